"""
The planning interfaces of the node: solve_path (a service and an action) and solve_batch.

/ik_service/solve_path is both a service and an action of that name; /ik_service/solve_batch
a service. They live on a companion node `<name>_planner` spun by a MultiThreadedExecutor of two
threads, so that a long path or batch never holds up /ik_service/solve, and an action's
cancel request is taken while its goal runs. Each callback is a boundary: nothing escapes
it, an unexpected error becomes FAILURE with its message.
"""

from ik_service.ros.planning import handle_batch, handle_path
from ik_service_interfaces.action import SolvePath as SolvePathAction
from ik_service_interfaces.srv import SolveBatch, SolvePath
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup


class Planner:
    """The path and batch interfaces of an IKServiceNode, on its planner companion."""

    def __init__(self, node, companion, qos):
        """Create the services (queue `qos`) and the action on `companion` for `node`."""
        self._node = node
        group = ReentrantCallbackGroup()
        name = node.resolve_service_name('~/solve_path')
        companion.create_service(SolvePath, name, self._on_path, qos_profile=qos,
                                 callback_group=group)
        companion.create_service(SolveBatch, node.resolve_service_name('~/solve_batch'),
                                 self._on_batch, qos_profile=qos,
                                 callback_group=group)
        self._action = ActionServer(
            companion, SolvePathAction, name, self._execute, callback_group=group,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal: CancelResponse.ACCEPT)

    def _failed(self, response, what, exc):
        """Fill `response` as an unexpected FAILURE of `what`; log it; return the response."""
        self._node.get_logger().error(f'{what} failed unexpectedly: {exc!r}')
        response.success = False
        response.error_code = response.FAILURE
        response.message = f'internal error: {exc!r}'
        return response

    def _path(self, request, response, progress=None):
        """Answer a path request or goal into `response`, keeping its last point."""
        session, settings, last = self._node.current()
        try:
            answer, solution = handle_path(session, settings.options, settings.values,
                                           request, response, last,
                                           self._node.collision_settings(settings.values),
                                           progress)
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            return self._failed(type(response)(), 'solve_path', exc)
        if solution is not None:
            self._node.remember(solution)
        return answer

    def _on_path(self, request, response):
        """Serve the solve_path service."""
        return self._path(request, response)

    def _on_batch(self, request, response):
        """Serve the solve_batch service."""
        session, settings, _ = self._node.current()
        try:
            return handle_batch(session, settings.options, settings.values, request,
                                response, self._node.collision_settings(settings.values))
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            return self._failed(SolveBatch.Response(), 'solve_batch', exc)

    def _execute(self, goal):
        """Run a path goal: feedback after every point, stop within one when canceled."""
        feedback = SolvePathAction.Feedback()

        def progress(done, total):
            if goal.is_cancel_requested:
                return False
            feedback.fraction, feedback.points_done, feedback.points = done / total, done, total
            goal.publish_feedback(feedback)
            return True

        answer = self._path(goal.request, SolvePathAction.Result(), progress)
        if goal.is_cancel_requested:
            goal.canceled()
        elif answer.success:
            goal.succeed()
        else:
            goal.abort()
        return answer
