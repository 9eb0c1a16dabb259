"""/ik_service/solve_all over a real node: every closed-form solution, nearest the seed first."""

import signal

from ik_service.analytic import closed_form_for
from ik_service.core import RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import matrix_to_quaternion, pose_error
from ik_service.ros.conversions import joint_state_messages, JOINT_STATE_SLOTS
from ik_service_interfaces.srv import SolveAll
from ik_testing.processes import example_node
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

Response = SolveAll.Response
SERVICE = '/analytic/ik_service/solve_all'
THETA = np.array([0.07, 1.59, -2.06, -0.22, -1.09, 1.58, 0.3])   # Panda: 3 in-limit solutions


@pytest.fixture(scope='module')
def panda_node():
    """Start ik_node on example-robot-data's Panda in the /analytic namespace."""
    node = example_node('panda', '/analytic')
    yield node
    node.assert_stops_cleanly(signal.SIGINT)


def request_for(model, target, seed=THETA, locked=('panda_joint7',), frame_id='', **fields):
    """Return a SolveAll request for a (4, 4) target, seeded by name."""
    request = SolveAll.Request()
    request.target.header.frame_id = frame_id
    position = request.target.pose.position
    position.x, position.y, position.z = (float(v) for v in target[:3, 3])
    orientation = request.target.pose.orientation
    (orientation.x, orientation.y, orientation.z,
     orientation.w) = (float(v) for v in matrix_to_quaternion(target[:3, :3]))
    if seed is not None:
        request.seed_names = list(model.joint_names)
        request.seed_positions = [float(v) for v in seed]
    request.locked_joints = list(locked)
    for name, value in fields.items():
        setattr(request, name, value)
    return request


def test_every_solution_nearest_the_seed_first(panda_node, ros_client, panda):
    model, backend = panda
    target = backend.tip_poses(THETA)[0]
    response = ros_client.call(SolveAll, SERVICE, request_for(model, target))
    assert response.success, response.message
    assert response.error_code == Response.SUCCESS
    assert response.family == 'spherical_shoulder'
    assert list(response.joint_names) == list(model.joint_names)
    expected = closed_form_for(model, {'panda_joint7': THETA[6]}).solve_all(target, THETA)
    assert response.count == len(response.solutions) == len(response.branches) == len(expected)
    assert response.count > 1
    thetas = [np.array(s.position) for s in response.solutions]
    assert np.abs(thetas[0] - THETA).max() < 1e-9
    distances = [np.linalg.norm(theta - THETA) for theta in thetas]
    assert distances == sorted(distances)
    assert [str(s.branch) for s in expected] == list(response.branches)
    for solution, theta in zip(response.solutions, thetas):
        assert list(solution.name) == list(model.joint_names)
        assert model.within_limits(theta)
        error = pose_error(backend.tip_poses(theta)[0], target)
        assert np.linalg.norm(error[:3]) < 1e-10 and np.linalg.norm(error[3:]) < 1e-10


def test_a_target_in_a_link_frame(panda_node, ros_client, panda):
    model, backend = panda
    target_in_base = backend.tip_poses(THETA)[0]
    link_in_base = backend.frame_pose(THETA, 'panda_link3')
    request = request_for(model, np.linalg.inv(link_in_base) @ target_in_base,
                          frame_id='panda_link3')
    response = ros_client.call(SolveAll, SERVICE, request)
    assert response.success, response.message
    for solution in response.solutions:
        error = pose_error(backend.tip_poses(np.array(solution.position))[0], target_in_base)
        assert np.linalg.norm(error[:3]) < 1e-9 and np.linalg.norm(error[3:]) < 1e-9


def test_a_six_joint_tip_needs_no_lock(panda_node, ros_client, panda):
    model, _ = panda
    six_model = RobotModel.from_urdf_string(model.urdf_xml, model.base_frame, 'panda_link6')
    target = PinocchioBackend(six_model).tip_poses(THETA[:6])[0]
    response = ros_client.call(SolveAll, SERVICE, request_for(
        six_model, target, seed=THETA[:6], locked=(), tip_frame='panda_link6'))
    assert response.success, response.message
    assert response.family == 'spherical_shoulder'
    assert np.abs(np.array(response.solutions[0].position) - THETA[:6]).max() < 1e-9


@pytest.mark.parametrize('fields, code, words', [
    ({'locked': ()}, Response.FAILURE, 'lock 1 with locked'),
    ({'locked': ('elbow',)}, Response.INVALID_REQUEST, "unknown joint 'elbow'"),
    ({'tip_frame': 'hand'}, Response.INVALID_LINK_NAME, "unknown tip frame 'hand'"),
    ({'frame_id': 'map'}, Response.FRAME_TRANSFORM_FAILURE, "unknown frame_id 'map'"),
    ({'seed': THETA[:3]}, Response.INVALID_ROBOT_STATE, 'missing joints'),
    ({'far': True}, Response.NO_IK_SOLUTION, 'out of reach'),
])
def test_bad_requests_get_their_error_code_and_the_node_keeps_serving(
        panda_node, ros_client, panda, fields, code, words):
    model, backend = panda
    target = backend.tip_poses(THETA)[0]
    fields = dict(fields)
    if fields.pop('far', False):
        target[:3, 3] = (3.0, 0.0, 0.0)
    if 'seed' in fields:
        request = request_for(model, target, seed=None)
        request.seed_names = list(model.joint_names[:3])
        request.seed_positions = [float(v) for v in fields.pop('seed')]
    else:
        request = request_for(model, target, **fields)
    response = ros_client.call(SolveAll, SERVICE, request)
    assert not response.success
    assert response.error_code == code, response.message
    assert words in response.message
    assert response.count == 0 and len(response.solutions) == 0
    good = ros_client.call(SolveAll, SERVICE, request_for(model, target))
    assert good.error_code in (Response.SUCCESS, Response.NO_IK_SOLUTION)


def test_a_zero_quaternion_is_an_invalid_request(panda_node, ros_client, panda):
    model, backend = panda
    request = request_for(model, backend.tip_poses(THETA)[0])
    request.target.pose.orientation.w = 0.0
    request.target.pose.orientation.x = request.target.pose.orientation.y = 0.0
    request.target.pose.orientation.z = 0.0
    response = ros_client.call(SolveAll, SERVICE, request)
    assert response.error_code == Response.INVALID_REQUEST
    assert 'quaternion is zero' in response.message


def test_the_solutions_messages_are_the_generated_ones_built_faster():
    """joint_state_messages fills the generated class's slots: equal to its constructor's."""
    assert sorted(JointState.__slots__) == sorted(JOINT_STATE_SLOTS)
    names = [f'joint{i}' for i in range(6)]
    thetas = np.random.default_rng(2).uniform(-6.0, 6.0, (229, 6))
    messages = joint_state_messages(names, thetas)
    assert len(messages) == 229 and not joint_state_messages(names, np.empty((0, 6)))
    for message, theta in zip(messages, thetas):
        built = JointState(name=names, position=theta.tolist())
        assert message == built
        assert deserialize_message(serialize_message(message), JointState) == built
    response = SolveAll.Response(solutions=messages)
    answer = deserialize_message(serialize_message(response), SolveAll.Response)
    assert [list(m.position) for m in answer.solutions] == thetas.tolist()
