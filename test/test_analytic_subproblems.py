"""The geometric subproblems, each against the rotation it inverts, on seeded random draws."""

import math

from ik_service.analytic import subproblems as sp
import numpy as np
import pytest

DRAWS = 200


def unit(rng):
    """Return a random unit vector as a tuple."""
    v = rng.normal(size=3)
    return tuple(v / np.linalg.norm(v))


def point(rng):
    """Return a random point as a tuple."""
    return tuple(rng.normal(size=3))


def same_angle(a, b):
    """Return whether two angles are equal modulo 2 pi (to 1e-9)."""
    return abs(sp.wrap(a - b)) < 1e-9


@pytest.fixture
def rng():
    """Return a seeded generator: every draw is reproducible."""
    return np.random.default_rng(15)


def test_rotate_is_rodrigues_rotation(rng):
    for _ in range(DRAWS):
        k, p, theta = unit(rng), point(rng), rng.uniform(-4, 4)
        skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        matrix = np.eye(3) + math.sin(theta) * skew + (1 - math.cos(theta)) * skew @ skew
        assert np.allclose(sp.rotate(k, theta, p), matrix @ p, atol=1e-14)


def test_rotation_onto_finds_the_angle_that_rotated_the_point(rng):
    for _ in range(DRAWS):
        k, p, theta = unit(rng), point(rng), rng.uniform(-math.pi, math.pi)
        assert same_angle(sp.rotation_onto(k, p, sp.rotate(k, theta, p)), theta)


def test_rotation_onto_a_point_on_the_axis_leaves_the_angle_free():
    k = (0.0, 0.0, 1.0)
    assert sp.rotation_onto(k, (0.0, 0.0, 2.0), (0.0, 0.0, 2.0)) is None
    assert sp.rotation_onto(k, (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)) is None


def test_rotation_to_height_finds_both_angles(rng):
    for _ in range(DRAWS):
        k, h, p, theta = unit(rng), point(rng), point(rng), rng.uniform(-math.pi, math.pi)
        height = float(np.dot(h, sp.rotate(k, theta, p)))
        roots = sp.rotation_to_height(k, h, p, height)
        assert any(same_angle(angle, theta) for angle, _ in roots)
        assert [sign for _, sign in roots] == [1, -1]
        for angle, _ in roots:
            assert float(np.dot(h, sp.rotate(k, angle, p))) == pytest.approx(height, abs=1e-12)


def test_rotation_to_height_out_of_reach_has_no_solution():
    k, h, p = (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)
    assert sp.rotation_to_height(k, h, p, 1.5) == ()


def test_rotation_to_height_at_the_extreme_is_one_double_root():
    k, h, p = (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)
    (angle, sign), = sp.rotation_to_height(k, h, p, 1.0 + 1e-12)
    assert same_angle(angle, 0.0) and sign == 0


def test_rotation_to_height_independent_of_the_angle_is_none():
    assert sp.rotation_to_height((0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (1.0, 2.0, 3.0), 3.0) is None


def test_rotation_to_distance_finds_both_angles(rng):
    for _ in range(DRAWS):
        k, p, q, theta = unit(rng), point(rng), point(rng), rng.uniform(-math.pi, math.pi)
        distance = sp.norm(np.subtract(sp.rotate(k, theta, p), q))
        roots = sp.rotation_to_distance(k, p, q, distance)
        assert any(same_angle(angle, theta) for angle, _ in roots)
        for angle, _ in roots:
            reached = sp.norm(np.subtract(sp.rotate(k, angle, p), q))
            assert reached == pytest.approx(distance, abs=1e-11)


def test_rotation_to_distance_beyond_reach_has_no_solution():
    k, p, q = (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (3.0, 0.0, 0.0)
    assert sp.rotation_to_distance(k, p, q, 5.0) == ()


def test_rotation_about_two_axes_finds_both_solutions(rng):
    for _ in range(DRAWS):
        k1, k2, p = unit(rng), unit(rng), point(rng)
        theta1, theta2 = rng.uniform(-math.pi, math.pi, size=2)
        q = sp.rotate(k1, theta1, sp.rotate(k2, theta2, p))
        solutions = sp.rotation_about_two_axes(k1, k2, p, q)
        assert any(same_angle(a, theta1) and same_angle(b, theta2) for a, b, _ in solutions)
        for a, b, _ in solutions:
            assert np.allclose(sp.rotate(k1, a, sp.rotate(k2, b, p)), q, atol=1e-10)


def test_rotation_about_two_axes_with_the_target_on_the_first_axis_takes_the_free_angle():
    k1, k2 = (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)
    p, q = (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
    for theta1, theta2, _ in sp.rotation_about_two_axes(k1, k2, p, q, free=0.7):
        assert theta1 == 0.7
        assert np.allclose(sp.rotate(k1, theta1, sp.rotate(k2, theta2, p)), q, atol=1e-12)


def test_rotation_about_two_axes_unreachable_has_no_solution():
    k1, k2 = (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)
    # p on the second axis stays in the xy plane under the first: no z component
    assert sp.rotation_about_two_axes(k1, k2, (1.0, 0.0, 0.0), (0.0, 0.6, 0.8)) == ()
    assert sp.rotation_about_two_axes(k1, k2, (0.0, 0.0, 1.0), (0.6, 0.0, 0.8)) != ()


def test_wrap_lands_in_the_half_open_interval():
    assert sp.wrap(math.pi) == math.pi
    assert sp.wrap(-math.pi) == math.pi
    assert sp.wrap(3 * math.pi + 0.25) == pytest.approx(-math.pi + 0.25)
    assert sp.wrap(-0.5) == -0.5
