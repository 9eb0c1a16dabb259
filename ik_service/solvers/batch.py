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
from ik_service.solvers.result import search_result
from ik_service.solvers.solver import Solver
from ik_service.solvers.targets import IKTarget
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


def _poses(model, poses):
    """Return poses as an (N, 4, 4) float64 array; InvalidInputError if malformed."""
    try:
        array = np.array(poses, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError('poses must be an (N, 4, 4) array of numbers') from None
    if array.ndim != 3 or array.shape[1:] != (4, 4) or len(array) == 0:
        raise InvalidInputError(f'poses must be an (N, 4, 4) array with N >= 1, not shape '
                                f'{array.shape}')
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


def _solve_share(solver, targets, poses, seeds, start):
    """
    Solve targets (n IKTarget, their poses (n, 4, 4)) from seeds (n, m) on one solver.

    Returns their IKResults, elapsed counted from `start` (the batch's) [s].
    """
    search = solver.search_for(targets[0])
    options = search.options
    if isinstance(search, CompiledSearch):
        m = solver.model.m
        theta, errors = np.empty((len(poses), m)), np.empty((len(poses), 1, 6))
        outcomes = search.native.search_many(
            np.ascontiguousarray(poses), np.ascontiguousarray(seeds),
            search.kept_starts, options.max_restarts + 1,
            options.timeout, theta, errors)
        rows = []
        for i, outcome in enumerate(outcomes):
            if not outcome.complete:  # more restarts than were handed over: on its own
                rows.append(solver.solve(targets[i], seeds[i]))
                continue
            checked = (outcome.success, outcome.position_error, outcome.orientation_error,
                       errors[i])
            rows.append(search_result(start, theta[i], checked, outcome.found,
                                      outcome.timed_out, outcome.iterations,
                                      outcome.attempts_started - 1, search.name))
        return rows
    return [solver.solve(target, seed) for target, seed in zip(targets, seeds)]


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
    poses = _poses(model, poses)
    seeds = _seeds(model, seeds, len(poses))
    solver = Solver(backend, options)
    targets = [IKTarget(frame, pose) for pose in poses]  # every target checked first
    solver.search_for(targets[0])  # UnknownFrameError before any thread starts
    if not CompiledSearch.supports(backend, options):
        rows, used = _solve_share(solver, targets, poses, seeds, start), 1
    else:
        used = workers or os.cpu_count() or 1
        used = max(1, min(used, len(poses) // _PER_WORKER or 1))
        shares = np.array_split(np.arange(len(poses)), used)
        solvers = [solver] + [Solver(type(backend)(model), options) for _ in shares[1:]]
        jobs = [(worker, [targets[i] for i in share], poses[share], seeds[share], start)
                for worker, share in zip(solvers, shares)]
        with concurrent.futures.ThreadPoolExecutor(max_workers=used) as pool:
            parts = list(pool.map(lambda job: _solve_share(*job), jobs))
        rows = [row for part in parts for row in part]
    return BatchResult(
        success=np.array([row.success for row in rows], dtype=bool),
        theta=np.array([row.theta for row in rows]).reshape(len(rows), model.m),
        position_error=np.array([row.position_error for row in rows]),
        orientation_error=np.array([row.orientation_error for row in rows]),
        reasons=tuple(row.reason for row in rows),
        iterations=np.array([row.iterations for row in rows], dtype=int),
        restarts=np.array([row.restarts for row in rows], dtype=int),
        elapsed=time.perf_counter() - start, workers=used)
