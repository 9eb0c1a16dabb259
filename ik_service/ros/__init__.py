"""
The thin rclpy adapter: one module per interface, each mapping its messages and nothing else.

`solve_ik`, `solve_all`, `solve_path`, `solve_batch`, `apply_obstacles` and `target_pose`
map their messages onto the ROS-free request pipeline (`ik_service.pipeline`) and back,
inside the callback boundary (`boundary.serve`); `node` wires them, with the robot's source
(`robot_source`), the parameters (`parameters`) and what the node shows (`monitor`).
"""
