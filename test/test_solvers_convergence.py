"""Every method converges on reachable targets (FK of random configurations), limits hold."""

import os

from ik_service.core.model import RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import load_example_robot
from ik_service.solvers import IKTarget, METHOD_NAMES, Solver, SolverOptions
import numpy as np
import pytest

TWO_LINK_URDF = os.path.join(os.path.dirname(__file__), '..', 'config', 'two_link.urdf')
INLINE_TWO_LINK = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base_link"/><link name="link1"/><link name="link2"/><link name="tool0"/>
  <joint name="joint1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="1" velocity="1"/>
  </joint>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="1" velocity="1"/>
  </joint>
  <joint name="tool0_joint" type="fixed"><parent link="link2"/><child link="tool0"/>
    <origin xyz="1 0 0"/></joint>
</robot>
"""
ARMS = ('ur5', 'panda', 'xarm7', 'kinova')


def two_link_model():
    """Return the 2-link planar arm (l1 = l2 = 1 m): config/two_link.urdf, else inline."""
    if os.path.exists(TWO_LINK_URDF):
        return RobotModel.from_urdf_file(TWO_LINK_URDF, 'base_link', 'tool0')
    return RobotModel.from_urdf_string(INLINE_TWO_LINK, 'base_link', 'tool0')


def reachable_targets(backend, count, seed):
    """Return [(theta_true (m,), tip_in_base (4, 4))] for random configurations."""
    rng = np.random.default_rng(seed)
    model = backend.model
    result = []
    for _ in range(count):
        theta = model.random_configuration(rng)
        result.append((theta, backend.tip_poses(theta)[0]))
    return result


def assert_verified(backend, result, target, position_tolerance, orientation_tolerance):
    """Check a successful result independently: finite, within limits, FK on the target."""
    model = backend.model
    assert result.success, result.message
    assert result.reason == 'converged'
    assert np.all(np.isfinite(result.theta))
    assert model.within_limits(result.theta)
    pose = backend.tip_poses(result.theta)[0]
    assert np.linalg.norm(pose[:3, 3] - target[:3, 3]) <= position_tolerance
    if orientation_tolerance is not None:
        rotation = pose[:3, :3] @ target[:3, :3].T
        angle = np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1, 1))
        assert angle <= orientation_tolerance * 1.01 + 1e-12


def options_for(method, **changes):
    """Return generous options for a method (time is no concern in a test)."""
    base = {'method': method, 'timeout': 5.0, 'max_restarts': 200}
    if method == 'jacobian_transpose':
        base.update(max_iterations=20000, position_tolerance=1e-4, orientation_tolerance=1e-4)
    if method == 'damped_least_squares':
        base.update(max_iterations=5000)  # linear convergence near singular targets
    base.update(changes)
    return SolverOptions(**base)


@pytest.mark.parametrize('method', METHOD_NAMES)
def test_two_link_position_only(method):
    model = two_link_model()
    assert model.m == 2
    backend = PinocchioBackend(model)
    solver = Solver(backend, options_for(method, orientation_weight=0.0,
                                         position_tolerance=1e-6))
    for theta_true, target in reachable_targets(backend, 8, seed=1):
        x = np.cos(theta_true[0]) + np.cos(theta_true.sum())
        y = np.sin(theta_true[0]) + np.sin(theta_true.sum())
        np.testing.assert_allclose(target[:2, 3], (x, y), atol=1e-12)
        result = solver.solve(IKTarget('tool0', target))
        assert_verified(backend, result, target, 1e-6, None)
        assert result.orientation_error == 0.0


@pytest.mark.parametrize('robot', ARMS)
@pytest.mark.parametrize('method', [m for m in METHOD_NAMES if m != 'jacobian_transpose'])
def test_full_pose_from_mid_range_seed(robot, method):
    model = load_example_robot(robot)
    backend = PinocchioBackend(model)
    solver = Solver(backend, options_for(method))
    for _, target in reachable_targets(backend, 4, seed=ARMS.index(robot)):
        result = solver.solve(IKTarget(model.tip_frames[0], target))
        assert_verified(backend, result, target, 1e-6, 1e-6)
        assert result.position_error <= 1e-6 and result.orientation_error <= 1e-6


@pytest.mark.parametrize('robot', ARMS)
def test_jacobian_transpose_from_a_nearby_seed(robot):
    # Gradient descent converges linearly: it is tested from a seed 0.2 rad away per joint.
    model = load_example_robot(robot)
    backend = PinocchioBackend(model)
    solver = Solver(backend, options_for('jacobian_transpose'))
    rng = np.random.default_rng(7)
    for theta_true, target in reachable_targets(backend, 3, seed=11):
        seed = model.clamp(theta_true + rng.uniform(-0.2, 0.2, model.m))
        result = solver.solve(IKTarget(model.tip_frames[0], target), seed=seed)
        assert_verified(backend, result, target, 1e-4, 1e-4)


def test_z1_default_method():
    model = load_example_robot('z1')
    backend = PinocchioBackend(model)
    solver = Solver(backend, SolverOptions(timeout=5.0, max_restarts=200))
    for _, target in reachable_targets(backend, 10, seed=5):
        assert_verified(backend, solver.solve(target), target, 1e-6, 1e-6)
