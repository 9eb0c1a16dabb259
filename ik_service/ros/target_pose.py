"""
Target following: the ~/target_pose topic onto the pipeline's `follow`, commands out.

The subscription (depth 1) runs on a companion thread of its own, so a stream faster than
the solver drops old targets instead of queueing them: the newest target is always the one
solved, and the service never waits on the stream. The real robot's joint states, when
following.joint_states_input_topic names them, are the warm start.

What is published (`CommandOutput`, by following.output): with following.command_rate 0,
each solution as it is solved (JointState only); with a rate, a timer on the same thread
steps a `CommandStream` toward the latest solution and publishes one command a period,
within the following.* limits per second, braking and holding after
following.deadman_timeout without an answer.
"""

import time

from geometry_msgs.msg import PoseStamped
from ik_service.following import CommandStream, stream_limits
from ik_service.pipeline import run
from ik_service.pipeline.following import Follower
from ik_service.pipeline.requests import Request
from ik_service.pipeline.stages import measured, path_limits
from ik_service.ros import parameters
from ik_service.ros.boundary import guard, StartupError
from ik_service.ros.command_output import CommandOutput, OUTPUTS
from ik_service.ros.conversions import stamped_pose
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
        Raises StartupError for a joint-state input that is the output (a feedback loop), a
        bad following.* value, or a controller output without a command rate.
        """
        self._host, self._monitor = host, monitor
        self._follower = Follower()
        self._robot_joints = None
        output = check_following(host, values)
        self._output = CommandOutput(node, output, values)
        rate = values['following.command_rate']
        self._stream = CommandStream(1.0 / rate) if rate > 0 else None
        if self._stream is not None:
            node.create_timer(self._stream.period, self._on_tick)
        node.create_subscription(PoseStamped, host.resolve_topic_name('~/target_pose'),
                                 self._on_target, TARGET_QOS)
        topic = values['following.joint_states_input_topic']
        if topic:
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
        if theta is None:
            return
        model = followed.model
        if self._stream is None:
            self._output.publish(model, self._host.get_clock().now().to_msg(), theta)
            return
        values = context.values
        self._output.check(model)  # a bad joint order is told here, per target
        limits = stream_limits(path_limits(context, model), values['following.velocity_scaling'],
                               values['following.acceleration_scaling'],
                               values['following.max_jerk'], model)
        self._stream.aim(context.session, theta, limits, values['following.deadman_timeout'],
                         time.monotonic(), measured(model, context.robot_joints))

    def _on_tick(self):
        """Publish the command stream's next command (a timer of the follower's thread)."""
        logger = self._host.get_logger()
        guard(logger, 'the command stream', self._publish_step,
              lambda code, text: logger.error(f'no command published: {text}',
                                              throttle_duration_sec=1.0))

    def _publish_step(self):
        """Step the command stream one period and publish the command (nothing before aim)."""
        step = self._stream.step(time.monotonic())
        if step is None:
            return
        command = step.command
        self._output.publish(step.model, self._host.get_clock().now().to_msg(),
                             command.position, command.velocity, command.acceleration)


def check_following(host, values):
    """
    Return the resolved topic of following's output; StartupError if it cannot start.

    Refused: a bad following.* value, a controller output without a command rate, and a
    joint-state input that is the output (a feedback loop). host: the node resolving names.
    """
    for name in values:
        reason = name.startswith('following.') and parameters.check(name, values[name])
        if reason:
            raise StartupError(reason)
    kind = values['following.output']
    if values['following.command_rate'] == 0 and kind != 'joint_state':
        raise StartupError(
            f"following.output '{kind}' feeds a controller, which needs a smoothed command "
            'stream: set following.command_rate (e.g. 100.0 Hz)')
    output = host.resolve_topic_name(values[OUTPUTS[kind][1]])
    topic = values['following.joint_states_input_topic']
    if topic and host.resolve_topic_name(topic) == output:
        raise StartupError(
            f"following.joint_states_input_topic '{output}' is the topic the node "
            'publishes on: set following.joint_states_output_topic to another topic to '
            'avoid a feedback loop')
    return output


def request_of(message):
    """Return the pipeline's Request of a target PoseStamped (collision.avoid decides)."""
    return Request(targets=(stamped_pose(message, 'target_pose'),))
