cmake_minimum_required(VERSION 3.8)
project(hydroexo_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ActuatorState.msg"
  "msg/ValveCommand.msg"
  "msg/MotionIntent.msg"
  "msg/ControllerState.msg"
  "msg/PlantTruth.msg"
  "msg/PlantReport.msg"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)

# ============================================================================================
# BEGIN PyPI-wheel workaround (ROS 2 Jazzy from `ros-jazzy-*` wheels into a Python venv).
#
# Defect: the exported `<pkg>__rosidl_generator_py` imported targets of the PyPI wheels carry the
# include dirs of the wheels' build interpreter (/opt/python/cp311-cp311/include/python3.11), and
# CMake's generate step fails with "includes non-existent path". This block re-points every such
# imported target to this machine's Python and NumPy include dirs.
#
# Guard: it only acts when an imported target names a /opt/python/ include dir that does not exist
# on this machine, so in a normal colcon workspace on a real ROS 2 install it does nothing.
# -DHYDROEXO_PYPI_WHEEL_WORKAROUND=OFF disables it altogether.
# ============================================================================================
option(HYDROEXO_PYPI_WHEEL_WORKAROUND
  "Re-point wheel-exported imported targets that name missing /opt/python/ include dirs" ON)
if(HYDROEXO_PYPI_WHEEL_WORKAROUND)
  get_property(_hx_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  set(_hx_broken "")
  foreach(_hx_t IN LISTS _hx_targets)
    get_target_property(_hx_inc ${_hx_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(_hx_inc)
      foreach(_hx_dir IN LISTS _hx_inc)
        if(_hx_dir MATCHES "^/opt/python/" AND NOT EXISTS "${_hx_dir}")
          list(APPEND _hx_broken ${_hx_t})
          break()
        endif()
      endforeach()
    endif()
  endforeach()
  if(_hx_broken)
    find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
    foreach(_hx_t IN LISTS _hx_broken)
      set_target_properties(${_hx_t} PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
    endforeach()
    list(LENGTH _hx_broken _hx_n)
    message(STATUS "hydroexo_msgs: PyPI wheel workaround re-pointed ${_hx_n} imported target(s) to "
      "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
  endif()
endif()
# END PyPI-wheel workaround
# ============================================================================================

ament_package()
