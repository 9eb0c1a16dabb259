"""
Fuzz the running node through /ik_service/solve and its target topic (hypothesis).

The fast CI profile: a fixed, derandomized hypothesis run of a few hundred requests.
Every request must get an answer with a known code and a message; a request with an
invalid field never succeeds (and gets that field's code when it is the only one); every
success is checked by the core's FK against the target and the joint limits; the node
process stays alive and serves a valid request afterwards. The long profile (>= 10,000
cases) is benchmark/reliability.py.
"""

import math
import signal
import time

from geometry_msgs.msg import PoseStamped
from hypothesis import example, given, HealthCheck, settings
from ik_service.core.robots import example_robot
from ik_service_interfaces.srv import SolveIK
from ik_testing.clients import solve_request, wait_for
from ik_testing.judge import judge, match_joint_states, RobotCheck
from ik_testing.processes import NodeProcess
from ik_testing.reliability import (
    Case, empty_case, publish_targets, reachable_request, solve_cases, StreamRecorder,
)
from ik_testing.robots import TWO_LINK_URDF
import numpy as np
import pytest

Response = SolveIK.Response
NAMESPACE = '/rfuzz'
PANDA_NAMESPACE = '/rfuzz_panda'
SERVICE = f'{NAMESPACE}/ik_service/solve'
TWO_LINK = RobotCheck.from_file(TWO_LINK_URDF, orientation_weight=0.0)
PANDA_PATH, PANDA_BASE, PANDA_TIPS = example_robot('panda')
PANDA = RobotCheck.from_file(PANDA_PATH, PANDA_BASE, PANDA_TIPS[0], orientation_weight=1.0)
CI_PROFILE = settings(max_examples=200, deadline=None, derandomize=True, database=None,
                      suppress_health_check=[HealthCheck.too_slow,
                                             HealthCheck.filter_too_much])


def hand_picked(position=(1.2, 0.5, 0.0), quaternion=(0.0, 0.0, 0.0, 1.0), invalid=(),
                **fields):
    """Return a Case of a target (default: the 2-link arm's reachable (1.2, 0.5)), fields set."""
    request = solve_request(position, quaternion, **fields)
    return Case(request, invalid, label='hand-picked')


@pytest.fixture(scope='module')
def fuzz_node():
    """Start ik_node on the bundled 2-link arm with the bundled YAML in /rfuzz."""
    node = NodeProcess(['-r', f'__ns:={NAMESPACE}'])
    yield node
    node.assert_stops_cleanly(signal.SIGINT)


@pytest.fixture(scope='module')
def panda_node():
    """Start ik_node on Panda (6-D targets, orientation weight 1) in /rfuzz_panda."""
    node = NodeProcess(['-r', f'__ns:={PANDA_NAMESPACE}',
                        '-p', f'robot_description_file:={PANDA_PATH}',
                        '-p', f'base_frame:={PANDA_BASE}', '-p', f'tip_frame:={PANDA_TIPS[0]}',
                        '-p', 'solver.orientation_weight:=1.0'])
    yield node
    node.assert_stops_cleanly(signal.SIGINT)


def ask(ros_client, service, case):
    """Call the service with the case's request; the RosClient fails the test on no answer."""
    return ros_client.call(SolveIK, service, case.request, timeout=30.0)


@CI_PROFILE
@given(case=solve_cases(TWO_LINK))
@example(case=empty_case())
@example(case=hand_picked(quaternion=(0.0, 0.0, 0.0, 0.0),
                          invalid={'pose': Response.INVALID_REQUEST}))
@example(case=hand_picked(quaternion=(0.0, 0.0, 3.0, 4.0)))
@example(case=hand_picked(position=(math.nan, 0.5, 0.0),
                          invalid={'pose': Response.INVALID_REQUEST}))
@example(case=hand_picked(method='simplex', damping=math.nan, timeout=-1e-9,
                          invalid={'method': Response.UNKNOWN_METHOD,
                                   'damping': Response.INVALID_REQUEST,
                                   'timeout': Response.INVALID_REQUEST}))
def test_service_fuzz_on_the_two_link_arm(fuzz_node, ros_client, case):
    response = ask(ros_client, SERVICE, case)
    problems = judge(TWO_LINK, case, response)
    assert not problems, (case, problems)
    assert fuzz_node.process.poll() is None, fuzz_node.output


@settings(CI_PROFILE, max_examples=60)
@given(case=solve_cases(PANDA))
def test_service_fuzz_on_a_seven_dof_arm(panda_node, ros_client, case):
    response = ask(ros_client, f'{PANDA_NAMESPACE}/ik_service/solve', case)
    problems = judge(PANDA, case, response)
    assert not problems, (case, problems)
    assert panda_node.process.poll() is None, panda_node.output


def test_target_topic_fuzz_publishes_only_matching_joint_states(fuzz_node, ros_client):
    recorder = StreamRecorder(ros_client.node, NAMESPACE)
    try:
        assert wait_for(recorder.connected, timeout=30.0)

        good = publish_targets(recorder, TWO_LINK, settings(CI_PROFILE, max_examples=150),
                               pause=0.002)
        sentinel = PoseStamped()
        sentinel.pose.position.x, sentinel.pose.position.y = 0.123456, 1.654321

        def answered():
            good.append((recorder.publish(sentinel), sentinel))
            time.sleep(0.05)
            _, received = recorder.snapshot()
            point = (0.123456, 1.654321, 0.0)
            return any(np.linalg.norm(TWO_LINK.fk(np.array(p), 'tool0')[:3, 3] - point) < 1e-5
                       for _, _, p in received[-5:])
        assert wait_for(answered, timeout=20.0, interval=0.0), 'the sentinel got no answer'
        sent, received = recorder.snapshot()
    finally:
        recorder.close()
    latencies, unmatched, seen, problems = match_joint_states([TWO_LINK], good, received)
    assert received and unmatched == 0, problems[:5]
    assert len(sent) >= 150
    assert fuzz_node.process.poll() is None, fuzz_node.output


def test_the_node_is_alive_and_serves_after_the_storm(fuzz_node, ros_client):
    assert fuzz_node.process.poll() is None, fuzz_node.output
    rng = np.random.default_rng(5)
    for _ in range(5):
        request, case = reachable_request(TWO_LINK, rng)
        response = ros_client.call(SolveIK, SERVICE, request)
        assert response.success, response.message
        assert not judge(TWO_LINK, case, response)
    assert 'unexpectedly' not in fuzz_node.output, fuzz_node.output
    assert 'Traceback' not in fuzz_node.output, fuzz_node.output


def test_a_huge_but_finite_quaternion_is_never_a_false_success(fuzz_node, ros_client):
    # (0, 0, 1e200, 1e200) is 90 deg about z; the tip at joints (0.5, -0.5) points along x
    # (0 deg), and no 2-link posture has that position with the tip at 90 deg: unreachable.
    case = hand_picked(position=(math.cos(0.5) + 1.0, math.sin(0.5), 0.0),
                       quaternion=(0.0, 0.0, 1e200, 1e200), orientation_weight=1.0)
    case.weight, case.ambiguous = 1.0, True
    response = ask(ros_client, SERVICE, case)
    assert not judge(TWO_LINK, case, response), response.message


@pytest.mark.parametrize('method', ['gauss_newton', 'damped_least_squares', 'newton',
                                    'jacobian_transpose'])
@pytest.mark.parametrize('target', ['pose', 'unreachable_position'])
def test_a_one_joint_chain_is_served_by_every_method(fuzz_node, ros_client, method, target):
    if target == 'pose':
        # link1 at joint1 = 0.5 rad: at the origin, turned 0.5 rad about z
        case = hand_picked(position=(0.0, 0.0, 0.0),
                           quaternion=(0.0, 0.0, math.sin(0.25), math.cos(0.25)),
                           tip_frame='link1', orientation_weight=1.0, method=method)
        case.weight = 1.0
    else:
        # position only, 0.7 m above the plane the one joint moves link1 in
        case = hand_picked(position=(-0.9, 1.0, 0.7), tip_frame='link1', method=method)
    case.request.seed_names, case.request.seed_positions = ['joint1', 'joint2'], [0.0, 0.0]
    case.seed = {'joint1': 0.0, 'joint2': 0.0}
    response = ask(ros_client, SERVICE, case)
    assert not judge(TWO_LINK, case, response), response.message
    assert response.success == (target == 'pose'), response.message
