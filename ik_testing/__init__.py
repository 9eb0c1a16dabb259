"""
The support code of test/ and benchmark/: one place for what both need.

Not part of the ik_service package: setup.py's find_packages excludes it and nothing of it
is installed. pytest finds it through `pythonpath = .` (setup.cfg); a benchmark script
puts the repository root on sys.path before importing it. Neither test/ nor benchmark/
imports the other.

- `ik_testing.robots`: the bundled and generated URDFs (`TREE`: every joint type),
  Pinocchio backends of the test robots (`backend_of`).
- `ik_testing.processes`: `ChildProcess` and `NodeProcess`, a real ik_node process with
  its output captured; `example_node`, `topic_node`.
- `ik_testing.clients`: `CallingClient`, the one rclpy client spun in a thread of its own
  (calls time out and return None), `RosClient` (calls fail the test), parameter helpers,
  `solve_request`, `wait_for`.
- `ik_testing.judge`: `RobotCheck`, the independent judge of answers (Pinocchio's plain
  model of the whole URDF, never ik_service's reduction), and `judge` of one response.
- `ik_testing.reliability`: hypothesis strategies of requests and targets, fault drills
  and bad parameter values, shared by the reliability tests and benchmark/reliability.py.
- `ik_testing.numeric`: central differences, duration percentiles.
"""
