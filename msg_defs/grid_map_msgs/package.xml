<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>grid_map_msgs</name>
  <version>2.2.1</version>
  <description>Definition of the multi-layered grid map message type: the GridMap and GridMapInfo
    messages of ANYbotics/grid_map (branch jazzy, 2.2.1), vendored by rover_stability for machines
    without a grid_map_msgs install (services left out).</description>
  <maintainer email="rover-stability@example.com">rover_stability maintainers</maintainer>
  <license>BSD</license>
  <url type="repository">https://github.com/ANYbotics/grid_map</url>
  <author email="pfankhauser@anybotics.com">Péter Fankhauser</author>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
