"""
The request pipeline: one function per kind of call, each running the stages in order.

Every interface of the node maps its message to a `Request` and calls one of these with
the `Context` of the call; they return named results (failure is data) and raise
RequestError or the core's exceptions for a request they cannot serve, which
`ik_service.pipeline.errors.error_of` turns into the same code and message on every
interface. Stages: `ik_service.pipeline.stages`.
"""

import collections

from ik_service.pipeline.errors import Code, RequestError
from ik_service.pipeline.groups import group_tips, held
from ik_service.pipeline.stages import (
    batch_poses,
    batch_seeds,
    checker,
    frame_in_base,
    measured,
    model_for_tips,
    path_limits,
    path_steps,
    place,
    robot,
    seed,
    solver_options,
)
from ik_service.solvers import solve_batch, solve_path
from ik_service.solvers.batch import BatchResult
import numpy as np

#: A solve: the model solved, the SolverOptions it ran with and its IKResult.
Solved = collections.namedtuple('Solved', 'model options result')
#: A path: the model and its PathResult.
Planned = collections.namedtuple('Planned', 'model path')
#: A batch: the model, its BatchResult (one row per target, bad ones unsolved) and
#: {index: why} of the targets that were bad (not finite, a zero quaternion).
Batched = collections.namedtuple('Batched', 'model result invalid')
#: Every closed-form solution: the model, its ClosedForm, the in-limit Solutions nearest the
#: seed first, and how many solutions lie outside the limits when none is inside.
AllSolutions = collections.namedtuple('AllSolutions', 'model closed_form solutions outside')
#: The reason of a batch target that was not solved because it was bad.
INVALID_TARGET = 'invalid_target'
#: A followed target: its IKResult and the joints (m,) to publish, or None.
Followed = collections.namedtuple('Followed', 'model result theta')


def solve(context, request):
    """Solve a request's targets, one per tip (SolveIK); return Solved."""
    session = robot(context)
    if len(request.tips) != len(request.targets):
        raise RequestError(Code.INVALID_REQUEST,
                           f'{len(request.targets)} targets for {len(request.tips)} tip frames: '
                           'extra_tip_frames and extra_targets pair one to one')
    model = model_for_tips(session, group_tips(session, request))
    theta = seed(session, model, request, context.last_solution, context.robot_joints)
    model = held(session, model, request, theta)
    targets = [place(session, model, theta, tip, target)
               for tip, target in zip(model.tip_frames, request.targets)]
    options = solver_options(context, request)
    collisions = checker(session, model, context, request.collisions)
    result = session.solver_for(model).solve(targets[0] if len(targets) == 1 else targets,
                                             seed=theta, options=options,
                                             collisions=collisions)
    return Solved(model, options, result)


def path(context, request, progress=None):
    """
    Solve a Cartesian path through a request's waypoints (`targets`); return Planned.

    progress: None or the core's progress callback (feedback and cancellation).
    """
    session = robot(context)
    count, limit = len(request.targets), context.values['path.max_waypoints']
    if not count:
        raise RequestError(Code.INVALID_REQUEST, 'waypoints is empty: give at least one pose')
    if count > limit:  # before any waypoint is converted
        raise RequestError(Code.INVALID_REQUEST, f'{count} waypoints: a path takes at most '
                           f'{limit} (parameter path.max_waypoints)')
    model = model_for_tips(session, group_tips(session, request)[:1])
    tip = model.tip_frames[0]
    theta = seed(session, model, request, context.last_solution, context.robot_joints)
    model = held(session, model, request, theta)
    poses = [place(session, model, theta, tip, waypoint).target_in_base
             for waypoint in request.targets]
    steps = path_steps(context, request)
    options = solver_options(context, request)
    collisions = checker(session, model, context, request.collisions)
    result = solve_path(session.solver_for(model), poses, theta, options, tip,
                        limits=path_limits(context, model), progress=progress,
                        max_points=context.values['path.max_points'], collisions=collisions,
                        **steps)
    return Planned(model, result)


def batch(context, request):
    """Solve a batch of poses (`poses`, in `frame`) of one tip; return Batched."""
    session = robot(context)
    count, limit = len(request.poses), context.values['batch.max_targets']
    if count == 0:
        raise RequestError(Code.INVALID_REQUEST, 'targets is empty')
    if count > limit:
        raise RequestError(Code.INVALID_REQUEST, f'{count} targets: a batch takes at most '
                           f'{limit} (parameter batch.max_targets)')
    model = model_for_tips(session, group_tips(session, request)[:1])
    seeds = batch_seeds(session, model, request, count)
    if seeds is None:  # no seed given: the robot's measured joints, if known
        seeds = measured(model, context.robot_joints)
    poses, invalid = batch_poses(request)
    at = model.mid_configuration() if seeds is None else np.atleast_2d(seeds)[0]
    model = held(session, model, request, at)
    placed = frame_in_base(session, model, at, request.frame, 'frame_id')
    if placed is not None:
        poses = np.einsum('ij,njk->nik', placed, poses)
    options = solver_options(context, request)
    collisions = checker(session, model, context, request.collisions)
    per_target = seeds is not None and np.ndim(seeds) == 2
    if not invalid:  # every target solved as it is
        result = solve_batch(session.solver_for(model), poses, seeds, options,
                             model.tip_frames[0], collisions=collisions)
        return Batched(model, result, invalid)
    good = np.ones(count, dtype=bool)
    good[list(invalid)] = False
    rows = seeds if per_target else np.tile(at, (count, 1))  # the seed of every row
    if not good.any():
        return Batched(model, _unsolved(rows, count), invalid)
    result = solve_batch(session.solver_for(model), poses[good],
                         seeds[good] if per_target else seeds, options, model.tip_frames[0],
                         collisions=collisions)
    return Batched(model, _with_unsolved(result, good, rows), invalid)


def _unsolved(rows, count):
    """Return the BatchResult of `count` targets none of which was solved (seeds `rows`)."""
    return BatchResult(np.zeros(count, dtype=bool), np.array(rows, dtype=float),
                       np.full(count, np.inf), np.full(count, np.inf),
                       (INVALID_TARGET,) * count, np.zeros(count, dtype=int),
                       np.zeros(count, dtype=int), 0.0, 0)


def _with_unsolved(result, good, rows):
    """Return `result` (of the targets where good (N,) is True) spread over all N rows."""
    full = _unsolved(rows, len(good))
    for name in ('success', 'theta', 'position_error', 'orientation_error', 'iterations',
                 'restarts'):
        getattr(full, name)[good] = getattr(result, name)
    reasons = list(full.reasons)
    for index, reason in zip(np.flatnonzero(good), result.reasons):
        reasons[index] = reason
    return full._replace(reasons=tuple(reasons), elapsed=result.elapsed,
                         workers=result.workers)


def solve_all(context, request, closed_forms):
    """
    Return AllSolutions: every closed-form solution of a request's target (SolveAll).

    closed_forms: the caller's ClosedForms (built once per model); the seed is the
    request's or mid-range, and `locked_joints` are held at their seed values.
    """
    session = robot(context)
    model = model_for_tips(session, request.tips[:1])
    theta = seed(session, model, request, robot_joints=context.robot_joints)
    target = place(session, model, theta, model.tip_frames[0],
                   request.targets[0]).target_in_base
    locked = {name: float(theta[model.joint_index(name)]) for name in request.locked_joints}
    closed_form = closed_forms.of(session, model, locked)
    solutions = closed_form.solve_all(target, seed=theta)
    outside = 0 if solutions else len(closed_form.solve_all(target, limits=False))
    return AllSolutions(model, closed_form, solutions, outside)


def follow(context, request, follower):
    """
    Solve a followed target (`targets[0]`) of the default tip, warm-started; return Followed.

    follower: the node's Follower (warm start and what to publish); the context's
    robot_joints, when known, are the warm start.
    """
    session = robot(context)
    model = session.model
    start = follower.start_configuration(session, measured(model, context.robot_joints))
    target = place(session, model, start, session.tip_frame, request.targets[0])
    collisions = checker(session, model, context, request.collisions)
    result = session.solver_for(model).solve(target, seed=start, options=context.options,
                                             collisions=collisions)
    return Followed(model, result, follower.publishable(session, result, context.values))
