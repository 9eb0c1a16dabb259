"""Method 'analytic': the nearest in-limit closed-form solution, or the numerical fallback."""

from ik_service.analytic import closed_form_for
from ik_service.solvers import IKTarget, METHOD_NAMES, Solver, SolverOptions
from ik_testing.robots import backend_of
import numpy as np
import pytest


def analytic_solver(robot, **options):
    """Return (backend, Solver with method 'analytic') of an example robot."""
    backend = backend_of(robot)
    return backend, Solver(backend, SolverOptions(method='analytic', **options))


def test_analytic_is_a_method_like_the_others():
    assert 'analytic' in METHOD_NAMES
    assert SolverOptions(method='analytic').method == 'analytic'


@pytest.mark.parametrize('robot', ['ur5', 'ur10', 'z1'])
def test_the_answer_is_the_in_limit_solution_nearest_the_seed(robot):
    backend, solver = analytic_solver(robot)
    model = backend.model
    closed_form = closed_form_for(model)
    rng = np.random.default_rng(11)
    for _ in range(40):
        theta = model.random_configuration(rng)
        target = backend.tip_poses(theta)[0]
        seed = model.clamp(theta + rng.uniform(-0.02, 0.02, model.m))
        result = solver.solve(IKTarget(model.tip_frames[0], target), seed)
        assert result.success and result.method == 'analytic', result.message
        assert result.iterations == 0 and result.restarts == 0 and result.note == ''
        assert result.position_error <= 1e-10 and result.orientation_error <= 1e-10
        np.testing.assert_allclose(result.theta, theta, rtol=0, atol=1e-8)
        every = closed_form.solve_all(target)
        nearest = min(np.linalg.norm(s.theta - seed) for s in every)
        assert np.linalg.norm(result.theta - seed) <= nearest + 1e-12


def test_a_chain_without_a_closed_form_is_solved_numerically_and_says_so():
    backend, solver = analytic_solver('panda')
    model = backend.model
    target = backend.tip_poses(model.random_configuration(np.random.default_rng(2)))[0]
    result = solver.solve(IKTarget(model.tip_frames[0], target))
    assert result.success and result.method == 'levenberg_marquardt'
    assert result.note.startswith('no closed form for this chain (')
    assert result.note.endswith('solved by levenberg_marquardt instead')
    assert result.note in result.message


def test_a_position_only_target_is_solved_numerically_and_says_so():
    backend, solver = analytic_solver('ur5', orientation_weight=0.0)
    model = backend.model
    target = backend.tip_poses(model.mid_configuration() + 0.3)[0]
    result = solver.solve(IKTarget(model.tip_frames[0], target))
    assert result.success and result.method == 'levenberg_marquardt'
    assert 'leaves axes free' in result.note


def test_an_unreachable_target_fails_with_the_numerical_best_effort():
    backend, solver = analytic_solver('ur5', timeout=0.2)
    model = backend.model
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    result = solver.solve(IKTarget(model.tip_frames[0], far))
    assert not result.success and result.reason in ('unreachable', 'timed_out')
    assert result.note == ('no closed-form solution within the limits: solved by '
                           'levenberg_marquardt instead')
    assert result.position_error > 1.0 and model.within_limits(result.theta)


def test_several_tips_are_solved_numerically_and_say_so():
    backend, solver = analytic_solver('talos_arms')
    model = backend.model
    poses = backend.tip_poses(model.mid_configuration())
    targets = [IKTarget(frame, poses[i]) for i, frame in enumerate(model.tip_frames)]
    result = solver.solve(targets)
    assert result.success and 'the closed form solves one tip, not 2' in result.note


def test_a_path_solved_in_closed_form_keeps_one_branch():
    """Each point's nearest solution to the previous one: the branch never flips."""
    from ik_service.solvers import solve_path

    backend = backend_of('ur5')
    model = backend.model
    closed_form = closed_form_for(model)
    seed = np.array([0.3, -1.2, 1.4, -1.7, -1.5, 0.4])
    start = backend.tip_poses(seed)[0]
    end = start.copy()
    end[:3, 3] += [0.0, 0.15, 0.1]
    path = solve_path(backend, [end], seed, SolverOptions(method='analytic', timeout=5.0),
                      jump_threshold=0.1)
    assert path.reason == 'success' and path.fraction == 1.0
    branches = set()
    for theta in path.theta:
        pose = backend.tip_poses(theta)[0]
        solutions = closed_form.solve_all(pose, limits=False)
        nearest = min(solutions, key=lambda s: np.abs(np.angle(np.exp(1j * (s.theta - theta))))
                      .max())
        branches.add(nearest.branch)
    assert len(branches) == 1
