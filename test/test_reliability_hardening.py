"""
Hardening of the running node (issue 11): every bad robot, file and seed over real ROS.

Each test sends the bad input to a real ik_node, then checks the node is alive, said why it
refused, and still serves the old robot correctly (every success judged by FK and limits).
"""

import contextlib
import math
import os
import signal
import time

from ik_service.core.robots import example_robot_data_dir
from ik_service_interfaces.srv import SolveIK
from ik_testing.clients import get_parameter, set_parameter, wait_for
from ik_testing.judge import RobotCheck
from ik_testing.processes import NodeProcess, topic_node
from ik_testing.reliability import LATCHED, reachable_request
from ik_testing.robots import three_link_urdf, two_link_xml
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from std_msgs.msg import String

NAMESPACE = '/hard'
NODE = f'{NAMESPACE}/ik_service'
SERVICE = f'{NODE}/solve'
TWO_LINK_XML = two_link_xml()
TWO_LINK = RobotCheck(TWO_LINK_XML)
LIMIT = '<limit lower="-3" upper="3" effort="1" velocity="1"/>'


def _joint(name, parent, child, axis='0 0 1', limit=LIMIT, origin='1 0 0'):
    """Return a revolute joint element."""
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{origin}"/><axis xyz="{axis}"/>'
            f'{limit}</joint>')


def _robot(links, *joints):
    """Return a robot of `links` (names) and joint elements."""
    return ('<robot name="broken">' + ''.join(f'<link name="{link}"/>' for link in links)
            + ''.join(joints) + '</robot>')


# name -> (URDF, a part of the reason the node must give)
BROKEN_ROBOTS = {
    'two parent joints, same parent and child': (
        _robot(('base_link', 'a'), _joint('j1', 'base_link', 'a'),
               _joint('j2', 'base_link', 'a')),
        "link 'a' has two parent joints: 'j1' and 'j2'"),
    'two parent joints, ambiguous tip': (
        _robot(('base_link', 'a', 'b'), _joint('j1', 'base_link', 'a'),
               _joint('j2', 'base_link', 'b'), _joint('j3', 'b', 'a')),
        "link 'a' has two parent joints: 'j1' and 'j3'"),
    'joint loop': (
        _robot(('base_link', 'a', 'b'), _joint('j1', 'base_link', 'a'), _joint('j2', 'a', 'b'),
               _joint('j3', 'base_link', 'b')),
        "link 'b' has two parent joints: 'j2' and 'j3'"),
    'zero axis': (
        _robot(('base_link', 'a'), _joint('j1', 'base_link', 'a', axis='0 0 0')),
        "joint 'j1' of type 'revolute' has a zero <axis>"),
    'lower limit above upper': (
        _robot(('base_link', 'a'), _joint(
            'j1', 'base_link', 'a',
            limit='<limit lower="1" upper="-1" effort="1" velocity="1"/>')),
        'has lower 1.0 > upper -1.0'),
    'non-finite origin': (
        _robot(('base_link', 'a'), _joint('j1', 'base_link', 'a', origin='1 inf 0')),
        "attribute 'xyz' is not finite"),
}


@pytest.fixture(scope='module')
def node():
    """Start ik_node on the bundled 2-link arm in /hard."""
    process = NodeProcess(['-r', f'__ns:={NAMESPACE}'])
    yield process
    process.assert_stops_cleanly(signal.SIGINT)


def serves(ros_client, process, check=TWO_LINK, service=SERVICE, seed=3):
    """Assert the node is alive and solves a reachable target of `check`'s robot right."""
    assert process.process.poll() is None, process.output
    request, case = reachable_request(check, np.random.default_rng(seed))
    response = ros_client.call(SolveIK, service, request)
    assert response.success, response.message
    assert tuple(response.joint_names) == tuple(check.joint_names)
    assert not check.reaches(response.joint_names, response.positions,
                             [(check.tip_frame, request.target)])


def logged(process, prefix, reason):
    """Return whether a line of the node's output has `prefix` and then `reason`."""
    return any(prefix in line and reason in line.split(prefix, 1)[1]
               for line in process.output.splitlines())


def refuses(ros_client, name, value, reason):
    """Set parameter `name` to `value`; assert the refusal gives `reason`, the value is kept."""
    before = get_parameter(ros_client, NODE, name)
    result = set_parameter(ros_client, NODE, name, value)
    assert not result.successful, f'{name} = {value!r} was accepted'
    assert reason in result.reason, result.reason
    assert get_parameter(ros_client, NODE, name) == before


def test_loading_cross_checks_pinocchio_against_the_reference(node, ros_client):
    assert wait_for(lambda: 'Pinocchio and the reference agree: FK' in node.output), node.output
    serves(ros_client, node)


@pytest.mark.parametrize('case', sorted(BROKEN_ROBOTS))
def test_a_broken_robot_description_is_refused_and_the_old_robot_kept(node, ros_client, case):
    urdf, reason = BROKEN_ROBOTS[case]
    refuses(ros_client, 'robot_description', urdf, reason)
    assert wait_for(lambda: logged(node, 'parameter change refused: ', reason)), node.output
    serves(ros_client, node)


@contextlib.contextmanager
def robot_from_the_topic(ros_client, namespace, urdf):
    """Yield (node process, latched robot_description publisher) once `urdf` is loaded."""
    process = topic_node(namespace)
    publisher = ros_client.node.create_publisher(String, f'{namespace}/robot_description',
                                                 LATCHED)
    try:
        publisher.publish(String(data=urdf))
        assert wait_for(lambda: 'loaded robot from the robot_description topic'
                        in process.output, timeout=30.0), process.output
        yield process, publisher
    finally:
        ros_client.node.destroy_publisher(publisher)
        code = process.stop(signal.SIGINT)
    assert code == 0 and 'Traceback' not in process.output, process.output


def test_a_broken_robot_on_the_topic_is_refused_and_the_old_robot_kept(ros_client):
    namespace = '/hard_topic'
    with robot_from_the_topic(ros_client, namespace, TWO_LINK_XML) as (process, publisher):
        for urdf, reason in BROKEN_ROBOTS.values():
            publisher.publish(String(data=urdf))
            assert wait_for(lambda: logged(process, 'from the topic rejected: ', reason),
                            timeout=30.0), process.output
            serves(ros_client, process, service=f'{namespace}/ik_service/solve')


def test_base_and_tip_change_live_on_a_robot_from_the_topic(ros_client):
    namespace = '/hard_tips'
    node, service = f'{namespace}/ik_service', f'{namespace}/ik_service/solve'
    three_link = three_link_urdf()
    with robot_from_the_topic(ros_client, namespace, three_link) as (process, _):
        result = set_parameter(ros_client, node, 'tip_frame', 'l3')
        assert result.successful, result.reason
        serves(ros_client, process, RobotCheck(three_link, tip_frame='l3'), service)
        result = set_parameter(ros_client, node, 'base_frame', 'l1')
        assert result.successful, result.reason
        serves(ros_client, process, RobotCheck(three_link, 'l1', 'l3'), service)
        result = set_parameter(ros_client, node, 'tip_frame', 'nowhere')
        assert not result.successful and "unknown frame 'nowhere'" in result.reason
        serves(ros_client, process, RobotCheck(three_link, 'l1', 'l3'), service)


def test_a_fifo_is_refused_at_once_and_the_parameter_services_keep_answering(
        node, ros_client, tmp_path):
    fifo = str(tmp_path / 'robot.urdf')
    os.mkfifo(fifo)
    try:
        refuses(ros_client, 'robot_description_file', fifo, 'not a regular file (a FIFO)')
        assert get_parameter(ros_client, NODE, 'solver.method').string_value
        serves(ros_client, node)
    finally:
        try:  # a node blocked in open() or read() of the FIFO sees an end of file
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        except OSError:
            pass


@pytest.mark.parametrize('kind', ('device', 'too large', 'directory'))
def test_files_that_are_not_a_urdf_are_refused(node, ros_client, tmp_path, kind):
    if kind == 'device':
        path, reason = '/dev/zero', 'not a regular file (a character device)'
    elif kind == 'directory':
        path, reason = str(tmp_path), 'not a regular file (a directory)'
    else:
        path, reason = str(tmp_path / 'huge.urdf'), 'more than the limit of 8388608'
        with open(path, 'wb') as stream:
            stream.truncate(9 * 1024 * 1024)  # sparse: the size alone must refuse it
    refuses(ros_client, 'robot_description_file', path, reason)
    serves(ros_client, node)


def _latin1_urdf(tmp_path):
    """Write the bundled URDF in Latin-1 with an u-umlaut in a comment; return its path."""
    path = tmp_path / 'latin1.urdf'
    text = TWO_LINK_XML.replace('<robot name="two_link">',
                                '<!-- Gr\u00fc\u00dfe -->\n<robot name="two_link">')
    path.write_bytes(text.encode('latin-1'))
    return str(path)


def test_a_file_that_is_not_utf8_is_refused_live(node, ros_client, tmp_path):
    refuses(ros_client, 'robot_description_file', _latin1_urdf(tmp_path),
            'not UTF-8 text (byte 0xfc at offset')
    serves(ros_client, node)


def test_a_file_that_is_not_utf8_at_start_up_is_one_line_and_exit_1(tmp_path):
    process = NodeProcess(['-r', '__ns:=/hard_start',
                           '-p', f'robot_description_file:={_latin1_urdf(tmp_path)}'])
    assert wait_for(lambda: process.process.poll() is not None, timeout=30.0), process.output
    assert process.stop() == 1, process.output
    assert 'cannot start: cannot read URDF file' in process.output
    assert 'not UTF-8 text' in process.output
    assert 'Traceback' not in process.output, process.output


def test_a_huge_seed_on_a_continuous_joint_still_solves(ros_client):
    path = os.path.join(example_robot_data_dir(), 'pr2_description/urdf/pr2.urdf')
    base, tip = 'torso_lift_link', 'r_wrist_roll_link'
    process = NodeProcess(['-r', '__ns:=/hard_pr2', '-p', f'robot_description_file:={path}',
                           '-p', f'base_frame:={base}', '-p', f'tip_frame:={tip}',
                           '-p', 'solver.orientation_weight:=1.0'])
    check = RobotCheck.from_file(path, base, tip, orientation_weight=1.0)
    joint = check.joint_names.index('r_forearm_roll_joint')
    assert check.model.joint_types[joint] == 'continuous'
    try:
        for huge in (1e12, -1e100, 1e300):
            request, case = reachable_request(check, np.random.default_rng(5))
            seed = list(request.seed_positions)
            seed[joint] += huge
            request.seed_positions = seed
            response = ros_client.call(SolveIK, '/hard_pr2/ik_service/solve', request)
            assert response.success, f'seed {huge}: {response.message}'
            assert not check.reaches(response.joint_names, response.positions,
                                     [(tip, request.target)])
            assert abs(response.positions[joint]) <= 2 * math.pi  # near the reduced seed
    finally:
        code = process.stop(signal.SIGINT)
    assert code == 0 and 'Traceback' not in process.output, process.output


def test_a_default_client_loses_its_reply_to_other_clients_replies_not_to_the_node(
        node, ros_client):
    """
    Where a reply at the default client QoS is lost (README, "Service clients").

    rmw_fastrtps hands every reply of a service to the reader of every client, which
    takes them one per executor wake-up and keeps its own: a client that does not take for
    as long as ten other replies arrive (keep last 10) finds its own pushed out. The node
    wrote it (a reply written once reaches a deeper reader), so the loss is the reader's.
    """
    outcomes = {}
    for depth, others in ((None, 3), (None, 30), (100, 30)):
        context = rclpy.Context()  # its own, so nothing of it outlives the test
        rclpy.init(context=context)
        waiting = rclpy.create_node(f'hard_waiting_{depth or 0}_{others}',
                                    context=context)  # not spun yet
        profile = {} if depth is None else {'qos_profile': QoSProfile(depth=depth)}
        client = waiting.create_client(SolveIK, SERVICE, **profile)
        executor = SingleThreadedExecutor(context=context)
        try:
            assert client.wait_for_service(timeout_sec=20.0)
            request, _ = reachable_request(TWO_LINK, np.random.default_rng(1))
            future = client.call_async(request)
            for index in range(others):  # replies to another client, while this one waits
                serves(ros_client, node, seed=index)
            # let this client's DDS threads store the other replies before it takes any
            # (on a loaded machine they lag, and its own reply would be taken first)
            time.sleep(2.0)
            executor.add_node(waiting)
            executor.spin_until_future_complete(future, timeout_sec=3.0)
            outcomes[(depth, others)] = future.done()
        finally:
            executor.shutdown(timeout_sec=5.0)
            waiting.destroy_node()
            rclpy.try_shutdown(context=context)
    assert outcomes == {(None, 3): True, (None, 30): False, (100, 30): True}, outcomes
    serves(ros_client, node)
