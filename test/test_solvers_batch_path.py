"""Batches of independent targets and Cartesian paths, from the core (no ROS)."""

import re

from ik_service.core.errors import InvalidInputError, UnknownFrameError
from ik_service.solvers import IKTarget, Solver, SolverOptions
from ik_service.solvers.batch import solve_batch
from ik_service.solvers.path import interpolate, solve_path
from ik_testing.robots import backend_of
import numpy as np
import pinocchio as pin
import pytest

# Tests check behaviour, not speed: a loaded machine must not turn a point into a timeout.
PATIENT = SolverOptions(timeout=5.0)
# A Panda configuration with room around its tip.
PANDA_START = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


def random_poses(backend, count, seed=0):
    """Return (count, 4, 4) tip poses of random configurations."""
    model = backend.model
    rng = np.random.default_rng(seed)
    return np.array([backend.tip_poses(model.random_configuration(rng))[0]
                     for _ in range(count)])


def test_a_batch_gives_the_answers_of_single_solves():
    backend = backend_of('panda')
    model = backend.model
    options = SolverOptions(timeout=30.0, max_restarts=40)
    poses = random_poses(backend, 1000)
    seeds = np.tile(model.mid_configuration(), (len(poses), 1))
    seeds[::2] = model.clamp(seeds[::2] + 0.3)
    batch = solve_batch(backend, poses, seeds, options)
    assert batch.workers >= 1 and batch.theta.shape == (1000, model.m)
    solver = Solver(backend, options)
    for i, pose in enumerate(poses):
        single = solver.solve(IKTarget(model.tip_frames[0], pose), seeds[i])
        assert batch.success[i] == single.success and batch.reasons[i] == single.reason
        assert batch.iterations[i] == single.iterations
        assert batch.restarts[i] == single.restarts
        np.testing.assert_array_equal(batch.theta[i], single.theta)
        assert batch.position_error[i] == single.position_error
    assert batch.success.mean() > 0.99


def test_a_kept_solver_serves_batches_paths_and_single_solves_alike():
    backend = backend_of('panda')
    frame = backend.model.tip_frames[0]
    options = SolverOptions(timeout=30.0, max_restarts=40)
    solver = Solver(backend, options)  # its cached search and worker copies serve every call
    poses = random_poses(backend, 200, seed=5)
    first = solve_batch(solver, poses[:100], workers=2)
    singles = [solver.solve(IKTarget(frame, pose)) for pose in poses[100:]]
    second = solve_batch(solver, poses[100:], workers=2)
    fresh = solve_batch(backend, poses[:100], options=options, workers=2)
    assert first.workers == second.workers == 2
    np.testing.assert_array_equal(first.theta, fresh.theta)
    np.testing.assert_array_equal(first.iterations, fresh.iterations)
    np.testing.assert_array_equal(second.theta, [single.theta for single in singles])
    np.testing.assert_array_equal(second.restarts, [single.restarts for single in singles])
    assert first.success.all() and second.success.all()
    end = backend.tip_poses(PANDA_START)[0]
    end[:3, 3] += [0.0, 0.1, 0.05]
    kept = solve_path(solver, [end], PANDA_START, PATIENT)
    new = solve_path(backend, [end], PANDA_START, PATIENT)
    assert kept.fraction == new.fraction == 1.0
    np.testing.assert_array_equal(kept.theta, new.theta)


def test_a_batch_of_a_python_method_runs_in_order_on_one_thread():
    backend = backend_of('ur5')
    options = SolverOptions(method='gauss_newton', timeout=30.0)
    poses = random_poses(backend, 12, seed=1)
    batch = solve_batch(backend, poses, options=options)
    single = Solver(backend, options)
    assert batch.workers == 1
    for i, pose in enumerate(poses):
        np.testing.assert_array_equal(
            batch.theta[i], single.solve(IKTarget(backend.model.tip_frames[0], pose)).theta)


def test_a_batch_with_an_unreachable_target_reports_it_in_its_row():
    backend = backend_of('ur5')
    poses = random_poses(backend, 70, seed=2)
    poses[33, :3, 3] = [5.0, 0.0, 0.0]
    batch = solve_batch(backend, poses, workers=2,
                        options=SolverOptions(max_restarts=50, timeout=30.0))
    assert not batch.success[33] and batch.reasons[33] == 'unreachable'
    assert batch.position_error[33] > 3.0
    assert batch.success[np.arange(70) != 33].all()


def test_a_target_past_the_kept_restarts_gets_the_answer_of_its_single_solve():
    from ik_service.solvers.search import KEPT_RESTARTS

    backend = backend_of('ur5')
    options = SolverOptions(max_restarts=KEPT_RESTARTS + 20, timeout=30.0)
    poses = random_poses(backend, 70, seed=4)
    poses[[5, 40], :3, 3] = [[5.0, 0.0, 0.0], [0.0, 4.0, 1.0]]
    batch = solve_batch(backend, poses, options=options, workers=2)
    solver = Solver(backend, options)
    for i in (5, 40, 41):
        single = solver.solve(IKTarget(backend.model.tip_frames[0], poses[i]))
        assert (batch.success[i], batch.reasons[i]) == (single.success, single.reason)
        assert (batch.iterations[i], batch.restarts[i]) == (single.iterations, single.restarts)
        np.testing.assert_array_equal(batch.theta[i], single.theta)
    assert batch.restarts[5] == batch.restarts[40] == KEPT_RESTARTS + 20
    assert batch.reasons[5] == batch.reasons[40] == 'unreachable'
    assert batch.success[41]


@pytest.mark.parametrize('poses, seeds, words', [
    (np.zeros((0, 4, 4)), None, 'N >= 1'),
    (np.zeros((3, 4)), None, '(N, 4, 4)'),
    ('x', None, 'numbers'),
    (np.full((2, 4, 4), np.nan), None, '2 of poses are not finite rigid transforms'),
    (None, np.zeros((2, 3)), 'seeds must be None'),
    (None, np.full(6, np.nan), 'finite'),
])
def test_bad_batches_are_refused(poses, seeds, words):
    backend = backend_of('ur5')
    if poses is None:
        poses = random_poses(backend, 3)
    with pytest.raises(InvalidInputError, match=re.escape(words)):
        solve_batch(backend, poses, seeds)


def test_the_interpolated_steps_keep_within_the_step_bounds():
    rng = np.random.default_rng(3)
    start = pin.exp6(pin.Motion(rng.normal(size=6))).homogeneous
    goal = pin.exp6(pin.Motion(rng.normal(size=6))).homogeneous
    points = interpolate(start, [goal], 0.05, 0.1)
    np.testing.assert_allclose(points[-1][0], goal, atol=1e-12)
    previous = start
    for pose, waypoint in points:
        assert waypoint == 0
        step = pin.log6(pin.SE3(previous[:3, :3], previous[:3, 3]).inverse()
                        * pin.SE3(pose[:3, :3], pose[:3, 3]))
        assert np.linalg.norm(pose[:3, 3] - previous[:3, 3]) <= 0.05 + 1e-12
        assert np.linalg.norm(step.angular) <= 0.1 + 1e-12
        previous = pose


def test_a_straight_line_is_followed_within_the_jump_and_velocity_limits():
    backend = backend_of('panda')
    model = backend.model
    start = backend.tip_poses(PANDA_START)[0]
    end = start.copy()
    end[:3, 3] += [0.0, 0.3, 0.0]
    scaling = 0.5
    path = solve_path(backend, [end], PANDA_START, PATIENT, max_step=0.01, jump_threshold=0.2,
                      velocity_scaling=scaling)
    assert path.reason == 'success' and path.fraction == 1.0 and path.failed_waypoint == -1
    assert path.points == 30 and path.theta.shape == (31, model.m)
    np.testing.assert_array_equal(path.theta[0], PANDA_START)
    for theta in path.theta[1:]:
        tip = backend.tip_poses(theta)[0]
        offset = tip[:3, 3] - start[:3, 3]
        assert abs(offset[0]) <= 1e-5 and abs(offset[2]) <= 1e-5  # on the line
        assert -1e-5 <= offset[1] <= 0.3 + 1e-5
        assert np.linalg.norm(pin.log3(tip[:3, :3] @ start[:3, :3].T)) <= 1e-5
    steps = np.abs(np.diff(path.theta, axis=0))
    assert steps.max() <= 0.2 and path.max_jump == pytest.approx(steps.max())
    limits = model.pinocchio_model.velocityLimit * scaling
    assert np.all(np.diff(path.times) > 0.0)
    assert np.all(steps / np.diff(path.times)[:, None] <= limits * (1 + 1e-6))
    assert np.all(np.abs(path.velocities) <= limits * (1 + 1e-6))
    assert np.abs(path.velocities[[0, -1]]).max() == 0.0  # at rest at both ends
    assert path.max_position_error <= 1e-6


def test_a_path_that_leaves_the_workspace_stops_at_its_waypoint():
    backend = backend_of('panda')
    start = backend.tip_poses(PANDA_START)[0]
    near, far = start.copy(), start.copy()
    near[:3, 3] += [0.0, 0.1, 0.0]
    far[:3, 3] += [0.0, 0.1, 1.5]
    path = solve_path(backend, [near, far], PANDA_START, PATIENT)
    assert path.reason in ('unreachable', 'timed_out') and path.failed_waypoint == 1
    assert 10 / path.points < path.fraction < 1.0
    assert len(path.theta) - 1 == round(path.fraction * path.points)
    assert 'segment to waypoint 1' in path.message


def test_a_jump_beyond_the_threshold_is_a_failure_not_a_branch_flip():
    backend = backend_of('panda')
    start = backend.tip_poses(PANDA_START)[0]
    end = start.copy()
    end[:3, 3] += [0.0, 0.3, 0.0]
    path = solve_path(backend, [end], PANDA_START, PATIENT, max_step=0.1, jump_threshold=1e-3)
    assert path.reason == 'jump' and path.fraction == 0.0 and len(path.theta) == 1
    assert 'jumps' in path.message and 'jump_threshold 0.001' in path.message


@pytest.mark.parametrize('changes, error, words', [
    ({'waypoints': []}, InvalidInputError, 'waypoints must be an (N, 4, 4) array with N >= 1'),
    ({'waypoints': [np.full((4, 4), np.nan)]}, InvalidInputError, 'the first waypoints[0]'),
    ({'velocity_scaling': 0.0}, InvalidInputError, 'velocity_scaling must be finite and > 0'),
    ({'velocity_scaling': 2.0}, InvalidInputError, 'in (0, 1]'),
    ({'max_step': -1.0}, InvalidInputError, 'max_step'),
    ({'jump_threshold': float('nan')}, InvalidInputError, 'jump_threshold'),
    ({'seed': np.zeros(3)}, InvalidInputError, '7 joints'),
    ({'tip_frame': 'panda_link3'}, UnknownFrameError, "unknown tip frame 'panda_link3'"),
])
def test_bad_paths_are_refused(changes, error, words):
    backend = backend_of('panda')
    arguments = {'waypoints': [backend.tip_poses(PANDA_START)[0]], 'seed': PANDA_START}
    arguments.update(changes)
    with pytest.raises(error, match=re.escape(words)):
        solve_path(backend, **arguments)


def test_progress_is_reported_point_by_point_and_can_cancel():
    backend = backend_of('panda')
    start = backend.tip_poses(PANDA_START)[0]
    end = start.copy()
    end[:3, 3] += [0.0, 0.2, 0.0]
    seen = []
    path = solve_path(backend, [end], PANDA_START, PATIENT,
                      progress=lambda done, total: seen.append((done, total)))
    assert path.reason == 'success' and path.points == 20
    assert seen == [(done, 20) for done in range(1, 21)]
    stopped = solve_path(backend, [end], PANDA_START, PATIENT,
                         progress=lambda done, total: done / total < 0.25)
    assert stopped.reason == 'canceled' and stopped.fraction == 0.25
    assert len(stopped.theta) == 6 and 'canceled' in stopped.message


def test_the_batch_rigidity_test_is_the_single_targets_rule():
    from ik_service.solvers.targets import _is_rigid, rigid_poses

    rng = np.random.default_rng(9)
    poses = []
    for scale in (0.0, 1e-8, 1e-7, 3e-7, 1e-6, 3e-6, 1e-3):
        for _ in range(40):
            pose = pin.exp6(pin.Motion(rng.normal(size=6))).homogeneous
            pose[:3, :3] += scale * rng.normal(size=(3, 3))
            poses.append(pose)
    mirrored = np.diag([1.0, 1.0, -1.0, 1.0])
    odd = [mirrored, np.full((4, 4), np.nan), np.eye(4) * 2, np.eye(4) + np.eye(4, k=1) * 1e300]
    last = np.eye(4)
    last[3, 0] = 1e-9
    poses = np.array(poses + odd + [last])
    expected = np.array([_is_rigid(pose) for pose in poses])
    np.testing.assert_array_equal(rigid_poses(poses), expected)
    assert expected.any() and not expected.all()


def test_a_path_longer_than_max_points_is_refused_before_any_solve():
    backend = backend_of('panda')
    start = backend.tip_poses(PANDA_START)[0]
    end = start.copy()
    end[:3, 3] += [0.0, 0.3, 0.0]
    with pytest.raises(InvalidInputError, match='the path is 300 points .* at most 100'):
        solve_path(backend, [end], PANDA_START, PATIENT, max_step=0.001, max_points=100)
