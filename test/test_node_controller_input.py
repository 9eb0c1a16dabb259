"""solve_path's trajectories pass joint_trajectory_controller's input checks, over real ROS."""

import math
import signal

from geometry_msgs.msg import PoseStamped
from ik_service.core.pose import matrix_to_quaternion
from ik_service.solvers.timing import joint_limits
from ik_service_interfaces.action import SolvePath as SolvePathAction
from ik_service_interfaces.srv import SolvePath
from ik_testing.clients import goal_result
from ik_testing.controllers import (
    assert_within_limits,
    optimal_duration,
    refusals,
    timed_points,
)
from ik_testing.processes import example_node
import numpy as np
import pinocchio as pin
import pytest
from rclpy.action import ActionClient

NODE = '/controller_input/ik_service'
START = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
ACCELERATION = 2.0  # [rad/s^2] path.max_acceleration


@pytest.fixture(scope='module')
def panda_node():
    """Start ik_node on the Panda, 6-D, in /controller_input."""
    node = example_node('panda', '/controller_input',
                        extra=('-p', f'path.max_acceleration:={ACCELERATION}'))
    yield node
    node.assert_stops_cleanly(signal.SIGINT)


def waypoint(tip_in_base):
    """Return a PoseStamped of a (4, 4) pose in the base frame."""
    message = PoseStamped()
    pose = message.pose
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in tip_in_base[:3, 3])
    (pose.orientation.x, pose.orientation.y, pose.orientation.z,
     pose.orientation.w) = (float(v) for v in matrix_to_quaternion(tip_in_base[:3, :3]))
    return message


def turned_line(model, backend, request, from_start=False, **fields):
    """Fill a SolvePath request or goal: 0.2 m along y with a 60 degree turn about z."""
    start = backend.tip_poses(START)[0]
    end = start.copy()
    end[:3, :3] = pin.exp3(np.array([0.0, 0.0, math.pi / 3])) @ start[:3, :3]
    end[:3, 3] += [0.0, 0.2, 0.0]
    request.waypoints = ([waypoint(start)] if from_start else []) + [waypoint(end)]
    request.seed_names, request.seed_positions = list(model.joint_names), START.tolist()
    for name, value in fields.items():
        setattr(request, name, value)
    return request


def assert_a_controller_takes_it(trajectory, model, velocity_scaling, acceleration_scaling):
    """Check what the controller checks, the limits (also by differences), near-optimality."""
    assert refusals(trajectory, list(model.joint_names)) == []
    limits = joint_limits(model, ACCELERATION).scaled(velocity_scaling, acceleration_scaling)
    times, positions, velocities, accelerations = timed_points(trajectory)
    assert_within_limits(times, positions, velocities, accelerations, limits)
    optimum = optimal_duration(positions, limits)
    assert optimum * (1 - 1e-3) <= times[-1] <= 1.1 * optimum, (times[-1], optimum)


@pytest.mark.parametrize('from_start', [False, True])
@pytest.mark.parametrize('velocity_scaling, acceleration_scaling', [(1.0, 1.0), (0.4, 0.3)])
def test_solve_path_trajectories_pass_the_controllers_checks(
        panda_node, ros_client, panda, from_start, velocity_scaling, acceleration_scaling):
    model, backend = panda
    request = turned_line(model, backend, SolvePath.Request(), from_start,
                          velocity_scaling=velocity_scaling,
                          acceleration_scaling=acceleration_scaling)
    response = ros_client.call(SolvePath, NODE + '/solve_path', request)
    assert response.success and response.fraction == 1.0, response.message
    assert_a_controller_takes_it(response.trajectory, model, velocity_scaling,
                                 acceleration_scaling)


def test_the_actions_trajectory_passes_the_controllers_checks(panda_node, ros_client, panda):
    model, backend = panda
    client = ActionClient(ros_client.node, SolvePathAction, NODE + '/solve_path')
    try:
        assert client.wait_for_server(timeout_sec=20.0)
        goal = turned_line(model, backend, SolvePathAction.Goal(), from_start=True,
                           velocity_scaling=0.5)
        answer = goal_result(client, goal)
        assert answer.success, answer.message
        assert_a_controller_takes_it(answer.trajectory, model, 0.5, 1.0)
    finally:
        client.destroy()


def test_the_judge_refuses_what_the_controller_refuses(panda_node, ros_client, panda):
    """The checks can fail: each defect of a good trajectory is named."""
    model, backend = panda
    response = ros_client.call(SolvePath, NODE + '/solve_path',
                               turned_line(model, backend, SolvePath.Request()))
    joints = list(model.joint_names)
    trajectory = response.trajectory
    assert refusals(trajectory, joints) == []
    assert 'is not a controller joint' in ' '.join(refusals(trajectory, joints[:-1] + ['x']))
    points = trajectory.points
    points[2].time_from_start = points[1].time_from_start
    assert 'not after' in ' '.join(refusals(trajectory, joints))
    points[2].time_from_start = points[3].time_from_start
    points[2].time_from_start.nanosec += 1
    points[-1].velocities[0] = 0.1
    points[3].accelerations = points[3].accelerations[:-1]
    points[4].positions[1] = math.nan
    reasons = ' '.join(refusals(trajectory, joints))
    for words in ('the last point moves', 'point 3: 6 accelerations', 'point 4: values not'):
        assert words in reasons
