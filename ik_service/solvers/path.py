"""
A Cartesian path of one tip frame into a joint trajectory: `solve_path`.

The path starts at the tip's pose at the seed and runs through the waypoints, each
segment along the SE(3) geodesic T(s) = T_a exp(s xi), xi = log(T_a^-1 T_b) (a body twist:
the tip's origin moves |v| [m] along it and turns |w| [rad]), cut into the fewest equal
steps that keep each within `max_step` [m] and `max_rotation_step` [rad]. Each point is
solved seeded from the previous point's solution, with the solver's options; a point fails
when its solve fails, or when its solution jumps from the previous one by more than
`jump_threshold` [rad or m] in some joint (a branch flip is a failure, never a silent
jump). The path stops at the first failing point. `fraction` is MoveIt's: the share of the
path's points that were achieved. Times come from the joints' velocity limits (the URDF's,
times `velocity_scaling`): each step takes as long as its slowest joint needs.
"""

import math
import time
import typing

from ik_service.core.errors import InvalidInputError, UnknownFrameError
from ik_service.solvers.solver import solver_of
from ik_service.solvers.targets import IKTarget, rigid_stack
import numpy as np
import pinocchio as pin

SUCCESS = 'success'
JUMP = 'jump'
CANCELED = 'canceled'


class PathResult(typing.NamedTuple):
    """
    What `solve_path` returns.

    theta: (p, m) the trajectory's joint vectors [rad | m], the seed first (p - 1 points
    achieved); times: (p,) [s] time_from_start of each, 0 for the seed; fraction: achieved
    points / planned points, in [0, 1]; failed_waypoint: the index of the waypoint whose
    segment failed (or was being solved when canceled), or -1; reason: 'success', 'jump'
    (a solution beyond jump_threshold), 'canceled' (by `progress`) or the failing solve's
    reason ('unreachable', 'timed_out'); message: says where and why;
    max_jump: [rad or m] the largest joint change between consecutive points;
    max_position_error, max_orientation_error: [m], [rad] the largest verified residuals
    along the achieved points; points: the planned points (the seed excluded).
    """

    theta: np.ndarray
    times: np.ndarray
    fraction: float
    failed_waypoint: int
    reason: str
    message: str
    max_jump: float
    max_position_error: float
    max_orientation_error: float
    points: int


def _positive(name, value, unit):
    """Return value as a float, or raise InvalidInputError unless finite and > 0."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} must be a number [{unit}], got {value!r}') from None
    if not (math.isfinite(value) and value > 0):
        raise InvalidInputError(f'{name} must be finite and > 0 [{unit}], got {value!r}')
    return value


def interpolate(start, waypoints, max_step, max_rotation_step):
    """
    Return [(pose (4, 4), waypoint index)] of the path from start (4, 4) through waypoints.

    Each segment follows the SE(3) geodesic in the fewest equal steps of at most
    max_step [m] and max_rotation_step [rad] (each point the last one times the segment's
    step exp(xi / steps); the segment ends exactly on its waypoint); the start itself is
    not returned.
    """
    points = []
    current = pin.SE3(start[:3, :3], start[:3, 3])
    for index, waypoint in enumerate(waypoints):
        goal = pin.SE3(waypoint[:3, :3], waypoint[:3, 3])
        twist = pin.log6(current.inverse() * goal)
        steps = max(1, math.ceil(max(np.linalg.norm(twist.linear) / max_step,
                                     np.linalg.norm(twist.angular) / max_rotation_step)))
        increment = pin.exp6(twist * (1.0 / steps))  # T(s + 1/steps) = T(s) exp(xi / steps)
        pose = current
        for _ in range(steps - 1):
            pose = pose * increment
            points.append((pose.homogeneous, index))
        points.append((waypoint, index))
        current = goal
    return points


def _velocities(model, velocity_scaling):
    """Return (m,) the joints' velocity limits [rad/s | m/s] times the scaling (inf: none)."""
    pin_model = model.pinocchio_model
    limits = np.array([pin_model.velocityLimit[pin_model.joints[pin_model.getJointId(
        name)].idx_v] for name in model.joint_names])
    limits = np.where(np.isfinite(limits) & (limits > 0), limits, np.inf)
    return limits * velocity_scaling


def solve_path(robot, waypoints, seed, options=None, tip_frame=None, max_step=0.01,
               max_rotation_step=0.05, jump_threshold=0.5, velocity_scaling=1.0,
               progress=None, max_points=None, collisions=None):
    """
    Solve a Cartesian path of one tip frame; return a `PathResult`.

    robot: the `Solver` of the model (its cached search is reused) or its KinematicsBackend
    (a new Solver); waypoints: (w, 4, 4) tip_in_base poses [m], w >= 1; seed: (m,) the
    start configuration [rad | m] (the path starts at its tip pose); options:
    SolverOptions of every point (None: the solver's); tip_frame: one of the
    model's tip frames (None: the first); max_step [m], max_rotation_step [rad]: the
    largest step between points; jump_threshold [rad or m]: the largest joint change
    between consecutive points; velocity_scaling: in (0, 1], times the velocity limits;
    progress: None, or a callable(points achieved, points planned) called after every
    point; when it returns False the path stops there, with reason 'canceled'; max_points:
    None, or
    the most points the path may be cut into (InvalidInputError beyond it, before any
    solve); collisions: a `CollisionChecker` of the backend's model, or None: with one,
    every point is collision-free (`ik_service.solvers.avoiding`), and a point with no
    collision-free solution within the jump threshold ends the path there.
    Raises InvalidInputError for malformed arguments, UnknownFrameError for the tip.
    """
    solver = solver_of(robot)
    model, backend = solver.model, solver.backend
    options = solver.options if options is None else options
    frame = model.tip_frames[0] if tip_frame is None else tip_frame
    waypoints = rigid_stack(waypoints, 'waypoints')
    max_step = _positive('max_step', max_step, 'm')
    max_rotation_step = _positive('max_rotation_step', max_rotation_step, 'rad')
    jump_threshold = _positive('jump_threshold', jump_threshold, 'rad or m')
    velocity_scaling = _positive('velocity_scaling', velocity_scaling, '1')
    if velocity_scaling > 1.0:
        raise InvalidInputError(f'velocity_scaling must be in (0, 1], got {velocity_scaling}')
    if frame not in model.tip_frames:
        raise UnknownFrameError(frame, model.tip_frames, kind='tip frame')
    theta = model.clamp(model.check_joint_vector(seed))
    start = backend.tip_poses(theta)[model.tip_frames.index(frame)]
    # built now, not in a first timeout
    search = solver.search_for(IKTarget(frame, start), options, collisions)
    points = interpolate(start, waypoints, max_step, max_rotation_step)
    if max_points is not None and len(points) > max_points:
        raise InvalidInputError(f'the path is {len(points)} points at max_step {max_step:g} m '
                                f'and max_rotation_step {max_rotation_step:g} rad; at most '
                                f'{max_points} are allowed: take larger steps')
    slowness = (1.0 / _velocities(model, velocity_scaling)).tolist()  # [s per rad | m]
    problem = search.problem
    thetas, times = [theta], [0.0]
    max_jump = max_position = max_orientation = 0.0
    reason, failed, message = SUCCESS, -1, ''
    clock = time.perf_counter
    for number, (pose, waypoint) in enumerate(points):
        # the search of every point is the same: aim it, run it (Solver.solve's checks hold)
        problem.set_targets((IKTarget.of_rigid(frame, pose),))
        result = search.run(thetas[-1], clock())
        # per joint |change| in floats: for m ~ 7 cheaper than numpy's reductions
        step = [abs(change) for change in (result.theta - thetas[-1]).tolist()]
        jump = max(step)
        if not result.success or jump > jump_threshold:
            where = f'point {number + 1} of {len(points)} (segment to waypoint {waypoint})'
            failed = waypoint
            if not result.success:
                reason, message = result.reason, f'{where}: {result.reason}, {result.message}'
            else:
                joint = model.joint_names[step.index(jump)]
                reason = JUMP
                message = (f"{where}: joint '{joint}' jumps {jump:.3g} > jump_threshold "
                           f'{jump_threshold:g}')
            break
        thetas.append(result.theta)
        times.append(times[-1] + max(map(float.__mul__, step, slowness)))
        max_jump = max(max_jump, jump)
        max_position = max(max_position, result.position_error)
        max_orientation = max(max_orientation, result.orientation_error)
        if progress is not None and progress(len(thetas) - 1, len(points)) is False:
            reason, failed = CANCELED, waypoint
            message = (f'point {number + 1} of {len(points)} (segment to waypoint '
                       f'{waypoint}): canceled after it')
            break
    achieved = len(thetas) - 1
    if reason == SUCCESS:
        message = f'{achieved} points through {len(waypoints)} waypoints'
    return PathResult(np.array(thetas), np.array(times), achieved / len(points), failed,
                      reason, message, float(max_jump), max_position, max_orientation,
                      len(points))
