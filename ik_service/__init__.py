"""ik_service: inverse kinematics for ROS 2 robots, a ROS-free core and a thin rclpy adapter."""
