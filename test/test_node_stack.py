"""
What a ROS stack expects of the node, over real ROS.

Honest residuals and free axes, the start-up warnings, namespaced robot_description,
best-effort targets, markers and diagnostics.
"""

import os
import signal
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from ik_service.core import RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import matrix_to_quaternion, pose_error
from ik_service.core.robots import example_robot, example_robot_data_dir
from ik_service.ros.conversions import matrix_to_pose
from ik_service_interfaces.srv import SolveIK
from ik_testing.clients import set_parameter, solve_request, wait_for
from ik_testing.processes import NodeProcess
from ik_testing.robots import REPOSITORY, TWO_LINK_URDF
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

PANDA_YAML = os.path.join(REPOSITORY, 'config', 'panda.yaml')
SERVICE = '/stack/ik_service/solve'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Inbox:
    """Messages of one topic received by the test client, with a wait for the next one."""

    def __init__(self, ros_client, message_type, topic, qos=10):
        """Subscribe on the client's node."""
        self.messages = []
        self._node = ros_client.node
        self._lock = threading.Lock()
        self.subscription = self._node.create_subscription(message_type, topic, self._on,
                                                           qos)

    def _on(self, message):
        with self._lock:
            self.messages.append(message)

    def wait_for(self, predicate=lambda message: True, timeout=20.0):
        """Return the newest message that satisfies `predicate`, waiting for one."""
        def found():
            with self._lock:
                matches = [message for message in self.messages if predicate(message)]
            return matches[-1] if matches else None
        return wait_for(found, timeout=timeout)

    def close(self):
        """Destroy the subscription."""
        self._node.destroy_subscription(self.subscription)


class Panda:
    """Panda's model (base panda_link0, tip panda_hand_tcp) with FK, beside the node."""

    def __init__(self):
        """Load the model the node loads from config/panda.yaml."""
        path, base, tips = example_robot('panda')
        self.model = RobotModel.from_urdf_file(path, base, tips)
        self.backend = PinocchioBackend(self.model)

    def random_target(self, rng):
        """Return a reachable tip_in_base (4, 4)."""
        return self.backend.tip_poses(self.model.random_configuration(rng))[0]

    def reached(self, response):
        """Return the tip pose (4, 4) of a response's joints."""
        assert list(response.joint_names) == list(self.model.joint_names)
        return self.backend.tip_poses(np.array(response.positions))[0]


@pytest.fixture(scope='module')
def panda_node():
    """Start ik_node with the shipped Panda YAML (6-D) in the /stack namespace."""
    node = NodeProcess(['-r', '__ns:=/stack'], params_file=PANDA_YAML)
    yield node
    node.assert_stops_cleanly(signal.SIGINT)


@pytest.fixture(scope='module')
def panda():
    """Return the test's own Panda model."""
    return Panda()


def test_a_six_d_solve_reports_its_true_residuals(panda_node, ros_client, panda):
    target = panda.random_target(np.random.default_rng(14))
    response = ros_client.solve(solve_request(target), SERVICE)
    assert response.success, response.message
    error = pose_error(panda.reached(response), target)
    assert np.allclose(response.tip_errors, error, atol=1e-9)
    assert response.position_error == pytest.approx(np.linalg.norm(error[:3]), abs=1e-9)
    assert response.orientation_error == pytest.approx(np.linalg.norm(error[3:]), abs=1e-9)
    assert response.orientation_error < 1e-5
    assert list(response.free_axes) == []
    assert 'left free' not in response.message


def test_a_position_only_solve_reports_its_real_orientation_and_the_free_axes(
        panda_node, ros_client, panda):
    target = panda.random_target(np.random.default_rng(7))
    flipped = target.copy()
    flipped[:3, :3] = target[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # pi about the tool x
    seed = panda.model.mid_configuration()
    response = ros_client.solve(solve_request(flipped, orientation_weight=0.0,
                                              seed_names=list(panda.model.joint_names),
                                              seed_positions=seed.tolist()), SERVICE)
    assert response.success, response.message
    error = pose_error(panda.reached(response), flipped)
    assert np.linalg.norm(error[:3]) < 1e-5
    assert response.orientation_error == pytest.approx(np.linalg.norm(error[3:]), abs=1e-9)
    assert response.orientation_error > 0.01, 'the orientation was left free, not reached'
    assert np.allclose(response.tip_errors, error, atol=1e-9)
    assert list(response.free_axes) == ['rx', 'ry', 'rz']
    assert 'rx ry rz left free' in response.message


def test_a_six_joint_chain_started_position_only_warns(panda_node):
    node = NodeProcess(['-r', '__ns:=/position_only', '-p', 'solver.orientation_weight:=0.0'],
                       params_file=PANDA_YAML)
    try:
        assert wait_for(lambda: 'solved position only' in node.output), node.output
        assert 'a 7-joint chain solved position only' in node.output
    finally:
        node.assert_stops_cleanly(signal.SIGINT)
    assert 'solved position only' not in panda_node.output, 'the 6-D node must not warn'


def test_an_ambiguous_default_tip_lists_the_candidates():
    path = os.path.join(example_robot_data_dir(), 'baxter_description', 'urdf', 'baxter.urdf')
    node = NodeProcess(['-r', '__ns:=/baxter', '-p', f'robot_description_file:={path}'],
                       params_file=None)
    try:
        assert wait_for(lambda: 'set tip_frame to choose' in node.output), node.output
        assert "'left_gripper'" in node.output and "'right_gripper'" in node.output
    finally:
        node.assert_stops_cleanly(signal.SIGINT)


def test_namespaced_nodes_read_their_own_robot_description(ros_client):
    panda_path, _, _ = example_robot('panda')
    urdfs = {'/left_robot': TWO_LINK_URDF, '/right_robot': panda_path}
    nodes = {namespace: NodeProcess(['-r', f'__ns:={namespace}'], params_file=None)
             for namespace in urdfs}
    publishers = []
    try:
        for namespace, path in urdfs.items():
            publisher = ros_client.node.create_publisher(
                String, f'{namespace}/robot_description', LATCHED)
            publishers.append(publisher)
            with open(path, encoding='utf-8') as stream:
                publisher.publish(String(data=stream.read()))
        for namespace, joints in (('/left_robot', 2), ('/right_robot', 7)):
            def loaded(namespace=namespace):
                response = ros_client.solve(SolveIK.Request(), f'{namespace}/ik_service/solve')
                return response if response.error_code != SolveIK.Response.NO_ROBOT_MODEL \
                    else None
            response = wait_for(loaded)
            assert response, nodes[namespace].output
            assert len(response.joint_names) == joints, nodes[namespace].output
            assert "waiting on 'robot_description'" in nodes[namespace].output
    finally:
        for publisher in publishers:
            ros_client.node.destroy_publisher(publisher)
        for node in nodes.values():
            node.assert_stops_cleanly(signal.SIGINT)


def test_a_best_effort_publisher_is_followed(panda_node, ros_client, panda):
    states = Inbox(ros_client, JointState, '/stack/joint_states')
    publisher = ros_client.node.create_publisher(
        PoseStamped, '/stack/ik_service/target_pose',
        QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    try:
        assert wait_for(lambda: publisher.get_subscription_count() > 0)
        rng = np.random.default_rng(3)
        for _ in range(3):
            target = panda.random_target(rng)
            message = PoseStamped()
            message.pose = matrix_to_pose(target)

            def followed(target=target):
                publisher.publish(message)  # best effort: a lost message is sent again
                state = states.wait_for(timeout=0.5)
                return state if state is not None and np.linalg.norm(
                    pose_error(panda.reached(state_response(state)), target)) < 1e-5 else None
            assert wait_for(followed, timeout=20.0), panda_node.output
    finally:
        ros_client.node.destroy_publisher(publisher)
        states.close()


def state_response(state):
    """Return a SolveIK.Response with the joints of a JointState (for Panda.reached)."""
    response = SolveIK.Response()
    response.joint_names, response.positions = list(state.name), list(state.position)
    return response


def axes_origin(marker):
    """Return the origin (3,) of an axes LINE_LIST marker (its first point)."""
    point = marker.points[0]
    return np.array([point.x, point.y, point.z])


def solve_until_drawn(ros_client, inbox, request, drawn, service=SERVICE):
    """
    Solve `request` until markers that satisfy `drawn` arrive; return (response, array).

    The markers show the newest outcome: a target the follower solves in between (one of
    an earlier test, late) can take a solve's place, so the solve is made again.
    """
    response, array = None, None
    for _ in range(10):
        response = ros_client.solve(request, service)
        array = inbox.wait_for(drawn, timeout=2.0)
        if array:
            break
    return response, array


def test_markers_show_the_target_the_reached_pose_and_the_error(
        panda_node, ros_client, panda):
    inbox = Inbox(ros_client, MarkerArray, '/stack/ik_service/markers', LATCHED)
    try:
        assert wait_for(lambda: inbox.subscription.get_publisher_count() > 0)
        target = panda.random_target(np.random.default_rng(21))

        def shows_target(array):
            markers = {(m.ns, m.id): m for m in array.markers}
            return ('target', 0) in markers and np.allclose(
                axes_origin(markers['target', 0]), target[:3, 3], atol=1e-6)
        response, array = solve_until_drawn(ros_client, inbox, solve_request(target),
                                            shows_target)
        assert response.success, response.message
        assert array, 'no markers of the solve'
        assert array.markers[0].action == Marker.DELETEALL
        markers = {(m.ns, m.id): m for m in array.markers[1:]}
        assert set(markers) == {('target', 0), ('reached', 0), ('error', 0), ('label', 0)}
        assert all(m.header.frame_id == 'panda_link0' for m in markers.values())
        target_axes = markers['target', 0]
        x_end = target_axes.points[1]
        assert np.allclose([x_end.x, x_end.y, x_end.z], target[:3, 3] + 0.1 * target[:3, 0],
                           atol=1e-6)
        assert np.allclose(axes_origin(markers['reached', 0]),
                           panda.reached(response)[:3, 3], atol=1e-9)
        assert markers['error', 0].color.g > 0.5 > markers['error', 0].color.r  # green

        unreachable = target.copy()
        unreachable[:3, 3] = [3.0, 0.0, 0.5]

        def shows_failure(array):
            markers = {(m.ns, m.id): m for m in array.markers}
            return ('error', 0) in markers and markers['error', 0].color.r > 0.5
        failed, array = solve_until_drawn(ros_client, inbox,
                                          solve_request(unreachable, timeout=0.2),
                                          shows_failure)
        assert not failed.success
        assert array, 'no red markers of the failed solve'
        markers = {(m.ns, m.id): m for m in array.markers}
        assert np.allclose(axes_origin(markers['target', 0]), [3.0, 0.0, 0.5], atol=1e-6)
    finally:
        inbox.close()


def test_markers_can_be_switched_off_and_on(ros_client):
    node = NodeProcess(['-r', '__ns:=/markers_off', '-p', 'markers.max_rate:=0.0'])
    inbox = Inbox(ros_client, MarkerArray, '/markers_off/ik_service/markers', LATCHED)
    service = '/markers_off/ik_service/solve'
    try:
        assert wait_for(lambda: inbox.subscription.get_publisher_count() > 0)
        request = SolveIK.Request()
        request.target.pose.position.x, request.target.pose.position.y = 1.2, 0.5
        for _ in range(5):
            assert ros_client.solve(request, service).success
        assert set_parameter(ros_client, '/markers_off/ik_service', 'markers.max_rate',
                             20.0).successful
        request.target.pose.position.x = 0.5
        assert ros_client.solve(request, service).success
        array = inbox.wait_for()
        assert array, 'markers after switching them on'
        target = {(m.ns, m.id): m for m in array.markers}['target', 0]
        assert np.allclose(axes_origin(target), [0.5, 0.5, 0.0], atol=1e-6)
        assert all(np.allclose(axes_origin({(m.ns, m.id): m for m in a.markers}[
            'target', 0]), [0.5, 0.5, 0.0], atol=1e-6) for a in inbox.messages), \
            'the solves made while off are never drawn'
    finally:
        inbox.close()
        node.assert_stops_cleanly(signal.SIGINT)


def test_a_burst_is_drawn_once_its_newest_outcome():
    """A MarkerPublisher keeps only the newest offer: a timer tick draws it once."""
    from ik_service.ros.markers import MarkerPublisher
    from ik_service.session import RobotSession
    from rclpy.clock import Clock

    class Publisher:

        def __init__(self):
            self.published = []

        def publish(self, message):
            self.published.append(message)

    with open(TWO_LINK_URDF, encoding='utf-8') as stream:
        session = RobotSession(stream.read())
    publisher = Publisher()
    markers = MarkerPublisher(publisher, Clock())
    for x in (0.1, 0.2, 0.3):
        markers.offer(session, ('tool0',), [0.0, 0.0], [x, 0, 0, 0, 0, 0], True)
    markers.flush()
    markers.flush()
    assert len(publisher.published) == 1
    target = {(m.ns, m.id): m for m in publisher.published[0].markers}['target', 0]
    assert np.allclose(axes_origin(target), [2.0 - 0.3, 0.0, 0.0])


def statuses(array):
    """Return {status name: (level, message, {key: value})} of a DiagnosticArray."""
    return {status.name: (status.level, status.message,
                          {value.key: value.value for value in status.values})
            for status in array.status}


def level(array, name):
    """Return the level of the status `name` as an int, or None if it is missing."""
    found = statuses(array).get(name)
    return None if found is None else ord(found[0]) if isinstance(found[0], bytes) \
        else found[0]


def test_diagnostics_report_the_model_the_solves_and_the_following(panda_node, ros_client,
                                                                   panda):
    inbox = Inbox(ros_client, DiagnosticArray, '/diagnostics')
    try:
        rng = np.random.default_rng(5)
        for _ in range(12):
            assert ros_client.solve(solve_request(panda.random_target(rng)), SERVICE).success
        unknown_tip = ros_client.solve(solve_request(panda.random_target(rng),
                                                     tip_frame='hand'), SERVICE)
        assert unknown_tip.error_code == SolveIK.Response.INVALID_LINK_NAME

        def counted(array):
            found = statuses(array).get('/stack/ik_service: solver')
            return found is not None and int(found[2]['solves_total']) >= 13
        array = inbox.wait_for(counted)
        assert array, [statuses(a) for a in inbox.messages[-3:]]
        found = statuses(array)
        _, _, model = found['/stack/ik_service: model']
        assert level(array, '/stack/ik_service: model') == ord(DiagnosticStatus.OK)
        assert model['robot'] == 'panda' and model['joints'] == '7'
        assert model['base_frame'] == 'panda_link0' and model['tip_frame'] == 'panda_hand_tcp'
        assert model['position_only'] == 'false'
        assert 'fk_jacobian_cross_check_max_error' in model
        _, _, solver = found['/stack/ik_service: solver']
        rate = float(solver['success_rate_percent'])
        assert rate < 100.0
        # WARN below 90 % of the calls in the window (earlier tests' calls count too)
        assert level(array, '/stack/ik_service: solver') == ord(
            DiagnosticStatus.WARN if rate < 90.0 else DiagnosticStatus.OK)
        assert float(solver['solves_per_s']) > 0
        assert float(solver['solve_time_p99_ms']) >= float(solver['solve_time_p50_ms']) > 0
        assert solver['last_error_code'] == 'INVALID_LINK_NAME'
        assert "unknown tip frame 'hand'" in solver['last_error_message']
        following = found['/stack/ik_service: following'][2]
        assert {'followed_per_s', 'targets_total', 'targets_dropped'} <= set(following)
        collisions = found['/stack/ik_service: collisions'][2]
        assert level(array, '/stack/ik_service: collisions') == ord(DiagnosticStatus.OK)
        assert collisions['avoid'] == 'false' and collisions['obstacles'] == '0'
        assert collisions['geometry'] == ('17 collision geometries on 11 links, 44 pairs to '
                                          'check (the SRDF disables the others)')
    finally:
        inbox.close()


def test_diagnostics_are_an_error_without_a_model(ros_client):
    node = NodeProcess(['-r', '__ns:=/no_model'], params_file=None)
    inbox = Inbox(ros_client, DiagnosticArray, '/diagnostics')
    try:
        array = inbox.wait_for(lambda a: '/no_model/ik_service: model' in statuses(a))
        assert array, node.output
        assert level(array, '/no_model/ik_service: model') == ord(DiagnosticStatus.ERROR)
        assert statuses(array)['/no_model/ik_service: model'][1] == 'no robot model loaded'
    finally:
        inbox.close()
        node.assert_stops_cleanly(signal.SIGINT)


def test_following_figures_count_the_targets(ros_client):
    node = NodeProcess(['-r', '__ns:=/follow_figures'])
    states = Inbox(ros_client, JointState, '/follow_figures/joint_states')
    inbox = Inbox(ros_client, DiagnosticArray, '/diagnostics')
    publisher = ros_client.node.create_publisher(PoseStamped,
                                                 '/follow_figures/ik_service/target_pose', 10)
    name = '/follow_figures/ik_service: following'

    def target(x):
        message = PoseStamped()
        message.pose.position.x, message.pose.position.y = x, 0.5
        return message

    def figures(predicate=lambda found: True):
        array = inbox.wait_for(lambda a: name in statuses(a) and predicate(statuses(a)[name][2]))
        assert array, node.output
        return statuses(array)[name][2]
    try:
        assert wait_for(lambda: publisher.get_subscription_count() > 0)
        # best effort: a sample sent before the node has matched the publisher is lost
        assert wait_for(lambda: publisher.publish(target(1.0)) or states.wait_for(
            timeout=1.0), timeout=20.0)
        # the retries above may have sent more than one target, and on a loaded machine the
        # last one's joint state may come late: every followed target publishes one joint
        # state, so the figures are counted against the joint states received
        time.sleep(0.5)
        joined = len(states.messages)
        before = figures(lambda found: int(found['targets_total']) >= joined)
        for count in range(1, 6):
            received = len(states.messages)
            publisher.publish(target(1.0 + 0.1 * count))
            assert wait_for(lambda received=received: len(states.messages) > received)
        assert len(states.messages) >= joined + 5
        # a late joint state of a retry can satisfy one of the waits above, so the last
        # target's joint state may still be on its way: every followed target publishes one,
        # so the newest figures and the joint states received come to agree

        def agreed():
            found = figures()
            return found if int(found['targets_total']) == len(states.messages) else None
        following = wait_for(agreed)
        assert following, (figures(), len(states.messages))
        assert int(following['targets_total']) >= joined + 5
        assert float(following['success_rate_percent']) == 100.0
        assert int(following['targets_dropped']) == int(before['targets_dropped'])
        assert level(inbox.wait_for(lambda a: name in statuses(a)), name) == ord(
            DiagnosticStatus.OK)
    finally:
        ros_client.node.destroy_publisher(publisher)
        states.close()
        inbox.close()
        node.assert_stops_cleanly(signal.SIGINT)


def test_the_orientation_a_target_message_asks_is_what_markers_show(panda):
    """Markers rebuild the target from the reached pose and the error twist, exactly."""
    from ik_service.ros.markers import target_poses

    rng = np.random.default_rng(4)
    reached, target = panda.random_target(rng), panda.random_target(rng)
    rebuilt = target_poses(reached[None], pose_error(reached, target)[None])[0]
    assert np.allclose(rebuilt, target, atol=1e-12)
    assert matrix_to_quaternion(rebuilt[:3, :3]) is not None


def test_diagnostic_rules():
    """The levels of the module's rules, on figures and sessions built here."""
    from ik_service.ros import diagnostics
    from ik_service.session import RobotSession
    from ik_service.solvers import SolverOptions

    path, base, tips = example_robot('panda')
    with open(path, encoding='utf-8') as stream:
        session = RobotSession(stream.read(), base, tips[0])
    six_d, position_only = SolverOptions(), SolverOptions(orientation_weight=0.0)
    assert diagnostics.model_status('n', None, six_d).level == DiagnosticStatus.ERROR
    assert diagnostics.model_status('n', session, six_d).level == DiagnosticStatus.OK
    assert diagnostics.model_status('n', session, position_only).level == DiagnosticStatus.WARN
    session.cross_check_error = 1e-6  # as the load-time cross-check would report it
    status = diagnostics.model_status('n', session, six_d)
    assert status.level == DiagnosticStatus.WARN and 'cross-check' in status.message

    window = diagnostics.Window()
    for sequence in (1, 2, 5, 6, 1, 2):  # 3 and 4 never arrived; then a new publisher
        window.note_sequence(sequence)
    assert window.snapshot()['dropped'] == 2
    names = {SolveIK.Response.FAILURE: 'FAILURE'}
    for _ in range(9):
        window.record(True, 0.001)
    window.record(False, 0.05, SolveIK.Response.NO_IK_SOLUTION, 'unreachable')
    figures = window.snapshot()
    assert figures['success_rate'] == 0.9 and figures['count'] == 10
    assert diagnostics.solver_status('n', figures, names, SolveIK.Response.FAILURE).level \
        == DiagnosticStatus.OK
    window.record(False, 0.05, SolveIK.Response.NO_IK_SOLUTION, 'unreachable')
    status = diagnostics.solver_status('n', window.snapshot(), names, SolveIK.Response.FAILURE)
    assert status.level == DiagnosticStatus.WARN
    window.record(False, 0.0, SolveIK.Response.FAILURE, 'internal error: boom')
    status = diagnostics.solver_status('n', window.snapshot(), names, SolveIK.Response.FAILURE)
    assert status.level == DiagnosticStatus.ERROR
    assert {v.key: v.value for v in status.values}['last_error_code'] == 'FAILURE'
