"""The regularised Newton method: analytic second-order term and descent of every step."""

from hypothesis import given, settings, strategies
from ik_service.solvers import IKTarget, SolverOptions
from ik_service.solvers.newton import Newton
from ik_service.solvers.problem import Problem
from ik_service.solvers.search import Search
from ik_service.solvers.second_order import (
    energy_hessian_term,
    left_jacobian_inverse,
    left_jacobian_inverse_derivative,
)
from ik_service.solvers.targets import as_targets
from ik_testing.numeric import central_difference
from ik_testing.robots import backend_of
import numpy as np
import pinocchio as pin
import pytest


def random_problem(robot, rng, weights=None):
    """Return (problem, theta) for targets at random configurations, theta elsewhere."""
    backend = backend_of(robot)
    model = backend.model
    poses = backend.tip_poses(model.random_configuration(rng))
    targets = as_targets(model, [IKTarget(frame, poses[i], weights=weights)
                                 for i, frame in enumerate(model.tip_frames)])
    return Problem(backend, targets, 1.0), model.random_configuration(rng)


def gradient(problem, theta):
    """Return grad E (m,) = J_e^T W raw, from the problem's unweighted evaluation."""
    raw, e, jacobian = problem.evaluate(theta)
    return jacobian.T @ e


@pytest.mark.parametrize('angle', [0.0, 1e-7, 1e-3, 0.05, 0.0999, 0.1001, 1.0, 2.5, 3.0])
def test_left_jacobian_inverse_and_its_derivative(angle):
    rng = np.random.default_rng(int(angle * 1000))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    vector = angle * axis
    rotation = pin.exp3(vector)
    # pin.Jlog3 goes through the matrix (its log loses ~1e-11 near the identity)
    np.testing.assert_allclose(left_jacobian_inverse(vector), pin.Jlog3(rotation).T,
                               atol=1e-9)
    h = 1e-6
    numeric = central_difference(left_jacobian_inverse, vector, h)
    np.testing.assert_allclose(left_jacobian_inverse_derivative(vector), numeric, atol=1e-8)


@pytest.mark.parametrize('robot', ['panda', 'kinova', 'ur5', 'allegro'])
def test_hessian_matches_central_differences_of_the_gradient(robot):
    rng = np.random.default_rng(2)
    weights = [1.0, 2.0, 0.5, 0.3, 1.5, 0.7]
    for _ in range(5):
        problem, theta = random_problem(robot, rng, weights)
        raw, e, jacobian = problem.evaluate(theta)
        u = problem.weights.reshape(-1) * raw
        hessian = jacobian.T @ jacobian + energy_hessian_term(problem, theta, u)
        numeric = central_difference(lambda t: gradient(problem, t), theta, 1e-6)
        scale = 1.0 + np.abs(hessian).max()
        np.testing.assert_allclose(hessian, numeric, atol=2e-7 * scale)
        # the finite-difference error falls like h^2
        errors = [np.abs(central_difference(lambda t: gradient(problem, t), theta, h)
                         - hessian).max() for h in (1e-2, 5e-3, 2.5e-3)]
        slope = np.polyfit(np.log([1e-2, 5e-3, 2.5e-3]), np.log(errors), 1)[0]
        assert 1.7 < slope < 2.3


@settings(max_examples=60, deadline=None)
@given(seed=strategies.integers(0, 2 ** 32 - 1),
       robot=strategies.sampled_from(['panda', 'ur5', 'kinova', 'xarm7']),
       damping=strategies.sampled_from([0.0, 1e-6, 1e-2, 1.0]))
def test_every_newton_step_descends(seed, robot, damping):
    rng = np.random.default_rng(seed)
    problem, theta = random_problem(robot, rng)
    options = SolverOptions(method='newton', damping=damping)
    newton = Newton(problem, options)
    search = Search(problem, options, newton)
    search.start(problem.model.clamp(theta))
    state = search.evaluate(problem.model.clamp(theta))
    newton.reset(state)
    step, shifted = newton.direction(state)
    hessian, grad = newton.hessian(state)
    assert step is not None and np.all(np.isfinite(step))
    assert grad @ step < 0
    # H + r I, with r >= 0 the shift that made the step descend, is positive definite
    shift = shifted[0, 0] - hessian[0, 0]
    np.testing.assert_allclose(shifted - hessian, shift * np.eye(problem.m), atol=1e-9)
    assert shift >= 0 and np.linalg.eigvalsh(shifted).min() > 0
    # a short move along the step lowers the energy
    raw, e, _ = problem.evaluate(state.theta + 1e-4 * step / max(1.0, np.abs(step).max()))
    assert 0.5 * e @ e < state.energy
