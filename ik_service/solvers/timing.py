"""
Time-optimal timing of a joint path under velocity and acceleration limits: `time_path`.

The joint path through the points theta (p, m) is the cubic spline q(s) of its joint-space
arc length s [rad | m] (the points at their cumulative distances). TOPP-RA, from the
toppra library, finds the fastest path speed sd(s) >= 0 at gridpoints such that every
joint's velocity q'(s) sd and acceleration q'(s) sdd + q''(s) sd^2 stay within their
limits, at rest at both ends; the time of each point integrates ds / sd at constant sdd
between gridpoints. The gridpoints: on a path of at most SHORT points every point and the
midpoints between them; on a longer one every (p // GRIDPOINTS)-th point, and the points
around corners with the middles of their steps (TOPP-RA's cost is per gridpoint: 1000 of
them took 124 us per point of a 1000-point path); then every point is checked and the
timing slowed should one exceed a limit. Each point gets its time, velocity and
acceleration, so a controller can interpolate between points with a quintic. A point that
repeats the one before (a path from the seed's own pose) comes MIN_STEP after it.

The limits (`JointLimits`) are the URDF's velocity limits, MoveIt's defaults where a limit
is missing (DEFAULT_VELOCITY, DEFAULT_ACCELERATION: 1 rad/s and 1 rad/s^2, or m/s and
m/s^2; the URDF has no acceleration limits), and per joint a MoveIt `joint_limits.yaml`'s
`max_velocity` and `max_acceleration` where it has them (`joint_limits`). No joint is ever
timed as if it could move infinitely fast.

toppra is imported on the first call (it pulls in scipy and matplotlib, seconds of start-up
that a program which never times a path should not pay), or by `prepare`: the node's
planner thread calls it in its warm-up, so that no first path waits seconds for the import.
"""

import logging
import math
import typing

from ik_service.core.errors import InvalidInputError
import numpy as np
import yaml

_TOPPRA = []
_CONSTRAINTS = {}  # toppra's constraints by their limits
DEFAULT_VELOCITY = 1.0  # [rad/s | m/s] of a joint without a velocity limit
DEFAULT_ACCELERATION = 1.0  # [rad/s^2 | m/s^2] of a joint without an acceleration limit
SHORT = 8  # a path of at most this many points is timed on its midpoints too
GRIDPOINTS = 64  # a longer path is timed on every (p // GRIDPOINTS)-th point, and corners
BOUND_CHANGE = 0.02  # a corner: the speed the limits allow changes by 2 % over a step
MIN_STEP = 1e-9  # [s] the least time between two points (a message's resolution)
INSIDE = (0.5,)  # where inside a step of a short path or a corner gridpoints go too


class JointLimits(typing.NamedTuple):
    """The limits a path is timed with: velocity (m,) [rad/s | m/s], acceleration (m,)."""

    velocity: np.ndarray
    acceleration: np.ndarray

    def scaled(self, velocity_scaling, acceleration_scaling):
        """Return the limits times the scalings (each in (0, 1])."""
        return JointLimits(self.velocity * velocity_scaling,
                           self.acceleration * acceleration_scaling)


def read_joint_limits(text):
    """
    Return {joint: {'max_velocity': v, 'max_acceleration': a}} of a MoveIt joint_limits.yaml.

    Only the limits a joint has (has_velocity_limits / has_acceleration_limits true, or
    absent with the value given) are kept; each value is finite and > 0.
    Raises InvalidInputError naming the joint and key of a bad entry.
    """
    try:
        document = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise InvalidInputError(f'joint limits: not YAML: {exc}') from None
    entries = document.get('joint_limits', {}) if isinstance(document, dict) else None
    if not isinstance(entries, dict):
        raise InvalidInputError("joint limits: expected a mapping 'joint_limits: {joint: "
                                "{max_velocity: ..., max_acceleration: ...}}'")
    limits = {}
    for joint, entry in entries.items():
        if not isinstance(entry, dict):
            raise InvalidInputError(f"joint limits: '{joint}' must be a mapping")
        kept = {}
        for key, flag in (('max_velocity', 'has_velocity_limits'),
                          ('max_acceleration', 'has_acceleration_limits')):
            if key not in entry or entry.get(flag, True) is False:
                continue
            value = entry[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not (math.isfinite(value) and value > 0):
                raise InvalidInputError(f"joint limits: '{joint}' {key} must be a finite "
                                        f'number > 0, got {value!r}')
            kept[key] = float(value)
        limits[str(joint)] = kept
    return limits


def joint_limits(model, acceleration=DEFAULT_ACCELERATION, overrides=None):
    """
    Return the `JointLimits` of the model's joints.

    model: a RobotModel (velocity from its URDF, DEFAULT_VELOCITY where it has none);
    acceleration: [rad/s^2 | m/s^2] of every joint; overrides: None or
    `read_joint_limits`' mapping, whose values win per joint (names of other joints are
    ignored: a joint_limits.yaml covers the whole robot).
    """
    pin_model = model.pinocchio_model
    velocity = np.array([pin_model.velocityLimit[pin_model.joints[pin_model.getJointId(
        name)].idx_v] for name in model.joint_names], dtype=np.float64)
    velocity = np.where(np.isfinite(velocity) & (velocity > 0), velocity, DEFAULT_VELOCITY)
    accelerations = np.full(model.m, float(acceleration))
    for i, name in enumerate(model.joint_names):
        entry = (overrides or {}).get(name, {})
        velocity[i] = entry.get('max_velocity', velocity[i])
        accelerations[i] = entry.get('max_acceleration', accelerations[i])
    return JointLimits(velocity, accelerations)


class Timing(typing.NamedTuple):
    """
    The timing of a joint path.

    times: (p,) [s] time_from_start of each point, strictly increasing from 0 (by
    MIN_STEP at least);
    velocities: (p, m) [rad/s | m/s]; accelerations: (p, m) [rad/s^2 | m/s^2], the
    acceleration leaving each point (the last one's, arriving); duration: times[-1] [s].
    """

    times: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    duration: float


def _toppra():
    """Return (toppra, toppra.algorithm, toppra.constraint), imported once."""
    if not _TOPPRA:
        import toppra
        import toppra.algorithm
        import toppra.constraint
        logging.getLogger('toppra').setLevel(logging.ERROR)  # its info lines per path
        _TOPPRA.append((toppra, toppra.algorithm, toppra.constraint))
    return _TOPPRA[0]


def prepare():
    """Import toppra now (seconds, once per process), so that no path's timing waits on it."""
    _toppra()


def _limits(name, limits, m):
    """Return (m,) limits as floats; InvalidInputError unless finite and > 0."""
    limits = np.asarray(limits, dtype=np.float64).reshape(-1)
    if limits.shape != (m,) or not np.all(np.isfinite(limits) & (limits > 0.0)):
        raise InvalidInputError(f'{name} must be {m} finite numbers > 0, got {limits.tolist()}')
    return limits


def _constraints(velocity, acceleration):
    """Return toppra's velocity and acceleration constraints of (m,) limits, built once each."""
    key = (velocity.tobytes(), acceleration.tobytes())
    constraints = _CONSTRAINTS.get(key)
    if constraints is None:
        _, _, constraint = _toppra()
        if len(_CONSTRAINTS) >= 16:  # a few robots' limits and scalings
            _CONSTRAINTS.clear()
        # built once: their constructors format every limit into messages (10 ms a pair);
        # they keep no state of a path, so threads share them
        constraints = [constraint.JointVelocityConstraint(velocity),
                       constraint.JointAccelerationConstraint(acceleration)]
        _CONSTRAINTS[key] = constraints
    return constraints


def _gridpoints(arc, first, second, velocity, acceleration):
    """
    Return (indices of the points that are gridpoints, (p - 1,) the steps timed inside too).

    arc: (p,) the points' arc lengths; first, second: (p, m) q'(s) and q''(s) there;
    velocity, acceleration: (m,) the limits. A path of at most SHORT points: every point
    and every step. Longer: every (p // GRIDPOINTS)-th point, and both ends of and inside
    every step across which the speed the limits allow, min_j min(v_j / |q_j'|,
    sqrt(a_j / |q_j''|)), changes by more than BOUND_CHANGE (a corner, where the limits
    bind between the points).
    """
    p = len(arc)
    if p <= SHORT:
        return np.arange(p), np.ones(p - 1, dtype=bool)
    chosen = np.zeros(p, dtype=bool)
    chosen[::max(1, p // GRIDPOINTS)] = True
    chosen[-1] = True
    with np.errstate(divide='ignore', invalid='ignore'):
        bound = np.minimum(np.min(velocity / np.abs(first), axis=1),
                           np.min(np.sqrt(acceleration / np.abs(second)), axis=1))
        changes = np.abs(np.diff(np.log(bound))) > BOUND_CHANGE
    chosen[1:] |= changes
    chosen[:-1] |= changes
    return np.flatnonzero(chosen), changes


def _with_repeats(theta, repeats, limits):
    """
    Return the Timing of theta (p, m) whose points where repeats (p - 1,) repeat the one before.

    The path without them is timed; a repeated point comes MIN_STEP after the one it
    repeats, with its velocity and acceleration (those after it are MIN_STEP later too).
    """
    moved = np.concatenate(([True], ~repeats))
    timing = time_path(theta[moved], limits)
    kept = np.cumsum(moved) - 1  # each point's point in the path timed
    times = timing.times[kept] + MIN_STEP * np.cumsum(~moved)
    return Timing(times, timing.velocities[kept], timing.accelerations[kept],
                  float(times[-1]))


def time_path(theta, limits):
    """
    Return the time-optimal `Timing` of the joint path theta (p, m), rest to rest.

    limits: `JointLimits` (scaled already), each of its (m,) values finite and > 0. A path
    of one point takes no time. TOPP-RA runs on the gridpoints of `_gridpoints`; each
    point's speed follows from its interval's constant path acceleration, and should a
    point between gridpoints exceed a limit, the whole timing is slowed by the excess (so
    every point keeps every limit).
    Raises InvalidInputError for bad limits or a path toppra cannot time.
    """
    theta = np.asarray(theta, dtype=np.float64)
    p, m = theta.shape
    velocity_limits = _limits('velocity limits', limits.velocity, m)
    acceleration_limits = _limits('acceleration limits', limits.acceleration, m)
    if p == 1:
        return Timing(np.zeros(1), np.zeros((1, m)), np.zeros((1, m)), 0.0)
    toppra, algorithm, _ = _toppra()
    distances = np.linalg.norm(np.diff(theta, axis=0), axis=1)
    repeats = distances <= 1e-12 * (1.0 + distances.sum())
    if repeats.any():  # no joint moved: the point repeats the one before
        return _with_repeats(theta, repeats, limits)
    arc = np.concatenate(([0.0], np.cumsum(distances)))
    spline = toppra.SplineInterpolator(arc, theta)
    first, second = spline(arc, 1), spline(arc, 2)
    chosen, timed_inside = _gridpoints(arc, first, second, velocity_limits,
                                       acceleration_limits)
    # inside the steps of a short path (so that it can speed up and slow down between two
    # points at rest) and of a corner (where the limits would bind between the points)
    inside = [arc[:-1][timed_inside] + fraction * distances[timed_inside]
              for fraction in INSIDE]
    grid = np.sort(np.concatenate([arc[chosen]] + inside))
    instance = algorithm.TOPPRA(_constraints(velocity_limits, acceleration_limits), spline,
                                gridpoints=grid, solver_wrapper='seidel')
    rate, speed, _ = instance.compute_parameterization(0.0, 0.0)
    if speed is None or not np.all(np.isfinite(speed)):
        raise InvalidInputError(f'the path of {p} points cannot be timed within the '
                                'velocity and acceleration limits')
    # the squared speed is linear in s at each interval's constant path acceleration: at
    # every gridpoint and point, in order
    where = np.union1d(grid, arc)
    interval = np.clip(np.searchsorted(grid, where, side='right') - 1, 0, len(grid) - 2)
    squared = np.maximum(np.maximum(speed, 0.0)[interval] ** 2
                         + 2.0 * rate[interval] * (where - grid[interval]), 0.0)
    steps = 2.0 * np.diff(where) / (np.sqrt(squared[:-1]) + np.sqrt(squared[1:]))
    if not np.all(np.isfinite(steps)):
        raise InvalidInputError(f'the path of {p} points stops inside (a joint would '
                                'need an unbounded speed): it cannot be timed')
    # a trajectory message counts nanoseconds: times closer would be equal there, and
    # joint_trajectory_controller refuses a trajectory whose times do not increase
    steps = np.maximum(steps, MIN_STEP)
    at_points = np.searchsorted(where, arc)
    times = np.concatenate(([0.0], np.cumsum(steps)))[at_points]
    point_speed = np.sqrt(squared[at_points])[:, None]
    point_rate = rate[interval[at_points]][:, None]  # the interval leaving each point
    velocities = first * point_speed
    accelerations = first * point_rate + second * point_speed ** 2
    velocities[[0, -1]] = 0.0
    excess = max(1.0, np.max(np.abs(velocities) / velocity_limits),
                 math.sqrt(np.max(np.abs(accelerations) / acceleration_limits)))
    if excess > 1.0:  # slower by `excess`: velocities / excess, accelerations / excess^2
        times, velocities = times * excess, velocities / excess
        accelerations = accelerations / excess ** 2
    return Timing(times, velocities, accelerations, float(times[-1]))
