"""
SolvePath (service and action) and SolveBatch: request -> core call -> response.

Like `ik_service.ros.service.handle`, these never raise for a bad request: each failure
maps to an error code and a message. Frames, seeds and the solver overrides mean what they
mean in SolveIK (the helpers are shared with it).
"""

import time

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped
from ik_service.core import IKError, InvalidInputError, UnknownMethodError
from ik_service.core.pose import pose_matrix
from ik_service.ros.collisions import checker_of
from ik_service.ros.conversions import pose_values, RequestError, seed_from_names
from ik_service.ros.service import (
    error_response,
    FAILURE_CODES,
    model_for_tips,
    request_options,
    seed_of,
    target_of,
)
from ik_service.solvers import solve_batch, solve_path
from ik_service.solvers.path import CANCELED, JUMP, SUCCESS
from ik_service_interfaces.srv import SolveBatch, SolvePath
import numpy as np
from trajectory_msgs.msg import JointTrajectoryPoint

PathResponse = SolvePath.Response
BatchResponse = SolveBatch.Response

# The path request's fields that take a parameter when 0: {field: parameter}.
PATH_DEFAULTS = {'max_step': 'path.max_step', 'max_rotation_step': 'path.max_rotation_step',
                 'jump_threshold': 'path.jump_threshold',
                 'velocity_scaling': 'path.velocity_scaling'}


def tip_of(session, request):
    """Return the request's tip frame (its own or the node's); RequestError if unknown."""
    tip = request.tip_frame or session.tip_frame
    if tip not in session.model.frame_names:
        raise RequestError(PathResponse.INVALID_LINK_NAME,
                           f"unknown tip frame '{tip}'; frames are: "
                           f"{', '.join(session.model.frame_names)}")
    return tip


def _answers(call, response, started):
    """Run call() -> response; map the core's and the request's errors to error codes."""
    try:
        return call()
    except RequestError as exc:
        return error_response(response, exc.code, str(exc), started)
    except UnknownMethodError as exc:
        return error_response(response, response.UNKNOWN_METHOD, str(exc), started)
    except IKError as exc:  # InvalidInputError among them
        return error_response(response, response.INVALID_REQUEST, str(exc), started)


def _duration(seconds):
    """Return the builtin_interfaces/Duration of a time [s] >= 0."""
    whole = int(seconds)
    return Duration(sec=whole, nanosec=int(round((seconds - whole) * 1e9)))


def handle_path(session, options, values, request, response, last_solution, collisions,
                progress=None):
    """
    Answer one SolvePath request (service or action goal) by filling `response`.

    session: the RobotSession or None; options: the node's SolverOptions; values: the
    node's parameter values (path.* defaults and bounds); last_solution: (model, theta)
    or None; collisions: the node's CollisionSettings; progress: None or the core's
    progress callback (the action's feedback and cancellation). Returns (response,
    (model, last theta) or None).
    """
    started = time.perf_counter()
    if session is None:
        return error_response(response, response.NO_ROBOT_MODEL,
                              'no robot model is loaded yet', started), None
    outcome = []

    def call():
        if not request.waypoints:
            raise RequestError(response.INVALID_REQUEST,
                               'waypoints is empty: give at least one pose')
        tip = tip_of(session, request)
        model = model_for_tips(session, (tip,))
        seed = seed_of(session, model, request, last_solution)
        poses = [target_of(session, model, seed, tip, waypoint, f'waypoints[{i}]')
                 .target_in_base for i, waypoint in enumerate(request.waypoints)]
        steps = {}
        for field, parameter in PATH_DEFAULTS.items():
            value = getattr(request, field)
            steps[field] = values[parameter] if value == 0.0 else value
        options_of_request = request_options(options, request)
        checker = checker_of(session, model, collisions, request.collisions)
        path = solve_path(session.solver_for(model), poses, seed,
                          options_of_request, tip, progress=progress,
                          max_points=values['path.max_points'], collisions=checker, **steps)
        outcome.append((model, path))
        return _path_response(response, model, path, started)

    answer = _answers(call, response, started)
    if not outcome:
        return answer, None
    model, path = outcome[0]
    return answer, (model, path.theta[-1]) if len(path.theta) > 1 else None


def _path_response(response, model, path, started):
    """Fill `response` from a PathResult; return it."""
    trajectory = response.trajectory
    trajectory.joint_names = list(model.joint_names)
    trajectory.points = [JointTrajectoryPoint(positions=theta.tolist(),
                                              time_from_start=_duration(seconds))
                         for theta, seconds in zip(path.theta, path.times)]
    response.success = path.reason == SUCCESS
    if path.reason == SUCCESS:
        response.error_code = response.SUCCESS
    elif path.reason == CANCELED:
        response.error_code = response.PREEMPTED
    elif path.reason == JUMP:
        response.error_code = response.NO_IK_SOLUTION
    else:
        response.error_code = FAILURE_CODES.get(path.reason, response.NO_IK_SOLUTION)
    response.message = path.message
    response.fraction = float(path.fraction)
    response.failed_waypoint = int(path.failed_waypoint)
    response.max_jump = float(path.max_jump)
    response.max_position_error = float(path.max_position_error)
    response.max_orientation_error = float(path.max_orientation_error)
    response.solve_time = time.perf_counter() - started
    return response


def _batch_seeds(session, model, request, count):
    """Return None, one seed (m,) or (count, m) seeds of a batch; RequestError if unfit."""
    names, positions = list(request.seed_names), list(request.seed_positions)
    if not names and not positions:
        return None
    if not names or len(positions) not in (len(names), count * len(names)):
        raise RequestError(BatchResponse.INVALID_ROBOT_STATE,
                           f'{len(positions)} seed_positions for {len(names)} seed_names and '
                           f'{count} targets: give one seed ({len(names)} values) or one per '
                           f'target ({count * len(names)} values)')
    rows = np.array(positions, dtype=float).reshape(-1, len(names))
    first = seed_from_names(names, rows[0], model, session.all_joint_names)
    order = [names.index(joint) for joint in model.joint_names]  # checked by seed_from_names
    seeds = rows[:, order]
    if not np.all(np.isfinite(seeds)):
        raise RequestError(BatchResponse.INVALID_ROBOT_STATE, 'seed_positions must be finite')
    seeds[0] = first
    return seeds[0] if len(seeds) == 1 else seeds


def handle_batch(session, options, values, request, response, collisions):
    """
    Answer one SolveBatch request by filling `response`; never raises for a bad request.

    values: the node's parameter values (batch.max_targets bounds the request);
    collisions: the node's CollisionSettings.
    """
    started = time.perf_counter()
    if session is None:
        return error_response(response, response.NO_ROBOT_MODEL,
                              'no robot model is loaded yet', started)

    def call():
        count, limit = len(request.targets), values['batch.max_targets']
        if count == 0:
            raise RequestError(response.INVALID_REQUEST, 'targets is empty')
        if count > limit:
            raise RequestError(response.INVALID_REQUEST,
                               f'{count} targets: a batch takes at most {limit} '
                               '(parameter batch.max_targets)')
        tip = tip_of(session, request)
        model = model_for_tips(session, (tip,))
        seeds = _batch_seeds(session, model, request, count)
        try:
            poses = np.array([pose_matrix(*pose_values(pose)) for pose in request.targets])
        except InvalidInputError as exc:
            raise RequestError(response.INVALID_REQUEST, f'targets: {exc}') from None
        if request.frame_id not in ('', session.base_frame):
            at = model.mid_configuration() if seeds is None else np.atleast_2d(seeds)[0]
            frame = target_of(session, model, at, tip, _stamped(request), 'frame_id')
            poses = np.einsum('ij,njk->nik', frame.target_in_base, poses)
        options_of_request = request_options(options, request)
        checker = checker_of(session, model, collisions, request.collisions)
        result = solve_batch(session.solver_for(model), poses, seeds,
                             options_of_request, tip, collisions=checker)
        response.joint_names = list(model.joint_names)
        response.solved = result.success.tolist()
        response.error_codes = [response.SUCCESS if ok else
                                FAILURE_CODES.get(reason, response.NO_IK_SOLUTION)
                                for ok, reason in zip(result.success, result.reasons)]
        response.positions = result.theta.reshape(-1).tolist()
        solved = int(result.success.sum())
        response.success = solved == count
        response.error_code = response.SUCCESS if response.success else response.NO_IK_SOLUTION
        response.message = (f'{solved} of {count} targets solved by {result.workers} '
                            f'workers in {result.elapsed:.3g} s')
        response.solve_time = time.perf_counter() - started
        return response

    return _answers(call, response, started)


def _stamped(request):
    """Return an identity PoseStamped in the batch's frame_id (to place that frame)."""
    stamped = PoseStamped()
    stamped.header.frame_id = request.frame_id
    stamped.pose.orientation.w = 1.0
    return stamped
