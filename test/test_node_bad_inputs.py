"""
Each bad input, sent to every interface it applies to, gets one code and one message.

The table below is the contract of the request pipeline (`ik_service.pipeline`): a bad
input answers alike on SolveIK, SolvePath (service and action), SolveBatch, SolveAll and
ApplyObstacles, and following logs it in the same words. Where a request names the field
that was wrong ("target: ...", "waypoints[0]: ..."), the rest of the message is compared.
"""

import math
import re
import signal

from geometry_msgs.msg import Pose, PoseStamped
from ik_service.core.pose import matrix_to_quaternion
from ik_service_interfaces.action import SolvePath as SolvePathAction
from ik_service_interfaces.msg import Obstacle
from ik_service_interfaces.srv import ApplyObstacles, SolveAll, SolveBatch, SolveIK, SolvePath
from ik_testing.clients import goal_result, wait_for
from ik_testing.processes import example_node, NodeProcess
import numpy as np
import pytest
from rcl_interfaces.srv import DescribeParameters
from rclpy.action import ActionClient
from shape_msgs.msg import SolidPrimitive

Codes = SolveIK.Response
PANDA, BARE, TWO_LINK = '/bad_panda', '/bad_bare', '/bad_two'
START = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785)
# the field a message names first, e.g. "waypoints[0]: " or "frame_id: "
FIELD = re.compile(r'^[a-z_]+(\[\d+\])?: ')


@pytest.fixture(scope='module')
def nodes():
    """Start the three nodes: Panda, no robot at all, and the two-link arm (no geometry)."""
    started = {PANDA: example_node('panda', PANDA),
               BARE: NodeProcess(['-r', f'__ns:={BARE}', '-p',
                                  f'robot_description_topic:={BARE}/none'], params_file=None),
               TWO_LINK: NodeProcess(['-r', f'__ns:={TWO_LINK}'])}
    yield started
    for process in started.values():
        process.assert_stops_cleanly(signal.SIGINT)


def _fill_pose(pose, tip_in_base, nan=False):
    """Fill a geometry_msgs/Pose from a (4, 4) pose (x NaN if `nan`); return it."""
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in tip_in_base[:3, 3])
    if nan:
        pose.position.x = math.nan
    x, y, z, w = matrix_to_quaternion(tip_in_base[:3, :3])
    pose.orientation.x, pose.orientation.y = float(x), float(y)
    pose.orientation.z, pose.orientation.w = float(z), float(w)
    return pose


def _target(namespace, panda):
    """Return a reachable (4, 4) target of the node's robot and its seed {joint: value}."""
    if namespace == PANDA:
        model, backend = panda
        return backend.tip_poses(np.array(START))[0], dict(zip(model.joint_names, START))
    target = np.eye(4)
    target[:3, 3] = (1.2, 0.5, 0.0)
    return target, {'joint1': 0.1, 'joint2': 0.3}


def _common(request, bad, seed):
    """Apply the seed, the solver fields and `collisions` of a bad input to a request."""
    request.seed_names = list(seed)
    request.seed_positions = list(seed.values())[:len(seed) - (1 if 'short_seed' in bad else 0)]
    for name in ('method', 'damping', 'timeout', 'max_step', 'velocity_scaling',
                 'jump_threshold', 'collisions'):
        if name in bad:
            setattr(request, name, bad[name])
    if 'tip' in bad:
        request.tip_frame = bad['tip']
    return request


def _stamped(target, bad):
    """Return the PoseStamped of a target with the bad input's frame and NaN."""
    stamped = PoseStamped()
    stamped.header.frame_id = bad.get('frame', '')
    _fill_pose(stamped.pose, target, bad.get('nan', False))
    return stamped


def solve_ik(ros_client, namespace, target, seed, bad):
    """Send the bad input to SolveIK."""
    request = _common(SolveIK.Request(), bad, seed)
    request.target = _stamped(target, bad)
    return ros_client.call(SolveIK, namespace + '/ik_service/solve', request)


def solve_path(ros_client, namespace, target, seed, bad):
    """Send the bad input to the SolvePath service (one waypoint)."""
    request = _common(SolvePath.Request(), bad, seed)
    request.waypoints = [_stamped(target, bad)]
    return ros_client.call(SolvePath, namespace + '/ik_service/solve_path', request)


def solve_path_action(ros_client, namespace, target, seed, bad):
    """Send the bad input as a SolvePath action goal; return its result."""
    goal = _common(SolvePathAction.Goal(), bad, seed)
    goal.waypoints = [_stamped(target, bad)]
    client = ActionClient(ros_client.node, SolvePathAction, namespace + '/ik_service/solve_path')
    try:
        assert client.wait_for_server(timeout_sec=20.0)
        return goal_result(client, goal)
    finally:
        client.destroy()


def solve_batch(ros_client, namespace, target, seed, bad):
    """Send the bad input to SolveBatch (one target; its frame is the batch's frame_id)."""
    request = _common(SolveBatch.Request(), bad, seed)
    request.frame_id = bad.get('frame', '')
    request.targets = [_fill_pose(Pose(), target, bad.get('nan', False))]
    return ros_client.call(SolveBatch, namespace + '/ik_service/solve_batch', request)


def solve_all(ros_client, namespace, target, seed, bad):
    """Send the bad input to SolveAll (joint 7 locked on Panda)."""
    request = _common(SolveAll.Request(), bad, seed)
    request.target = _stamped(target, bad)
    request.locked_joints = ['panda_joint7'] if namespace == PANDA else []
    return ros_client.call(SolveAll, namespace + '/ik_service/solve_all', request)


def apply_obstacles(ros_client, namespace, target, seed, bad):
    """Send an obstacle (a sphere at the target) to ApplyObstacles."""
    obstacle = Obstacle(id='ball', operation=Obstacle.ADD)
    obstacle.pose.orientation.w = 1.0
    obstacle.primitives.append(SolidPrimitive(type=SolidPrimitive.SPHERE, dimensions=[0.05]))
    obstacle.primitive_poses.append(_fill_pose(Pose(), np.eye(4)))
    return ros_client.call(ApplyObstacles, namespace + '/ik_service/apply_obstacles',
                           ApplyObstacles.Request(obstacles=[obstacle]))


EVERY = (solve_ik, solve_path, solve_path_action, solve_batch, solve_all)
SOLVING = (solve_ik, solve_path, solve_path_action, solve_batch)
PATHS = (solve_path, solve_path_action)

# bad input, the node it is sent to, its interfaces, the code, words of the message, and
# whether the messages must be equal (a batch's seeds follow a rule of their own)
CASES = [
    ('no robot', {}, BARE, EVERY + (apply_obstacles,), Codes.NO_ROBOT_MODEL,
     'no robot model is loaded yet: set robot_description'),
    ('unknown tip', {'tip': 'hand'}, PANDA, EVERY, Codes.INVALID_LINK_NAME,
     "unknown tip frame 'hand'; frames are: "),
    ('unknown frame', {'frame': 'map'}, PANDA, EVERY, Codes.FRAME_TRANSFORM_FAILURE,
     "unknown frame_id 'map'; frames are: "),
    ('NaN pose', {'nan': True}, PANDA, EVERY, Codes.INVALID_REQUEST,
     'not 3 finite numbers'),
    ('wrong seed length', {'short_seed': True}, PANDA, EVERY, Codes.INVALID_ROBOT_STATE,
     'seed'),
    ('bad method', {'method': 'simplex'}, PANDA, SOLVING, Codes.UNKNOWN_METHOD,
     "unknown method 'simplex'; methods are: "),
    ('damping out of range', {'damping': 2e6}, PANDA, SOLVING, Codes.INVALID_REQUEST,
     'damping must be a finite number in [0, 1e+06], got 2000000.0, or -1 to take the '
     'parameter'),
    ('timeout out of range', {'timeout': 0.0}, PANDA, SOLVING, Codes.INVALID_REQUEST,
     'timeout must be a finite number in [1e-06, 3600] [s], got 0.0, or -1 to take the '
     'parameter'),
    ('path step out of range', {'max_step': 20.0}, PANDA, PATHS, Codes.INVALID_REQUEST,
     'max_step must be a finite number in [1e-06, 10] [m], got 20.0, or 0 to take the '
     'parameter'),
    ('avoidance without geometry', {'collisions': SolveIK.Request.COLLISIONS_AVOID}, TWO_LINK,
     SOLVING, Codes.COLLISION_CHECKING_UNAVAILABLE,
     'collision checking is unavailable for this robot: the URDF has no <collision> geometry'),
]


@pytest.mark.parametrize('case, bad, namespace, interfaces, code, words', CASES,
                         ids=[case[0] for case in CASES])
def test_a_bad_input_gets_one_code_and_one_message_on_every_interface(
        nodes, ros_client, panda, case, bad, namespace, interfaces, code, words):
    target, seed = _target(namespace, panda)
    answers = {send.__name__: send(ros_client, namespace, target, seed, bad)
               for send in interfaces}
    for name, answer in answers.items():
        assert not answer.success, name
        assert answer.error_code == code, f'{name}: {answer.error_code} {answer.message}'
        assert words in answer.message, f'{name}: {answer.message}'
    # a batch's seeds follow a rule of their own, and it answers a bad target per target
    texts = {name: FIELD.sub('', answer.message) for name, answer in answers.items()
             if not (name == 'solve_batch' and case in ('wrong seed length', 'NaN pose'))}
    assert len(set(texts.values())) == 1, texts
    # the node keeps serving: a good request still answers
    if namespace == PANDA:
        good = solve_ik(ros_client, namespace, target, seed, {})
        assert good.success, good.message


@pytest.mark.parametrize('field', ['max_step', 'velocity_scaling', 'jump_threshold'])
def test_a_request_field_is_held_to_its_parameter_range(nodes, ros_client, panda, field):
    """A path field accepts exactly the range the parameter's descriptor shows."""
    described = ros_client.call(DescribeParameters, PANDA + '/ik_service/describe_parameters',
                                DescribeParameters.Request(names=[f'path.{field}']))
    (bounds,) = described.descriptors[0].floating_point_range
    low, high = bounds.from_value, bounds.to_value
    target, seed = _target(PANDA, panda)
    for inside in (low, high):
        answer = solve_path(ros_client, PANDA, target, seed, {field: inside})
        assert answer.error_code != Codes.INVALID_REQUEST, answer.message
    for outside in (low / 2, high * 1.01):
        answer = solve_path(ros_client, PANDA, target, seed, {field: outside})
        assert answer.error_code == Codes.INVALID_REQUEST
        assert f'{field} must be a finite number in [{low:g}, {high:g}]' in answer.message


@pytest.mark.parametrize('case, bad, namespace', [
    ('no robot', {}, BARE),
    ('unknown frame', {'frame': 'map'}, PANDA),
    ('NaN pose', {'nan': True}, PANDA),
])
def test_following_refuses_a_bad_target_with_the_same_message(
        nodes, ros_client, panda, case, bad, namespace):
    """A target on ~/target_pose answers nobody: its refusal is logged in SolveIK's words."""
    target, seed = _target(namespace, panda)
    expected = FIELD.sub('', solve_ik(ros_client, namespace, target, seed, bad).message)
    stamped = _stamped(target, bad)
    publisher = ros_client.node.create_publisher(
        PoseStamped, namespace + '/ik_service/target_pose', 10)
    process = nodes[namespace]
    line = f'target_pose rejected: {"target_pose: " if bad else ""}{expected}'
    try:
        def logged():
            publisher.publish(stamped)
            return line in process.output
        assert wait_for(logged, timeout=20.0, interval=0.3), process.output[-2000:]
    finally:
        ros_client.node.destroy_publisher(publisher)
