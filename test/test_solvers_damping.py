"""
What `damping` means for each method, as the option table and the docs state it.

Each test takes the first step of a method's reference step (the compiled step is held to
it by test_solvers_compiled.py) at a configuration away from the joint limits and checks it
against the formula of the method's row.
"""

import os

from ik_service.core.errors import InvalidInputError
from ik_service.solvers import IKTarget, Solver, SolverOptions
from ik_service.solvers.options import BY_NAME
from ik_service.solvers.registry import method_class, STEP_METHODS
from ik_service.solvers.second_order import energy_hessian_term
from ik_testing.robots import backend_of
import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def first_step(method, damping, compiled=False):
    """Return (step d (m,), state, search) of the first proposal of `method` on the UR5."""
    backend = backend_of('ur5')
    model = backend.model
    theta = model.mid_configuration() + 0.3
    target = IKTarget(model.tip_frames[0], backend.tip_poses(theta + 0.05)[0])
    options = SolverOptions(method=method, damping=damping, compiled=compiled)
    search = Solver(backend, options).search_for(target)
    search.start(theta.copy())
    state = search.evaluate(search.seed)
    search.step.reset(state)
    trial = search.step.propose(state)
    return trial - state.theta, state, search


@pytest.mark.parametrize('method', STEP_METHODS)
def test_the_option_table_and_the_docs_state_damping_for_every_method(method):
    assert method in BY_NAME['damping'].description
    with open(os.path.join(REPO, 'docs', 'solvers.md'), encoding='utf-8') as stream:
        docs = stream.read()
    assert f'| `{method}` |' in docs


@pytest.mark.parametrize('damping', [1e-3, 1e-1, 10.0])
def test_damped_least_squares_damping_is_its_fixed_lambda(damping):
    step, state, _ = first_step('damped_least_squares', damping)
    normal = state.J.T @ state.J + damping ** 2 * np.eye(len(step))
    np.testing.assert_allclose(step, -np.linalg.solve(normal, state.J.T @ state.e),
                               rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize('damping', [1e-3, 1e-1, 10.0])
def test_levenberg_marquardt_damping_is_lambda_over_the_scale_of_its_matrix(damping):
    step, state, _ = first_step('levenberg_marquardt', damping)
    normal = state.J.T @ state.J
    shift = damping * (1.0 + normal.diagonal().max())
    expected = -np.linalg.solve(normal + shift * np.eye(len(step)), state.J.T @ state.e)
    np.testing.assert_allclose(step, expected, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize('damping', [1e-2, 1.0, 10.0])
def test_newton_damping_is_the_initial_shift_of_its_hessian(damping):
    step, state, search = first_step('newton', damping)
    problem = search.problem
    u = problem.weights.reshape(-1) * state.raw
    hessian = state.J.T @ state.J + energy_hessian_term(problem, state.theta, u)
    gradient = state.J.T @ state.e
    expected = -np.linalg.solve(hessian + damping * np.eye(len(step)), gradient)
    assert float(gradient @ expected) < 0.0  # the first shift already descends here
    np.testing.assert_allclose(step, expected, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize('damping', [0.0, 1.0, 100.0])
def test_jacobian_transpose_damping_bounds_its_first_step_length(damping):
    step, state, _ = first_step('jacobian_transpose', damping)
    gradient = state.J.T @ state.e
    moved = state.J @ gradient
    alpha = (gradient @ gradient) / (moved @ moved + damping * (gradient @ gradient))
    np.testing.assert_allclose(step, -alpha * gradient, rtol=1e-12, atol=1e-15)
    if damping > 0:
        assert np.linalg.norm(step) <= np.linalg.norm(gradient) / damping


@pytest.mark.parametrize('compiled', [False, True])
def test_gauss_newton_does_not_use_damping(compiled):
    backend = backend_of('panda')
    model = backend.model
    rng = np.random.default_rng(5)
    for _ in range(5):
        target = IKTarget(model.tip_frames[0],
                          backend.tip_poses(model.random_configuration(rng))[0])
        answers = [Solver(backend, SolverOptions(method='gauss_newton', damping=damping,
                                                 compiled=compiled, max_restarts=3,
                                                 timeout=60.0)).solve(target)
                   for damping in (0.0, 0.5, 1e3)]
        for answer in answers[1:]:
            assert answer.iterations == answers[0].iterations
            np.testing.assert_array_equal(answer.theta, answers[0].theta)


def test_the_compiled_search_takes_the_options_damping():
    backend = backend_of('panda')
    model = backend.model
    target = IKTarget(model.tip_frames[0],
                      backend.tip_poses(model.random_configuration(np.random.default_rng(6)))[0])
    solutions = {}
    for damping in (1e-3, 0.3):
        solver = Solver(backend, SolverOptions(method='damped_least_squares', damping=damping))
        assert solver.search_for(target).spec.damping == damping
        solutions[damping] = solver.solve(target)
    assert solutions[1e-3].iterations != solutions[0.3].iterations


@pytest.mark.parametrize('compiled', [False, True])
@pytest.mark.parametrize('method', STEP_METHODS)
def test_minus_one_is_the_methods_own_default(method, compiled):
    """The option's default -1 runs each method at its step's `default_damping`."""
    assert SolverOptions().damping == -1.0
    default = method_class(method).default_damping
    assert default >= 0.0
    backend = backend_of('panda')
    model = backend.model
    target = IKTarget(model.tip_frames[0],
                      backend.tip_poses(model.random_configuration(np.random.default_rng(7)))[0])
    answers = [Solver(backend, SolverOptions(method=method, damping=damping, compiled=compiled,
                                             max_restarts=2, timeout=60.0)).solve(target)
               for damping in (-1.0, default)]
    assert answers[0].iterations == answers[1].iterations
    np.testing.assert_array_equal(answers[0].theta, answers[1].theta)
    if compiled:
        search = Solver(backend, SolverOptions(method=method)).search_for(target)
        assert search.spec.damping == default


@pytest.mark.parametrize('value', [-0.5, -2.0, -1e-12])
def test_only_minus_one_is_valid_below_zero(value):
    with pytest.raises(InvalidInputError, match=r'in \[0, 1e\+06\], or -1'):
        SolverOptions(damping=value)
