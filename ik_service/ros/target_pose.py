"""
Target following: the ~/target_pose topic onto the pipeline's `follow`, joint states out.

The subscription (depth 1) runs on a companion thread of its own, so a stream faster than
the solver drops old targets instead of queueing them: the newest target is always the one
solved, and the service never waits on the stream. The real robot's joint states, when
following.joint_states_input_topic names them, are the warm start.
"""

from geometry_msgs.msg import PoseStamped
from ik_service.pipeline import run
from ik_service.pipeline.following import Follower
from ik_service.pipeline.requests import Request
from ik_service.ros.boundary import guard, StartupError
from ik_service.ros.conversions import joint_state_message, stamped_pose
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

# Targets: newest only, and best effort so that best-effort publishers (teleop devices) match
# as well as reliable ones.
TARGET_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


class TargetFollowing:
    """~/target_pose and the joint states of a host IKServiceNode."""

    def __init__(self, host, node, values, group, monitor):
        """
        Subscribe to ~/target_pose on `node` (the follower companion) and publish there.

        values: the parameter values at start (the read-only topic names); group: the
        callback group of the robot's joint states on `host`; monitor: the node's Monitor,
        told of every followed target (diagnostics, markers).
        Raises StartupError for a joint-state input that is the output (a feedback loop).
        """
        self._host, self._monitor = host, monitor
        self._follower = Follower()
        self._robot_joints = None
        output = host.resolve_topic_name(values['following.joint_states_output_topic'])
        self._joint_states = node.create_publisher(JointState, output, 10)
        node.create_subscription(PoseStamped, host.resolve_topic_name('~/target_pose'),
                                 self._on_target, TARGET_QOS)
        topic = values['following.joint_states_input_topic']
        if not topic:
            return
        if host.resolve_topic_name(topic) == output:
            raise StartupError(
                f"following.joint_states_input_topic '{output}' is the topic the node "
                'publishes on: set following.joint_states_output_topic to another topic to '
                'avoid a feedback loop')
        host.create_subscription(JointState, topic, self._on_robot_joints, 10,
                                 callback_group=group)

    def _on_robot_joints(self, message):
        """Keep the newest joint states of the real robot, by joint name."""
        self._robot_joints = dict(zip(message.name, message.position))

    @property
    def robot_joints(self):
        """Return the real robot's newest joints {name: value}, or None (none yet, or no input)."""
        return self._robot_joints

    def _on_target(self, message, info):
        """Follow one target pose; nothing escapes the callback (it would stop the spin)."""
        logger = self._host.get_logger()
        self._monitor.note_target(info['publication_sequence_number'])

        def refused(code, text):
            self._monitor.followed(None, None)
            logger.warn(f'target_pose rejected: {text}', throttle_duration_sec=1.0)

        guard(logger, 'following', lambda: self._follow(message), refused)

    def _follow(self, message):
        """Solve one target pose and publish its joint states (or nothing)."""
        context = self._host.call_context()
        followed = run.follow(context, request_of(message), self._follower)
        result, theta = followed.result, followed.theta
        self._monitor.followed(context.session, result)
        if not result.success:
            self._host.get_logger().warn(
                f'target_pose unreachable ({result.reason}, position error '
                f'{result.position_error:.3g} m); '
                + ('publishing the best effort' if theta is not None else 'nothing published'),
                throttle_duration_sec=1.0)
        if theta is not None:
            self._joint_states.publish(joint_state_message(
                followed.model, theta, self._host.get_clock().now().to_msg()))


def request_of(message):
    """Return the pipeline's Request of a target PoseStamped (collision.avoid decides)."""
    return Request(targets=(stamped_pose(message, 'target_pose'),))
