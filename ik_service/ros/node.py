"""
The ik_service node: the SolveIK service, target following and joint-state publishing.

Executors, callback groups and threads:
- a MultiThreadedExecutor runs the service in a reentrant group (several calls are
  served at once), the parameter services in the default group, and robot_description
  and the robot's joint states in a third group;
- target following runs on its own thread: a companion node `<name>_follower` (same
  namespace, no parameters of its own) holds the target subscription (depth 1) and the
  joint-state publisher, spun by a SingleThreadedExecutor. rclpy's MultiThreadedExecutor
  delivered stream messages 2 ms to 1 s late here, its single-threaded one in about
  1.5 ms; this way the stream and the service never wait on each other.
Shared state is an immutable RobotSession and a settings snapshot, both replaced by
reference (atomic in Python); each thread has its own Pinocchio data (see RobotSession).
"""

import collections
import os
import signal
import sys
import threading

from geometry_msgs.msg import PoseStamped
from ik_service.core import IKError
from ik_service.ros import parameters
from ik_service.ros.conversions import joint_state_message, RequestError
from ik_service.ros.follower import Follower
from ik_service.ros.resources import resolve_path
from ik_service.ros.service import handle, options_from_parameters
from ik_service.session import RobotSession
from ik_service_interfaces.srv import SolveIK
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import String


Settings = collections.namedtuple('Settings', 'values options')


class StartupError(Exception):
    """The node cannot start: a bad URDF, an unknown frame, a feedback loop."""


class IKServiceNode(Node):
    """The ROS adapter: messages in, core calls, messages out; no IK logic here."""

    def __init__(self, **kwargs):
        """Declare parameters, load the robot if one is named, create the interfaces."""
        super().__init__('ik_service', **kwargs)
        values = parameters.declare_all(self)
        self._session = None
        self._pending = None
        self._last_solution = None
        self._solution_lock = threading.Lock()
        self._follower = Follower()
        self._robot_joints = None
        try:
            self._settings = Settings(values, options_from_parameters(values))
            self._session = self._session_from_parameters(values)
        except IKError as exc:
            raise StartupError(str(exc)) from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        service_group = ReentrantCallbackGroup()
        input_group = MutuallyExclusiveCallbackGroup()
        self.create_service(SolveIK, '~/solve', self._on_solve, callback_group=service_group)
        self._follow_node = rclpy.create_node(
            f'{self.get_name()}_follower', namespace=self.get_namespace(),
            context=self.context, use_global_arguments=False, start_parameter_services=False)
        self._joint_states = self._follow_node.create_publisher(
            JointState, self.resolve_topic_name(values['following.joint_states_output_topic']),
            10)
        self._follow_node.create_subscription(
            PoseStamped, self.resolve_topic_name('~/target_pose'), self._on_target,
            QoSProfile(depth=1))
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, values['robot_description_topic'],
                                 self._on_robot_description, latched,
                                 callback_group=input_group)
        self._subscribe_robot_joints(input_group, values)
        self._follow_stop = threading.Event()
        self._follow_thread = threading.Thread(target=self._spin_follower, name='ik_follow',
                                               daemon=True)
        self._follow_thread.start()
        if self._session is not None:
            self._log_model('loaded')
        else:
            topic = values['robot_description_topic']
            self.get_logger().info(f"no robot named by parameters: waiting on '{topic}'")

    def _subscribe_robot_joints(self, group, values):
        """Subscribe to the real robot's joint states, refusing a feedback loop."""
        topic = values['following.joint_states_input_topic']
        if not topic:
            return
        resolved_in = self.resolve_topic_name(topic)
        resolved_out = self.resolve_topic_name(values['following.joint_states_output_topic'])
        if resolved_in == resolved_out:
            raise StartupError(
                f"following.joint_states_input_topic '{resolved_in}' is the topic the node "
                'publishes on: set following.joint_states_output_topic to another topic to '
                'avoid a feedback loop')
        self.create_subscription(JointState, topic, self._on_robot_joints, 10,
                                 callback_group=group)

    def _session_from_parameters(self, values):
        """Return the RobotSession the parameters name, or None if they name no robot."""
        urdf, source = values['robot_description'], 'the robot_description parameter'
        if not urdf and values['robot_description_file']:
            path = resolve_path(values['robot_description_file'])
            try:
                with open(path, encoding='utf-8') as stream:
                    urdf = stream.read()
            except OSError as exc:
                raise IKError(f"cannot read robot_description_file '{path}': "
                              f'{exc.strerror}') from None
            source = path
        if not urdf:
            return None
        return RobotSession(urdf, values['base_frame'], values['tip_frame'], source)

    def _log_model(self, verb):
        """Log the loaded robot in one line."""
        model = self._session.model
        self.get_logger().info(
            f'{verb} robot from {self._session.source}: base {model.base_frame}, tip '
            f'{model.tip_frames[0]}, {model.m} joints {list(model.joint_names)}')

    def _on_set_parameters(self, changes):
        """Validate a parameter change as a whole: new options, and the new robot if any."""
        candidate = dict(self._settings.values)
        for change in changes:
            reason = parameters.check(change.name, change.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            candidate[change.name] = change.value
        self._pending = None
        session = self._session
        try:
            options = options_from_parameters(candidate)
            if any(c.name in parameters.MODEL_PARAMETERS for c in changes):
                session = self._session_from_parameters(candidate)
        except IKError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if session is None and self._session is not None:
            return SetParametersResult(
                successful=False, reason='that leaves no robot: name a robot_description '
                'or a robot_description_file')
        self._pending = (Settings(candidate, options), session)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, changes):
        """Apply the change validated just before, at once: settings and robot together."""
        if self._pending is None:
            return
        (self._settings, session), self._pending = self._pending, None
        if session is not self._session:
            self._session = session
            self._log_model('swapped to')

    def _on_robot_description(self, message):
        """Load a robot from the topic when no parameter names one; keep the old on error."""
        values = self._settings.values
        if values['robot_description'] or values['robot_description_file']:
            self.get_logger().info('robot_description topic ignored: a parameter names the '
                                   'robot', once=True)
            return
        try:
            session = RobotSession(message.data, values['base_frame'], values['tip_frame'],
                                   'the robot_description topic')
        except IKError as exc:
            self.get_logger().error(f'robot_description from the topic rejected: {exc}')
            return
        verb = 'loaded' if self._session is None else 'swapped to'
        self._session = session
        self._log_model(verb)

    def _on_robot_joints(self, message):
        """Keep the newest joint states of the real robot, by joint name."""
        self._robot_joints = dict(zip(message.name, message.position))

    def _robot_theta(self, session):
        """Return the real robot's joints (m,) for `session`, or None if unknown."""
        joints = self._robot_joints
        if joints is None:
            return None
        try:
            theta = np.array([joints[n] for n in session.model.joint_names], dtype=float)
        except KeyError:
            return None
        return theta if np.all(np.isfinite(theta)) else None

    def _on_solve(self, request, response):
        """Serve /ik_service/solve; every failure becomes an error code, never an exception."""
        session, options = self._session, self._settings.options
        try:
            with self._solution_lock:
                last = self._last_solution
            answer, solution = handle(session, options, request, last,
                                      self.get_clock().now().to_msg())
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self.get_logger().error(f'solve failed unexpectedly: {exc!r}')
            answer, solution = response, None
            answer.success = False
            answer.error_code = SolveIK.Response.FAILURE
            answer.message = f'internal error: {exc!r}'
        if solution is not None:
            with self._solution_lock:
                self._last_solution = solution
        return answer

    def _spin_follower(self):
        """Spin the follower node on this thread until the node is destroyed."""
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self._follow_node)
        try:
            spin_until(executor, self._follow_stop)
        finally:
            executor.shutdown(timeout_sec=1.0)

    def destroy_node(self):
        """Stop the following thread and the follower node, then destroy the node."""
        self._follow_stop.set()
        self._follow_thread.join(timeout=5.0)
        self._follow_node.destroy_node()
        return super().destroy_node()

    def _on_target(self, message):
        """Follow one target pose; nothing escapes the callback (it would stop the spin)."""
        try:
            self._follow(message)
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self.get_logger().error(f'following failed unexpectedly: {exc!r}')

    def _follow(self, message):
        """Follow one target pose: solve it and publish joint states."""
        session, settings = self._session, self._settings
        if session is None:
            self.get_logger().warn('target_pose ignored: no robot model loaded',
                                   throttle_duration_sec=2.0)
            return
        try:
            theta, result = self._follower.update(session, settings.options, settings.values,
                                                  message, self._robot_theta(session))
        except (RequestError, IKError) as exc:
            self.get_logger().warn(f'target_pose rejected: {exc}', throttle_duration_sec=1.0)
            return
        if not result.success:
            self.get_logger().warn(
                f'target_pose unreachable ({result.reason}, position error '
                f'{result.position_error:.3g} m); '
                + ('publishing the best effort' if theta is not None else 'nothing published'),
                throttle_duration_sec=1.0)
        if theta is not None:
            self._joint_states.publish(
                joint_state_message(session.model, theta, self.get_clock().now().to_msg()))


def spin_until(executor, stop):
    """
    Spin until `stop` is set (by SIGINT or SIGTERM) or the context is shut down.

    The node handles both signals itself, in Python: the executor wakes at least every
    0.1 s, so a signal is acted on within that time whatever the executor was waiting
    for (rclpy's own handler could leave a waiting MultiThreadedExecutor asleep).
    """
    try:
        while not stop.is_set() and rclpy.ok(context=executor.context):
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass


def main(args=None):
    """Run the node until SIGINT or SIGTERM; exit 1 with one log line if it cannot start."""
    stop = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: stop.set())
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = MultiThreadedExecutor(num_threads=max(4, os.cpu_count() or 1))
    code = 0
    try:
        node = IKServiceNode()
        executor.add_node(node)
        spin_until(executor, stop)
    except StartupError as exc:
        rclpy.logging.get_logger('ik_service').fatal(f'cannot start: {exc}')
        code = 1
    finally:
        executor.shutdown(timeout_sec=5.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
