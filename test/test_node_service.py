"""The node as its own process, called through /ik_service/solve by a real rclpy client."""

import math
import signal

from ik_service.core import RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import matrix_to_quaternion, pose_error
from ik_service.core.robots import example_robot
from ik_service.solvers.registry import STEP_METHODS
from ik_service_interfaces.srv import SolveIK
from ik_testing.clients import CallingClient, solve_request, wait_for
from ik_testing.processes import example_node, NodeProcess
from ik_testing.robots import TWO_LINK_URDF
import numpy as np
import pytest

Response = SolveIK.Response


@pytest.fixture(scope='module')
def two_link_node():
    """Start ik_node on the bundled robot with the bundled YAML, as `make run` does."""
    node = NodeProcess()
    yield node
    node.assert_stops_cleanly(signal.SIGINT)


@pytest.fixture(scope='module')
def panda_node():
    """Start ik_node on example-robot-data's Panda in the /panda namespace."""
    node = example_node('panda', '/panda')
    yield node
    node.assert_stops_cleanly(signal.SIGTERM)


def two_link_model():
    """Return the bundled robot's model and backend, built independently of the node."""
    model = RobotModel.from_urdf_file(TWO_LINK_URDF)
    return model, PinocchioBackend(model)


def request_at(x, y, z=0.0, quaternion=(0.0, 0.0, 0.0, 1.0), **fields):
    """Return a SolveIK request for a target position (and orientation)."""
    return solve_request((x, y, z), quaternion, **fields)


def assert_two_link_solution(response, x, y):
    """Check a response by the closed-form FK of the 2-link arm (l1 = l2 = 1 m)."""
    assert response.success, response.message
    assert response.error_code == Response.SUCCESS
    assert list(response.joint_names) == ['joint1', 'joint2']
    t1, t2 = response.positions
    reached = (math.cos(t1) + math.cos(t1 + t2), math.sin(t1) + math.sin(t1 + t2))
    assert math.dist(reached, (x, y)) < 1e-5
    assert response.position_error < 1e-5
    assert response.solve_time > 0


def test_minimal_request_on_the_default_robot(two_link_node, ros_client):
    response = ros_client.solve(request_at(1.2, 0.5))
    assert_two_link_solution(response, 1.2, 0.5)
    model, backend = two_link_model()
    tip = backend.tip_poses(np.array(response.positions))[0]
    assert np.linalg.norm(tip[:3, 3] - [1.2, 0.5, 0.0]) < 1e-5


@pytest.mark.parametrize('method', STEP_METHODS)
def test_every_method_through_the_service(two_link_node, ros_client, method):
    request = request_at(0.3, -1.1, method=method)
    request.seed_names, request.seed_positions = ['joint1', 'joint2'], [0.5, 0.5]
    response = ros_client.solve(request)
    assert_two_link_solution(response, 0.3, -1.1)
    assert response.iterations > 0
    assert method in response.message


def test_seed_damping_and_timeout_overrides(two_link_node, ros_client):
    request = request_at(1.0, 1.0, method='damped_least_squares', damping=0.05, timeout=1.0)
    request.seed_names = ['joint2', 'joint1']
    request.seed_positions = [-1.0, 1.0]
    response = ros_client.solve(request)
    assert_two_link_solution(response, 1.0, 1.0)
    t1, t2 = response.positions
    assert t2 < 0, 'the elbow-down seed leads to the elbow-down solution'


def test_target_in_another_link_frame(two_link_node, ros_client):
    request = request_at(1.5, 0.0)
    request.target.header.frame_id = 'link1'
    request.seed_names = ['joint1', 'joint2']
    request.seed_positions = [0.5, 0.3]
    response = ros_client.solve(request)
    expected = (1.5 * math.cos(0.5), 1.5 * math.sin(0.5))
    assert_two_link_solution(response, *expected)


@pytest.mark.parametrize('fields, code, words', [
    ({'x': math.nan}, Response.INVALID_REQUEST, 'not 3 finite numbers'),
    ({'x': math.inf}, Response.INVALID_REQUEST, 'not 3 finite numbers'),
    ({'quaternion': (0.0, 0.0, 0.0, 0.0)}, Response.INVALID_REQUEST, 'quaternion is zero'),
    ({'tip_frame': 'hand'}, Response.INVALID_LINK_NAME, "unknown tip frame 'hand'"),
    ({'frame_id': 'map'}, Response.FRAME_TRANSFORM_FAILURE, "unknown frame_id 'map'"),
    ({'seed': (['joint1'], [0.0])}, Response.INVALID_ROBOT_STATE, 'missing joints'),
    ({'seed': (['joint1', 'joint2', 'elbow'], [0.0, 0.0, 0.0])},
     Response.INVALID_ROBOT_STATE, "unknown joints ['elbow']"),
    ({'seed': (['joint1', 'joint1'], [0.0, 0.0])}, Response.INVALID_ROBOT_STATE,
     'more than once'),
    ({'seed': (['joint1', 'joint2'], [0.0])}, Response.INVALID_ROBOT_STATE, '1 positions'),
    ({'seed': (['joint1', 'joint2'], [0.0, math.nan])}, Response.INVALID_ROBOT_STATE,
     'finite'),
    ({'method': 'simplex'}, Response.UNKNOWN_METHOD, 'methods are: '),
    ({'damping': -0.5}, Response.INVALID_REQUEST,
     'damping must be a finite number in [0, 1e+06], got -0.5, or -1 to take the parameter'),
    ({'damping': math.nan}, Response.INVALID_REQUEST, 'in [0, 1e+06], got nan'),
    ({'damping': 2e6}, Response.INVALID_REQUEST, 'in [0, 1e+06], got 2000000.0'),
    ({'timeout': 0.0}, Response.INVALID_REQUEST,
     'timeout must be a finite number in [1e-06, 3600] [s], got 0.0'),
    ({'timeout': -3.0}, Response.INVALID_REQUEST, 'got -3.0'),
    ({'orientation_weight': -2.0}, Response.INVALID_REQUEST,
     'orientation_weight must be a finite number in [0, 1000] [m/rad], got -2.0'),
    ({'extra_tip_frames': ['link1']}, Response.INVALID_REQUEST, 'extra_tip_frames'),
])
def test_bad_requests_get_their_error_code_and_the_node_keeps_serving(
        two_link_node, ros_client, fields, code, words):
    fields = dict(fields)
    request = request_at(fields.pop('x', 1.2), 0.5,
                         quaternion=fields.pop('quaternion', (0.0, 0.0, 0.0, 1.0)))
    request.target.header.frame_id = fields.pop('frame_id', '')
    if 'seed' in fields:
        request.seed_names, request.seed_positions = fields.pop('seed')
    for name, value in fields.items():
        setattr(request, name, value)
    response = ros_client.solve(request)
    assert not response.success
    assert response.error_code == code, response.message
    assert words in response.message
    assert_two_link_solution(ros_client.solve(request_at(1.2, 0.5)), 1.2, 0.5)


def test_unreachable_target_is_a_failure_with_its_residual(two_link_node, ros_client):
    response = ros_client.solve(request_at(3.0, 0.0, timeout=0.05))
    assert not response.success
    assert response.error_code in (Response.NO_IK_SOLUTION, Response.TIMED_OUT)
    assert response.position_error == pytest.approx(1.0, abs=1e-3)
    assert len(response.positions) == 2


def test_seven_dof_arm_reaches_poses_made_by_fk(panda_node, ros_client):
    path, base, tips = example_robot('panda')
    model = RobotModel.from_urdf_file(path, base, tips)
    backend = PinocchioBackend(model)
    rng = np.random.default_rng(2026)
    for _ in range(5):
        target = backend.tip_poses(model.random_configuration(rng))[0]
        request = request_at(*target[:3, 3], quaternion=matrix_to_quaternion(target[:3, :3]),
                             timeout=5.0)
        response = ros_client.solve(request, '/panda/ik_service/solve')
        assert response.success, response.message
        assert list(response.joint_names) == list(model.joint_names)
        theta = np.array(response.positions)
        assert model.within_limits(theta)
        error = pose_error(backend.tip_poses(theta)[0], target)
        assert np.linalg.norm(error[:3]) < 1e-5 and np.linalg.norm(error[3:]) < 1e-5
        assert response.position_error == pytest.approx(np.linalg.norm(error[:3]), abs=1e-9)


def test_bad_urdf_at_start_up_is_one_clear_line_and_a_non_zero_exit(tmp_path):
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="x"><link name="a"></robot>')
    node = NodeProcess(['-r', '__ns:=/broken', '-p', f'robot_description_file:={broken}'],
                       params_file=None)
    assert wait_for(lambda: node.process.poll() is not None, timeout=20.0)
    assert node.stop() == 1
    assert 'cannot start: the URDF is not well-formed XML' in node.output
    assert 'Traceback' not in node.output


def test_unknown_tip_at_start_up_exits_non_zero():
    node = NodeProcess(['-r', '__ns:=/badtip', '-p', 'tip_frame:=gripper'])
    assert wait_for(lambda: node.process.poll() is not None, timeout=20.0)
    assert node.stop() == 1
    assert "cannot start: unknown frame 'gripper'; frames are: base_link" in node.output


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM] * 3)
def test_sigint_and_sigterm_stop_cleanly_while_serving(ros_client, sig):
    node = NodeProcess(['-r', '__ns:=/stop'])
    try:
        # the node of the previous case had the same name: until discovery has dropped its
        # service and matched this one's, a request can go to the old one and be lost
        assert wait_for(lambda: CallingClient.call(
            ros_client, SolveIK, '/stop/ik_service/solve', request_at(1.2, 0.5), 2.0),
            timeout=30.0), node.output
        for _ in range(3):
            assert_two_link_solution(ros_client.solve(request_at(1.2, 0.5),
                                                      '/stop/ik_service/solve'), 1.2, 0.5)
    finally:
        code = node.stop(sig)
    assert code == 0, node.output
    assert 'Traceback' not in node.output
