# Work-around for a defect of the ROS 2 Jazzy PyPI wheels.
#
# The exported targets `<pkg>::<pkg>__rosidl_generator_py` of several wheel message packages
# (std_msgs, geometry_msgs, builtin_interfaces, ...; files
# `<prefix>/share/<pkg>/cmake/export_<pkg>__rosidl_generator_pyExport.cmake`) list
# INTERFACE_INCLUDE_DIRECTORIES under `/opt/python/cp311-cp311/...`, the wheel build host.
# CMake's generate step then fails with "Imported target ... includes non-existent path".
#
# Dropping the non-existent entries from the imported targets is safe: rosidl_generator_py adds
# the local Python and NumPy include directories to the generated library itself.
# This never creates those paths and never edits files outside the build tree.
#
# Usage (at the END of CMakeLists.txt, after ament_package()):
#   include(cmake/drop_missing_include_dirs.cmake)
#   drop_missing_include_dirs_deferred()

function(drop_missing_include_dirs)
  get_property(_targets DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  set(_dropped_total 0)
  foreach(_target IN LISTS _targets)
    foreach(_prop INTERFACE_INCLUDE_DIRECTORIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES)
      get_target_property(_dirs "${_target}" ${_prop})
      if(NOT _dirs)
        continue()
      endif()
      set(_kept "")
      set(_changed FALSE)
      foreach(_dir IN LISTS _dirs)
        # Keep generator expressions and relative entries untouched; drop only absolute paths
        # that do not exist on this machine.
        if(_dir MATCHES "^\\$<" OR NOT IS_ABSOLUTE "${_dir}" OR EXISTS "${_dir}")
          list(APPEND _kept "${_dir}")
        else()
          set(_changed TRUE)
          math(EXPR _dropped_total "${_dropped_total} + 1")
          message(VERBOSE "drop_missing_include_dirs: ${_target}: dropping ${_dir}")
        endif()
      endforeach()
      if(_changed)
        set_property(TARGET "${_target}" PROPERTY ${_prop} "${_kept}")
      endif()
    endforeach()
  endforeach()
  message(STATUS
    "drop_missing_include_dirs: dropped ${_dropped_total} non-existent include dir(s) of imported targets")
endfunction()

# Run drop_missing_include_dirs() at the end of this directory's configure step, after every
# find_package() (including those done inside ament/rosidl macros) has created its targets.
macro(drop_missing_include_dirs_deferred)
  cmake_language(DEFER DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" CALL drop_missing_include_dirs)
endmacro()
