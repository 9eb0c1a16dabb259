"""Method 'analytic' over real ROS: SolveIK on a UR5 node, by request and by parameter."""

import signal

from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import matrix_to_quaternion
from ik_service.core.robots import load_example_robot
from ik_service_interfaces.srv import SolveIK
from ik_testing.processes import example_node
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

NODE = '/ur5/ik_service'
SERVICE = NODE + '/solve'


@pytest.fixture(scope='module')
def ur5_node():
    """Start ik_node on example-robot-data's UR5 in the /ur5 namespace, 6-D."""
    node = example_node('ur5', '/ur5')
    yield node
    node.assert_stops_cleanly(signal.SIGINT)


def request_for(tip_in_base, theta, **fields):
    """Return a SolveIK request for a (4, 4) pose, seeded at theta (m,) of the UR5."""
    request = SolveIK.Request()
    pose = request.target.pose
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in tip_in_base[:3, 3])
    x, y, z, w = matrix_to_quaternion(tip_in_base[:3, :3])
    pose.orientation.x, pose.orientation.y = float(x), float(y)
    pose.orientation.z, pose.orientation.w = float(z), float(w)
    request.seed_names = list(load_example_robot('ur5').joint_names)
    request.seed_positions = [float(v) for v in theta]
    for name, value in fields.items():
        setattr(request, name, value)
    return request


def test_the_closed_form_answers_a_request_for_method_analytic(ur5_node, ros_client):
    model = load_example_robot('ur5')
    backend = PinocchioBackend(model)
    rng = np.random.default_rng(5)
    for _ in range(10):
        theta = model.random_configuration(rng)
        seed = model.clamp(theta + 0.01)
        response = ros_client.call(SolveIK, SERVICE, request_for(
            backend.tip_poses(theta)[0], seed, method='analytic'))
        assert response.success, response.message
        assert response.message.startswith('solved by analytic in 0 iterations')
        np.testing.assert_allclose(response.positions, theta, rtol=0, atol=1e-8)
        assert response.position_error <= 1e-10 and response.orientation_error <= 1e-10


def test_the_parameter_chooses_analytic_and_a_fallback_says_why(ur5_node, ros_client):
    model = load_example_robot('ur5')
    backend = PinocchioBackend(model)
    set_request = SetParameters.Request(parameters=[Parameter(
        name='solver.method', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                   string_value='analytic'))])
    result = ros_client.call(SetParameters, NODE + '/set_parameters', set_request).results[0]
    assert result.successful, result.reason
    theta = model.mid_configuration() + 0.2
    response = ros_client.call(SolveIK, SERVICE, request_for(backend.tip_poses(theta)[0],
                                                             theta))
    assert response.success and response.message.startswith('solved by analytic')
    position_only = request_for(backend.tip_poses(theta)[0], theta, orientation_weight=0.0)
    response = ros_client.call(SolveIK, SERVICE, position_only)
    assert response.success, response.message
    assert response.message.startswith('solved by levenberg_marquardt')
    assert 'leaves axes free: solved by levenberg_marquardt instead' in response.message
