"""
gauss_newton's step: the pseudo-inverse step inside its trust region, the dogleg outside.

The reference step (ik_service/solvers/gauss_newton.py) is checked against the formulas of
its docstring; the compiled step is held to it by test_solvers_compiled.py.
"""

from ik_service.solvers import IKTarget, Solver, SolverOptions
from ik_service.solvers.gauss_newton import GaussNewton
from ik_testing.robots import backend_of
import numpy as np
import pytest


def first_proposal(offset):
    """Return (step (m,), state) of gauss_newton's first trial on the UR5."""
    backend = backend_of('ur5')
    model = backend.model
    theta = model.mid_configuration() + 0.3
    target = IKTarget(model.tip_frames[0], backend.tip_poses(theta + offset)[0])
    search = Solver(backend, SolverOptions(method='gauss_newton', compiled=False)).search_for(
        target)
    search.start(theta.copy())
    state = search.evaluate(search.seed)
    search.step.reset(state)
    return search.step.propose(state) - state.theta, state


def test_a_step_inside_the_radius_is_the_pseudo_inverse_step():
    step, state = first_proposal(0.01)
    expected = -np.linalg.pinv(state.J) @ state.e
    assert np.linalg.norm(expected) < GaussNewton.radius_initial
    np.testing.assert_allclose(step, expected, rtol=1e-8, atol=1e-13)


@pytest.mark.parametrize('radius', [0.05, 0.2])
def test_a_step_outside_the_radius_ends_on_it_along_the_dogleg(radius, monkeypatch):
    monkeypatch.setattr(GaussNewton, 'radius_initial', radius)
    step, state = first_proposal(0.3)
    gradient = state.J.T @ state.e
    newton = -np.linalg.pinv(state.J) @ state.e
    moved = state.J @ gradient
    cauchy = -(gradient @ gradient) / (moved @ moved) * gradient
    assert np.linalg.norm(newton) > radius
    np.testing.assert_allclose(np.linalg.norm(step), radius, rtol=1e-12)
    if np.linalg.norm(cauchy) >= radius:  # along the gradient
        np.testing.assert_allclose(step, cauchy * radius / np.linalg.norm(cauchy), rtol=1e-10)
    else:  # on the segment from the Cauchy step to the Gauss-Newton step
        tau = (step - cauchy) @ (newton - cauchy) / ((newton - cauchy) @ (newton - cauchy))
        assert 0.0 <= tau <= 1.0
        np.testing.assert_allclose(step, cauchy + tau * (newton - cauchy), rtol=1e-9,
                                   atol=1e-12)
    assert gradient @ step < 0.0  # a descent direction either way


def test_near_a_singular_target_it_solves_from_the_seed():
    """
    Panda's hardest benchmark target (sigma_min 8e-4 at the solution) from the mid seed.

    The dogleg solves it from the seed (51 trials here); a few restarts are allowed so that
    no rounding of another CPU decides the test. Backtracking along -J^+ e needed 1,114.
    """
    backend = backend_of('panda')
    model = backend.model
    thetas = np.random.default_rng(0).uniform(model.lower, model.upper, size=(1000, model.m))
    theta = thetas[958]
    singular_values = np.linalg.svd(backend.tip_jacobians(theta)[0], compute_uv=False)
    assert singular_values.min() < 1e-3
    target = IKTarget(model.tip_frames[0], backend.tip_poses(theta)[0])
    options = SolverOptions(method='gauss_newton', position_tolerance=1e-5,
                            orientation_tolerance=1e-5, max_restarts=5, timeout=10.0)
    result = Solver(backend, options).solve(target, model.mid_configuration())
    assert result.success
