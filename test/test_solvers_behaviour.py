"""Solver behaviour: failures as data, limits, determinism, timeout, multi-tip, bad input."""

import re
import subprocess
import sys
import time

from ik_service.core.backend import KinematicsBackend
from ik_service.core.errors import InvalidInputError, UnknownFrameError, UnknownMethodError
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import pose_matrix
from ik_service.core.robots import load_example_robot
from ik_service.solvers import (
    IKTarget,
    METHOD_NAMES,
    REASONS,
    solve,
    Solver,
    SolverOptions,
)
from ik_service.solvers.problem import Problem
from ik_service.solvers.targets import as_targets
from ik_testing.robots import backend_of
import numpy as np
import pytest


class DelegatingBackend(KinematicsBackend):
    """A backend that is not a PinocchioBackend: exercises the solver's generic path."""

    def __init__(self, model):
        """Wrap a PinocchioBackend of the model."""
        super().__init__(model)
        self._inner = PinocchioBackend(model)

    def tip_poses(self, theta):
        """Return the inner backend's tip poses."""
        return self._inner.tip_poses(theta)

    def tip_jacobians(self, theta):
        """Return the inner backend's tip Jacobians."""
        return self._inner.tip_jacobians(theta)

    def frame_pose(self, theta, frame):
        """Return the inner backend's frame pose."""
        return self._inner.frame_pose(theta, frame)


def random_target(backend, rng):
    """Return (theta, tip_in_base (4, 4)) of the first tip at a random configuration."""
    theta = backend.model.random_configuration(rng)
    return theta, backend.tip_poses(theta)[0]


def test_unreachable_target_is_reported_with_its_residual():
    backend = backend_of('ur5')
    target = np.eye(4)
    target[:3, 3] = (5.0, 0.0, 0.3)
    for method in METHOD_NAMES:
        result = solve(backend, target, options=SolverOptions(
            method=method, max_restarts=3, max_iterations=200, timeout=30.0))
        assert not result.success
        assert result.reason == 'unreachable'
        assert result.restarts == 3
        assert np.all(np.isfinite(result.theta))
        assert backend.model.within_limits(result.theta)
        distance = np.linalg.norm(backend.tip_poses(result.theta)[0][:3, 3] - target[:3, 3])
        assert result.position_error == pytest.approx(distance, rel=1e-12)
        assert result.position_error > 3.0  # UR5 reaches about 1 m
        assert result.reason in REASONS and 'unreachable' in result.message


@pytest.mark.parametrize('method', METHOD_NAMES)
def test_singular_configurations_give_no_nan(method):
    backend = backend_of('ur5')
    model = backend.model
    singular = np.zeros(model.m)  # stretched arm, wrist aligned: rank-deficient Jacobian
    target = backend.tip_poses(singular)[0]
    beyond = target.copy()
    beyond[:3, 3] *= 1.5
    options = SolverOptions(method=method, max_restarts=1, max_iterations=50, timeout=10.0)
    for goal in (target, beyond):
        result = solve(backend, goal, seed=singular, options=options)
        assert np.all(np.isfinite(result.theta))
        assert np.isfinite(result.position_error) and np.isfinite(result.orientation_error)
        assert model.within_limits(result.theta)
    assert solve(backend, target, seed=singular, options=options).success


def test_limits_hold_on_every_returned_theta():
    backend = backend_of('panda')
    model = backend.model
    rng = np.random.default_rng(4)
    for method in METHOD_NAMES:
        options = SolverOptions(method=method, max_iterations=30, max_restarts=2,
                                timeout=10.0)
        for _ in range(5):
            # targets near the limits, seeds on the far side of them
            theta = np.where(rng.random(model.m) < 0.5, model.lower + 1e-3, model.upper - 1e-3)
            seed = model.lower + model.upper - theta
            result = solve(backend, backend.tip_poses(theta)[0], seed=seed, options=options)
            assert model.within_limits(result.theta), (method, result.theta)


def test_deterministic_with_a_fixed_seed():
    backend = backend_of('xarm7')
    rng = np.random.default_rng(8)
    options = SolverOptions(max_iterations=4, max_restarts=500, timeout=30.0, random_seed=3)
    for _ in range(5):
        _, target = random_target(backend, rng)
        first = solve(backend, target, options=options)
        second = Solver(backend, options).solve(target)
        assert first.restarts > 0  # 4 iterations are too few: restarts are exercised
        assert first.success == second.success
        assert np.array_equal(first.theta, second.theta)
        assert (first.iterations, first.restarts) == (second.iterations, second.restarts)


def test_timeout_is_honoured():
    backend = backend_of('panda')
    target = np.eye(4)
    target[:3, 3] = (3.0, 0.0, 0.0)
    for timeout in (0.02, 0.1):
        options = SolverOptions(timeout=timeout, max_restarts=10 ** 9, max_iterations=20)
        start = time.perf_counter()
        result = solve(backend, target, options=options)
        wall = time.perf_counter() - start
        assert result.reason == 'timed_out' and not result.success
        assert result.restarts > 0
        assert timeout <= result.elapsed <= wall
        assert wall < timeout + 1.0  # generous: one iteration is ~20 us


@pytest.mark.parametrize('robot', ['allegro', 'talos_arms'])
def test_multi_tip_solve(robot):
    backend = backend_of(robot)
    model = backend.model
    assert len(model.tip_frames) > 1
    solver = Solver(backend, SolverOptions(timeout=10.0, max_restarts=100))
    rng = np.random.default_rng(9)
    for _ in range(3):
        poses = backend.tip_poses(model.random_configuration(rng))
        targets = [IKTarget(frame, poses[i]) for i, frame in enumerate(model.tip_frames)]
        result = solver.solve(targets)
        assert result.success, result.message
        assert result.tip_errors.shape == (len(targets), 6)
        solved = backend.tip_poses(result.theta)
        for i in range(len(targets)):
            assert np.linalg.norm(solved[i, :3, 3] - poses[i, :3, 3]) <= 1e-6
        assert model.within_limits(result.theta)


def test_stacked_jacobian_is_zero_outside_each_tips_support():
    backend = backend_of('allegro')
    model = backend.model
    rng = np.random.default_rng(10)
    poses = backend.tip_poses(model.random_configuration(rng))
    targets = as_targets(model, [IKTarget(f, poses[i]) for i, f in enumerate(model.tip_frames)])
    problem = Problem(backend, targets, 1.0)
    raw, e, jacobian = problem.evaluate(model.random_configuration(rng))
    for t, support in enumerate(model.tip_supports):
        block = jacobian[6 * t:6 * t + 6]
        assert np.all(block[:, ~support] == 0.0)
        assert np.abs(block[:, support]).max() > 0


def test_generic_backend_path_matches_the_pinocchio_path():
    model = load_example_robot('kinova')
    fast, generic = PinocchioBackend(model), DelegatingBackend(model)
    rng = np.random.default_rng(12)
    for weights in (None, [1.0, 0.5, 2.0, 0.0, 0.3, 1.0]):
        _, target = random_target(fast, rng)
        targets = as_targets(model, IKTarget(model.tip_frames[0], target, weights=weights))
        theta = model.random_configuration(rng)
        for a, b in zip(Problem(fast, targets, 0.7).evaluate(theta),
                        Problem(generic, targets, 0.7).evaluate(theta)):
            np.testing.assert_allclose(a, b, atol=1e-12)
    result = solve(generic, target, options=SolverOptions(timeout=10.0, max_restarts=50))
    assert result.success


def test_continuous_joints_unwrap_toward_the_seed():
    backend = backend_of('kinova')
    model = backend.model
    continuous = np.array([kind == 'continuous' for kind in model.joint_types])
    assert continuous.any()
    rng = np.random.default_rng(13)
    solver = Solver(backend, SolverOptions(timeout=10.0, max_restarts=100))
    for _ in range(5):
        _, target = random_target(backend, rng)
        seed = model.random_configuration(rng)
        seed[continuous] += rng.choice([-4 * np.pi, 2 * np.pi, 6 * np.pi], continuous.sum())
        result = solver.solve(target, seed=seed)
        assert result.success
        assert np.all(np.abs(result.theta[continuous] - seed[continuous]) <= np.pi + 1e-12)


def test_closest_solution_choice():
    backend = backend_of('ur5')
    rng = np.random.default_rng(14)
    for _ in range(3):
        _, target = random_target(backend, rng)
        seed = backend.model.random_configuration(rng)
        first = solve(backend, target, seed, SolverOptions(timeout=10.0, max_restarts=20))
        closest = solve(backend, target, seed, SolverOptions(
            timeout=10.0, max_restarts=20, solution_choice='closest'))
        assert first.success and closest.success
        assert closest.restarts == 20
        assert (np.linalg.norm(closest.theta - seed)
                <= np.linalg.norm(first.theta - seed) + 1e-9)


def test_rest_posture_pull_on_a_redundant_arm():
    backend = backend_of('panda')
    model = backend.model
    rng = np.random.default_rng(15)
    for _ in range(5):
        # the pull is local: from a seed 0.3 rad per joint away, it picks the rest posture
        # out of the arm's self-motion, where the plain solve lands anywhere on it
        theta_true, target = random_target(backend, rng)
        seed = model.clamp(theta_true + rng.uniform(-0.3, 0.3, model.m))
        plain = solve(backend, target, seed, SolverOptions(timeout=10.0))
        pulled = solve(backend, target, seed, SolverOptions(
            timeout=10.0, rest_weight=1e-2, rest_posture=theta_true))
        assert plain.success and pulled.success
        assert np.linalg.norm(pulled.theta - theta_true) < 1e-3
        assert (np.linalg.norm(pulled.theta - theta_true)
                < np.linalg.norm(plain.theta - theta_true))


def test_position_only_and_per_axis_tolerances():
    backend = backend_of('panda')
    rng = np.random.default_rng(16)
    _, target = random_target(backend, rng)
    target = target.copy()
    target[:3, :3] = np.eye(3)  # any orientation: position only cannot fail on it
    result = solve(backend, target, options=SolverOptions(orientation_weight=0.0,
                                                          timeout=10.0))
    assert result.success and result.orientation_error == 0.0
    assert result.position_error <= 1e-6
    _, target = random_target(backend, rng)
    loose = IKTarget(backend.model.tip_frames[0], target, tolerances=[1e-3] * 3 + [1e-2] * 3)
    result = solve(backend, loose, options=SolverOptions(timeout=10.0))
    assert result.success
    assert np.all(np.abs(result.tip_errors[0]) <= [1e-3] * 3 + [1e-2] * 3)


@pytest.mark.parametrize('field, value, words', [
    ('damping', -0.5, 'damping must be a finite number in [0, 1e+06], or -1 (the '
                      "method's default), got -0.5"),
    ('damping', float('nan'), 'in [0, 1e+06]'),
    ('damping', 2e6, 'in [0, 1e+06]'),
    ('max_iterations', 0, 'max_iterations must be an integer in [1, 100000]'),
    ('max_iterations', 2.5, 'integer in [1, 100000]'),
    ('max_iterations', True, 'integer in [1, 100000]'),
    ('position_tolerance', 0.0, 'position_tolerance must be a finite number in [1e-12, 1] [m]'),
    ('orientation_tolerance', float('inf'), 'in [1e-12, 3.14159] [rad]'),
    ('timeout', -0.1, 'timeout must be a finite number in [1e-06, 3600] [s]'),
    ('timeout', 0.0, 'in [1e-06, 3600]'),
    ('max_restarts', -1, 'max_restarts must be an integer in [0, 1e+09]'),
    ('random_seed', -5, 'integer in [0, 2.14748e+09]'),
    ('orientation_weight', -1, 'orientation_weight must be a finite number in [0, 1000]'),
    ('solution_choice', 'best', 'first, closest'),
    ('rest_weight', -1.0, 'in [0, 1e+06]'),
    ('rest_posture', [0.0, float('nan')], 'finite'),
    ('compiled', 1, 'True or False'),
])
def test_bad_options_raise_invalid_input(field, value, words):
    with pytest.raises(InvalidInputError, match=re.escape(words)):
        SolverOptions(**{field: value})
    with pytest.raises(InvalidInputError):
        SolverOptions().replace(**{field: value})


def test_the_range_bounds_themselves_are_accepted():
    """Every range is closed: its ends are valid values (the ROS descriptors show them)."""
    from ik_service.solvers.options import OPTIONS

    for option in OPTIONS:
        if option.low is None:
            continue
        for value in (option.low, option.high):
            assert getattr(SolverOptions(**{option.name: value}), option.name) == value


def test_unknown_method_lists_the_methods():
    with pytest.raises(UnknownMethodError) as error:
        SolverOptions(method='simplex')
    for name in METHOD_NAMES:
        assert name in str(error.value)


def test_bad_targets_and_seeds_raise():
    backend = backend_of('ur5')
    model = backend.model
    good = backend.tip_poses(model.mid_configuration())[0]
    for bad in (np.full((4, 4), np.nan), np.zeros((3, 4)), 2 * good, [[1, 2], [3, 4]], 'x'):
        with pytest.raises(InvalidInputError):
            solve(backend, [IKTarget(model.tip_frames[0], bad)])
    infinite = good.copy()
    infinite[0, 3] = np.inf
    with pytest.raises(InvalidInputError, match='not finite'):
        solve(backend, [IKTarget(model.tip_frames[0], infinite)])
    with pytest.raises(UnknownFrameError, match=model.tip_frames[0]):
        solve(backend, [IKTarget('no_such_link', good)])
    with pytest.raises(InvalidInputError):
        solve(backend, [IKTarget(model.tip_frames[0], good, weights=[1, 1, 1, -1, 0, 0])])
    with pytest.raises(InvalidInputError, match='every weight'):
        solve(backend, [IKTarget(model.tip_frames[0], good, weights=0.0)])
    with pytest.raises(InvalidInputError):
        solve(backend, good, seed=np.zeros(model.m + 1))
    with pytest.raises(InvalidInputError):
        solve(backend, good, seed=np.full(model.m, np.nan))
    with pytest.raises(InvalidInputError, match='rest_posture'):
        solve(backend, good, options=SolverOptions(rest_weight=1.0, rest_posture=[0.0]))
    with pytest.raises(InvalidInputError):
        solve(backend, [])
    result = Solver(backend).try_solve(np.full((4, 4), np.nan))
    assert result.reason == 'invalid_input' and not result.success and result.message


def test_solvers_import_no_ros():
    code = ('import sys, ik_service.solvers; '
            'bad = [m for m in sys.modules if m.split(".")[0] == "rclpy" '
            'or m.split(".")[0].endswith("_msgs")]; '
            'assert not bad, bad')
    subprocess.run([sys.executable, '-c', code], check=True)


def test_a_target_from_position_and_quaternion_is_the_matrix_target():
    backend = backend_of('panda')
    frame = backend.model.tip_frames[0]
    quaternion = (0.3, -0.2, 0.5, 0.7)  # not unit: normalised
    made = IKTarget.from_pose(frame, [0.4, 0.1, 0.5], quaternion)
    expected = IKTarget(frame, pose_matrix([0.4, 0.1, 0.5], quaternion))
    np.testing.assert_array_equal(made.target_in_base, expected.target_in_base)
    assert made.frame == frame and made.weights is None and made.tolerances is None
    assert not made.target_in_base.flags.writeable
    weighted = IKTarget.from_pose(frame, [0.4, 0.1, 0.5], quaternion, weights=[1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(weighted.weights, [1, 1, 1, 0, 0, 0])
    assert Solver(backend).solve(made).success
    for position, rotation, message in (([0.4, np.nan, 0.5], quaternion, 'position'),
                                        ([0.4, 0.5], quaternion, 'position'),
                                        ([0.4, 0.1, 0.5], (0, 0, 0, 0), 'zero'),
                                        ([0.4, 0.1, 0.5], (0, np.inf, 0, 1), 'not finite')):
        with pytest.raises(InvalidInputError, match=message):
            IKTarget.from_pose(frame, position, rotation)
    with pytest.raises(InvalidInputError, match='non-empty string'):
        IKTarget.from_pose('', [0.4, 0.1, 0.5], quaternion)
