"""The compiled three_parallel path against its Python reference: the same solutions."""

from ik_service.analytic import closed_form_for
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import load_example_robot
import numpy as np
import pytest

POSES = 200


@pytest.fixture(scope='module', params=['ur5', 'ur10', 'z1'])
def pair(request):
    """Return (compiled, Python) closed forms of one arm and its backend."""
    model = load_example_robot(request.param)
    compiled, python = closed_form_for(model), closed_form_for(model, compiled=False)
    return compiled, python, PinocchioBackend(model)


def assert_same(compiled, python):
    """Assert two tuples of Solution are the same solutions, in the same order."""
    assert len(compiled) == len(python)
    for a, b in zip(compiled, python):
        assert a.branch == b.branch and a.singular == b.singular
        assert np.abs(a.theta - b.theta).max() < 1e-12


def test_the_compiled_path_is_used_on_three_parallel_arms(pair):
    compiled, python, _ = pair
    assert compiled._compiled is not None and python._compiled is None


def test_every_solution_is_the_same(pair):
    compiled, python, backend = pair
    rng = np.random.default_rng(11)
    model = compiled.model
    for _ in range(POSES):
        theta = model.random_configuration(rng)
        target = backend.tip_poses(theta)[0]
        assert_same(compiled.solve_all(target, limits=False),
                    python.solve_all(target, limits=False))
        seed = model.random_configuration(rng)
        assert_same(compiled.solve_all(target, seed=seed), python.solve_all(target, seed=seed))
        a, b = compiled.closest(target, seed), python.closest(target, seed)
        assert (a is None) == (b is None)
        if a is not None:
            assert_same((a,), (b,))


def test_the_equivalents_are_the_reference_s_to_the_bit(pair):
    compiled, python, _ = pair
    rng = np.random.default_rng(5)
    model = compiled.model
    found = 0
    for index in range(100):
        thetas = rng.uniform(-np.pi, np.pi, (8, 6))
        thetas[index % 8] = (0.0, np.pi, -np.pi, 0.0, np.pi, 0.5)  # limits met exactly
        for seed in (None, model.random_configuration(rng).tolist()):
            rows, origin = compiled._equivalents(thetas, seed)
            expected_rows, expected_origin = python._equivalents(thetas, seed)
            assert np.array_equal(rows, expected_rows) and np.array_equal(origin, expected_origin)
            assert np.all((rows >= model.lower) & (rows <= model.upper))
            found += len(rows)
    assert found > 50


@pytest.mark.parametrize('theta', [[0.3, -1.0, 1.2, 0.4, 0.0, 0.5],     # wrist aligned
                                   [0.3, -1.0, 0.0, 0.4, 0.9, 0.5]])    # arm stretched
def test_singular_poses_are_the_same(theta):
    model = load_example_robot('ur5')
    compiled, python = closed_form_for(model), closed_form_for(model, compiled=False)
    target = PinocchioBackend(model).tip_poses(np.array(theta))[0]
    assert_same(compiled.solve_all(target, seed=theta), python.solve_all(target, seed=theta))
    assert_same(compiled.solve_all(target, limits=False), python.solve_all(target, limits=False))
    assert_same((compiled.closest(target, theta),), (python.closest(target, theta),))
