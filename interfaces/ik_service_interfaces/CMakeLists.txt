cmake_minimum_required(VERSION 3.22)
project(ik_service_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(shape_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Obstacle.msg"
  "msg/Obstacles.msg"
  "srv/ApplyObstacles.srv"
  "srv/SolveIK.srv"
  "srv/SolveAll.srv"
  "srv/SolvePath.srv"
  "srv/SolveBatch.srv"
  "action/SolvePath.action"
  DEPENDENCIES geometry_msgs sensor_msgs shape_msgs std_msgs trajectory_msgs action_msgs
)

# ROS 2 from PyPI wheels: their exported targets name the include directories
# of the machine that built them.  Repair those that do not exist here; a
# no-op on a regular ROS 2 install.
include(cmake/fix_wheel_include_dirs.cmake)
ik_service_interfaces_fix_wheel_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
