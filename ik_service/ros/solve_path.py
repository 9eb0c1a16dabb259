"""
SolvePath, as the service and the action ~/solve_path: the message onto the pipeline's `path`.

Both run on the planner companion (a MultiThreadedExecutor of two threads), so a long path
never holds up ~/solve, and an action's cancel request is taken while its goal runs.
`request_of` maps a request or goal to the pipeline's `Request`; `fill` maps a Planned into
the response or result.
"""

import time

from ik_service.pipeline import run
from ik_service.pipeline.errors import code_of_reason
from ik_service.pipeline.options import PATH_FIELDS, SOLVER_FIELDS
from ik_service.pipeline.requests import Request
from ik_service.ros.boundary import serve
from ik_service.ros.conversions import Converted, fill_trajectory, stamped_pose
from ik_service.solvers.path import SUCCESS
from ik_service_interfaces.action import SolvePath as SolvePathAction
from ik_service_interfaces.srv import SolvePath
from rclpy.action import ActionServer, CancelResponse, GoalResponse


class SolvePathInterfaces:
    """The ~/solve_path service and action of a host IKServiceNode, on `node`."""

    def __init__(self, host, node, qos, group, lanes):
        """
        Create both on `node` (the planner companion) in callback `group`, queue `qos`.

        lanes: the node's `Lanes`: a goal runs on the long lane, a service call on the short.
        """
        self._host, self._node, self._lanes = host, node, lanes
        name = host.resolve_service_name('~/solve_path')
        node.create_service(SolvePath, name, self._on_call, qos_profile=qos,
                            callback_group=group)
        # the action's own services and topics queue as deep as the node's services (the
        # default depth 10 dropped the goals of a burst: 11 of 50 were answered)
        self._action = ActionServer(
            node, SolvePathAction, name, self._execute, callback_group=group,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal: CancelResponse.ACCEPT,
            goal_service_qos_profile=qos, result_service_qos_profile=qos,
            cancel_service_qos_profile=qos)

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

    async def _on_call(self, message, response):
        """Serve the solve_path service, on the short lane."""
        stopping = self._lanes.stopping
        return await self._lanes.run(
            self._node, lambda: self._answer(message, response,
                                             lambda done, total: not stopping.is_set()),
            long=False)

    async def _execute(self, goal):
        """Run a path goal on the long lane: feedback after every point, stop when canceled."""
        feedback = SolvePathAction.Feedback()
        stopping = self._lanes.stopping

        def progress(done, total):
            if goal.is_cancel_requested or stopping.is_set():
                return False
            feedback.fraction, feedback.points_done, feedback.points = done / total, done, total
            goal.publish_feedback(feedback)
            return True

        answer = await self._lanes.run(
            self._node, lambda: self._answer(goal.request, SolvePathAction.Result(), progress),
            long=True)
        # the status says what the result says: a path stopped by the cancel is CANCELED
        # with PREEMPTED and its points so far; one that ended before the cancel took
        # effect keeps its own ending (succeeded, or aborted with its code)
        if answer.error_code == answer.PREEMPTED:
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
        targets=Converted(message.waypoints,
                          lambda i, pose: stamped_pose(pose, f'waypoints[{i}]')),
        seed_names=tuple(message.seed_names), seed_positions=tuple(message.seed_positions),
        settings={name: getattr(message, name) for name in SOLVER_FIELDS + PATH_FIELDS},
        collisions=message.collisions, group=message.group)


def fill(response, planned, started):
    """Fill `response` (a SolvePath response or action result) from a Planned; return it."""
    model, path = planned
    fill_trajectory(response.trajectory, model, path)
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
