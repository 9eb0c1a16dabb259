"""
Every iterative method through a running node: chosen per request and by the live parameter.

The node runs as its own process on example-robot-data's UR5 (6-D poses); each answer is
checked here by an independent FK. A method chosen by `ros2 param set /ik_service
solver.method <method>` (a set_parameters call) must serve the next request that names no
method, and say so in its message.
"""

import signal

from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import pose_error
from ik_service.core.robots import load_example_robot
from ik_service.solvers.registry import STEP_METHODS
from ik_testing.clients import get_parameter, set_parameter, solve_request
from ik_testing.processes import example_node
import numpy as np
import pytest

NODE = '/methods/ik_service'
SERVICE = NODE + '/solve'


@pytest.fixture(scope='module')
def ur5_node():
    """Start ik_node on the UR5 in the /methods namespace."""
    node = example_node('ur5', '/methods')
    yield node
    node.assert_stops_cleanly(signal.SIGTERM)


def solved_poses(ros_client, method=None, count=4, seed=7):
    """Solve `count` FK-made UR5 targets; return each (response, target (4, 4))."""
    model = load_example_robot('ur5')
    backend = PinocchioBackend(model)
    rng = np.random.default_rng(seed)
    answers = []
    for _ in range(count):
        target = backend.tip_poses(model.random_configuration(rng))[0]
        fields = {'timeout': 2.0} if method is None else {'timeout': 2.0, 'method': method}
        answers.append((ros_client.solve(solve_request(target, **fields), SERVICE), target))
    return answers


def assert_fk_verified(response, target, method):
    """Assert that the response solves target (by our own FK) with `method`, in limits."""
    model = load_example_robot('ur5')
    assert response.success, response.message
    assert response.message.startswith(f'solved by {method}'), response.message
    assert list(response.joint_names) == list(model.joint_names)
    theta = np.array(response.positions)
    assert model.within_limits(theta)
    error = pose_error(PinocchioBackend(model).tip_poses(theta)[0], target)
    assert np.linalg.norm(error[:3]) < 1e-6 and np.linalg.norm(error[3:]) < 1e-6


@pytest.mark.parametrize('method', STEP_METHODS)
def test_each_method_named_in_the_request_solves_fk_verified(ur5_node, ros_client, method):
    for response, target in solved_poses(ros_client, method):
        assert_fk_verified(response, target, method)


@pytest.mark.parametrize('method', STEP_METHODS)
def test_each_method_set_live_as_the_parameter_serves_the_next_requests(
        ur5_node, ros_client, method):
    result = set_parameter(ros_client, NODE, 'solver.method', method)
    assert result.successful, result.reason
    assert get_parameter(ros_client, NODE, 'solver.method').string_value == method
    for response, target in solved_poses(ros_client, seed=8):
        assert_fk_verified(response, target, method)
