"""
Faults and load on the running node: bad parameters, robot swaps, broken URDFs, SIGKILL.

The fast CI profile; benchmark/reliability.py runs the long one. Every success any client
sees is checked by the core's FK against its target and the joint limits.
"""

import math
import signal

from ik_service_interfaces.srv import SolveIK
from ik_testing.clients import get_parameter, value_of, wait_for
from ik_testing.judge import RobotCheck
from ik_testing.processes import NodeProcess, topic_node
from ik_testing.reliability import (
    BAD_PARAMETERS, broken_urdfs_keep_serving, concurrent_calls, kill_and_restart, LATCHED,
    reference_request, stream_during_swaps,
)
from ik_testing.robots import three_link_urdf, two_link_xml
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from std_msgs.msg import String

NAMESPACE = '/rfaults'
NODE = f'{NAMESPACE}/ik_service'
SERVICE = f'{NODE}/solve'
TWO_LINK_XML = two_link_xml()
TWO_LINK = RobotCheck(TWO_LINK_XML)
THREE_LINK = RobotCheck(three_link_urdf())


@pytest.fixture(scope='module')
def node():
    """Start ik_node on the bundled robot in /rfaults."""
    process = NodeProcess(['-r', f'__ns:={NAMESPACE}'])
    yield process
    process.assert_stops_cleanly(signal.SIGINT)


def answer_of(ros_client):
    """Return what the node answers to the reference request, as comparable values."""
    response = ros_client.call(SolveIK, SERVICE, reference_request())
    assert response.success, response.message
    return (response.message, tuple(response.positions), response.iterations)


@pytest.mark.parametrize('name, value', BAD_PARAMETERS,
                         ids=[f'{n}-{k}' for k, (n, _) in enumerate(BAD_PARAMETERS)])
def test_invalid_parameter_values_are_rejected_and_change_nothing(node, ros_client, name,
                                                                  value):
    before_answer = answer_of(ros_client)
    before = get_parameter(ros_client, NODE, name) if name != 'no.such.parameter' else None
    request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
    result = ros_client.call(SetParameters, f'{NODE}/set_parameters', request).results[0]
    assert not result.successful
    assert result.reason.strip(), 'a rejection must say why'
    if before is not None:
        assert get_parameter(ros_client, NODE, name) == before
    assert answer_of(ros_client) == before_answer


def test_several_parameters_at_once_with_one_bad_apply_none(node, ros_client):
    names = ['solver.method', 'solver.damping', 'solver.max_iterations', 'tip_frame']
    before = [get_parameter(ros_client, NODE, n) for n in names]
    before_answer = answer_of(ros_client)
    for bad in (value_of(math.nan), value_of('x'), value_of(-0.5)):
        request = SetParametersAtomically.Request(parameters=[
            Parameter(name='solver.method', value=value_of('newton')),
            Parameter(name='solver.max_iterations', value=value_of(7)),
            Parameter(name='tip_frame', value=value_of('link2')),
            Parameter(name='solver.damping', value=bad),
        ])
        result = ros_client.call(SetParametersAtomically,
                                 f'{NODE}/set_parameters_atomically', request).result
        assert not result.successful and result.reason.strip()
        assert [get_parameter(ros_client, NODE, n) for n in names] == before
        assert answer_of(ros_client) == before_answer


@pytest.mark.parametrize('clients, calls_per_client', [(4, 75), (16, 15)])
def test_concurrent_clients_get_every_reply(node, ros_client, clients, calls_per_client):
    """Calls are answered one at a time: more callers than the default queue (10) all wait."""
    figures = concurrent_calls(TWO_LINK, SERVICE, clients=clients,
                               calls_per_client=calls_per_client, timeout=30.0,
                               time_limit=120.0)
    calls = clients * calls_per_client
    assert figures['calls'] == calls, figures
    assert figures['replies'] == calls and figures['lost'] == 0, figures
    assert figures['false_successes'] == 0 and not figures['problems'], figures['problems'][:3]
    assert figures['successes'] >= 0.95 * figures['calls'], figures
    assert node.process.poll() is None, node.output


def test_robot_swapped_mid_stream_every_joint_state_matches_its_robot(ros_client):
    namespace = '/rfaults_swap'
    process = topic_node(namespace)
    try:
        figures = stream_during_swaps(
            ros_client.node, namespace, [TWO_LINK, THREE_LINK],
            [TWO_LINK_XML, three_link_urdf()], rate_hz=200, seconds=5.0, swap_period=0.5,
            broken=('<robot name="broken">',))
        assert process.process.poll() is None, process.output
    finally:
        code = process.stop(signal.SIGINT)
    assert figures['unmatched'] == 0, figures['problems'][:5]
    assert figures['swaps'] >= 6, figures
    # both robots answered targets: the swap took effect both ways
    assert figures['seen'].get('joint1', 0) > 0 and figures['seen'].get('a', 0) > 0, figures
    assert code == 0 and 'Traceback' not in process.output, process.output
    assert 'unexpectedly' not in process.output, process.output


def test_urdfs_that_stop_parsing_keep_the_old_model_serving(ros_client):
    namespace = '/rfaults_broken'
    process = topic_node(namespace)
    try:
        publisher = ros_client.node.create_publisher(
            String, f'{namespace}/robot_description', LATCHED)
        publisher.publish(String(data=TWO_LINK_XML))
        assert wait_for(lambda: 'loaded robot from the robot_description topic'
                        in process.output, timeout=30.0), process.output
        ros_client.node.destroy_publisher(publisher)
        figures = broken_urdfs_keep_serving(ros_client, namespace, TWO_LINK,
                                            lambda: process.output)
        assert process.process.poll() is None, process.output
    finally:
        code = process.stop(signal.SIGINT)
    assert not figures['problems'], figures['problems']
    assert figures['served_after'] == figures['published'] == figures['rejections_logged']
    assert code == 0 and 'Traceback' not in process.output, process.output


def test_sigkill_and_restart_while_clients_call_never_gives_a_wrong_answer(ros_client):
    namespace = '/rfaults_kill'

    def start():
        return NodeProcess(['-r', f'__ns:={namespace}'])

    figures = kill_and_restart(start, TWO_LINK, f'{namespace}/ik_service/solve', clients=3,
                               seconds_before=2.0, seconds_down=1.0, seconds_after=2.0)
    assert figures['kill_code'] == -signal.SIGKILL, figures
    assert figures['false_successes'] == 0 and not figures['problems'], figures['problems'][:3]
    assert figures['successes_before'] > 0 and figures['successes_after'] > 0, figures
    assert 'Traceback' not in figures['output'], figures['output']


def test_the_fault_node_still_solves_like_before(node, ros_client):
    rng = np.random.default_rng(11)
    theta = TWO_LINK.random_theta(rng)
    tip = TWO_LINK.fk(theta, 'tool0')[:3, 3]
    request = SolveIK.Request()
    request.target.pose.position.x, request.target.pose.position.y = tip[0], tip[1]
    response = ros_client.call(SolveIK, SERVICE, request)
    assert response.success, response.message
    assert not TWO_LINK.reaches(response.joint_names, response.positions,
                                [('tool0', request.target)])
