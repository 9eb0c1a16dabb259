"""
A Cartesian path of one tip frame into a joint trajectory: `solve_path`.

The path starts at the tip's pose at the seed and runs through the waypoints. Along each
segment the tip's origin moves on the straight line between the segment's ends and its
orientation turns by slerp (MoveIt's Cartesian interpolation: the origin never leaves the
line, however much the tool turns), cut into the fewest equal steps that keep each within
`max_step` [m] and `max_rotation_step` [rad] (`plan_segments`: the count comes from the
lengths alone, before any pose is built, so that a path over `max_points` is refused at
once). A segment of no length (a waypoint where the tip already is) adds no point. Each point is
solved seeded from the previous point's solution, with the solver's options; a point fails
when its solve fails, or when its solution jumps from the previous one by more than
`jump_threshold` [rad or m] in some joint (a branch flip is a failure, never a silent
jump). The path stops at the first failing point. `fraction` is MoveIt's: the share of the
path's length that was achieved. The achieved points are timed time-optimally, at rest at
both ends, within the joints' velocity and acceleration limits times `velocity_scaling`
and `acceleration_scaling` (`ik_service.solvers.timing`: TOPP-RA), each point with its
velocities and accelerations.

Counts never turn on the last bit of a float: a length that is a whole number of steps up
to COUNT_TOLERANCE (relative) is cut into that number of steps (`step_count`), so a 0.3 m
line at 0.01 m is 30 steps whether its computed length is 0.3 or 0.30000000000000004.
"""

import math
import typing

from ik_service.core.errors import InvalidInputError, UnknownFrameError
from ik_service.solvers.solver import solver_of
from ik_service.solvers.targets import IKTarget, rigid_stack
from ik_service.solvers.timing import joint_limits, time_path
import numpy as np
import pinocchio as pin

SUCCESS = 'success'
JUMP = 'jump'
CANCELED = 'canceled'
# A ratio within this (relative) of a whole number counts as that number in step counts.
COUNT_TOLERANCE = 1e-9


class PathResult(typing.NamedTuple):
    """
    What `solve_path` returns.

    theta: (p, m) the trajectory's joint vectors [rad | m], the seed first (p - 1 points
    achieved); times: (p,) [s] time_from_start of each, 0 for the seed, strictly
    increasing; velocities, accelerations: (p, m) [rad/s | m/s], [rad/s^2 | m/s^2] at each
    point (0 velocity at both ends); fraction: the
    achieved share of the path's length, in [0, 1] (1 for a path of no points);
    failed_waypoint: the index of the waypoint whose
    segment failed (or was being solved when canceled), or -1; reason: 'success', 'jump'
    (a solution beyond jump_threshold), 'canceled' (by `progress`) or the failing solve's
    reason ('unreachable', 'timed_out'); message: says where and why;
    max_jump: [rad or m] the largest joint change between consecutive points;
    max_position_error, max_orientation_error: [m], [rad] the largest verified residuals
    along the achieved points; points: the planned points (the seed excluded).
    """

    theta: np.ndarray
    times: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    fraction: float
    failed_waypoint: int
    reason: str
    message: str
    max_jump: float
    max_position_error: float
    max_orientation_error: float
    points: int


class Segment(typing.NamedTuple):
    """
    One segment of a path, planned but not built.

    start, goal: (4, 4) tip_in_base poses [m] of its ends; steps: how many points it adds
    (the last one is goal; 0 for a segment of no length); length: [m] the distance its
    origin moves; angle: [rad] the rotation from start to goal; turn: (3,) [rad] that
    rotation as a vector in the start's frame (start R exp(s turn) is the slerp).
    """

    start: np.ndarray
    goal: np.ndarray
    steps: int
    length: float
    angle: float
    turn: np.ndarray

    def pose(self, step):
        """Return (4, 4) the pose of point `step` in [1, steps]: the line and the slerp."""
        if step == self.steps:
            return self.goal
        s = step / self.steps
        pose = np.eye(4)
        pose[:3, :3] = self.start[:3, :3] @ pin.exp3(s * self.turn)
        pose[:3, 3] = self.start[:3, 3] + s * (self.goal[:3, 3] - self.start[:3, 3])
        return pose


def step_count(extent, max_step):
    """
    Return the fewest whole steps of at most max_step that cover extent (>= 0, same unit).

    A ratio extent / max_step within COUNT_TOLERANCE (relative) of a whole number k counts
    as k, so rounding in the last bit of a computed length never adds a step; 0 for an
    extent of no length. InvalidInputError if the ratio overflows.
    """
    ratio = extent / max_step
    if not math.isfinite(ratio):
        raise InvalidInputError(f'a path segment of {extent:g} at steps of {max_step:g} has '
                                'more steps than can be counted: take larger steps')
    nearest = round(ratio)
    if abs(ratio - nearest) <= COUNT_TOLERANCE * max(1.0, nearest):
        return nearest
    return math.ceil(ratio)


def plan_segments(start, waypoints, max_step, max_rotation_step):
    """
    Return [Segment] of the path from start (4, 4) through waypoints (w, 4, 4).

    Each segment's steps is the larger of its length's and its angle's `step_count`
    (max_rotation_step inf: the angle sets no steps); no pose is built.
    """
    segments = []
    current = start
    for waypoint in waypoints:
        turn = pin.log3(current[:3, :3].T @ waypoint[:3, :3])
        length = float(np.linalg.norm(waypoint[:3, 3] - current[:3, 3]))
        angle = float(np.linalg.norm(turn))
        steps = max(step_count(length, max_step), step_count(angle, max_rotation_step))
        segments.append(Segment(current, waypoint, steps, length, angle, turn))
        current = waypoint
    return segments


def interpolate(start, waypoints, max_step, max_rotation_step):
    """
    Return [(pose (4, 4), waypoint index)] of the path from start (4, 4) through waypoints.

    The points of `plan_segments`' segments, built (the start itself is not returned).
    """
    return [(segment.pose(step), index)
            for index, segment in enumerate(plan_segments(start, waypoints, max_step,
                                                          max_rotation_step))
            for step in range(1, segment.steps + 1)]


def _positive(name, value, unit):
    """Return value as a float, or raise InvalidInputError unless finite and > 0."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} must be a number [{unit}], got {value!r}') from None
    if not (math.isfinite(value) and value > 0):
        raise InvalidInputError(f'{name} must be finite and > 0 [{unit}], got {value!r}')
    return value


def _where(number, planned, index):
    """Return the words that place point `number` of `planned` on its segment `index`."""
    return f'point {number} of {planned} (segment to waypoint {index})'


def _scaling(name, value):
    """Return a scaling factor as a float; InvalidInputError unless in (0, 1]."""
    value = _positive(name, value, '1')
    if value > 1.0:
        raise InvalidInputError(f'{name} must be in (0, 1], got {value}')
    return value


def _achieved(segments, index, steps):
    """Return the share of the path's length achieved: segments before index, steps of it."""
    lengths = [segment.length for segment in segments]
    if sum(lengths) == 0.0:  # a path that only turns: its length is its angle
        lengths = [segment.angle for segment in segments]
    total = sum(lengths)
    if total == 0.0:
        return 1.0
    # each segment's weight times its share, so a path of one segment gets steps / its steps
    done = sum(lengths[:index]) / total
    if index < len(segments) and segments[index].steps:
        done += lengths[index] / total * (steps / segments[index].steps)
    return min(1.0, done)


def solve_path(robot, waypoints, seed, options=None, tip_frame=None, max_step=0.01,
               max_rotation_step=0.05, jump_threshold=0.5, velocity_scaling=1.0,
               acceleration_scaling=1.0, limits=None, progress=None, max_points=None,
               collisions=None):
    """
    Solve a Cartesian path of one tip frame; return a `PathResult`.

    robot: the `Solver` of the model (its cached search is reused) or its KinematicsBackend
    (a new Solver); waypoints: (w, 4, 4) tip_in_base poses [m], w >= 1; seed: (m,) the
    start configuration [rad | m] (the path starts at its tip pose); options:
    SolverOptions of every point (None: the solver's); tip_frame: one of the
    model's tip frames (None: the first); max_step [m], max_rotation_step [rad]: the
    largest step between points (with orientation_weight 0, position only, the rotation
    sets no steps); jump_threshold [rad or m]: the largest joint change
    between consecutive points; velocity_scaling, acceleration_scaling: in (0, 1], times
    the limits; limits: the `JointLimits` (None: `joint_limits(model)`, the URDF's and
    MoveIt's defaults);
    progress: None, or a callable(points achieved, points planned) called after every
    point; when it returns False the path stops there, with reason 'canceled'; max_points:
    None, or the most points the path may be cut into (InvalidInputError beyond it, from
    the segments' lengths, before any pose is built or solved); collisions: a
    `CollisionChecker` of the backend's model, or None: with one,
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
    velocity_scaling = _scaling('velocity_scaling', velocity_scaling)
    acceleration_scaling = _scaling('acceleration_scaling', acceleration_scaling)
    limits = (joint_limits(model) if limits is None else limits).scaled(
        velocity_scaling, acceleration_scaling)
    if frame not in model.tip_frames:
        raise UnknownFrameError(frame, model.tip_frames, kind='tip frame')
    theta = model.clamp(model.check_joint_vector(seed))
    start = backend.tip_poses(theta)[model.tip_frames.index(frame)]
    segments = plan_segments(start, waypoints, max_step,
                             max_rotation_step if options.orientation_weight else math.inf)
    planned = sum(segment.steps for segment in segments)
    if max_points is not None and planned > max_points:
        raise InvalidInputError(f'the path is {planned} points at max_step {max_step:g} m '
                                f'and max_rotation_step {max_rotation_step:g} rad; at most '
                                f'{max_points} are allowed: take larger steps')
    # built now, not in a first timeout
    search = solver.search_for(IKTarget(frame, start), options, collisions)
    problem = search.problem
    thetas = [theta]
    max_jump = max_position = max_orientation = 0.0
    reason, failed, message = SUCCESS, -1, ''
    index = step = 0
    for index, segment in enumerate(segments):
        for step in range(1, segment.steps + 1):
            # the search of every point is the same: aim it, run it (Solver.solve's checks)
            problem.set_targets((IKTarget.of_rigid(frame, segment.pose(step)),))
            # the point's timeout runs from its own search's start (no GIL wait counts)
            result = search.run(thetas[-1])
            # per joint |change| in floats: for m ~ 7 cheaper than numpy's reductions
            change = [abs(value) for value in (result.theta - thetas[-1]).tolist()]
            jump = max(change)
            if not result.success or jump > jump_threshold:
                where = _where(len(thetas), planned, index)
                failed, step = index, step - 1
                if not result.success:
                    reason, message = result.reason, f'{where}: {result.reason}, {result.message}'
                else:
                    joint = model.joint_names[change.index(jump)]
                    reason = JUMP
                    message = (f"{where}: joint '{joint}' jumps {jump:.3g} > jump_threshold "
                               f'{jump_threshold:g}')
                break
            thetas.append(result.theta)
            max_jump = max(max_jump, jump)
            max_position = max(max_position, result.position_error)
            max_orientation = max(max_orientation, result.orientation_error)
            if progress is not None and progress(len(thetas) - 1, planned) is False:
                reason, failed = CANCELED, index
                message = f'{_where(len(thetas) - 1, planned, index)}: canceled after it'
                break
        if reason != SUCCESS:
            break
    achieved = len(thetas) - 1
    if reason == SUCCESS:
        message = f'{achieved} points through {len(waypoints)} waypoints'
        fraction = 1.0
    else:
        fraction = _achieved(segments, index, step)
    thetas = np.array(thetas)
    timing = time_path(thetas, limits)
    return PathResult(thetas, timing.times, timing.velocities, timing.accelerations,
                      fraction, failed,
                      reason, message, float(max_jump), max_position, max_orientation,
                      planned)
