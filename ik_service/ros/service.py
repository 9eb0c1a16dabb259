"""
The SolveIK service: request -> core call -> response, with an error code for every failure.

`handle` never raises for a bad request: each failure maps to a SolveIK error code and a
message, so the node keeps serving.
"""

from array import array
import math
import time

from ik_service.core import (
    IKError,
    InvalidInputError,
    NoMovableJointError,
    UnknownFrameError,
    UnknownMethodError,
)
from ik_service.ros import parameters
from ik_service.ros.collisions import checker_of
from ik_service.ros.conversions import (
    pose_to_matrix,
    pose_values,
    RequestError,
    seed_from_names,
)
from ik_service.solvers import IKTarget, SolverOptions
from ik_service.solvers.options import BY_NAME as OPTIONS
from ik_service.solvers.result import IN_COLLISION, INVALID_INPUT, TIMED_OUT, UNREACHABLE
from ik_service_interfaces.srv import SolveIK
import numpy as np

Response = SolveIK.Response

# The request's "take the parameter" value of damping, timeout and orientation_weight.
USE_PARAMETER = -1.0
# The request fields that override the option of the same name.
OVERRIDES = ('damping', 'timeout', 'orientation_weight')

# The axes of a tip's error twist, as the response's free_axes names them.
AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')

# The error code of a failed solve, by the result's reason; anything else is NO_IK_SOLUTION
# (a loop that thinks it converged but fails the independent check is no solution).
FAILURE_CODES = {
    TIMED_OUT: Response.TIMED_OUT,
    UNREACHABLE: Response.NO_IK_SOLUTION,
    INVALID_INPUT: Response.INVALID_REQUEST,
    IN_COLLISION: Response.GOAL_IN_COLLISION,
}


def options_from_parameters(values):
    """Return the SolverOptions the node's parameter values {name: value} describe."""
    return SolverOptions(**parameters.solver_values(values))


def request_options(options, request):
    """
    Return `options` with the request's method, damping, timeout and weight overrides.

    -1 (`USE_PARAMETER`) takes the parameter; any other value must be valid by the option
    table's row (RequestError INVALID_REQUEST naming the range; an unknown method raises
    UnknownMethodError).
    """
    overrides = {}
    if request.method:
        overrides['method'] = request.method
    for name in OVERRIDES:
        value = getattr(request, name)
        if value != USE_PARAMETER:
            try:
                overrides[name] = OPTIONS[name].validate(value)
            except InvalidInputError as exc:
                raise RequestError(Response.INVALID_REQUEST,
                                   f'{exc}, or -1 to take the parameter') from None
    return options.replace(**overrides) if overrides else options


def target_of(session, model, theta, tip, pose_stamped, what):
    """
    Return the IKTarget of `tip` at a PoseStamped, in the base frame.

    An empty frame_id or the base frame is used as given; any other frame of the model is
    placed by the FK of theta (m,). RequestError for a bad pose or an unknown frame.
    """
    frame = pose_stamped.header.frame_id
    if frame in ('', session.base_frame):
        try:
            return IKTarget.from_pose(tip, *pose_values(pose_stamped.pose))
        except InvalidInputError as exc:
            raise RequestError(Response.INVALID_REQUEST, f'{what}: {exc}') from None
    target_in_frame = pose_to_matrix(pose_stamped.pose, what)
    if frame not in model.frame_names:
        raise RequestError(Response.FRAME_TRANSFORM_FAILURE,
                           f"{what}: unknown frame_id '{frame}'; frames are: "
                           f"{', '.join(model.frame_names)}")
    frame_in_base = session.solver_for(model).backend.frame_pose(theta, frame)
    return IKTarget(tip, frame_in_base @ target_in_frame)


def _tip_frames(session, request):
    """Return the tuple of tip frames of a request; RequestError for bad names."""
    if len(request.extra_tip_frames) != len(request.extra_targets):
        raise RequestError(Response.INVALID_REQUEST,
                           f'{len(request.extra_targets)} extra_targets but '
                           f'{len(request.extra_tip_frames)} extra_tip_frames')
    tips = (request.tip_frame or session.tip_frame,) + tuple(request.extra_tip_frames)
    for tip in tips:
        if tip not in session.model.frame_names:
            raise RequestError(Response.INVALID_LINK_NAME,
                               f"unknown tip frame '{tip}'; frames are: "
                               f"{', '.join(session.model.frame_names)}")
    if len(set(tips)) != len(tips):
        raise RequestError(Response.INVALID_REQUEST, f'tip frames repeat: {list(tips)}')
    return tips


def model_for_tips(session, tips):
    """Return the session's model for `tips`; RequestError if the tips make no chain."""
    try:
        return session.model_for(tips)
    except (NoMovableJointError, UnknownFrameError) as exc:
        raise RequestError(Response.INVALID_LINK_NAME, str(exc)) from None
    except IKError as exc:
        raise RequestError(Response.INVALID_REQUEST, str(exc)) from None


def seed_of(session, model, request, last_solution):
    """
    Return the seed theta: the request's, else the last solution, else mid-range.

    A continuous joint's seed beyond +-1e6 rad is reduced modulo 2 pi (RobotModel.reduce_turns).
    """
    if request.seed_names or request.seed_positions:
        return model.reduce_turns(seed_from_names(request.seed_names, request.seed_positions,
                                                  model, session.all_joint_names))
    if last_solution is not None and last_solution[0] is model:
        return last_solution[1]
    return model.mid_configuration()


def error_response(response, code, message, started):
    """Fill `response` as a failure with `code`, `message` and the time spent; return it."""
    response.success = False
    response.error_code = code
    response.message = message
    response.solve_time = time.perf_counter() - started
    return response


def _targets(session, model, seed, request, tips):
    """Return the IKTargets of a request (its target, then its extra targets) in the base."""
    if not request.extra_targets:
        return target_of(session, model, seed, tips[0], request.target, 'target')
    poses = [request.target] + list(request.extra_targets)
    names = ['target'] + [f'extra_targets[{i}]' for i in range(len(poses) - 1)]
    return [target_of(session, model, seed, tip, pose, name)
            for tip, pose, name in zip(tips, poses, names)]


def handle(session, options, request, response, last_solution, collisions):
    """
    Answer one SolveIK request by filling `response` (a fresh SolveIK.Response).

    session: the RobotSession or None; options: the SolverOptions of the node's
    parameters; last_solution: (model, theta) of the previous success or None;
    collisions: the node's CollisionSettings (collision.* and the scene).
    Returns (response, (model, theta) or None).
    """
    started = time.perf_counter()
    if session is None:
        return error_response(response, Response.NO_ROBOT_MODEL,
                              'no robot model is loaded yet: set robot_description or '
                              'robot_description_file, or publish on the robot_description '
                              'topic', started), None
    try:
        tips = _tip_frames(session, request)
        model = model_for_tips(session, tips)
        seed = seed_of(session, model, request, last_solution)
        targets = _targets(session, model, seed, request, tips)
        options = request_options(options, request)
        checker = checker_of(session, model, collisions, request.collisions)
        result = session.solver_for(model).solve(targets, seed=seed, options=options,
                                                 collisions=checker)
    except RequestError as exc:
        return error_response(response, exc.code, str(exc), started), None
    except UnknownMethodError as exc:
        return error_response(response, Response.UNKNOWN_METHOD, str(exc), started), None
    except InvalidInputError as exc:
        return error_response(response, Response.INVALID_REQUEST, str(exc), started), None
    success = bool(result.success)
    response.success = success
    response.error_code = (Response.SUCCESS if success
                           else FAILURE_CODES.get(result.reason, Response.NO_IK_SOLUTION))
    fill_residuals(response, result.tip_errors)
    response.free_axes = free_axes(options)
    response.message = _message(result, response)
    response.joint_names = list(model.joint_names)
    response.positions = result.theta.tolist()
    response.iterations = int(result.iterations)
    response.restarts = int(result.restarts)
    response.solve_time = time.perf_counter() - started
    return response, ((model, result.theta) if success else None)


def free_axes(options):
    """
    Return the names of the axes a solve with `options` leaves free (weight 0).

    The service's targets take their weights from the options: position (x y z) always
    counts, rotation (rx ry rz) unless orientation_weight is 0 (a position-only solve).
    """
    return [] if options.orientation_weight > 0 else list(AXES[3:])


def fill_residuals(response, tip_errors):
    """
    Fill the response's residuals from a solve's verification twists, every axis counted.

    tip_errors: (k, 6) reached minus target in the base frame [m, m, m, rad, rad, rad].
    position_error and orientation_error are the largest norms over the tips, free axes
    included, so a position-only solve reports how far off its orientation really is.
    """
    values = array('d', np.asarray(tip_errors, dtype=np.float64).tobytes())  # no per-item copy
    response.tip_errors = values
    position = orientation = 0.0
    for i in range(0, len(values), 6):  # a NaN stays NaN: `not x <= largest` keeps it
        norm = math.hypot(values[i], values[i + 1], values[i + 2])
        position = norm if not norm <= position else position
        norm = math.hypot(values[i + 3], values[i + 4], values[i + 5])
        orientation = norm if not norm <= orientation else orientation
    response.position_error, response.orientation_error = position, orientation


def _message(result, response):
    """Return the human-readable message of a solver result whose residuals `response` has."""
    residual = (f'position error {response.position_error:.3g} m, orientation error '
                f'{response.orientation_error:.3g} rad')
    if response.free_axes:
        residual += (f"; {' '.join(response.free_axes)} left free (position only: "
                     'orientation_weight 0), the orientation error is not solved for')
    note = f'; {result.note}' if result.note else ''
    if result.success:
        return (f'solved by {result.method} in {result.iterations} iterations '
                f'({residual}{note})')
    detail = f' ({result.detail})' if result.detail else ''
    return f'{result.reason}{detail}: best effort has {residual}{note}'
