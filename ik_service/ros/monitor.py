"""
What the node shows about itself: /diagnostics, ~/markers and ~/obstacle_markers.

`Monitor` runs on the monitor companion's thread: a 1 Hz /diagnostics timer and the markers
timer (at most markers.max_rate). The solving threads only hand their outcomes over
(`solved`, `followed`: a window of figures, a marker offer under a lock), so they never
build a message here. ~/obstacle_markers is published with every new scene (under the
scene's lock, in order).
"""

from diagnostic_msgs.msg import DiagnosticArray
from ik_service.pipeline.errors import Code
from ik_service.pipeline.groups import group_tips
from ik_service.pipeline.requests import Request
from ik_service.ros import diagnostics
from ik_service.ros.conversions import CODE_NAMES
from ik_service.ros.markers import MarkerPublisher, obstacle_markers
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

# Markers: the newest array, kept for a late RViz.
MARKER_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Monitor:
    """The diagnostics and markers of a host IKServiceNode, drawn on `node`'s thread."""

    def __init__(self, host, node, values):
        """Create the publishers and timers on `node` (the monitor companion)."""
        self._host = host
        self._solves = diagnostics.Window()
        self._followed = diagnostics.Window()
        self._markers = MarkerPublisher(node.create_publisher(
            MarkerArray, host.resolve_topic_name('~/markers'), MARKER_QOS), host.get_clock())
        self._marker_timer = node.create_timer(1.0, self._draw_markers)
        self._obstacle_markers = host.create_publisher(
            MarkerArray, host.resolve_topic_name('~/obstacle_markers'), MARKER_QOS)
        self.schedule_markers(values['markers.max_rate'])
        self._diagnostics = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        node.create_timer(1.0, self._publish_diagnostics)

    def _drawing(self):
        """Return whether markers are drawn (markers.max_rate > 0)."""
        return self._host.call_context().values['markers.max_rate'] > 0

    def solved(self, session, request, answer):
        """Take a SolveIK answer to `request` on `session` (any thread)."""
        self._solves.record(answer.success, answer.solve_time, answer.error_code,
                            answer.message)
        if answer.positions and self._drawing():
            tips = group_tips(session, Request(tips=(request.tip_frame,), group=request.group))
            self._markers.offer(session, (tips[0] or session.tip_frame,)
                                + tuple(request.extra_tip_frames), answer.positions,
                                answer.tip_errors, answer.success)

    def note_target(self, sequence):
        """Take the publication sequence number of a followed target (drops are counted)."""
        self._followed.note_sequence(sequence)

    def followed(self, session, result):
        """Take a followed target's IKResult on `session`, or (None, None) for a refused one."""
        if result is None:
            self._followed.record(False)
            return
        self._followed.record(result.success, result.elapsed)
        if self._drawing():
            self._markers.offer(session, (session.tip_frame,), result.theta,
                                result.tip_errors, result.success)

    def publish_obstacles(self, scene):
        """Publish `scene` on ~/obstacle_markers (latched)."""
        self._obstacle_markers.publish(obstacle_markers(scene,
                                                        self._host.get_clock().now().to_msg()))

    def schedule_markers(self, max_rate):
        """Draw the markers `max_rate` times a second [Hz] on their timer (0: never)."""
        if max_rate > 0:
            self._marker_timer.timer_period_ns = int(1e9 / max_rate)
            self._marker_timer.reset()
        else:
            self._marker_timer.cancel()

    def _draw_markers(self):
        """Publish the markers of the newest outcome (the marker timer); never raises."""
        try:
            self._markers.flush()
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self._host.get_logger().error(f'markers failed: {exc!r}',
                                          throttle_duration_sec=10.0)

    def _publish_diagnostics(self):
        """Publish /diagnostics: the model, the solves and the following (a timer, 1 Hz)."""
        try:
            host = self._host
            context = host.call_context()
            name = host.get_fully_qualified_name()
            self._diagnostics.publish(diagnostics.diagnostic_array(
                host.get_clock().now().to_msg(), [
                    diagnostics.model_status(name, context.session, context.options),
                    diagnostics.solver_status(name, self._solves.snapshot(), CODE_NAMES,
                                              int(Code.FAILURE)),
                    diagnostics.following_status(name, self._followed.snapshot()),
                    diagnostics.collision_status(
                        name, context.session, context.values['collision.avoid'],
                        context.values['collision.padding'], context.scene)]))
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self._host.get_logger().error(f'diagnostics failed: {exc!r}',
                                          throttle_duration_sec=10.0)
