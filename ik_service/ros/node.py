"""
The ik_service node: the SolveIK service, target following, joint states, markers, diagnostics.

Executors, callback groups and threads (four, so that service calls, parameter changes and
the target stream never wait on one another):
- a MultiThreadedExecutor runs the node itself: the parameter services in the default
  callback group, robot_description and the robot's joint states in a second group;
- the solve service runs on its own thread: a companion node `<name>_solver` (same
  namespace, no parameters of its own) holds `~/solve` (the node's name, resolved with
  its remappings), spun by a SingleThreadedExecutor. Calls are answered one at a time, in
  order, each within its timeout: the solver holds the GIL for its first millisecond
  anyway, so concurrent calls would not run faster, and handing each call from the
  MultiThreadedExecutor's waiting thread to a worker cost 0.2 ms of a 1 ms round trip here;
- target following runs on a third thread: a companion node `<name>_follower` holds the
  target subscription (depth 1) and the joint-state publisher, spun the same way.
  rclpy's MultiThreadedExecutor delivered stream messages 2 ms to 1 s late here;
- the markers and /diagnostics timers run on a fourth: a companion `<name>_monitor`, spun
  the same way (a wake of the node's MultiThreadedExecutor costs about 1 ms of the GIL,
  which a 10 Hz timer there would take from the other threads).
Shared state is an immutable RobotSession and a settings snapshot, both replaced by
reference (atomic in Python); each thread has its own Pinocchio data (see RobotSession).

Robots: from the robot_description parameter, else robot_description_file, else the
robot_description topic; the last URDF taken from the topic stays the source when base_frame
or tip_frame change live. Every load goes through `_load`: a URDF that cannot be read, fails
the tree checks or the cross-check, or breaks anything else is refused with its reason (in the
parameter reply and the log) and the old robot keeps serving; at start-up it is one
"cannot start" line and exit code 1.
"""

import collections
import os
import signal
import sys
import threading

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from ik_service.collision.scene import Scene
from ik_service.core import IKError, URDFError
from ik_service.core.urdf import read_urdf_file
from ik_service.ros import diagnostics, parameters
from ik_service.ros.collisions import apply_obstacles, CollisionSettings
from ik_service.ros.conversions import CODE_NAMES, joint_state_message, RequestError
from ik_service.ros.follower import Follower
from ik_service.ros.markers import MarkerPublisher, obstacle_markers
from ik_service.ros.planner import Planner
from ik_service.ros.resources import package_dirs, resolve_path
from ik_service.ros.service import handle, options_from_parameters
from ik_service.ros.solve_all import SolveAllService
from ik_service.session import NO_COLLISION_GEOMETRY, RobotSession
from ik_service_interfaces.msg import Obstacles
from ik_service_interfaces.srv import ApplyObstacles, SolveIK
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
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
from visualization_msgs.msg import MarkerArray


Settings = collections.namedtuple('Settings', 'values options')

# Calls are answered one at a time: up to 100 requests (and replies) wait in line, where the
# services default (keep last 10) would drop requests of an eleventh concurrent caller.
SERVICE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# Targets: newest only, and best effort so that best-effort publishers (teleop devices) match
# as well as reliable ones.
TARGET_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
# Obstacles: every operation, in order, kept for a late node (a publisher's history).
OBSTACLES_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Markers: the newest array, kept for a late RViz.
MARKER_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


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
        self._topic_urdf = None
        self._topic_srdf = None
        self._scene = None
        self._scene_lock = threading.Lock()
        self._solves = diagnostics.Window()
        self._followed = diagnostics.Window()
        try:
            self._settings = Settings(values, options_from_parameters(values))
            self._session = self._session_from_parameters(values)
        except IKError as exc:
            raise StartupError(str(exc)) from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        input_group = MutuallyExclusiveCallbackGroup()
        self._companions = []
        self._warm_ups = []
        solver_node = self._companion('solver')
        solver_node.create_service(
            SolveIK, self.resolve_service_name('~/solve'), self._on_solve,
            qos_profile=SERVICE_QOS)
        # ~/solve_all on the same thread: its closed forms hold Pinocchio Data of their own
        SolveAllService(lambda: self._session).serve(
            solver_node, self.resolve_service_name('~/solve_all'), SERVICE_QOS)
        self._planner = Planner(self, self._companion('planner', threads=2), SERVICE_QOS)
        follow_node = self._companion('follower')
        monitor = self._companion('monitor')
        self._markers = MarkerPublisher(monitor.create_publisher(
            MarkerArray, self.resolve_topic_name('~/markers'), MARKER_QOS), self.get_clock())
        self._marker_timer = monitor.create_timer(1.0, self._draw_markers)
        self._obstacle_markers = self.create_publisher(
            MarkerArray, self.resolve_topic_name('~/obstacle_markers'), MARKER_QOS)
        self._schedule_markers(values['markers.max_rate'])
        self._diagnostics = monitor.create_publisher(DiagnosticArray, '/diagnostics', 10)
        monitor.create_timer(1.0, self._publish_diagnostics)
        self._joint_states = follow_node.create_publisher(
            JointState, self.resolve_topic_name(values['following.joint_states_output_topic']),
            10)
        follow_node.create_subscription(
            PoseStamped, self.resolve_topic_name('~/target_pose'), self._on_target,
            TARGET_QOS)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, values['robot_description_topic'],
                                 self._on_robot_description, latched,
                                 callback_group=input_group)
        self.create_subscription(String, values['robot_description_semantic_topic'],
                                 self._on_robot_description_semantic, latched,
                                 callback_group=input_group)
        self.create_service(ApplyObstacles, self.resolve_service_name('~/apply_obstacles'),
                            self._on_apply_obstacles, callback_group=input_group)
        self.create_subscription(Obstacles, self.resolve_topic_name('~/obstacles'),
                                 self._on_obstacles, OBSTACLES_QOS, callback_group=input_group)
        self._subscribe_robot_joints(input_group, values)
        if self._session is not None:
            # before the threads start: their first callback is the warm-up, not a call
            self._model_loaded('loaded')
        else:
            topic = values['robot_description_topic']
            self.get_logger().info(f"no robot named by parameters: waiting on '{topic}'")
        for _, _, thread in self._companions:
            thread.start()

    def _companion(self, role, threads=1):
        """
        Return a companion node `<name>_<role>` with an executor and a thread.

        threads: 1, a SingleThreadedExecutor; more, a MultiThreadedExecutor of that many
        (for callbacks that must run while another one does, such as an action's cancel).
        Same namespace and context, no parameters and no global arguments of its own (names
        are resolved by this node, remappings included). The thread starts at the end of
        __init__; `destroy_node` stops it.
        """
        node = rclpy.create_node(
            f'{self.get_name()}_{role}', namespace=self.get_namespace(), context=self.context,
            use_global_arguments=False, start_parameter_services=False)
        executor = (SingleThreadedExecutor(context=self.context) if threads == 1 else
                    MultiThreadedExecutor(num_threads=threads, context=self.context))
        executor.add_node(node)
        thread = threading.Thread(target=spin, args=(executor,), name=f'ik_{role}', daemon=True)
        self._companions.append((node, executor, thread))
        self._warm_ups.append(node.create_guard_condition(self._warm_up))
        return node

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
        """
        Return the RobotSession the parameters name (or the topic's last URDF), or None.

        Raises IKError with the reason for anything that stops the robot from loading.
        """
        urdf, source = values['robot_description'], 'the robot_description parameter'
        if not urdf and values['robot_description_file']:
            source = resolve_path(values['robot_description_file'])
            urdf = read_urdf_file(source, values['robot_description_file_max_bytes'])
        elif not urdf and self._topic_urdf is not None:
            urdf, source = self._topic_urdf, 'the robot_description topic'
        if not urdf:
            return None
        srdf = values['robot_description_semantic']
        if not srdf and values['robot_description_semantic_file']:
            srdf = read_urdf_file(resolve_path(values['robot_description_semantic_file']),
                                  values['robot_description_file_max_bytes'])
        elif not srdf:
            srdf = self._topic_srdf
        return _load(urdf, values, source, srdf)

    def _model_loaded(self, verb):
        """Log the robot just loaded, warn of a doubtful set-up, warm every solving thread."""
        session = self._session
        model = session.model
        logger = self.get_logger()
        logger.info(
            f'{verb} robot from {session.source}: base {model.base_frame}, tip '
            f'{model.tip_frames[0]}, {model.m} joints {list(model.joint_names)}; '
            f'Pinocchio and the reference agree: {session.agreement.describe()}')
        if session.geometry is not None:
            logger.info(f'collision geometry: {session.geometry.summary}')
            if session.geometry.unknown_srdf_links:
                logger.warn('the SRDF names links the URDF does not have: '
                            f'{list(session.geometry.unknown_srdf_links)}')
        else:
            has_none = session.geometry_problem == NO_COLLISION_GEOMETRY
            report = (logger.info if has_none and not self._settings.values['collision.avoid']
                      else logger.error)
            report(f'no collision checking: {session.geometry_problem}')
        with self._scene_lock:
            if self._scene is None:
                self._scene = Scene(model.frame_names)
            else:
                self._scene, dropped = self._scene.for_frames(model.frame_names)
                if dropped:
                    logger.warn(f'obstacles on links this robot does not have were removed: '
                                f'{list(dropped)}')
            self._publish_obstacles()
        if len(model.tip_candidates) > 1:
            logger.warn(
                f"tip_frame '' chose '{model.tip_frames[0]}' among chain ends as long: "
                f'{list(model.tip_candidates)}; set tip_frame to choose')
        if (model.m >= diagnostics.POSITION_ONLY_WARNING_JOINTS
                and self._settings.options.orientation_weight == 0):
            logger.warn(
                f'a {model.m}-joint chain solved position only (solver.orientation_weight '
                '0): the orientation of the tip is left free; set solver.orientation_weight '
                '(e.g. 1.0) to solve 6-D poses')
        for guard in self._warm_ups:
            guard.trigger()

    def _warm_up(self):
        """Solve once on this thread with the current robot and settings (a guard condition)."""
        session = self._session
        if session is None:
            return
        try:
            session.warm_up(self._settings.options)
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self.get_logger().error(f'warm-up failed: {exc!r}')

    def _publish_diagnostics(self):
        """Publish /diagnostics: the model, the solves and the following (a timer, 1 Hz)."""
        try:
            name = self.get_fully_qualified_name()
            self._diagnostics.publish(diagnostics.diagnostic_array(
                self.get_clock().now().to_msg(), [
                    diagnostics.model_status(name, self._session, self._settings.options),
                    diagnostics.solver_status(name, self._solves.snapshot(), CODE_NAMES,
                                              SolveIK.Response.FAILURE),
                    diagnostics.following_status(name, self._followed.snapshot()),
                    diagnostics.collision_status(
                        name, self._session, self._settings.values['collision.avoid'],
                        self._settings.values['collision.padding'], self._scene)]))
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self.get_logger().error(f'diagnostics failed: {exc!r}', throttle_duration_sec=10.0)

    def _schedule_markers(self, max_rate):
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
            self.get_logger().error(f'markers failed: {exc!r}', throttle_duration_sec=10.0)

    def _on_set_parameters(self, changes):
        """Validate a parameter change as a whole; nothing escapes (it would stop the node)."""
        try:
            return self._check_parameters(changes)
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self._pending = None
            self.get_logger().error(f'parameter change refused, unexpected error: {exc!r}')
            return SetParametersResult(successful=False, reason=f'internal error: {exc!r}')

    def _check_parameters(self, changes):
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
            self.get_logger().error(f'parameter change refused: {exc}')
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
        previous_rate = self._settings.values['markers.max_rate']
        (self._settings, session), self._pending = self._pending, None
        if self._settings.values['markers.max_rate'] != previous_rate:
            self._schedule_markers(self._settings.values['markers.max_rate'])
        if session is not self._session:
            self._session = session
            self._model_loaded('swapped to')

    def _named_by_parameters(self, values, name):
        """Return whether parameter `name` or `name`_file is set (its topic is then ignored)."""
        if values[name] or values[name + '_file']:
            self.get_logger().info(f'{name} topic ignored: a parameter names it', once=True)
            return True
        return False

    def _on_robot_description(self, message):
        """Load a robot from the topic when no parameter names one; keep the old on error."""
        values = self._settings.values
        if self._named_by_parameters(values, 'robot_description'):
            return
        try:
            session = _load(message.data, values, 'the robot_description topic')
        except IKError as exc:
            self.get_logger().error(f'robot_description from the topic rejected: {exc}')
            return
        verb = 'loaded' if self._session is None else 'swapped to'
        self._session, self._topic_urdf = session, message.data
        self._model_loaded(verb)

    def _on_robot_description_semantic(self, message):
        """Take the SRDF from the topic when no parameter names one; reload the robot with it."""
        values = self._settings.values
        if self._named_by_parameters(values, 'robot_description_semantic'):
            return
        self._topic_srdf = message.data
        session = self._session
        if session is None:
            return
        try:
            session = self._session_from_parameters(values)
        except IKError as exc:
            self.get_logger().error(f'robot_description_semantic from the topic rejected: {exc}')
            return
        self._session = session
        self._model_loaded('reloaded with the SRDF of the topic:')

    def collision_settings(self, values):
        """Return the CollisionSettings of parameter values {name: value} and the scene now."""
        return CollisionSettings(values['collision.avoid'], values['collision.padding'],
                                 self._scene)

    def _update_scene(self, messages):
        """Apply Obstacle operations to the scene as a whole; return its ids (RequestError)."""
        session = self._session
        if session is None:
            raise RequestError(ApplyObstacles.Response.NO_ROBOT_MODEL,
                               'no robot model is loaded yet: obstacles are placed in its frames')
        with self._scene_lock:
            self._scene = apply_obstacles(self._scene, messages, session.base_frame)
            self._publish_obstacles()
            return list(self._scene.ids)

    def _publish_obstacles(self):
        """Publish the scene on ~/obstacle_markers (latched), under the scene lock."""
        self._obstacle_markers.publish(obstacle_markers(self._scene,
                                                        self.get_clock().now().to_msg()))

    def _on_apply_obstacles(self, request, response):
        """Serve ~/apply_obstacles; every failure is an error code, the scene unchanged."""
        try:
            response.ids = self._update_scene(request.obstacles)
            response.success, response.error_code = True, response.SUCCESS
            response.message = f'{len(response.ids)} obstacles'
        except RequestError as exc:
            response.success, response.error_code, response.message = False, exc.code, str(exc)
            response.ids = list(self._scene.ids) if self._scene is not None else []
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self.get_logger().error(f'apply_obstacles failed unexpectedly: {exc!r}')
            response.success, response.error_code = False, response.FAILURE
            response.message = f'internal error: {exc!r}'
        return response

    def _on_obstacles(self, message):
        """Apply the obstacles of the topic; a bad message is logged and changes nothing."""
        try:
            self._update_scene(message.obstacles)
        except RequestError as exc:
            self.get_logger().error(f'obstacles from the topic rejected: {exc}')
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self.get_logger().error(f'obstacles failed unexpectedly: {exc!r}')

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

    def current(self):
        """Return (session, settings, last solution) as they are now, for one call."""
        with self._solution_lock:
            last = self._last_solution
        return self._session, self._settings, last

    def remember(self, solution):
        """Keep (model, theta) as the last solution, the seed of a call without one."""
        with self._solution_lock:
            self._last_solution = solution

    def _on_solve(self, request, response):
        """Serve /ik_service/solve; every failure becomes an error code, never an exception."""
        session, settings, last = self.current()
        try:
            answer, solution = handle(session, settings.options, request, response, last,
                                      self.collision_settings(settings.values))
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self.get_logger().error(f'solve failed unexpectedly: {exc!r}')
            answer, solution = SolveIK.Response(), None  # nothing half-filled goes out
            answer.success = False
            answer.error_code = SolveIK.Response.FAILURE
            answer.message = f'internal error: {exc!r}'
        if solution is not None:
            self.remember(solution)
        self._solves.record(answer.success, answer.solve_time, answer.error_code,
                            answer.message)
        if answer.positions and self._settings.values['markers.max_rate'] > 0:
            self._markers.offer(session, (request.tip_frame or session.tip_frame,)
                                + tuple(request.extra_tip_frames), answer.positions,
                                answer.tip_errors, answer.success)
        return answer

    def destroy_node(self):
        """Stop the companion threads and destroy their nodes, then destroy the node."""
        for _, executor, _ in self._companions:
            executor.shutdown(timeout_sec=1.0)
        for node, _, thread in self._companions:
            if thread.is_alive():
                thread.join(timeout=5.0)
            node.destroy_node()
        return super().destroy_node()

    def _on_target(self, message, info):
        """Follow one target pose; nothing escapes the callback (it would stop the spin)."""
        try:
            self._followed.note_sequence(info['publication_sequence_number'])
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
                                                  message, self._robot_theta(session),
                                                  self.collision_settings(settings.values))
        except (RequestError, IKError) as exc:
            self._followed.record(False)
            self.get_logger().warn(f'target_pose rejected: {exc}', throttle_duration_sec=1.0)
            return
        self._followed.record(result.success, result.elapsed)
        if not result.success:
            self.get_logger().warn(
                f'target_pose unreachable ({result.reason}, position error '
                f'{result.position_error:.3g} m); '
                + ('publishing the best effort' if theta is not None else 'nothing published'),
                throttle_duration_sec=1.0)
        if theta is not None:
            self._joint_states.publish(
                joint_state_message(session.model, theta, self.get_clock().now().to_msg()))
        if settings.values['markers.max_rate'] > 0:
            self._markers.offer(session, (session.tip_frame,), result.theta,
                                result.tip_errors, result.success)


def _load(urdf_xml, values, source, srdf_xml=None):
    """
    Return the RobotSession of `urdf_xml` with the base and tip of `values`; the one load path.

    source: where the URDF came from (a file's path is where relative meshes are looked
    for); srdf_xml: the SRDF text or None; collision.package_dirs comes from `values`.

    Every failure is an IKError with its reason: the core's own, and anything unexpected
    from below it (Pinocchio, numpy) wrapped as a URDFError, so that no URDF can stop the node.
    """
    try:
        urdf_path = source if os.path.isfile(source) else None
        return RobotSession(urdf_xml, values['base_frame'], values['tip_frame'], source,
                            srdf_xml=srdf_xml,
                            package_dirs=package_dirs(values['collision.package_dirs']),
                            urdf_path=urdf_path)
    except IKError:
        raise
    except Exception as exc:  # noqa: B902 - a URDF must never take the node down
        raise URDFError(f'the robot from {source} cannot be loaded: {exc!r}') from None


def spin(executor):
    """
    Spin `executor` until it is shut down (or its context is).

    No timeout: with one, rclpy's executors create and destroy a timer for every wait,
    which costs each callback tens of microseconds. The node handles SIGINT and SIGTERM
    itself, on the main thread, and stops the executors by shutting them down (which wakes
    them), so a signal is acted on at once whatever an executor was waiting for.
    """
    try:
        executor.spin()
    except ExternalShutdownException:
        pass


def main(args=None):
    """Run the node until SIGINT or SIGTERM; exit 1 with one log line if it cannot start."""
    stop = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: stop.set())
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = spinner = None
    executor = MultiThreadedExecutor(num_threads=max(4, os.cpu_count() or 1))
    code = 0
    try:
        node = IKServiceNode()
        executor.add_node(node)
        spinner = threading.Thread(target=spin, args=(executor,), name='ik_executor',
                                   daemon=True)
        spinner.start()
        while not stop.wait(0.1) and spinner.is_alive():
            pass
        if not stop.is_set():
            node.get_logger().fatal('the executor stopped unexpectedly: shutting down')
            code = 1
    except StartupError as exc:
        rclpy.logging.get_logger('ik_service').fatal(f'cannot start: {exc}')
        code = 1
    finally:
        executor.shutdown(timeout_sec=5.0)
        if spinner is not None:
            spinner.join(timeout=5.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
