"""Path step counts and geometry: counts never turn on a float's last bit; lines stay lines."""

import math

from ik_service.core.errors import InvalidInputError
from ik_service.core.model import RobotModel
from ik_service.solvers import SolverOptions
from ik_service.solvers.path import plan_segments, solve_path, step_count
from ik_service.solvers.timing import (
    _gridpoints,
    DEFAULT_ACCELERATION,
    DEFAULT_VELOCITY,
    joint_limits,
    JointLimits,
    MIN_STEP,
    read_joint_limits,
    time_path,
)
from ik_testing.controllers import assert_within_limits, optimal_duration
from ik_testing.robots import backend_of, two_link_xml
import numpy as np
import pinocchio as pin
import pytest

PATIENT = SolverOptions(timeout=5.0)
PANDA_START = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


@pytest.mark.parametrize('max_step', [0.01, 0.001, 0.05, 0.1, 1e-4, 0.3, 1.0 / 3.0])
@pytest.mark.parametrize('k', [1, 2, 3, 7, 10, 29, 30, 31, 100, 333, 1000, 99999])
def test_a_length_of_k_steps_give_or_take_an_ulp_is_k_steps(max_step, k):
    length = k * max_step
    for extent in (length, math.nextafter(length, 0.0), math.nextafter(length, math.inf),
                   math.nextafter(math.nextafter(length, math.inf), math.inf)):
        assert step_count(extent, max_step) == k
    assert step_count(length + 0.5 * max_step, max_step) == k + 1
    assert step_count(length - 0.5 * max_step, max_step) == k


def test_a_length_of_no_steps_is_none_and_a_sliver_is_one():
    assert step_count(0.0, 0.01) == 0
    assert step_count(1e-14, 0.01) == 0
    assert step_count(1e-6, 0.01) == 1
    assert step_count(0.3, math.inf) == 0


def test_the_tests_lines_are_their_nominal_counts_wherever_they_start():
    """A 0.3 m line at 0.01 m is 30 steps from any start, though its length's last bit varies."""
    rng = np.random.default_rng(11)
    for _ in range(2000):
        start = np.eye(4)
        start[:3, 3] = rng.uniform(-1.0, 1.0, 3)
        end = start.copy()
        end[:3, 3] += [0.0, 0.3, 0.0]
        (segment,) = plan_segments(start, [end], 0.01, 0.05)
        assert segment.steps == 30
        (segment,) = plan_segments(start, [end], 0.001, 0.05)
        assert segment.steps == 300


def test_the_max_points_refusal_counts_from_the_lengths_before_any_pose_is_built():
    backend = backend_of('panda')
    start = backend.tip_poses(PANDA_START)[0]
    end = start.copy()
    end[:3, 3] += [0.0, 0.3, 0.0]
    with pytest.raises(InvalidInputError, match='the path is 300000000 points .* at most 100000'):
        solve_path(backend, [end], PANDA_START, PATIENT, max_step=1e-9, max_points=100000)
    with pytest.raises(InvalidInputError, match='more steps than can be counted'):
        solve_path(backend, [end], PANDA_START, PATIENT, max_step=1e-310, max_points=100000)


def test_a_line_with_a_quarter_turn_keeps_the_origin_on_the_line_and_slerps():
    backend = backend_of('panda')
    start = backend.tip_poses(PANDA_START)[0]
    turn = pin.exp3(np.array([0.0, 0.0, math.pi / 2]))
    end = start.copy()
    end[:3, :3] = turn @ start[:3, :3]  # a quarter turn about the base's z
    end[:3, 3] += [0.0, 0.3, 0.0]
    (segment,) = plan_segments(start, [end], 0.01, 0.05)
    assert segment.steps == step_count(math.pi / 2, 0.05) == 32
    path = solve_path(backend, [end], PANDA_START, PATIENT, max_step=0.01,
                      max_rotation_step=0.05)
    assert path.reason == 'success' and path.points == 32 and path.fraction == 1.0
    direction = (end[:3, 3] - start[:3, 3]) / 0.3
    for number, theta in enumerate(path.theta[1:], start=1):
        tip = backend.tip_poses(theta)[0]
        offset = tip[:3, 3] - start[:3, 3]
        along = offset @ direction
        assert np.linalg.norm(offset - along * direction) <= 1e-6  # on the line
        assert along == pytest.approx(0.3 * number / 32, abs=1e-6)  # evenly along it
        slerp = pin.exp3(np.array([0.0, 0.0, math.pi / 2 * number / 32])) @ start[:3, :3]
        assert np.linalg.norm(pin.log3(slerp.T @ tip[:3, :3])) <= 1e-6


def test_a_waypoint_where_the_tip_already_is_adds_no_point():
    backend = backend_of('panda')
    start = backend.tip_poses(PANDA_START)[0]
    end = start.copy()
    end[:3, 3] += [0.0, 0.05, 0.0]
    path = solve_path(backend, [start, end, end], PANDA_START, PATIENT, max_step=0.01)
    assert path.reason == 'success' and path.points == 5 and len(path.theta) == 6
    assert np.all(np.diff(path.times) > 0.0)
    still = solve_path(backend, [start], PANDA_START, PATIENT)
    assert still.reason == 'success' and still.points == 0 and still.fraction == 1.0
    assert len(still.theta) == 1


def test_the_fraction_is_the_achieved_share_of_the_length():
    """The 2-link arm (reach 2 m) on a line from (1.5, 0) to (2.5, 0) gets half of it."""
    backend = backend_of('two_link')
    options = SolverOptions(orientation_weight=0.0, timeout=0.2)
    seed = np.array([0.3, 1.0])
    begin, finish = np.eye(4), np.eye(4)
    begin[:3, 3], finish[:3, 3] = [1.5, 0.0, 0.0], [2.5, 0.0, 0.0]
    path = solve_path(backend, [begin, finish], seed, options, max_step=0.01)
    assert path.reason in ('unreachable', 'timed_out') and path.failed_waypoint == 1
    tip = backend.tip_poses(path.theta[-1])[0][:3, 3]
    start = backend.tip_poses(seed)[0][:3, 3]
    first = np.linalg.norm(begin[:3, 3] - start)
    achieved = first + np.linalg.norm(tip - begin[:3, 3])
    assert path.fraction == pytest.approx(achieved / (first + 1.0), abs=1e-6)
    assert tip[0] == pytest.approx(2.0, abs=1e-6)


def panda_path(offset, max_step=0.01, **arguments):
    """Return the PathResult of a Panda line from PANDA_START by offset (3,) [m]."""
    backend = backend_of('panda')
    end = backend.tip_poses(PANDA_START)[0]
    end[:3, 3] += offset
    return backend, solve_path(backend, [end], PANDA_START, PATIENT, max_step=max_step,
                               **arguments)


@pytest.mark.parametrize('velocity_scaling, acceleration_scaling', [(1.0, 1.0), (0.3, 0.5)])
def test_a_timed_path_keeps_every_point_within_the_scaled_limits(
        velocity_scaling, acceleration_scaling):
    backend, path = panda_path([0.0, 0.25, 0.1], velocity_scaling=velocity_scaling,
                               acceleration_scaling=acceleration_scaling)
    limits = joint_limits(backend.model).scaled(velocity_scaling, acceleration_scaling)
    assert path.reason == 'success' and len(path.times) == len(path.theta)
    steps = np.diff(path.times)
    assert np.all(steps > 0.0) and path.times[0] == 0.0
    assert path.velocities.shape == path.accelerations.shape == path.theta.shape
    assert np.all(np.abs(path.velocities) <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(path.accelerations) <= limits.acceleration * (1 + 1e-6))
    # and by finite differences of the points themselves
    assert np.all(np.abs(np.diff(path.theta, axis=0)) / steps[:, None]
                  <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(np.diff(path.velocities, axis=0)) / steps[:, None]
                  <= limits.acceleration * (1 + 1e-3))
    assert not np.any(path.velocities[[0, -1]])


def test_a_timed_path_is_within_a_tenth_of_the_time_optimal_duration():
    backend, path = panda_path([0.0, 0.25, 0.1], max_step=0.05)
    # the optimum of the same joint path, timed on a grid 16 times finer
    optimum = optimal_duration(path.theta, joint_limits(backend.model))
    assert optimum <= path.times[-1] <= 1.1 * optimum


def test_a_long_path_with_corners_is_timed_on_fewer_gridpoints_within_its_limits():
    """A square of 600 points 1 mm apart: every limit kept, within 1.1x of the optimum."""
    backend = backend_of('panda')
    start = backend.tip_poses(PANDA_START)[0]
    corners = []
    for offset in ((0.0, 0.15, 0.0), (0.0, 0.15, 0.15), (0.0, 0.0, 0.15), (0.0, 0.0, 0.0)):
        corner = start.copy()
        corner[:3, 3] += offset
        corners.append(corner)
    path = solve_path(backend, corners, PANDA_START, PATIENT, max_step=0.001,
                      jump_threshold=0.2)
    assert path.reason == 'success' and path.points == 600
    limits = joint_limits(backend.model)
    assert len(_gridpoints(*_spline_terms(path.theta), limits.velocity,
                           limits.acceleration)[0]) < 300
    assert_within_limits(path.times, path.theta, path.velocities, path.accelerations, limits)
    optimum = optimal_duration(path.theta, limits, refinement=4)
    assert optimum * (1 - 1e-3) <= path.times[-1] <= 1.1 * optimum


def _spline_terms(theta):
    """Return (arc (p,), q' (p, m), q'' (p, m)) of the cubic spline time_path times."""
    from ik_service.solvers.timing import _toppra

    arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(theta, axis=0), axis=1))))
    spline = _toppra()[0].SplineInterpolator(arc, theta)
    return arc, spline(arc, 1), spline(arc, 2)


def test_joints_without_limits_get_moveits_defaults_and_a_yaml_overrides_them():
    backend = backend_of('panda')
    model = backend.model
    limits = joint_limits(model)
    np.testing.assert_array_equal(limits.velocity, model.pinocchio_model.velocityLimit)
    assert np.all(limits.acceleration == DEFAULT_ACCELERATION)
    text = ('joint_limits:\n  panda_joint1: {has_velocity_limits: true, max_velocity: 0.5,'
            ' has_acceleration_limits: true, max_acceleration: 3.75}\n'
            '  panda_joint2: {has_acceleration_limits: false, max_acceleration: 99.0}\n'
            '  not_a_joint: {max_velocity: 1.0}\n')
    tuned = joint_limits(model, acceleration=2.0, overrides=read_joint_limits(text))
    assert tuned.velocity[0] == 0.5 and tuned.acceleration[0] == 3.75
    assert tuned.acceleration[1] == 2.0 and tuned.velocity[1] == limits.velocity[1]
    with pytest.raises(InvalidInputError, match="'panda_joint1' max_velocity must be"):
        read_joint_limits('joint_limits: {panda_joint1: {max_velocity: -1}}')
    with pytest.raises(InvalidInputError, match='expected a mapping'):
        read_joint_limits('- 1')
    # a URDF velocity of 0 is no limit (pinocchio reads it so)
    xml = two_link_xml().replace('velocity="2.0"', 'velocity="0"', 1)
    unlimited = joint_limits(RobotModel.from_urdf_string(xml))
    assert unlimited.velocity.tolist() == [DEFAULT_VELOCITY, 2.0]


def test_a_joint_without_a_velocity_limit_never_gets_time_zero():
    theta = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.2]])
    limits = JointLimits(np.array([DEFAULT_VELOCITY, DEFAULT_VELOCITY]),
                         np.array([DEFAULT_ACCELERATION, DEFAULT_ACCELERATION]))
    timing = time_path(theta, limits)
    assert np.all(np.diff(timing.times) > 0.0)
    assert timing.duration >= 2.0 * math.sqrt(1.0 / DEFAULT_ACCELERATION) * (1 - 1e-6)
    with pytest.raises(InvalidInputError, match='velocity limits must be 2 finite numbers'):
        time_path(theta, JointLimits(np.array([math.inf, 1.0]), limits.acceleration))


def test_points_that_repeat_are_a_nanosecond_apart_at_least():
    """A trajectory message counts nanoseconds: closer times would be equal there."""
    # the first point repeated (a path from the seed's own pose), twice more, one on the way
    # and the last: each was timed apart by 1e-12 rad and TOPP-RA stopped there
    line = [np.array([0.1, -0.2]) + np.array([0.02, 0.01]) * k for k in range(12)]
    limits = JointLimits(np.array([1.0, 2.0]), np.array([3.0, 3.0]))
    for theta in (np.array(line[:1] + line), np.array(line[:1] * 3 + line[1:4] + line[3:]
                                                      + line[-1:])):
        for path in (theta[:8], theta):  # timed on its midpoints too, and on its points
            assert_a_message_keeps_its_times_apart(time_path(path, limits).times)
    still = time_path(np.array(line[:1] * 3), limits)
    assert still.times.tolist() == [0.0, MIN_STEP, 2 * MIN_STEP]
    assert not np.any(still.velocities) and not np.any(still.accelerations)


def assert_a_message_keeps_its_times_apart(times):
    """Check that times (p,) [s] stay strictly increasing in whole nanoseconds."""
    assert np.all(np.diff(times) >= MIN_STEP * (1 - 1e-6))
    nanoseconds = [int(round(t * 1e9)) for t in times]
    assert all(b > a for a, b in zip(nanoseconds, nanoseconds[1:]))


def test_a_closed_form_angle_on_a_joint_limit_is_kept_whatever_the_ratio_rounds_to():
    """_in_limits lists every angle + 2 pi k within the limits, also one exactly on lower."""
    from ik_service.analytic.closed_form import ClosedForm, TWO_PI

    ik = ClosedForm(backend_of('ur5').model)
    rng = np.random.default_rng(21)
    for _ in range(3000):
        # limits of joint 0 set to [lower, lower + 4], an angle whose equivalent is lower
        angle = float(rng.uniform(-10.0, 10.0))
        lower = angle + TWO_PI * int(rng.choice([-2, -1, 1, 2]))
        ik._lower[0], ik._upper[0] = lower, lower + 4.0
        values = ik._in_limits(0, angle)
        assert values and values[0] == pytest.approx(lower, abs=1e-12)
        assert all(lower <= value <= lower + 4.0 for value in values)


@pytest.mark.parametrize('method', ['levenberg_marquardt', 'gauss_newton'])
def test_a_search_s_timeout_runs_from_its_own_start_unless_told(method):
    """A late start (a GIL wait before the search) is no reason to time out at 0 iterations."""
    import time

    from ik_service.solvers import IKTarget, Solver

    backend = backend_of('panda')
    frame = backend.model.tip_frames[0]
    target = backend.tip_poses(backend.model.mid_configuration())[0]  # far from the seed
    search = Solver(backend).search_for(IKTarget(frame, target),
                                        SolverOptions(method=method, timeout=0.05))
    stale = search.run(PANDA_START, time.perf_counter() - 1.0)
    assert stale.reason == 'timed_out' and not stale.success
    fresh = search.run(PANDA_START)
    assert fresh.success and fresh.iterations > 0
