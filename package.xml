<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ik_service</name>
  <version>0.1.0</version>
  <description>
    Inverse kinematics as a ROS 2 service: loads any URDF into Pinocchio,
    solves with Jacobian-transpose, Gauss-Newton, damped least squares,
    Levenberg-Marquardt or regularized Newton, serves /ik_service/solve,
    follows target poses and publishes joint states.
  </description>
  <maintainer email="ik_service@example.com">ik_service developers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>
  <depend>shape_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rcl_interfaces</depend>
  <depend>action_msgs</depend>
  <depend>ik_service_interfaces</depend>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- TOPP-RA path timing (ik_service.solvers.timing): pip's toppra. -->
  <exec_depend>python3-toppra-pip</exec_depend>
  <!-- Jerk-limited command streams (ik_service.following): pip's ruckig. -->
  <exec_depend>python3-ruckig-pip</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- Pinocchio: the `pin` wheel in the venv, ros-jazzy-pinocchio on a ROS install. -->
  <exec_depend>pinocchio</exec_depend>
  <!-- coal (hpp-fcl): the collision checks, with Pinocchio (the pin wheel ships it). -->
  <exec_depend>coal</exec_depend>
  <!-- For launch/ik_service.launch.py. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- For the launch file's rviz:=true. -->
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- The robots of the tests (Panda, UR5, ...): example-robot-data. -->
  <test_depend>example-robot-data</test_depend>
  <!-- MoveIt's interfaces (/compute_ik ...) are served when moveit_msgs imports: optional at
       run time (moveit.require makes it required), so only the tests depend on it. -->
  <test_depend>moveit_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
