# grid_map_msgs as ANYbotics/grid_map publishes it for ROS 2 Jazzy (branch jazzy, 2.2.1): the two
# messages field for field (the .msg files are the upstream text), so a real elevation-map
# publisher's GridMap has the same RIHS01 type hash. Built by `make setup` only when no
# grid_map_msgs is on the underlay. Upstream's services and its grid_map_cmake_helpers are left out:
# the monitor subscribes the message and nothing else.
cmake_minimum_required(VERSION 3.20)
project(grid_map_msgs C CXX)

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GridMapInfo.msg"
  "msg/GridMap.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

# Wheel defect work-around (rover_stability_msgs' file, the one copy); must come last.
include("${CMAKE_CURRENT_SOURCE_DIR}/../rover_stability_msgs/cmake/drop_missing_include_dirs.cmake")
drop_missing_include_dirs_deferred()
