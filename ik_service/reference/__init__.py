"""
The reference implementation: the project's own URDF reader and numpy kinematics.

Independent of Pinocchio and urdfdom, and written to be read rather than to be fast:
- `urdf`: the one URDF reader of the project. Every URDF, from a file, a parameter or a
  topic, is read and checked here before Pinocchio builds it (`RobotModel` calls it);
- `numpy_backend`: `NumpyBackend`, forward kinematics and Jacobians by chaining the URDF's
  joint transforms, a `KinematicsBackend` like the production `PinocchioBackend`;
- `cross_check`: the load-time check that both backends agree on a robot the node loads
  (1e-9), so that a URDF feature one of the readers takes differently is refused, not served.
Tests and benchmarks compare against these too. Nothing here imports Pinocchio or ROS.
"""
