"""
The oracle: the project's own numpy kinematics, and the load-time cross-check against it.

Independent of Pinocchio, and written to be read rather than to be fast. It reads the URDF
tree of the core's one reader (`ik_service.core.urdf`); the core never imports this package.
- `numpy_backend`: `NumpyBackend`, forward kinematics and Jacobians by chaining the URDF's
  joint transforms, a `KinematicsBackend` like the production `PinocchioBackend`;
- `cross_check`: the load-time check that both backends agree on a robot the node loads
  (1e-9), so that a URDF feature one of the readers takes differently is refused, not served.
Tests and benchmarks compare against these too. Nothing here imports Pinocchio or ROS.
"""
