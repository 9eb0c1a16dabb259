"""The node's parameters, target following and robot_description topic, over real ROS."""

import math
import os
import signal
import threading
import time

from geometry_msgs.msg import PoseStamped
from ik_service_interfaces.srv import SolveIK, SolvePath
from ik_testing.clients import CallingClient, get_parameter, set_parameter, wait_for
from ik_testing.processes import NodeProcess
from ik_testing.robots import three_link_urdf, TWO_LINK_URDF
import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

Response = SolveIK.Response


def solve_at(ros_client, service, x, y):
    """Call SolveIK on a position target; return the response."""
    request = SolveIK.Request()
    request.target.pose.position.x, request.target.pose.position.y = x, y
    return ros_client.call(SolveIK, service, request)


def two_link_reach(theta):
    """Return the tip position (x, y) of the 2-link arm at theta."""
    t1, t2 = theta
    return math.cos(t1) + math.cos(t1 + t2), math.sin(t1) + math.sin(t1 + t2)


@pytest.fixture(scope='module')
def node():
    """Start ik_node on the bundled robot in the /params namespace."""
    process = NodeProcess(['-r', '__ns:=/params'])
    yield process
    process.assert_stops_cleanly(signal.SIGINT)


@pytest.mark.parametrize('name, value, reason', [
    ('solver.method', 'simplex', "unknown method 'simplex'; methods are: jacobian_transpose"),
    ('solver.damping', 'x', 'solver.damping must be a float, not str'),
    ('solver.damping', 2e6, 'out of range Min: -1.0, Max: 1000000.0'),
    ('solver.damping', -0.5, "in [0, 1e+06], or -1 (the method's default), got -0.5"),
    ('solver.timeout', 0.0, 'solver.timeout'),
    ('solver.max_iterations', 0, 'solver.max_iterations'),
    ('solver.position_tolerance', math.nan, 'solver.position_tolerance'),
    ('solver.method', 3, 'Wrong parameter type'),
    ('tip_frame', 'gripper', "unknown frame 'gripper'"),
    ('base_frame', 'tool0', "no movable joint between base frame 'tool0'"),
    ('robot_description', '<robot name="x"><link name="a"></robot>', 'not well-formed'),
    ('robot_description_file', '/nonexistent/robot.urdf', 'cannot read'),
    ('robot_description_topic', '/other', 'read-only'),
])
def test_invalid_parameters_are_rejected_with_a_reason_and_change_nothing(
        node, ros_client, name, value, reason):
    before = get_parameter(ros_client, '/params/ik_service', name)
    result = set_parameter(ros_client, '/params/ik_service', name, value)
    assert not result.successful
    assert reason in result.reason
    assert get_parameter(ros_client, '/params/ik_service', name) == before
    response = solve_at(ros_client, '/params/ik_service/solve', 1.2, 0.5)
    assert response.success and 'levenberg_marquardt' in response.message


def test_an_integer_sets_a_float_parameter_as_a_float(node, ros_client):
    """`ros2 param set /ik_service solver.damping 1` sends an integer: it is taken."""
    before = get_parameter(ros_client, '/params/ik_service', 'solver.damping')
    assert set_parameter(ros_client, '/params/ik_service', 'solver.damping', 1).successful
    value = get_parameter(ros_client, '/params/ik_service', 'solver.damping')
    assert value.type == ParameterType.PARAMETER_DOUBLE and value.double_value == 1.0
    assert solve_at(ros_client, '/params/ik_service/solve', 1.2, 0.5).success
    assert set_parameter(ros_client, '/params/ik_service', 'solver.damping',
                         before.double_value).successful


def test_descriptors_show_exactly_the_accepted_ranges(node, ros_client):
    """Each range's ends are accepted and what lies just outside is refused, by the table."""
    from ik_service.solvers.options import OPTIONS

    ranged = [o for o in OPTIONS if o.parameter and o.low is not None]
    names = ['solver.' + o.name for o in ranged]
    descriptors = ros_client.call(DescribeParameters, '/params/ik_service/describe_parameters',
                                  DescribeParameters.Request(names=names)).descriptors
    for option, name, descriptor in zip(ranged, names, descriptors):
        span = (descriptor.floating_point_range if option.kind is float
                else descriptor.integer_range)
        assert len(span) == 1, name
        # a marker below the range (damping's -1, the method's default) widens the span
        low = option.low if option.marker is None else min(option.low, option.marker)
        assert (span[0].from_value, span[0].to_value) == (low, option.high), name
        assert option.description in descriptor.description
        before = get_parameter(ros_client, '/params/ik_service', name)
        if option.kind is float:
            outside = (low - max(0.5 * abs(low), 1e-9),
                       option.high + max(0.5 * abs(option.high), 1e-9))
        else:
            outside = (low - 1, option.high + 1)
        if option.marker is not None:  # between the marker and the range: refused
            outside += (0.5 * (option.marker + option.low),)
        for value in outside:
            assert not set_parameter(ros_client, '/params/ik_service', name, value).successful
        accepted = (option.low, option.high) + (() if option.marker is None else (option.marker,))
        for value in accepted:
            assert set_parameter(ros_client, '/params/ik_service', name, value).successful
        restored = before.double_value if option.kind is float else before.integer_value
        assert set_parameter(ros_client, '/params/ik_service', name, restored).successful
    assert solve_at(ros_client, '/params/ik_service/solve', 1.2, 0.5).success


def test_valid_parameters_apply_live(node, ros_client):
    assert set_parameter(ros_client, '/params/ik_service', 'solver.method', 'newton').successful
    assert get_parameter(ros_client, '/params/ik_service',
                         'solver.method').string_value == 'newton'
    response = solve_at(ros_client, '/params/ik_service/solve', 0.2, 1.4)
    assert response.success and 'solved by newton' in response.message
    assert set_parameter(ros_client, '/params/ik_service', 'tip_frame', 'link2').successful
    response = solve_at(ros_client, '/params/ik_service/solve', 0.8, 0.6)
    assert response.success
    t1 = response.positions[0]
    assert math.dist((math.cos(t1), math.sin(t1)), (0.8, 0.6)) < 1e-5, 'link2 starts at 1 m'
    for name, value in (('solver.method', 'levenberg_marquardt'), ('tip_frame', '')):
        assert set_parameter(ros_client, '/params/ik_service', name, value).successful


def test_a_stream_of_targets_is_answered_by_matching_joint_states(node, ros_client):
    received = []
    done = threading.Event()

    def on_joint_state(message):
        received.append(message)
        done.set()

    subscription = ros_client.node.create_subscription(
        JointState, '/params/joint_states', on_joint_state, 10)
    publisher = ros_client.node.create_publisher(PoseStamped, '/params/ik_service/target_pose',
                                                 1)
    try:
        # both ways matched: a joint state published before this subscription matched the
        # node's publisher is lost (it is not latched), and no other would follow
        assert wait_for(lambda: publisher.get_subscription_count() > 0
                        and subscription.get_publisher_count() > 0)
        for k in range(10):
            target = (1.5 * math.cos(0.1 * k), 1.5 * math.sin(0.1 * k))
            message = PoseStamped()
            message.pose.position.x, message.pose.position.y = target
            count = len(received)

            def answered():
                # the node takes targets best effort (depth 1): a sample may be lost, as in
                # any stream, so the same target goes out again until it is answered
                publisher.publish(message)
                return len(received) > count
            assert wait_for(answered, timeout=10.0, interval=0.2), 'no joint states'
            state = received[-1]
            assert list(state.name) == ['joint1', 'joint2']
            assert math.dist(two_link_reach(state.position), target) < 1e-5
    finally:
        ros_client.node.destroy_subscription(subscription)
        ros_client.node.destroy_publisher(publisher)


def test_a_long_solve_holds_up_neither_parameters_nor_the_stream(node, ros_client):
    """The service, the parameters and following each have a thread: none waits on another."""
    long_call = SolveIK.Request()
    long_call.target.pose.position.x = 5.0  # out of reach: the solve runs its full timeout
    long_call.timeout = 3.0
    long_call.method = 'newton'  # pure Python: the GIL is shared by switching, not released
    assert set_parameter(ros_client, '/params/ik_service', 'solver.max_restarts',
                         100000).successful
    client = ros_client.client(SolveIK, '/params/ik_service/solve')
    assert client.wait_for_service(timeout_sec=20.0)
    received = []
    subscription = ros_client.node.create_subscription(
        JointState, '/params/joint_states', lambda message: received.append(message), 10)
    publisher = ros_client.node.create_publisher(PoseStamped, '/params/ik_service/target_pose',
                                                 1)
    try:
        assert wait_for(lambda: publisher.get_subscription_count() > 0)
        started = time.monotonic()
        future = client.call_async(long_call)
        time.sleep(0.2)  # the long solve is running
        assert get_parameter(ros_client, '/params/ik_service',
                             'solver.method').string_value == 'levenberg_marquardt'
        assert set_parameter(ros_client, '/params/ik_service', 'solver.damping', 0.02).successful
        message = PoseStamped()
        message.pose.position.x, message.pose.position.y = 0.3, 1.6
        publisher.publish(message)
        assert wait_for(lambda: received, timeout=10.0), 'no joint states during the solve'
        answered = time.monotonic() - started
        assert not future.done(), 'the long solve ended first: the test proves nothing'
        assert answered < 2.5
        assert math.dist(two_link_reach(received[-1].position), (0.3, 1.6)) < 1e-5
        assert wait_for(future.done, timeout=20.0)
        response = future.result()
        assert response.error_code == Response.TIMED_OUT and not response.success
        assert time.monotonic() - started >= 3.0
    finally:
        ros_client.node.destroy_subscription(subscription)
        ros_client.node.destroy_publisher(publisher)
        set_parameter(ros_client, '/params/ik_service', 'solver.damping', 0.01)
        set_parameter(ros_client, '/params/ik_service', 'solver.max_restarts', 10)


def test_callers_queued_behind_a_long_solve_are_all_answered(node, ros_client):
    """Calls wait in line, one at a time: 15 behind a long one (more than the default 10)."""
    assert set_parameter(ros_client, '/params/ik_service', 'solver.max_restarts',
                         100000).successful
    long_call = SolveIK.Request()
    long_call.target.pose.position.x = 5.0
    long_call.timeout, long_call.method = 1.0, 'newton'
    callers = [CallingClient(f'queued_caller_{os.getpid()}_{k}') for k in range(16)]
    answers = [None] * len(callers)

    def call(index):
        request = long_call
        if index:
            request = SolveIK.Request()
            request.target.pose.position.x = request.target.pose.position.y = 1.0
        answers[index] = callers[index].call(SolveIK, '/params/ik_service/solve', request,
                                             timeout=20.0)

    threads = [threading.Thread(target=call, args=(k,)) for k in range(len(callers))]
    try:
        for caller in callers:
            assert caller.client(SolveIK, '/params/ik_service/solve').wait_for_service(
                timeout_sec=20.0)
        threads[0].start()
        time.sleep(0.3)  # the long solve holds the service
        for thread in threads[1:]:
            thread.start()
        for thread in threads:
            thread.join(timeout=60.0)
    finally:
        for caller in callers:
            caller.close()
        set_parameter(ros_client, '/params/ik_service', 'solver.max_restarts', 10)
    assert answers[0] is not None and answers[0].error_code == Response.TIMED_OUT
    assert all(a is not None and a.success for a in answers[1:]), [
        a and a.error_code for a in answers]


def test_unreachable_target_publishes_nothing_by_default(node, ros_client):
    received = []
    subscription = ros_client.node.create_subscription(
        JointState, '/params/joint_states', received.append, 10)
    publisher = ros_client.node.create_publisher(PoseStamped, '/params/ik_service/target_pose',
                                                 1)
    try:
        assert wait_for(lambda: publisher.get_subscription_count() > 0)
        far = PoseStamped()
        far.pose.position.x = 5.0
        publisher.publish(far)
        near = PoseStamped()
        near.pose.position.x, near.pose.position.y = 1.0, 1.0
        assert not wait_for(lambda: received, timeout=1.0)
        publisher.publish(near)
        assert wait_for(lambda: received, timeout=10.0)
        assert all(math.dist(two_link_reach(m.position), (1.0, 1.0)) < 1e-5 for m in received)
    finally:
        ros_client.node.destroy_subscription(subscription)
        ros_client.node.destroy_publisher(publisher)


def test_robot_description_from_the_topic_and_its_swap(ros_client):
    process = NodeProcess(['-r', '__ns:=/topic', '-p', 'solver.orientation_weight:=0.0'],
                          params_file=None)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    # relative by default: the node reads robot_description in its namespace
    publisher = ros_client.node.create_publisher(String, '/topic/robot_description', latched)
    try:
        response = solve_at(ros_client, '/topic/ik_service/solve', 1.2, 0.5)
        assert response.error_code == Response.NO_ROBOT_MODEL
        assert 'no robot model is loaded' in response.message
        with open(TWO_LINK_URDF, encoding='utf-8') as stream:
            publisher.publish(String(data=stream.read()))
        assert wait_for(lambda: solve_at(ros_client, '/topic/ik_service/solve', 1.2,
                                         0.5).success, timeout=20.0)
        publisher.publish(String(data='<robot name="broken">'))
        assert wait_for(lambda: 'rejected' in process.output, timeout=10.0)
        assert solve_at(ros_client, '/topic/ik_service/solve', 1.2, 0.5).success
        publisher.publish(String(data=three_link_urdf()))

        def swapped():
            answer = solve_at(ros_client, '/topic/ik_service/solve', 0.6, 0.9)
            return answer if list(answer.joint_names) == ['a', 'b', 'c'] else None
        response = wait_for(swapped, timeout=20.0)
        assert response and response.success, process.output
        a, b, c = response.positions
        reach = (0.5 * (math.cos(a) + math.cos(a + b) + math.cos(a + b + c)),
                 0.5 * (math.sin(a) + math.sin(a + b) + math.sin(a + b + c)))
        assert math.dist(reach, (0.6, 0.9)) < 1e-5
    finally:
        ros_client.node.destroy_publisher(publisher)
        process.assert_stops_cleanly(signal.SIGTERM)


def test_beside_a_real_robot_the_output_is_remapped_and_warm_started(ros_client):
    loop = NodeProcess(['-r', '__ns:=/loop', '-p',
                        'following.joint_states_input_topic:=joint_states'])
    # the default output topic is joint_states too: the node must refuse to start
    assert wait_for(lambda: loop.process.poll() is not None, timeout=20.0)
    assert loop.stop() == 1
    assert 'feedback loop' in loop.output

    process = NodeProcess(['-r', '__ns:=/robot',
                           '-p', 'following.joint_states_output_topic:=ik_joint_command',
                           '-p', 'following.joint_states_input_topic:=joint_states'])
    robot = ros_client.node.create_publisher(JointState, '/robot/joint_states', 10)
    target = ros_client.node.create_publisher(PoseStamped, '/robot/ik_service/target_pose', 1)
    commands = []
    subscription = ros_client.node.create_subscription(
        JointState, '/robot/ik_joint_command', commands.append, 10)
    try:
        assert wait_for(lambda: target.get_subscription_count() > 0
                        and robot.get_subscription_count() > 0)
        state = JointState(name=['joint1', 'joint2'], position=[0.2, -1.0])
        robot.publish(state)
        message = PoseStamped()
        message.pose.position.x, message.pose.position.y = 1.0, -0.6
        assert wait_for(lambda: (target.publish(message), commands)[1], timeout=10.0)
        t1, t2 = commands[-1].position
        assert math.dist(two_link_reach((t1, t2)), (1.0, -0.6)) < 1e-5
        assert t2 < 0, 'warm-started from the robot (elbow down), not from mid-range'
    finally:
        for entity in (robot, target):
            ros_client.node.destroy_publisher(entity)
        ros_client.node.destroy_subscription(subscription)
        process.assert_stops_cleanly(signal.SIGINT)


def test_an_empty_seed_takes_the_robots_measured_joints(ros_client):
    """With a joint-state input, every request without a seed starts where the robot is."""
    process = NodeProcess(['-r', '__ns:=/measured',
                           '-p', 'following.joint_states_output_topic:=ik_joint_command',
                           '-p', 'following.joint_states_input_topic:=joint_states'])
    robot = ros_client.node.create_publisher(JointState, '/measured/joint_states', 10)
    try:
        assert wait_for(lambda: robot.get_subscription_count() > 0)
        robot.publish(JointState(name=['joint1', 'joint2'], position=[0.2, -1.0]))  # elbow down
        elbow_up = SolveIK.Request(seed_names=['joint1', 'joint2'], seed_positions=[0.0, 1.0])
        elbow_up.target.pose.position.x, elbow_up.target.pose.position.y = 1.0, 0.6
        first = ros_client.call(SolveIK, '/measured/ik_service/solve', elbow_up)
        assert first.success and first.positions[1] > 0  # the last solution: elbow up

        def from_the_robot():
            answer = solve_at(ros_client, '/measured/ik_service/solve', 1.0, 0.6)
            return answer if answer.success and answer.positions[1] < 0 else None
        answer = wait_for(from_the_robot, timeout=10.0)  # the joint state may come late
        assert answer, 'an empty seed started from the last solution, not the robot'
        assert math.dist(two_link_reach(answer.positions), (1.0, 0.6)) < 1e-5
        path = SolvePath.Request()
        path.waypoints = [PoseStamped()]
        path.waypoints[0].pose.position.x, path.waypoints[0].pose.position.y = 1.0, 0.6
        planned = ros_client.call(SolvePath, '/measured/ik_service/solve_path', path)
        assert list(planned.trajectory.points[0].positions) == [0.2, -1.0], planned.message
    finally:
        ros_client.node.destroy_publisher(robot)
        process.assert_stops_cleanly(signal.SIGINT)


def follow_once(ros_client, namespace, position, timeout=10.0):
    """
    Publish one target until a joint state answers it; return that joint state or None.

    The target is published again every 0.1 s until an answer arrives, since the first
    messages after discovery may be lost before both ends have matched.
    """
    received = []
    subscription = ros_client.node.create_subscription(
        JointState, f'{namespace}/joint_states', received.append, 10)
    publisher = ros_client.node.create_publisher(
        PoseStamped, f'{namespace}/ik_service/target_pose', 1)
    try:
        assert wait_for(lambda: publisher.get_subscription_count() > 0)
        message = PoseStamped()
        message.pose.position.x, message.pose.position.y = position
        wait_for(lambda: (publisher.publish(message), received)[1], timeout=timeout,
                 interval=0.1)
        answer = received[0] if received else None
        time.sleep(0.3)  # let the answers to repeated publishes land here, not in a next call
        return answer
    finally:
        ros_client.node.destroy_subscription(subscription)
        ros_client.node.destroy_publisher(publisher)


def test_best_effort_and_joint_step_limit_apply_live(node, ros_client):
    assert follow_once(ros_client, '/params', (0.0, 2.0)) is not None
    assert set_parameter(ros_client, '/params/ik_service', 'following.publish_best_effort',
                         True).successful
    state = follow_once(ros_client, '/params', (0.0, 3.0))
    assert state is not None, 'the best effort is published'
    assert math.dist(two_link_reach(state.position), (0.0, 3.0)) == pytest.approx(1.0,
                                                                                  abs=1e-3)
    assert set_parameter(ros_client, '/params/ik_service', 'following.publish_best_effort',
                         False).successful
    before = follow_once(ros_client, '/params', (2.0, 0.0)).position
    assert set_parameter(ros_client, '/params/ik_service', 'following.max_joint_step',
                         0.05).successful
    after = follow_once(ros_client, '/params', (0.0, -2.0)).position
    assert max(abs(a - b) for a, b in zip(after, before)) == pytest.approx(0.05, abs=1e-9)
    assert set_parameter(ros_client, '/params/ik_service', 'following.max_joint_step',
                         0.0).successful
