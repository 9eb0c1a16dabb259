"""
Many independent targets in one call: `solve_batch`.

Each target is solved as `Solver.solve` would solve it alone, with its own seed and the
same options (so the same inputs give the same answers, as long as no timeout cuts a solve
short). Where the compiled search runs the options (levenberg_marquardt on a
PinocchioBackend, see `ik_service.solvers.compiled`), the targets are split among worker
threads, one per core by default, each with its own backend, Pinocchio Data and compiled
search, whose whole share runs in C++ with the GIL released (`LMSearch.search_many`).
Otherwise they are solved one after the other on the given backend.
"""

import concurrent.futures
import os
import time
import typing

from ik_service.core.errors import InvalidInputError
from ik_service.solvers.compiled import CompiledSearch
from ik_service.solvers.options import SolverOptions
from ik_service.solvers.result import reason_of
from ik_service.solvers.solver import Solver
from ik_service.solvers.targets import IKTarget, rigid_poses
import numpy as np

# Fewer targets than this per worker are not worth another thread.
_PER_WORKER = 32


class BatchResult(typing.NamedTuple):
    """
    What `solve_batch` returns: one row per target, in the order given.

    success: (N,) bool, each verified as `IKResult.success` is; theta: (N, m) [rad | m],
    the solution or best effort of each target (`model.joint_names` order);
    position_error, orientation_error: (N,) [m], [rad] as in `IKResult`; reasons: N of
    `ik_service.solvers.REASONS`; iterations, restarts: (N,) int; elapsed: [s] of the
    whole batch; workers: the threads that solved it.
    """

    success: np.ndarray
    theta: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    reasons: tuple
    iterations: np.ndarray
    restarts: np.ndarray
    elapsed: float
    workers: int


def _poses(poses):
    """Return poses as an (N, 4, 4) float64 array of rigid poses; InvalidInputError if not."""
    try:
        array = np.array(poses, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError('poses must be an (N, 4, 4) array of numbers') from None
    if array.ndim != 3 or array.shape[1:] != (4, 4) or len(array) == 0:
        raise InvalidInputError(f'poses must be an (N, 4, 4) array with N >= 1, not shape '
                                f'{array.shape}')
    bad = np.flatnonzero(~rigid_poses(array))
    if bad.size:
        raise InvalidInputError(
            f'{bad.size} target poses are not finite rigid transforms (their rotation must '
            'be orthonormal to 1e-6 with determinant 1 and their last row [0, 0, 0, 1]), '
            f'the first at index {bad[0]}')
    return array


def _seeds(model, seeds, count):
    """Return (count, m) seeds from None (mid-range), one (m,) or (count, m)."""
    if seeds is None:
        return np.tile(model.mid_configuration(), (count, 1))
    try:
        array = np.array(seeds, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError('seeds must be numbers') from None
    if array.shape == (model.m,):
        array = np.tile(array, (count, 1))
    if array.shape != (count, model.m):
        raise InvalidInputError(f'seeds must be None, ({model.m},) or ({count}, {model.m}), '
                                f'not shape {array.shape}; joints: {list(model.joint_names)}')
    if not np.all(np.isfinite(array)):
        raise InvalidInputError('seeds must be finite')
    return array


class _Rows(typing.NamedTuple):
    """The answers of one worker's share, as arrays (see BatchResult)."""

    success: np.ndarray
    theta: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    reasons: list
    iterations: np.ndarray
    restarts: np.ndarray


def _rows_of(results):
    """Return the _Rows of a list of IKResults."""
    return _Rows(np.array([r.success for r in results], dtype=bool),
                 np.array([r.theta for r in results]),
                 np.array([r.position_error for r in results]),
                 np.array([r.orientation_error for r in results]),
                 [r.reason for r in results],
                 np.array([r.iterations for r in results], dtype=int),
                 np.array([r.restarts for r in results], dtype=int))


def _solve_share(solver, frame, poses, seeds):
    """Solve poses (n, 4, 4) of tip `frame` from seeds (n, m) on one solver; its _Rows."""
    search = solver.search_for(IKTarget(frame, poses[0]))
    if not isinstance(search, CompiledSearch):
        return _rows_of([solver.solve(IKTarget(frame, pose), seed)
                         for pose, seed in zip(poses, seeds)])
    options = search.options
    theta, errors = np.empty((len(poses), solver.model.m)), np.empty((len(poses), 1, 6))
    outcomes = search.native.search_many(
        np.ascontiguousarray(poses), np.ascontiguousarray(seeds), search.kept_starts,
        options.max_restarts + 1, options.timeout, theta, errors)
    fields = np.array([(o.complete, o.found, o.success, o.timed_out, o.position_error,
                        o.orientation_error, o.iterations, o.attempts_started - 1)
                       for o in outcomes]).reshape(-1, 8)
    complete, found, success, timed_out = fields[:, :4].T.astype(bool)
    reasons = [reason_of(*flags) for flags in zip(found, success, timed_out)]
    rows = _Rows(success, theta, fields[:, 4].copy(), fields[:, 5].copy(), reasons,
                 fields[:, 6].astype(int), fields[:, 7].astype(int))
    for i in np.flatnonzero(~complete):  # more restarts than were handed over: on its own
        result = solver.solve(IKTarget(frame, poses[i]), seeds[i])
        rows.success[i], rows.theta[i] = result.success, result.theta
        rows.position_error[i] = result.position_error
        rows.orientation_error[i] = result.orientation_error
        rows.reasons[i] = result.reason
        rows.iterations[i], rows.restarts[i] = result.iterations, result.restarts
    return rows


def solve_batch(backend, poses, seeds=None, options=None, tip_frame=None, workers=None):
    """
    Solve many independent targets of one tip frame; return a `BatchResult`.

    backend: the KinematicsBackend of the model (its model is shared by the workers);
    poses: (N, 4, 4) tip_in_base targets [m]; seeds: None (each from the mid-range
    configuration), (m,) for all, or (N, m) one each [rad | m]; options: SolverOptions
    (None: the defaults); tip_frame: one of the model's tip frames (None: the first);
    workers: threads (None: one per core, fewer for a small batch; compiled search only).
    Raises InvalidInputError for malformed poses, seeds or options, UnknownFrameError.
    """
    start = time.perf_counter()
    model = backend.model
    options = SolverOptions() if options is None else options
    if not isinstance(options, SolverOptions):
        raise InvalidInputError('options must be a SolverOptions')
    frame = model.tip_frames[0] if tip_frame is None else tip_frame
    poses = _poses(poses)
    seeds = _seeds(model, seeds, len(poses))
    solver = Solver(backend, options)
    solver.search_for(IKTarget(frame, poses[0]))  # UnknownFrameError before any thread
    if not CompiledSearch.supports(backend, options):
        parts, used = [_solve_share(solver, frame, poses, seeds)], 1
    else:
        used = workers or os.cpu_count() or 1
        used = max(1, min(used, len(poses) // _PER_WORKER or 1))
        shares = np.array_split(np.arange(len(poses)), used)
        solvers = [solver] + [Solver(type(backend)(model), options) for _ in shares[1:]]
        jobs = [(worker, frame, poses[share], seeds[share])
                for worker, share in zip(solvers, shares)]
        with concurrent.futures.ThreadPoolExecutor(max_workers=used) as pool:
            parts = list(pool.map(lambda job: _solve_share(*job), jobs))
    return BatchResult(
        success=np.concatenate([p.success for p in parts]),
        theta=np.concatenate([p.theta for p in parts]).reshape(len(poses), model.m),
        position_error=np.concatenate([p.position_error for p in parts]),
        orientation_error=np.concatenate([p.orientation_error for p in parts]),
        reasons=tuple(reason for p in parts for reason in p.reasons),
        iterations=np.concatenate([p.iterations for p in parts]),
        restarts=np.concatenate([p.restarts for p in parts]),
        elapsed=time.perf_counter() - start, workers=used)
