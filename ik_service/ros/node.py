"""
The ik_service node: it wires the interfaces to the pipeline, and owns the robot and settings.

Interfaces (each a module that maps its messages onto `ik_service.pipeline` and nothing
else): ~/solve (`solve_ik`), ~/solve_all (`solve_all`), ~/solve_path as a service and an
action (`solve_path`), ~/solve_batch (`solve_batch`), ~/apply_obstacles and ~/obstacles
(`apply_obstacles`), ~/target_pose and the joint states (`target_pose`); /diagnostics and
the markers (`monitor`); MoveIt's interfaces when moveit_msgs is there (`moveit`). The
robot's source is `robot_source`, the obstacle scene a `SceneStore`.

Executors and threads: five executors, each spun by a thread of its own, so that service
calls, parameter changes, the target stream and the timers never wait on one another.
- `main` spins the node itself on a MultiThreadedExecutor, which hands its callbacks to a
  pool of max(4, cores) threads: the parameter services in the default callback group;
  robot_description, its SRDF, the real robot's joint states and the obstacle interfaces
  in a second group;
- the companion `<name>_solver` (same namespace, no parameters of its own) holds ~/solve and
  ~/solve_all, spun by a SingleThreadedExecutor. Calls are answered one at a time, in
  order, each within its timeout: the solver holds the GIL for its first millisecond
  anyway, so concurrent calls would not run faster, and handing each call from the
  MultiThreadedExecutor's waiting thread to a worker cost 0.2 ms of a 1 ms round trip here;
- `<name>_planner` holds ~/solve_path (service and action) and ~/solve_batch on a
  MultiThreadedExecutor of two threads, so a long path never holds up ~/solve and an
  action's cancel is taken while its goal runs;
- `<name>_follower` holds the target subscription (depth 1) and the joint-state publisher,
  spun by a SingleThreadedExecutor (rclpy's MultiThreadedExecutor delivered stream
  messages 2 ms to 1 s late here);
- `<name>_monitor` runs the markers and /diagnostics timers, spun the same way (a wake of
  the node's MultiThreadedExecutor costs about 1 ms of the GIL, which a 10 Hz timer there
  would take from the other threads).
The main thread only waits for SIGINT or SIGTERM.
Shared state is an immutable RobotSession and a settings snapshot, both replaced by
reference (atomic in Python); each thread has its own Pinocchio data (see RobotSession).

Robots: from the robot_description parameter, else robot_description_file, else the
robot_description topic (`RobotSource`); the last URDF taken from the topic stays the source
when base_frame or tip_frame change live. Every load goes through `load_session`: a URDF
that cannot be read, fails the tree checks or the cross-check, or breaks anything else is
refused with its reason (in the parameter reply and the log) and the old robot keeps
serving; at start-up it is one "cannot start" line and exit code 1. Swaps (by a parameter
or a topic, on different threads) take turns under one lock, and a parameter change that
names no model parameter keeps whichever robot serves when it is applied: the robot served
is the last one published or set.
"""

import collections
import os
import signal
import sys
import threading
import time

from ik_service.collision.store import SceneStore
from ik_service.core import IKError
from ik_service.pipeline.requests import Context
from ik_service.ros import diagnostics, moveit, parameters
from ik_service.ros.apply_obstacles import ObstacleInterfaces
from ik_service.ros.boundary import StartupError
from ik_service.ros.lanes import Lanes
from ik_service.ros.monitor import Monitor
from ik_service.ros.robot_source import named_by_parameters, RobotSource, SRDF, URDF
from ik_service.ros.solve_all import SolveAllService
from ik_service.ros.solve_batch import SolveBatchService
from ik_service.ros.solve_ik import SolveIKService
from ik_service.ros.solve_path import SolvePathInterfaces
from ik_service.ros.target_pose import TargetFollowing
from ik_service.session import NO_COLLISION_GEOMETRY
from ik_service.solvers import SolverOptions, timing
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.action import ActionServer
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

__all__ = ['IKServiceNode', 'main', 'StartupError']

Settings = collections.namedtuple('Settings', 'values options')
# A parameter change that names no model parameter keeps the robot served when it applies.
KEEP_ROBOT = object()

# Calls are answered one at a time: up to 100 requests (and replies) wait in line, where the
# services default (keep last 10) would drop requests of an eleventh concurrent caller.
SERVICE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# After SIGINT or SIGTERM, the node is destroyed within SHUTDOWN_SECONDS, and the process
# has ended EXIT_SECONDS later whatever still runs (issue 24: within 2 s of the signal).
SHUTDOWN_SECONDS = 1.2
EXIT_SECONDS = 0.5
# robot_description and its SRDF: the last one, kept for a late node.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def settings_of(values):
    """Return the Settings of parameter values {name: value}: them and their SolverOptions."""
    return Settings(values, SolverOptions(**parameters.solver_values(values)))


class IKServiceNode(Node):
    """The ROS adapter: it wires the interfaces and holds the session and the settings."""

    def __init__(self, **kwargs):
        """Declare parameters, load the robot if one is named, create the interfaces."""
        super().__init__('ik_service', **kwargs)
        values = self._declare()
        self._load(values)
        self._wire(values)

    def _declare(self):
        """Declare the parameters, their callbacks and the node's state; return the values."""
        values = parameters.declare_all(self)
        self._session = None
        # robot swaps (parameters and topics, on different threads) take turns; a parameter
        # change validated by one thread is applied by the same thread (rclpy calls both)
        self._swap_lock = threading.Lock()
        self._swaps = 0
        self._pending = {}
        self._last_solution = None
        self._following = None
        self._monitor = None
        self._wired = None
        self._solution_lock = threading.Lock()
        self._source = RobotSource()
        self._load(values, robot=False)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        return values

    def _load(self, values, robot=True):
        """Take the settings of `values`, and the robot they name if `robot`; StartupError."""
        try:
            self._settings = settings_of(values)
            if robot:
                self._session = self._source.load(values)
        except IKError as exc:
            raise StartupError(str(exc)) from None

    def _entities(self):
        """Return the set of this node's publishers, subscriptions, services and timers."""
        return {(kind, entity) for kind in ('publisher', 'subscription', 'service', 'timer')
                for entity in getattr(self, kind + 's')}

    def _wire(self, values):
        """Create the interfaces, their companion nodes and threads; start the threads."""
        before = self._entities()
        input_group = MutuallyExclusiveCallbackGroup()
        self._companions = []
        self._warm_ups = []
        solver = self._companion('solver')
        # the planner's warm-up also imports the path timing's toppra (seconds, once)
        planner = self._companion('planner', threads=2, prepare=timing.prepare)
        follower = self._companion('follower')
        self._monitor = Monitor(self, self._companion('monitor'), values)
        self._scene = SceneStore(self._monitor.publish_obstacles)
        SolveIKService(self, solver, SERVICE_QOS, self._monitor.solved)
        # ~/solve_all on the same thread: its closed forms hold Pinocchio Data of their own
        SolveAllService(self, solver, SERVICE_QOS)
        planning = ReentrantCallbackGroup()
        self._lanes = Lanes()
        SolvePathInterfaces(self, planner, SERVICE_QOS, planning, self._lanes)
        SolveBatchService(self, planner, SERVICE_QOS, planning, self._lanes)
        self._following = TargetFollowing(self, follower, values, input_group, self._monitor)
        ObstacleInterfaces(self, self._scene, input_group)
        moveit.serve(self, values, (solver, planner, planning, input_group), self._scene,
                     SERVICE_QOS)
        self.create_subscription(String, values[URDF + '_topic'], self._on_robot_description,
                                 LATCHED_QOS, callback_group=input_group)
        self.create_subscription(String, values[SRDF + '_topic'],
                                 self._on_robot_description_semantic, LATCHED_QOS,
                                 callback_group=input_group)
        self._wired = self._entities() - before
        if self._session is not None:
            # before the threads start: their first callback is the warm-up, not a call
            self._model_loaded('loaded')
        else:
            topic = values[URDF + '_topic']
            self.get_logger().info(f"no robot named by parameters: waiting on '{topic}'")
        for _, spinner in self._companions:
            spinner.start()

    def _unwire(self, deadline=None):
        """
        Stop the lanes and the companion threads, destroy what `_wire` created.

        deadline: as `destroy_node`'s (None: 5 s from now).
        """
        if self._wired is None:
            return
        deadline = time.monotonic() + 5.0 if deadline is None else deadline
        self._lanes.shutdown()
        for _, spinner in self._companions:
            spinner.stop()
        for node, spinner in self._companions:
            if spinner.join(deadline):  # a node destroyed under a spinning thread breaks it
                for server in [w for w in node.waitables if isinstance(w, ActionServer)]:
                    server.destroy()  # it holds the node's handle: the node would outlive it
                node.destroy_node()
        for kind, entity in self._wired:
            getattr(self, 'destroy_' + kind)(entity)
        self._wired, self._companions, self._following, self._monitor = None, [], None, None

    def _companion(self, role, threads=1, prepare=None):
        """
        Return a companion node `<name>_<role>` with an executor and a thread.

        threads: 1, a SingleThreadedExecutor; more, a MultiThreadedExecutor of that many
        (for callbacks that must run while another one does, such as an action's cancel).
        Same namespace and context, no parameters and no global arguments of its own (names
        are resolved by this node, remappings included). The thread starts at the end of
        __init__; `destroy_node` stops it. prepare: None, or a callable its warm-up calls
        too (once a robot is loaded), on its thread.
        """
        node = rclpy.create_node(
            f'{self.get_name()}_{role}', namespace=self.get_namespace(), context=self.context,
            use_global_arguments=False, start_parameter_services=False)
        executor = (SingleThreadedExecutor(context=self.context) if threads == 1 else
                    MultiThreadedExecutor(num_threads=threads, context=self.context))
        executor.add_node(node)
        self._companions.append((node, Spinner(executor, f'ik_{role}')))
        self._warm_ups.append(node.create_guard_condition(lambda: self._warm_up(prepare)))
        return node

    def call_context(self):
        """Return the Context of one call: the session, settings, scene and last solution now."""
        with self._solution_lock:
            last = self._last_solution
        settings = self._settings
        following = self._following  # None while the node is being built
        return Context(self._session, settings.values, settings.options, self._scene.scene,
                       last, None if following is None else following.robot_joints)

    def remember(self, solution):
        """Keep (model, theta) as the last solution, the seed of a call without one."""
        with self._solution_lock:
            self._last_solution = solution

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
        dropped = self._scene.for_robot(model.frame_names)
        if dropped:
            logger.warn(f'obstacles on links this robot does not have were removed: '
                        f'{list(dropped)}')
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

    def _warm_up(self, prepare=None):
        """
        Solve once on this thread with the current robot and settings (a guard condition).

        prepare: None, or what this thread sets up besides (`_companion`'s).
        """
        session = self._session
        if session is None:
            return
        try:
            session.warm_up(self._settings.options)
            if prepare is not None:
                prepare()
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self.get_logger().error(f'warm-up failed: {exc!r}')

    def _on_set_parameters(self, changes):
        """Validate a parameter change as a whole; nothing escapes (it would stop the node)."""
        self._pending.pop(threading.get_ident(), None)
        try:
            return self._check_parameters(changes)
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self._pending.pop(threading.get_ident(), None)
            self.get_logger().error(f'parameter change refused, unexpected error: {exc!r}')
            return SetParametersResult(successful=False, reason=f'internal error: {exc!r}')

    def _check_parameters(self, changes):
        """
        Validate a parameter change as a whole: new options, and the new robot if any.

        A robot is loaded only when a model parameter changes; otherwise the change keeps
        whatever robot serves when it is applied, so a swap by a topic meanwhile stands.
        """
        candidate = dict(self._settings.values)
        for change in changes:
            reason = parameters.check(change.name, change.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            candidate[change.name] = change.value
        session, swaps = KEEP_ROBOT, self._swaps
        try:
            settings = settings_of(candidate)
            if any(c.name in parameters.MODEL_PARAMETERS for c in changes):
                session = self._source.load(candidate)
        except IKError as exc:
            self.get_logger().error(f'parameter change refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        if session is None and self._session is not None:
            return SetParametersResult(
                successful=False, reason='that leaves no robot: name a robot_description '
                'or a robot_description_file')
        self._pending[threading.get_ident()] = (settings, session, swaps)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, changes):
        """
        Apply the change validated just before, at once: settings and robot together.

        A robot loaded for the change is served unless a topic swapped the robot since it
        was checked: the robot is then reloaded from the sources with the new values, so
        the last robot published wins (and is kept, with an error logged, if it cannot take
        them).
        """
        pending = self._pending.pop(threading.get_ident(), None)
        if pending is None:
            return
        settings, session, swaps = pending
        with self._swap_lock:
            previous_rate = self._settings.values['markers.max_rate']
            self._settings = settings
            if session is not KEEP_ROBOT and swaps != self._swaps:
                session = self._reload(settings.values, 'after a swap by the topic')
            monitor = self._monitor  # None while a managed node is inactive
            if monitor is not None and settings.values['markers.max_rate'] != previous_rate:
                monitor.schedule_markers(settings.values['markers.max_rate'])
            if session not in (KEEP_ROBOT, None, self._session):
                self._swap(session, 'swapped to')

    def _reload(self, values, why):
        """Return the RobotSession the sources give for `values`, or None (logged) if none."""
        try:
            return self._source.load(values)
        except IKError as exc:
            self.get_logger().error(f'robot not reloaded {why}: {exc}')
            return None

    def _swap(self, session, verb):
        """Serve `session` from now on (the swap lock held): log it, warm the threads."""
        self._session = session
        self._swaps += 1
        self._model_loaded(verb)

    def _ignored(self, values, name):
        """Return whether the topic of `name` is ignored (a parameter names it), saying so once."""
        if named_by_parameters(values, name):
            self.get_logger().info(f'{name} topic ignored: a parameter names it', once=True)
            return True
        return False

    def _on_robot_description(self, message):
        """Load a robot from the topic when no parameter names one; keep the old on error."""
        values = self._settings.values
        if self._ignored(values, URDF):
            return
        with self._swap_lock:
            try:
                session = self._source.from_topic(self._settings.values, message.data)
            except IKError as exc:
                self.get_logger().error(f'robot_description from the topic rejected: {exc}')
                return
            self._swap(session, 'loaded' if self._session is None else 'swapped to')

    def _on_robot_description_semantic(self, message):
        """Take the SRDF from the topic when no parameter names one; reload the robot with it."""
        values = self._settings.values
        if self._ignored(values, SRDF):
            return
        with self._swap_lock:
            self._source.topic_srdf = message.data
            if self._session is None:
                return
            try:
                session = self._source.load(self._settings.values)
            except IKError as exc:
                self.get_logger().error(
                    f'robot_description_semantic from the topic rejected: {exc}')
                return
            self._swap(session, 'reloaded with the SRDF of the topic:')

    def destroy_node(self, deadline=None):
        """
        Stop the lanes and the companion threads, destroy their nodes, then the node.

        deadline: the time.monotonic() by which to give up waiting for a companion thread
        still in a callback (None: 5 s from now); its node is then left to the process's
        exit (a node destroyed under a spinning thread breaks that thread).
        """
        self._unwire(deadline)
        return super().destroy_node()


class Spinner:
    """
    An executor spun on a daemon thread, from `start` until `stop`.

    No timeout: with one, rclpy's executors create and destroy a timer for every wait,
    which costs each callback tens of microseconds. The node handles SIGINT and SIGTERM
    itself, on the main thread, and stops the executors by shutting them down (which wakes
    them), so a signal is acted on at once whatever an executor was waiting for. That
    shutdown destroys the executor's guard condition, which a callback still running
    triggers as it ends (rclpy's InvalidHandle, raised on the spinning thread), and then
    drops it, which a wait being set up meets as None (an AttributeError there, seen when a
    lifecycle transition stopped a session): after `stop`, either is the end of spinning,
    not an error.
    """

    def __init__(self, executor, name):
        """Prepare to spin `executor` (rclpy) on a thread named `name`."""
        self.executor = executor
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)

    def start(self):
        """Start the thread."""
        self._thread.start()

    def stop(self):
        """Shut the executor down (its thread ends after the callback it runs, if any)."""
        self._stopping.set()
        self.executor.shutdown(timeout_sec=0.0)

    def join(self, deadline):
        """Wait for the thread until deadline (time.monotonic()); return whether it ended."""
        if self._thread.is_alive():
            self._thread.join(timeout=max(deadline - time.monotonic(), 0.0))
        return not self._thread.is_alive()

    def is_alive(self):
        """Return whether the thread runs (started and not ended)."""
        return self._thread.is_alive()

    def _spin(self):
        """Spin until the executor or its context is shut down."""
        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass
        except (InvalidHandle, AttributeError):
            if not self._stopping.is_set():
                raise


def main(args=None, node_class=None):
    """
    Run the node until SIGINT or SIGTERM; exit 1 with one log line if it cannot start.

    node_class: None (IKServiceNode) or its managed variant (`ik_service.ros.managed`).
    The node stops within SHUTDOWN_SECONDS of the signal whatever runs: paths end at their
    next point; waits are bounded; work that cannot stop midway (a batch's solve, a scene's
    build) is abandoned with the process at the deadline (`_exit_by`).
    """
    stop = threading.Event()
    stopped_at = []

    def on_signal(*_):
        stopped_at.append(time.monotonic())
        stop.set()

    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, on_signal)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    spinner = Spinner(MultiThreadedExecutor(num_threads=max(4, os.cpu_count() or 1)),
                      'ik_executor')
    code = 0
    try:
        node = (node_class or IKServiceNode)()
        spinner.executor.add_node(node)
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
        deadline = (stopped_at[0] if stopped_at else time.monotonic()) + SHUTDOWN_SECONDS
        spinner.stop()
        spinner.join(deadline)
        if node is not None:
            node.destroy_node(deadline)
        rclpy.try_shutdown()
        watcher = _exit_by(deadline + EXIT_SECONDS, code)
        if any(thread.is_alive() for thread in threading.enumerate()
               if thread not in (threading.current_thread(), watcher)):
            # work abandoned at the deadline (a warm-up's solve, a batch): Python must not
            # finalize under it, since a daemon thread that comes back from compiled code
            # to an interpreter being finalized is ended by pthread_exit, which aborts the
            # process through the C++ frames it unwinds ("terminate called without an
            # active exception")
            _end(code)
    return code


def _exit_by(deadline, code):
    """
    Start and return a thread that ends the process with `code` at `deadline`.

    deadline: time.monotonic() [s]. A daemon thread: Python's exit waits for its worker
    threads (rclpy's executors' pools, the batch's solvers), which finish their current job
    first; one that cannot stop midway would hold the process for as long as that job runs.
    """
    def watch():
        time.sleep(max(deadline - time.monotonic(), 0.0))
        _end(code)

    watcher = threading.Thread(target=watch, name='ik_exit', daemon=True)
    watcher.start()
    return watcher


def _end(code):
    """End the process now with `code`, its output flushed, whatever its threads are doing."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == '__main__':
    sys.exit(main())
