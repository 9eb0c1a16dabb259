"""Tests of pose errors, their Jacobian through the log map, and the Jacobian derivative."""

from ik_service.core import InvalidInputError
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import (
    matrix_to_quaternion,
    pose_error,
    pose_error_jacobian,
    pose_matrices,
    pose_matrix,
    quaternion_to_matrix,
)
from ik_service.core.robots import load_example_robot
from ik_testing.numeric import central_difference
import numpy as np
import pinocchio as pin
import pytest


def test_quaternion_round_trip_and_normalisation():
    rng = np.random.default_rng(3)
    for _ in range(50):
        rotation = pin.Quaternion(*rng.normal(size=4)).normalized().matrix()
        quaternion = matrix_to_quaternion(rotation)
        assert quaternion[3] >= 0
        np.testing.assert_allclose(quaternion_to_matrix(*quaternion), rotation, atol=1e-14)
        np.testing.assert_allclose(quaternion_to_matrix(*(3.0 * np.array(quaternion))),
                                   rotation, atol=1e-14)


def test_huge_and_tiny_quaternions_keep_their_direction():
    quarter_turn = quaternion_to_matrix(0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4))
    np.testing.assert_allclose(quaternion_to_matrix(0.0, 0.0, 1e200, 1e200), quarter_turn,
                               atol=1e-15)
    np.testing.assert_allclose(quaternion_to_matrix(0.0, 0.0, 1e-7, 1e-7), quarter_turn,
                               atol=1e-15)


@pytest.mark.parametrize('quaternion, message', [
    ((0.0, 0.0, 0.0, 0.0), 'zero'),
    ((np.nan, 0.0, 0.0, 1.0), 'not finite'),
    ((0.0, 0.0, np.inf, 1.0), 'not finite'),
])
def test_bad_quaternions(quaternion, message):
    with pytest.raises(InvalidInputError, match=message):
        quaternion_to_matrix(*quaternion)


def test_bad_positions():
    with pytest.raises(InvalidInputError, match='3 finite numbers'):
        pose_matrix([0.0, np.nan, 0.0], (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(InvalidInputError, match='3 finite numbers'):
        pose_matrix([0.0, 0.0], (0.0, 0.0, 0.0, 1.0))


def test_pose_matrices_read_rows_as_pose_matrix_does_and_name_the_bad_ones():
    rng = np.random.default_rng(8)
    rows = np.hstack((rng.uniform(-2, 2, (40, 3)), rng.normal(size=(40, 4))))
    rows[5, 3:] = (0.0, 0.0, 1e200, 1e200)
    rows[6, 3:] = (0.0, 0.0, 1e-7, 1e-7)
    bad = {10: (1, np.nan), 11: (3, 0.0), 12: (2, np.inf), 13: (6, -np.inf)}
    for row, (column, value) in bad.items():
        rows[row, column] = value
    rows[11, 3:] = 0.0
    poses, reasons = pose_matrices(rows)
    assert sorted(reasons) == sorted(bad)
    for row, values in enumerate(rows):
        if row in bad:
            with pytest.raises(InvalidInputError) as error:
                pose_matrix(values[:3], values[3:])
            assert reasons[row] == str(error.value)
            np.testing.assert_array_equal(poses[row], np.eye(4))
        else:
            np.testing.assert_allclose(poses[row], pose_matrix(values[:3], values[3:]),
                                       rtol=0, atol=1e-14)
    assert pose_matrices(np.empty((0, 7)))[0].shape == (0, 4, 4)


def test_pose_error_is_zero_at_target_and_measures_offsets():
    target = pose_matrix([0.1, 0.2, 0.3], (0.0, 0.0, np.sin(0.2), np.cos(0.2)))
    np.testing.assert_allclose(pose_error(target, target), np.zeros(6), atol=1e-15)
    moved = target.copy()
    moved[:3, 3] += [0.01, 0.0, -0.02]
    moved[:3, :3] = pin.exp3(np.array([0.0, 0.3, 0.0])) @ target[:3, :3]
    np.testing.assert_allclose(pose_error(moved, target), [0.01, 0.0, -0.02, 0.0, 0.3, 0.0],
                               atol=1e-14)


@pytest.mark.parametrize('robot', ['ur5', 'kinova', 'panda'])
def test_pose_error_jacobian_matches_finite_differences(robot):
    backend = PinocchioBackend(load_example_robot(robot))
    rng = np.random.default_rng(7)
    for _ in range(20):
        theta = backend.model.random_configuration(rng)
        target = backend.tip_poses(backend.model.random_configuration(rng))[0]
        poses, jacobians = backend.tip_kinematics(theta)
        analytic = pose_error_jacobian(poses[0], target, jacobians[0])
        numeric = central_difference(
            lambda t: pose_error(backend.tip_poses(t)[0], target), theta, 1e-6)
        np.testing.assert_allclose(analytic, numeric, atol=1e-7)


@pytest.mark.parametrize('robot', ['ur5', 'kinova', 'allegro', 'talos_arms'])
def test_jacobian_derivative_matches_finite_differences(robot):
    backend = PinocchioBackend(load_example_robot(robot))
    rng = np.random.default_rng(11)
    for _ in range(10):
        theta = backend.model.random_configuration(rng)
        analytic = backend.tip_jacobian_derivatives(theta)
        numeric = central_difference(backend.tip_jacobians, theta, 1e-6)
        assert analytic.shape == numeric.shape == (len(backend.model.tip_frames), 6,
                                                   backend.model.m, backend.model.m)
        np.testing.assert_allclose(analytic, numeric, atol=1e-8)


def test_jacobian_derivative_error_falls_like_h_squared():
    backend = PinocchioBackend(load_example_robot('panda'))
    theta = backend.model.random_configuration(np.random.default_rng(5))
    analytic = backend.tip_jacobian_derivatives(theta)
    steps = np.array([1e-1, 5e-2, 2e-2, 1e-2, 5e-3])
    errors = [np.abs(central_difference(backend.tip_jacobians, theta, h) - analytic).max()
              for h in steps]
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 1.8 < slope < 2.2, (slope, errors)
