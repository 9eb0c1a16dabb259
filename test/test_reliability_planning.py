"""
Hardening of the planning interfaces (issue 24), over real ROS with bounded loops.

Each test repeats one attack of the issue on a real ik_node and asserts the bound: a robot
swapped in by the topic is never undone by a concurrent parameter set; a scene of 1,000
obstacles is built before it is served, so a solve keeps its timeout; the worst accepted
requests raise the node's peak RSS by less than MEMORY_BOUND; SIGINT ends the node within
2 s whatever runs.
"""

import re
import signal
import threading
import time

from geometry_msgs.msg import Pose, PoseStamped
from ik_service.collision.scene import MAX_OBSTACLES
from ik_service.core.pose import matrix_to_quaternion
from ik_service.ros.conversions import matrix_to_pose
from ik_service_interfaces.action import SolvePath as SolvePathAction
from ik_service_interfaces.msg import Obstacle
from ik_service_interfaces.srv import ApplyObstacles, SolveBatch, SolveIK, SolvePath
from ik_testing.clients import CallingClient, set_parameter, value_of, wait_for
from ik_testing.judge import RobotCheck
from ik_testing.processes import example_node, topic_node
from ik_testing.reliability import LATCHED, reachable_request
from ik_testing.robots import three_link_urdf, two_link_xml
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
from shape_msgs.msg import SolidPrimitive
from std_msgs.msg import String

SWAPS = 30
NAMESPACE = '/plan_hard'
NODE = f'{NAMESPACE}/ik_service'
START = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785]
#: The most a solve's solve_time may exceed its timeout by (docs/design.md): the last
#: iteration, the collision check of its answer in a full scene, the request's stages.
TIMEOUT_MARGIN = 0.25
#: The most one accepted request may raise the node's peak RSS by (docs/design.md).
MEMORY_BOUND = 256 * 2 ** 20


def _damping_storm(namespace, stop, results):
    """Set solver.damping over and over from a client of its own until `stop`; count results."""
    client = CallingClient('planning_damping_storm')
    try:
        index = 0
        while not stop.is_set():
            damping = 0.01 + 0.001 * (index % 10)
            request = SetParameters.Request(parameters=[Parameter(
                name='solver.damping', value=value_of(damping))])
            response = client.call(SetParameters, f'{namespace}/ik_service/set_parameters',
                                   request, timeout=10.0)
            results.append(None if response is None else response.results[0].successful)
            index += 1
    finally:
        client.close()


def _served(ros_client, service, check, rng):
    """Return whether the node solves a reachable target of `check`'s robot, with its joints."""
    request, _ = reachable_request(check, rng)
    response = ros_client.call(SolveIK, service, request)
    return (response.success and tuple(response.joint_names) == tuple(check.joint_names)
            and not check.reaches(response.joint_names, response.positions,
                                  [(check.tip_frame, request.target)]))


def test_a_robot_swapped_by_the_topic_is_never_undone_by_parameter_sets(ros_client):
    namespace = '/plan_swaps'
    service = f'{namespace}/ik_service/solve'
    urdfs = (two_link_xml(), three_link_urdf())
    checks = tuple(RobotCheck(urdf) for urdf in urdfs)
    rng = np.random.default_rng(24)
    process = topic_node(namespace)
    publisher = ros_client.node.create_publisher(String, f'{namespace}/robot_description',
                                                 LATCHED)
    stop, sets = threading.Event(), []
    storm = threading.Thread(target=_damping_storm, args=(namespace, stop, sets))
    try:
        publisher.publish(String(data=urdfs[0]))
        assert wait_for(lambda: 'loaded robot from the robot_description topic'
                        in process.output, timeout=30.0), process.output
        assert set_parameter(ros_client, f'{namespace}/ik_service', 'solver.damping',
                             0.02).successful
        storm.start()
        for swap in range(1, SWAPS + 1):
            check = checks[swap % 2]
            publisher.publish(String(data=urdfs[swap % 2]))
            assert wait_for(lambda: process.output.count('swapped to robot') >= swap,
                            timeout=30.0), f'swap {swap} never served'
            sets_before = len(sets)
            # served, and still served after parameter sets that ran beside the swap
            assert _served(ros_client, service, check, rng), f'swap {swap}'
            assert wait_for(lambda: len(sets) >= sets_before + 3, timeout=30.0)
            assert _served(ros_client, service, check, rng), f'swap {swap} was undone'
    finally:
        stop.set()
        if storm.is_alive():
            storm.join(timeout=30.0)
        ros_client.node.destroy_publisher(publisher)
        code = process.stop(signal.SIGINT)
    assert code == 0 and 'Traceback' not in process.output, process.output
    # every swap is the topic's: a parameter set never swapped a robot back
    assert process.output.count('swapped to robot') == SWAPS, process.output
    assert len(sets) >= SWAPS * 3 and all(sets), sets


def test_a_topic_swap_between_a_parameter_check_and_its_apply_stands(ros_client):
    """The race's interleaving, made certain: check a change, swap by the topic, apply."""
    from ik_service.ros.node import IKServiceNode
    from rclpy.parameter import Parameter as Value

    three = three_link_urdf()
    renamed = three.replace('name="a"', 'name="x"').replace('name="b"', 'name="y"')
    node = IKServiceNode(namespace='/plan_interleave')
    try:
        node._on_robot_description(String(data=two_link_xml()))
        damping = [Value('solver.damping', value=0.03)]
        assert node._on_set_parameters(damping).successful
        node._on_robot_description(String(data=three))  # lands between check and apply
        node._after_set_parameters(damping)
        context = node.call_context()
        assert context.session.model.joint_names == ('a', 'b', 'c')
        assert context.options.damping == 0.03
        # a model parameter checked on one robot and applied after a swap to another
        tip = [Value('tip_frame', value='l2')]
        assert node._on_set_parameters(tip).successful
        node._on_robot_description(String(data=renamed))
        node._after_set_parameters(tip)
        model = node.call_context().session.model
        assert model.joint_names == ('x', 'y') and model.tip_frames == ('l2',)
    finally:
        node.destroy_node()


@pytest.fixture(scope='module')
def panda_node():
    """Yield a Panda node in /plan_hard, 6-D, the solver's timeout at the YAML's 0.05 s."""
    node = example_node('panda', NAMESPACE, ['-p', 'solver.timeout:=0.05'])
    yield node
    node.assert_stops_cleanly(signal.SIGINT)


def _box(name, position):
    """Return an ADD Obstacle of a 2 cm box at position (x, y, z) [m] in the base frame."""
    message = Obstacle(id=name, operation=Obstacle.ADD)
    message.pose.position.x, message.pose.position.y, message.pose.position.z = position
    message.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[0.02] * 3)]
    message.primitive_poses = [Pose()]
    return message


def _fk_request(model, backend, rng, **fields):
    """Return a SolveIK request of the FK pose of a random configuration, seeded at START."""
    request = SolveIK.Request(**fields)
    request.target.pose = matrix_to_pose(backend.tip_poses(model.random_configuration(rng))[0])
    request.seed_names, request.seed_positions = list(model.joint_names), list(START)
    return request


def test_a_full_scene_is_built_before_it_is_served_and_solves_keep_their_timeout(
        panda_node, ros_client, panda):
    model, backend = panda
    rng = np.random.default_rng(3)
    # a wall of boxes behind the robot, 2 m away: every one is checked, none is in the way
    obstacles = [_box(f'box{i}', (-2.0, -1.0 + 0.05 * (i % 40), 0.05 * (i // 40)))
                 for i in range(MAX_OBSTACLES)]
    _clear(ros_client)
    response = ros_client.call(ApplyObstacles, f'{NODE}/apply_obstacles',
                               ApplyObstacles.Request(obstacles=obstacles), timeout=300.0)
    assert response.success, response.message
    built = float(re.search(r'collision geometry built in ([0-9.e+-]+) s',
                            response.message).group(1))
    assert built > 0.0 and len(response.ids) == MAX_OBSTACLES
    for _ in range(5):
        request = _fk_request(model, backend, rng, collisions=SolveIK.Request.COLLISIONS_AVOID)
        answer = ros_client.call(SolveIK, f'{NODE}/solve', request, timeout=60.0)
        assert answer.error_code in (SolveIK.Response.SUCCESS, SolveIK.Response.TIMED_OUT,
                                     SolveIK.Response.NO_IK_SOLUTION), answer.message
        assert answer.solve_time <= 0.05 + TIMEOUT_MARGIN, (answer.solve_time, built)
    _clear(ros_client)


def _clear(ros_client):
    """
    Remove every obstacle; assert it was done.

    The first call to a service name is sent again until answered (RosClient.call): a
    scene's call made first would be sent again while its geometry is built, and built
    again for every copy.
    """
    cleared = ros_client.call(ApplyObstacles, f'{NODE}/apply_obstacles',
                              ApplyObstacles.Request(obstacles=[Obstacle(
                                  operation=Obstacle.REMOVE)]), timeout=120.0)
    assert cleared.success and not cleared.ids


def _memory(process):
    """Return (RSS, peak RSS) [bytes] of a node process, from /proc."""
    with open(f'/proc/{process.process.pid}/status', encoding='ascii') as stream:
        fields = dict(line.split(':', 1) for line in stream)
    return tuple(int(fields[name].split()[0]) * 1024 for name in ('VmRSS', 'VmHWM'))


def _reset_peak(process):
    """Reset the node's peak RSS to its RSS (Linux: write 5 to clear_refs)."""
    with open(f'/proc/{process.process.pid}/clear_refs', 'w', encoding='ascii') as stream:
        stream.write('5')


def _rows(model, backend, rng, count):
    """Return SolveBatch target_values of `count` FK poses of random configurations."""
    rows = np.empty((count, 7))
    for row in rows:
        pose = backend.tip_poses(model.random_configuration(rng))[0]
        row[:3], row[3:] = pose[:3, 3], matrix_to_quaternion(pose[:3, :3])
    return rows


def test_the_worst_accepted_requests_raise_the_peak_rss_by_less_than_the_bound(
        panda_node, ros_client, panda):
    model, backend = panda
    rng = np.random.default_rng(5)
    limit = 100000  # batch.max_targets' default (path.max_waypoints': 10,000)
    rows = _rows(model, backend, rng, 2000)
    flat = np.tile(rows, (limit // len(rows), 1))
    line = PoseStamped()
    line.pose = matrix_to_pose(backend.tip_poses(np.array(START))[0])
    wall = [_box(f'm{i}', (-2.0, -1.0 + 0.05 * (i % 40), 0.05 * (i // 40)))
            for i in range(MAX_OBSTACLES)]
    requests = {
        'a batch of batch.max_targets flat targets': (
            SolveBatch, 'solve_batch',
            SolveBatch.Request(target_values=flat.reshape(-1).tolist(), timeout=1e-4)),
        'a batch of batch.max_targets Pose targets': (
            SolveBatch, 'solve_batch',
            SolveBatch.Request(targets=[matrix_to_pose(np.eye(4))] * limit, timeout=1e-4)),
        'path.max_waypoints waypoints where the tip is': (
            SolvePath, 'solve_path',
            SolvePath.Request(waypoints=[line] * 10000, seed_names=list(model.joint_names),
                              seed_positions=START)),
        'a scene of 1,000 obstacles': (
            ApplyObstacles, 'apply_obstacles', ApplyObstacles.Request(obstacles=wall)),
    }
    grown = {}
    _clear(ros_client)
    # a small call to each service first: a first call is sent again until answered
    ros_client.call(SolveBatch, f'{NODE}/solve_batch',
                    SolveBatch.Request(target_values=flat[0].tolist()))
    ros_client.call(SolvePath, f'{NODE}/solve_path', SolvePath.Request(
        waypoints=[line], seed_names=list(model.joint_names), seed_positions=START))
    for name, (kind, service, request) in requests.items():
        _reset_peak(panda_node)
        before, _ = _memory(panda_node)
        answer = ros_client.call(kind, f'{NODE}/{service}', request, timeout=300.0)
        assert answer.success or name.startswith('a batch'), (name, answer.message)
        grown[name] = _memory(panda_node)[1] - before
    _clear(ros_client)
    assert all(growth < MEMORY_BOUND for growth in grown.values()), grown


def test_sigint_ends_the_node_within_2_s_during_a_big_batch_and_long_paths(ros_client, panda):
    model, backend = panda
    namespace = '/plan_stop'
    process = example_node('panda', namespace, ['-p', 'solver.timeout:=0.05'])
    client = ActionClient(ros_client.node, SolvePathAction, f'{namespace}/ik_service/solve_path')
    try:
        assert client.wait_for_server(timeout_sec=30.0), process.output
        rows = _rows(model, backend, np.random.default_rng(6), 1000)
        unreachable = np.tile(rows, (100, 1))
        unreachable[:, 0] += 5.0  # out of reach: each target takes its whole 5 ms timeout
        batch = SolveBatch.Request(target_values=unreachable.reshape(-1).tolist(),
                                   timeout=0.005)
        batch_client = ros_client.client(SolveBatch, f'{namespace}/ik_service/solve_batch')
        assert batch_client.wait_for_service(timeout_sec=30.0)
        batch_client.call_async(batch)  # 100,000 targets: minutes of work
        end = backend.tip_poses(np.array(START))[0]
        end[:3, 3] += (0.0, 0.25, 0.0)
        goal = SolvePathAction.Goal(seed_names=list(model.joint_names), seed_positions=START,
                                    max_step=3e-6)  # 83,334 points
        goal.waypoints = [PoseStamped(pose=matrix_to_pose(end))]
        feedback = threading.Event()
        for _ in range(2):
            client.send_goal_async(goal, feedback_callback=lambda _: feedback.set())
        assert feedback.wait(30.0), process.output
        time.sleep(1.0)
        assert process.process.poll() is None
        signalled = time.monotonic()
        process.process.send_signal(signal.SIGINT)
        code = process.process.wait(timeout=30.0)
        seconds = time.monotonic() - signalled
    finally:
        client.destroy()
        final = process.stop(signal.SIGINT)
    assert code == 0 == final, process.output
    assert seconds <= 2.0, (seconds, process.output)
    assert 'Traceback' not in process.output, process.output
