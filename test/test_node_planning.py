"""solve_path (service and action) and solve_batch over real ROS, on a Panda node."""

import math
import signal
import threading
import time

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import Pose, PoseStamped
from ik_service.core.pose import matrix_to_quaternion, pose_matrix
from ik_service.solvers import IKTarget, Solver, SolverOptions
from ik_service_interfaces.action import SolvePath as SolvePathAction
from ik_service_interfaces.srv import SolveBatch, SolvePath
from ik_testing.clients import goal_result, wait_for
from ik_testing.processes import example_node
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile

NODE = '/planning/ik_service'
START = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785]


@pytest.fixture(scope='module')
def panda_node():
    """Start ik_node on example-robot-data's Panda in the /planning namespace, 6-D."""
    node = example_node('panda', '/planning')
    yield node
    node.assert_stops_cleanly(signal.SIGINT)


def stamped(pose, tip_in_base):
    """Fill a geometry_msgs/Pose from a (4, 4) pose; return it."""
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in tip_in_base[:3, 3])
    x, y, z, w = matrix_to_quaternion(tip_in_base[:3, :3])
    pose.orientation.x, pose.orientation.y = float(x), float(y)
    pose.orientation.z, pose.orientation.w = float(z), float(w)
    return pose


def line_request(model, backend, offset, request=None, **fields):
    """Return a SolvePath request (or goal) of a straight line from START by `offset`."""
    request = request or SolvePath.Request()
    end = backend.tip_poses(np.array(START))[0]
    end[:3, 3] += offset
    waypoint = PoseStamped()
    stamped(waypoint.pose, end)
    request.waypoints = [waypoint]
    request.seed_names, request.seed_positions = list(model.joint_names), list(START)
    for name, value in fields.items():
        setattr(request, name, value)
    return request


def seconds(duration):
    """Return a builtin_interfaces/Duration in [s]."""
    return duration.sec + duration.nanosec * 1e-9


def test_a_straight_line_becomes_a_timed_trajectory(panda_node, ros_client, panda):
    model, backend = panda
    response = ros_client.call(SolvePath, NODE + '/solve_path',
                               line_request(model, backend, [0.0, 0.3, 0.0],
                                            velocity_scaling=0.5, jump_threshold=0.2))
    assert response.success and response.error_code == SolvePath.Response.SUCCESS
    assert response.fraction == 1.0 and response.failed_waypoint == -1
    trajectory = response.trajectory
    assert list(trajectory.joint_names) == list(model.joint_names)
    assert len(trajectory.points) == 31  # the start, then 30 points 1 cm apart
    start = backend.tip_poses(np.array(START))[0]
    thetas = np.array([point.positions for point in trajectory.points])
    times = np.array([seconds(point.time_from_start) for point in trajectory.points])
    for theta in thetas[1:]:
        offset = backend.tip_poses(theta)[0][:3, 3] - start[:3, 3]
        assert abs(offset[0]) <= 1e-5 and abs(offset[2]) <= 1e-5
    steps = np.abs(np.diff(thetas, axis=0))
    assert steps.max() <= 0.2 and response.max_jump == pytest.approx(steps.max())
    limits = model.pinocchio_model.velocityLimit * 0.5
    assert np.all(steps / np.diff(times)[:, None] <= limits * (1 + 1e-6))


def test_a_line_out_of_reach_stops_where_it_fails(panda_node, ros_client, panda):
    model, backend = panda
    response = ros_client.call(SolvePath, NODE + '/solve_path',
                               line_request(model, backend, [0.0, 0.0, 1.5]))
    assert not response.success and 0.0 < response.fraction < 1.0
    assert response.error_code in (SolvePath.Response.NO_IK_SOLUTION,
                                   SolvePath.Response.TIMED_OUT)
    assert response.failed_waypoint == 0
    assert len(response.trajectory.points) - 1 == round(response.fraction * 150)


@pytest.mark.parametrize('change, code, words', [
    ({'waypoints': []}, SolvePath.Response.INVALID_REQUEST, 'waypoints is empty'),
    ({'tip_frame': 'hand'}, SolvePath.Response.INVALID_LINK_NAME, "unknown tip frame 'hand'"),
    ({'seed_positions': [0.0]}, SolvePath.Response.INVALID_ROBOT_STATE, ''),
    ({'max_step': -1.0}, SolvePath.Response.INVALID_REQUEST, 'max_step'),
    ({'velocity_scaling': 3.0}, SolvePath.Response.INVALID_REQUEST, 'velocity_scaling'),
    # the smallest max_step a request may send is path.max_step's (1e-6): a 0.2 m line
    ({'max_step': 1e-6, 'length': 0.2}, SolvePath.Response.INVALID_REQUEST,
     'the path is 200000 points'),
    ({'max_step': 5e-7}, SolvePath.Response.INVALID_REQUEST, 'in [1e-06, 10] [m], got 5e-07'),
    ({'nan': True}, SolvePath.Response.INVALID_REQUEST, 'waypoints[0]'),
])
def test_bad_paths_get_their_error_code(panda_node, ros_client, panda, change, code, words):
    model, backend = panda
    change = dict(change)
    request = line_request(model, backend, [0.0, change.pop('length', 0.1), 0.0])
    if change.pop('nan', False):
        request.waypoints[0].pose.position.x = math.nan
    for name, value in change.items():
        setattr(request, name, value)
    response = ros_client.call(SolvePath, NODE + '/solve_path', request)
    assert not response.success and response.error_code == code, response.message
    assert words in response.message


def test_the_action_reports_progress_and_stops_when_canceled(panda_node, ros_client, panda):
    model, backend = panda
    client = ActionClient(ros_client.node, SolvePathAction, NODE + '/solve_path')
    assert client.wait_for_server(timeout_sec=20.0)
    feedback = []
    goal = line_request(model, backend, [0.0, 0.2, 0.0], request=SolvePathAction.Goal())
    answer = goal_result(client, goal, feedback_callback=lambda f: feedback.append(
        (f.feedback.points_done, f.feedback.points, f.feedback.fraction)))
    assert answer.success and answer.fraction == 1.0
    # feedback is a topic: the last messages may come after the result, so only its order
    # and its contents are checked
    assert feedback and [f[0] for f in feedback] == sorted(f[0] for f in feedback)
    assert all(total == 20 and 1 <= done <= 20 and fraction == done / 20
               for done, total, fraction in feedback)
    # a long path, canceled at its first feedback
    long_goal = line_request(model, backend, [0.0, 0.25, 0.0], request=SolvePathAction.Goal(),
                             max_step=1e-4)
    first = threading.Event()
    later = []

    def on_feedback(message):
        later.append(message.feedback.points_done)
        first.set()

    done = threading.Event()
    sent = client.send_goal_async(long_goal, feedback_callback=on_feedback)
    sent.add_done_callback(lambda _: done.set())
    assert done.wait(20.0) and sent.result().accepted
    assert first.wait(20.0)
    canceled = threading.Event()
    sent.result().cancel_goal_async().add_done_callback(lambda _: canceled.set())
    assert canceled.wait(20.0)
    finished = threading.Event()
    result = sent.result().get_result_async()
    result.add_done_callback(lambda _: finished.set())
    assert finished.wait(30.0)
    answer = result.result().result
    assert answer.error_code == SolvePathAction.Result.PREEMPTED and not answer.success
    assert 0.0 < answer.fraction < 1.0 and 'canceled' in answer.message
    client.destroy()


def test_a_burst_of_canceled_goals_is_answered_and_every_ending_is_honest(panda_node,
                                                                          ros_client, panda):
    """30 goals at once, each canceled once accepted: all answered, status as result says."""
    model, backend = panda
    client = ActionClient(ros_client.node, SolvePathAction, NODE + '/solve_path',
                          goal_service_qos_profile=QoSProfile(depth=100),
                          result_service_qos_profile=QoSProfile(depth=100),
                          cancel_service_qos_profile=QoSProfile(depth=100))
    assert client.wait_for_server(timeout_sec=20.0)
    goal = line_request(model, backend, [0.0, 0.2, 0.0], request=SolvePathAction.Goal(),
                        max_step=1e-3)
    lock, endings, answered = threading.Lock(), [], threading.Semaphore(0)

    def on_result(future):
        with lock:
            endings.append((future.result().status, future.result().result))
        answered.release()

    def on_accepted(future):
        handle = future.result()
        assert handle.accepted
        handle.cancel_goal_async()
        handle.get_result_async().add_done_callback(on_result)

    for _ in range(30):
        client.send_goal_async(goal).add_done_callback(on_accepted)
    assert all(answered.acquire(timeout=60.0) for _ in range(30)), len(endings)
    for status, result in endings:
        if status == GoalStatus.STATUS_CANCELED:
            assert result.error_code == result.PREEMPTED and not result.success
            assert len(result.trajectory.points) - 1 < 200 and 'canceled' in result.message
        else:
            assert status == GoalStatus.STATUS_SUCCEEDED and result.success
            assert result.error_code == result.SUCCESS and result.fraction == 1.0
    client.destroy()


def test_cancels_and_small_requests_never_wait_behind_long_goals(
        panda_node, ros_client, panda):
    """Two long goals: the cancel of each is answered at once, a small batch too."""
    model, backend = panda
    client = ActionClient(ros_client.node, SolvePathAction, NODE + '/solve_path')
    assert client.wait_for_server(timeout_sec=20.0)
    # 50,000 points each: tens of seconds of work, were they not canceled
    goal = line_request(model, backend, [0.0, 0.25, 0.0], request=SolvePathAction.Goal(),
                        max_step=5e-6)
    handles = []
    for _ in range(2):
        sent = client.send_goal_async(goal)
        assert wait_for(lambda: sent.done(), timeout=20.0) and sent.result().accepted
        handles.append(sent.result())
    time.sleep(0.5)  # the first is running, the second waits in the long lane
    pose = backend.tip_poses(np.array(START))[0]
    started = time.perf_counter()
    small = ros_client.call(SolveBatch, NODE + '/solve_batch',
                            SolveBatch.Request(targets=[stamped(Pose(), pose)]))
    small_seconds = time.perf_counter() - started
    assert small.success, small.message
    waits = []
    for handle in handles:
        started = time.perf_counter()
        canceling = handle.cancel_goal_async()
        assert wait_for(lambda: canceling.done(), timeout=20.0)
        waits.append(time.perf_counter() - started)
        assert canceling.result().goals_canceling
    results = [handle.get_result_async() for handle in handles]
    assert wait_for(lambda: all(r.done() for r in results), timeout=30.0)
    for result in results:
        assert result.result().status == GoalStatus.STATUS_CANCELED
        answer = result.result().result
        assert answer.error_code == answer.PREEMPTED and answer.fraction < 1.0
    # answered while the goals ran, not after them (the bound is loose for a busy machine)
    assert small_seconds < 2.0 and max(waits) < 1.0, (small_seconds, waits)
    client.destroy()


def test_a_trajectory_is_what_a_controller_accepts(panda_node, ros_client, panda):
    """Positions, velocities and accelerations at every point; times strictly increasing."""
    model, backend = panda
    response = ros_client.call(SolvePath, NODE + '/solve_path',
                               line_request(model, backend, [0.0, 0.2, 0.1],
                                            velocity_scaling=0.5, acceleration_scaling=0.25))
    assert response.success, response.message
    points = response.trajectory.points
    times = np.array([seconds(point.time_from_start) for point in points])
    assert np.all(np.diff(times) > 0.0) and times[0] == 0.0
    assert all(0 <= point.time_from_start.nanosec < 10 ** 9 for point in points)
    velocities = np.array([point.velocities for point in points])
    accelerations = np.array([point.accelerations for point in points])
    assert velocities.shape == accelerations.shape == (len(points), model.m)
    limits = model.pinocchio_model.velocityLimit * 0.5
    assert np.all(np.abs(velocities) <= limits * (1 + 1e-6))
    assert np.all(np.abs(accelerations) <= 1.0 * 0.25 * (1 + 1e-6))  # path.max_acceleration
    assert not np.any(velocities[[0, -1]])
    thetas = np.array([point.positions for point in points])
    assert np.all(np.abs(np.diff(thetas, axis=0)) / np.diff(times)[:, None]
                  <= limits * (1 + 1e-6))


def test_a_batch_gives_the_core_answers_per_target(panda_node, ros_client, panda):
    model, backend = panda
    rng = np.random.default_rng(4)
    poses = [backend.tip_poses(model.random_configuration(rng))[0] for _ in range(200)]
    request = SolveBatch.Request()
    request.targets = [stamped(Pose(), pose) for pose in poses]
    request.seed_names = list(model.joint_names)
    request.seed_positions = [float(v) for v in model.mid_configuration()]
    request.timeout = 30.0
    response = ros_client.call(SolveBatch, NODE + '/solve_batch', request, timeout=60.0)
    assert response.error_code in (SolveBatch.Response.SUCCESS,
                                   SolveBatch.Response.NO_IK_SOLUTION), response.message
    assert list(response.joint_names) == list(model.joint_names)
    thetas = np.array(response.positions).reshape(200, model.m)
    solver = Solver(backend, SolverOptions(timeout=30.0))
    for i, pose in enumerate(poses):
        # the node reads each pose through its quaternion: so is it solved here
        single = solver.solve(IKTarget(model.tip_frames[0], _through_quaternion(pose)),
                              model.mid_configuration())
        assert response.solved[i] == single.success
        np.testing.assert_allclose(thetas[i], single.theta, rtol=0, atol=1e-9)
    assert sum(response.solved) >= 190  # the node's restarts (10 in the bundled YAML)


def _through_quaternion(pose):
    """Return the pose as the node reads it: its rotation through a unit quaternion."""
    return pose_matrix(pose[:3, 3], matrix_to_quaternion(pose[:3, :3]))


def set_max_targets(ros_client, count):
    """Set the node's batch.max_targets parameter to count."""
    set_request = SetParameters.Request(parameters=[Parameter(
        name='batch.max_targets', value=ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                                       integer_value=count))])
    assert ros_client.call(SetParameters, NODE + '/set_parameters',
                           set_request).results[0].successful


def test_an_oversize_batch_is_refused_with_the_limit(panda_node, ros_client, panda):
    model, backend = panda
    set_max_targets(ros_client, 10)
    pose = backend.tip_poses(model.mid_configuration())[0]
    request = SolveBatch.Request(targets=[stamped(Pose(), pose) for _ in range(11)])
    response = ros_client.call(SolveBatch, NODE + '/solve_batch', request)
    assert response.error_code == SolveBatch.Response.INVALID_REQUEST
    assert 'at most 10 (parameter batch.max_targets)' in response.message
    request.seed_names, request.seed_positions = ['panda_joint1'], [0.0]
    request.targets = request.targets[:3]
    response = ros_client.call(SolveBatch, NODE + '/solve_batch', request)
    assert response.error_code == SolveBatch.Response.INVALID_ROBOT_STATE
    request.seed_names, request.seed_positions = [], []
    orientation = request.targets[1].orientation
    orientation.x = orientation.y = orientation.z = orientation.w = 0.0
    response = ros_client.call(SolveBatch, NODE + '/solve_batch', request)
    assert response.error_code == SolveBatch.Response.INVALID_REQUEST
    assert 'quaternion' in response.message
    assert response.error_codes[1] == SolveBatch.Response.INVALID_REQUEST
    assert 'targets[1]' in response.message


def test_bad_targets_get_their_own_codes_and_the_good_ones_are_solved(panda_node, ros_client,
                                                                      panda):
    """36 good targets and 4 bad ones (NaN, zero quaternion, inf): per-target codes."""
    model, backend = panda
    set_max_targets(ros_client, 1000)
    rng = np.random.default_rng(7)
    poses = [backend.tip_poses(model.random_configuration(rng))[0] for _ in range(40)]
    request = SolveBatch.Request(targets=[stamped(Pose(), pose) for pose in poses])
    request.timeout = 5.0
    request.targets[3].position.x = math.nan
    quaternion = request.targets[17].orientation
    quaternion.x = quaternion.y = quaternion.z = quaternion.w = 0.0
    request.targets[25].position.z = math.inf
    request.targets[39].orientation.w = math.nan
    bad = {3, 17, 25, 39}
    response = ros_client.call(SolveBatch, NODE + '/solve_batch', request, timeout=60.0)
    assert response.error_code == SolveBatch.Response.INVALID_REQUEST
    assert '4 bad targets not solved' in response.message
    assert all(f'targets[{i}]' in response.message for i in bad)
    thetas = np.array(response.positions).reshape(40, model.m)
    for i, pose in enumerate(poses):
        if i in bad:
            assert not response.solved[i]
            assert response.error_codes[i] == SolveBatch.Response.INVALID_REQUEST
        elif response.solved[i]:
            assert response.error_codes[i] == SolveBatch.Response.SUCCESS
            reached = backend.tip_poses(thetas[i])[0]
            assert np.linalg.norm(reached[:3, 3] - pose[:3, 3]) <= 1e-5
    assert sum(response.solved) >= 34


def _rows(poses):
    """Return SolveBatch's target_values of poses (4, 4): x y z qx qy qz qw each."""
    return [float(v) for pose in poses
            for v in (*pose[:3, 3], *matrix_to_quaternion(pose[:3, :3]))]


def test_flat_target_values_give_the_answers_of_pose_targets(panda_node, ros_client, panda):
    model, backend = panda
    set_max_targets(ros_client, 1000)
    rng = np.random.default_rng(11)
    poses = [backend.tip_poses(model.random_configuration(rng))[0] for _ in range(30)]
    answers = {}
    for layout in ('targets', 'target_values'):
        request = SolveBatch.Request(seed_names=list(model.joint_names),
                                     seed_positions=[float(v) for v in START], timeout=5.0)
        if layout == 'targets':
            request.targets = [stamped(Pose(), pose) for pose in poses]
        else:
            request.target_values = _rows(poses)
        answers[layout] = ros_client.call(SolveBatch, NODE + '/solve_batch', request,
                                          timeout=60.0)
    flat, posed = answers['target_values'], answers['targets']
    assert flat.error_code == posed.error_code, flat.message
    assert list(flat.solved) == list(posed.solved) and sum(flat.solved) >= 28
    assert list(flat.error_codes) == list(posed.error_codes)
    thetas = np.array(flat.positions).reshape(30, model.m)
    np.testing.assert_allclose(thetas, np.array(posed.positions).reshape(30, model.m),
                               rtol=0, atol=1e-9)
    for theta, pose, solved in zip(thetas, poses, flat.solved):
        if solved:
            assert np.linalg.norm(backend.tip_poses(theta)[0][:3, 3] - pose[:3, 3]) <= 1e-5


@pytest.mark.parametrize('values, targets, words', [
    ([0.5, 0.0, 0.5, 0.0, 0.0, 0.0], 0, '6 target_values: 7 per target'),
    ([0.5, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0], 1, '1 targets and 7 target_values: give one'),
])
def test_malformed_target_values_are_refused(panda_node, ros_client, values, targets, words):
    request = SolveBatch.Request(target_values=values, targets=[Pose()] * targets)
    response = ros_client.call(SolveBatch, NODE + '/solve_batch', request)
    assert response.error_code == SolveBatch.Response.INVALID_REQUEST
    assert words in response.message, response.message
    assert not response.solved


def test_bad_flat_rows_get_their_own_codes_and_too_many_are_refused_first(
        panda_node, ros_client, panda):
    model, backend = panda
    set_max_targets(ros_client, 10)
    rng = np.random.default_rng(12)
    poses = [backend.tip_poses(model.random_configuration(rng))[0] for _ in range(11)]
    values = _rows(poses)
    request = SolveBatch.Request(target_values=values, timeout=5.0)
    response = ros_client.call(SolveBatch, NODE + '/solve_batch', request)
    assert response.error_code == SolveBatch.Response.INVALID_REQUEST
    assert '11 targets: a batch takes at most 10' in response.message
    values = values[:70]
    values[7 * 2] = math.nan  # row 2: x
    values[7 * 6 + 3:7 * 6 + 7] = [0.0] * 4  # row 6: a zero quaternion
    request.target_values = values
    response = ros_client.call(SolveBatch, NODE + '/solve_batch', request, timeout=60.0)
    assert response.error_code == SolveBatch.Response.INVALID_REQUEST
    assert '2 bad targets not solved' in response.message
    assert 'target_values[2]' in response.message and 'target_values[6]' in response.message
    codes = list(response.error_codes)
    assert codes[2] == codes[6] == SolveBatch.Response.INVALID_REQUEST
    assert sum(response.solved) >= 7 and not response.solved[2] and not response.solved[6]
