"""
The request pipeline of the node: every interface's request goes through it, ROS-free.

A SolveIK call, top to bottom:
1. the interface module (`ik_service.ros.solve_ik`) maps the message to a `Request`, and
   its callback runs inside `ik_service.ros.boundary.serve`;
2. the pipeline (`run.solve`) runs the stages (`stages`): the robot (the session), the
   tips and frames, the seed, the options (`options`: one table, one "take the parameter"
   rule), the collision checker;
3. the session (`ik_service.session.RobotSession`) gives the model and this thread's solver;
4. the solver (`ik_service.solvers.Solver.solve`) returns an IKResult;
5. back in the interface module, the result fills the response; a request the pipeline
   refused became a code and a message by the one error map (`errors.error_of`).

Modules: `requests` (Request, StampedPose, Context), `errors` (Code, RequestError,
error_of), `options` (the planning option table and the request fields), `stages`, `run`
(solve, path, batch, solve_all, follow), `closed_forms` and `following` (state kept
between calls).
"""
