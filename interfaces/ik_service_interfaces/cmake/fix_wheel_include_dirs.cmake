# Repair the include directories of imported targets from ROS 2 PyPI wheels.
#
# The message wheels' exported `<pkg>__rosidl_generator_py` targets carry the
# Python and NumPy include directories of the manylinux machine that built
# them (/opt/python/cp311-cp311/...).  CMake refuses to use an imported target
# whose include directory does not exist.  Rather than creating those
# directories (which needs root), this replaces every missing Python or NumPy
# include directory of the targets imported so far by the ones of the Python
# found here, and drops any other missing directory.  On a regular ROS 2
# install every directory exists and nothing changes.

function(ik_service_interfaces_fix_wheel_include_dirs)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
  get_property(_targets DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
    PROPERTY IMPORTED_TARGETS)
  set(_fixed 0)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_new_dirs "")
    set(_changed FALSE)
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^\\$<" OR NOT IS_ABSOLUTE "${_dir}" OR EXISTS "${_dir}")
        list(APPEND _new_dirs "${_dir}")
      elseif(_dir MATCHES "numpy/(_core|core)/include$")
        list(APPEND _new_dirs ${Python3_NumPy_INCLUDE_DIRS})
        set(_changed TRUE)
      elseif(_dir MATCHES "/include/python3\\.[0-9]+$")
        list(APPEND _new_dirs ${Python3_INCLUDE_DIRS})
        set(_changed TRUE)
      else()
        message(STATUS "${_target}: dropping missing include directory ${_dir}")
        set(_changed TRUE)
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _new_dirs)
      set_target_properties(${_target} PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${_new_dirs}")
      math(EXPR _fixed "${_fixed} + 1")
    endif()
  endforeach()
  if(_fixed GREATER 0)
    message(STATUS "Repaired the include directories of ${_fixed} imported "
      "targets (Python ${Python3_INCLUDE_DIRS}, NumPy ${Python3_NumPy_INCLUDE_DIRS})")
  endif()
endfunction()
