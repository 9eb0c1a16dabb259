"""
What a joint_trajectory_controller accepts, judged as it judges its input; time-optimal.

`refusals` applies the checks ros2_controllers' joint_trajectory_controller (Jazzy) makes
on a trajectory_msgs/JointTrajectory from its topic or its action before it takes it
(validate_trajectory_msg, with the controller's default parameters), written here from
reading them, plus finite values (the controller interpolates whatever it is given). It
returns the reasons of a refusal, none for a trajectory the controller takes.
`optimal_duration` is the time-optimal duration of a joint path under velocity and
acceleration limits, to compare a timed path with.
"""

import math

import numpy as np

#: float epsilon: the controller's bound on a final velocity taken as zero.
FLOAT_EPSILON = float(np.finfo(np.float32).eps)


def _seconds(time):
    """Return a builtin_interfaces Time or Duration in [s]."""
    return time.sec + 1e-9 * time.nanosec


def refusals(trajectory, joints, allow_partial_joints_goal=False,
             allow_nonzero_velocity_at_trajectory_end=False):
    """
    Return why a controller of `joints` (its parameter `joints`) refuses `trajectory`.

    The controller's defaults: allow_partial_joints_goal false (every joint named),
    allow_nonzero_velocity_at_trajectory_end false, no integration of goals (positions at
    every point), no effort command interface. [] when it is accepted.
    """
    reasons = []
    names = list(trajectory.joint_names)
    if not allow_partial_joints_goal and len(names) != len(joints):
        reasons.append(f'{len(names)} joint names for a controller of {len(joints)} joints')
    if not names:
        reasons.append('no joint names')
    if not trajectory.points:
        return reasons + ['no points']
    reasons += [f'joint {name!r} is not a controller joint' for name in names
                if name not in joints]
    if len(set(names)) != len(names):
        reasons.append(f'joint names repeat: {names}')
    last = trajectory.points[-1]
    if not allow_nonzero_velocity_at_trajectory_end and any(
            abs(v) > FLOAT_EPSILON for v in last.velocities):
        reasons.append(f'the last point moves: velocities {list(last.velocities)}')
    stamp = trajectory.header.stamp
    if (stamp.sec, stamp.nanosec) != (0, 0):
        reasons.append('a start stamp: it is refused once its end has passed (0 = now)')
    previous = None
    for i, point in enumerate(trajectory.points):
        time = (point.time_from_start.sec, point.time_from_start.nanosec)
        if not 0 <= point.time_from_start.nanosec < 10 ** 9:
            reasons.append(f'point {i}: nanosec {point.time_from_start.nanosec} out of range')
        if previous is not None and time <= previous:
            reasons.append(f'point {i}: time_from_start {time} not after {previous}')
        previous = time
        if len(point.positions) != len(names):
            reasons.append(f'point {i}: {len(point.positions)} positions for {len(names)} '
                           'joints')
        for field in ('velocities', 'accelerations'):
            values = getattr(point, field)
            if len(values) not in (0, len(names)):
                reasons.append(f'point {i}: {len(values)} {field} for {len(names)} joints')
        if len(point.effort):
            reasons.append(f'point {i}: effort without an effort command interface')
        values = list(point.positions) + list(point.velocities) + list(point.accelerations)
        if not all(math.isfinite(v) for v in values):
            reasons.append(f'point {i}: values not finite')
    return reasons


def timed_points(trajectory):
    """Return (times (p,) [s], positions, velocities, accelerations (p, m)) of a trajectory."""
    points = trajectory.points
    return (np.array([_seconds(point.time_from_start) for point in points]),
            *(np.array([getattr(point, field) for point in points])
              for field in ('positions', 'velocities', 'accelerations')))


def assert_within_limits(times, positions, velocities, accelerations, limits):
    """Check a timed path against JointLimits: at every point and by finite differences."""
    steps = np.diff(times)
    assert np.all(steps > 0.0) and times[0] == 0.0
    assert velocities.shape == accelerations.shape == positions.shape
    assert np.all(np.abs(velocities) <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(accelerations) <= limits.acceleration * (1 + 1e-6))
    assert np.all(np.abs(np.diff(positions, axis=0)) / steps[:, None]
                  <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(np.diff(velocities, axis=0)) / steps[:, None]
                  <= limits.acceleration * (1 + 1e-3))
    assert not np.any(velocities[[0, -1]])


def optimal_duration(theta, limits, refinement=16):
    """
    Return the time-optimal duration [s] of the joint path theta (p, m) under JointLimits.

    The path is the cubic spline of its points at their joint-space arc lengths, timed by
    TOPP-RA on a grid `refinement` times finer than its points.
    """
    from ik_service.solvers.timing import time_path
    from scipy.interpolate import CubicSpline

    theta = np.asarray(theta, dtype=float)
    arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(theta, axis=0), axis=1))))
    fine = np.linspace(0.0, arc[-1], refinement * (len(theta) - 1) + 1)
    return time_path(CubicSpline(arc, theta)(fine), limits).duration
