"""
SolvePath, as the service and the action ~/solve_path: the message onto the pipeline's `path`.

Both run on the planner companion (a MultiThreadedExecutor of two threads), so a long path
never holds up ~/solve, and an action's cancel request is taken while its goal runs.
`request_of` maps a request or goal to the pipeline's `Request`; `fill` maps a Planned into
the response or result.
"""

import time

from builtin_interfaces.msg import Duration
from ik_service.pipeline import run
from ik_service.pipeline.errors import code_of_reason
from ik_service.pipeline.options import PATH_FIELDS, SOLVER_FIELDS
from ik_service.pipeline.requests import Request
from ik_service.ros.boundary import serve
from ik_service.ros.conversions import stamped_pose
from ik_service.solvers.path import SUCCESS
from ik_service_interfaces.action import SolvePath as SolvePathAction
from ik_service_interfaces.srv import SolvePath
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from trajectory_msgs.msg import JointTrajectoryPoint


class SolvePathInterfaces:
    """The ~/solve_path service and action of a host IKServiceNode, on `node`."""

    def __init__(self, host, node, qos, group):
        """Create both on `node` (the planner companion) in callback `group`, queue `qos`."""
        self._host = host
        name = host.resolve_service_name('~/solve_path')
        node.create_service(SolvePath, name, self._on_call, qos_profile=qos,
                            callback_group=group)
        self._action = ActionServer(
            node, SolvePathAction, name, self._execute, callback_group=group,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal: CancelResponse.ACCEPT)

    def _answer(self, message, response, progress=None):
        """Answer a request or goal `message` into `response`, keeping its last point."""
        started = time.perf_counter()
        context = self._host.call_context()

        def call():
            planned = run.path(context, request_of(message), progress)
            if len(planned.path.theta) > 1:
                self._host.remember((planned.model, planned.path.theta[-1]))
            return fill(response, planned, started)

        return serve(self._host.get_logger(), 'solve_path', type(response), call)

    def _on_call(self, message, response):
        """Serve the solve_path service."""
        return self._answer(message, response)

    def _execute(self, goal):
        """Run a path goal: feedback after every point, stop within one when canceled."""
        feedback = SolvePathAction.Feedback()

        def progress(done, total):
            if goal.is_cancel_requested:
                return False
            feedback.fraction, feedback.points_done, feedback.points = done / total, done, total
            goal.publish_feedback(feedback)
            return True

        answer = self._answer(goal.request, SolvePathAction.Result(), progress)
        if goal.is_cancel_requested:
            goal.canceled()
        elif answer.success:
            goal.succeed()
        else:
            goal.abort()
        return answer


def request_of(message):
    """Return the pipeline's Request of a SolvePath request or goal."""
    return Request(
        tips=(message.tip_frame,),
        targets=tuple(stamped_pose(pose, f'waypoints[{i}]')
                      for i, pose in enumerate(message.waypoints)),
        seed_names=tuple(message.seed_names), seed_positions=tuple(message.seed_positions),
        settings={name: getattr(message, name) for name in SOLVER_FIELDS + PATH_FIELDS},
        collisions=message.collisions)


def _duration(seconds):
    """Return the builtin_interfaces/Duration of a time [s] >= 0."""
    whole = int(seconds)
    return Duration(sec=whole, nanosec=int(round((seconds - whole) * 1e9)))


def fill(response, planned, started):
    """Fill `response` (a SolvePath response or action result) from a Planned; return it."""
    model, path = planned
    trajectory = response.trajectory
    trajectory.joint_names = list(model.joint_names)
    trajectory.points = [JointTrajectoryPoint(positions=theta.tolist(),
                                              time_from_start=_duration(seconds))
                         for theta, seconds in zip(path.theta, path.times)]
    response.success = path.reason == SUCCESS
    response.error_code = int(code_of_reason(path.reason))
    response.message = path.message
    response.fraction = float(path.fraction)
    response.failed_waypoint = int(path.failed_waypoint)
    response.max_jump = float(path.max_jump)
    response.max_position_error = float(path.max_position_error)
    response.max_orientation_error = float(path.max_orientation_error)
    response.solve_time = time.perf_counter() - started
    return response
