"""
Many independent targets in one call: `solve_batch`.

Each target is solved as `Solver.solve` would solve it alone, with its own seed and the
same options (so the same inputs give the same answers, as long as no timeout cuts a solve
short). Where the compiled search runs the options (levenberg_marquardt on a
PinocchioBackend, see `ik_service.solvers.compiled`), worker threads, one per core by
default, each with a compiled search of its own (its own Pinocchio model and Data), take
the targets one at a time from a queue they share, in C++ with the GIL released until none
is left (`CompiledSearch.search_many`); the answers come back as arrays. Otherwise the
targets are solved one after the other on the given backend.
"""

import concurrent.futures
import os
import threading
import time
import typing

from ik_service.core.errors import InvalidInputError
from ik_service.solvers.compiled import CompiledSearch
from ik_service.solvers.result import reason_of
from ik_service.solvers.solver import solver_of
from ik_service.solvers.targets import IKTarget, rigid_stack
import numpy as np

# Fewer targets than this per worker are not worth another thread.
_PER_WORKER = 32


class _Threads:
    """
    The worker threads of this process's batches, kept between calls.

    Starting and joining a thread pool took about 1 ms a call, 4% of a 1000-target batch on
    2 cores; these stay idle between batches. Concurrent batches share them: a job never
    waits on another, so one that starts late finds its batch's queue empty and returns.
    """

    def __init__(self):
        """Start with no threads."""
        self._lock = threading.Lock()
        self._size = 0
        self._pool = None

    def executor(self, size):
        """Return a ThreadPoolExecutor of at least `size` threads (a bigger one if needed)."""
        with self._lock:
            if self._size < size:
                if self._pool is not None:
                    self._pool.shutdown(wait=False)
                self._pool = concurrent.futures.ThreadPoolExecutor(
                    max_workers=size, thread_name_prefix='ik_batch')
                self._size = size
            return self._pool


_THREADS = _Threads()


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


def _compiled_rows(solver, search, frame, poses, seeds, workers):
    """
    Solve poses (N, 4, 4) of tip `frame` from seeds (N, m) in the compiled search; _Rows.

    The jobs of `CompiledSearch.search_many`, one in this thread and the others on the kept
    worker threads (`_THREADS`); their answers turned into rows at once (numpy); a target
    that needs more restarts than the kept ones is solved again on its own by `solver`
    (whose search is `search`), after the others.
    """
    jobs, theta, errors, outcomes = search.search_many(poses, seeds, workers)
    pool = _THREADS.executor(len(jobs) - 1) if len(jobs) > 1 else None
    futures = [pool.submit(job) for job in jobs[1:]]
    jobs[0]()
    for future in futures:
        future.result()
    found, success, timed_out = (outcomes[flag] != 0 for flag in ('found', 'success', 'timed_out'))
    codes = (4 * found + 2 * success + timed_out).tolist()  # reason_of's, looked up by code:
    reasons = [reason_of(bool(code & 4), bool(code & 2), bool(code & 1)) for code in range(8)]
    rows = _Rows(success, theta, outcomes['position_error'].copy(),
                 outcomes['orientation_error'].copy(), [reasons[code] for code in codes],
                 outcomes['iterations'].astype(int), outcomes['attempts_started'].astype(int) - 1)
    for i in np.flatnonzero(outcomes['complete'] == 0):  # past the kept restarts: on its own
        _put(rows, i, solver.solve(IKTarget(frame, poses[i]), seeds[i], search.options))
    return rows


def _put(rows, i, result):
    """Write the IKResult `result` into row i of `rows` (_Rows of arrays, in place)."""
    rows.success[i], rows.theta[i] = result.success, result.theta
    rows.position_error[i] = result.position_error
    rows.orientation_error[i] = result.orientation_error
    rows.reasons[i] = result.reason
    rows.iterations[i], rows.restarts[i] = result.iterations, result.restarts


def _keep_clear(rows, solver, options, frame, poses, seeds, collisions):
    """
    Replace every success of `rows` that collides by the avoiding search's answer (in place).

    collisions: the CollisionChecker; each success gets its exact check, and a colliding one
    is solved again by `Solver.solve(..., collisions=...)` from its seed, in this thread.
    """
    for i in np.flatnonzero(rows.success):
        if collisions.colliding_pairs(rows.theta[i]):
            _put(rows, i, solver.solve(IKTarget(frame, poses[i]), seeds[i], options,
                                       collisions))


def solve_batch(robot, poses, seeds=None, options=None, tip_frame=None, workers=None,
                collisions=None):
    """
    Solve many independent targets of one tip frame; return a `BatchResult`.

    robot: the `Solver` of the model (its cached search and worker copies are reused: keep
    one for repeated batches) or its KinematicsBackend (a new Solver); poses: (N, 4, 4)
    tip_in_base targets [m]; seeds: None (each from the mid-range configuration), (m,) for
    all, or (N, m) one each [rad | m]; options: SolverOptions (None: the solver's);
    tip_frame: one of the model's tip frames (None: the first); workers: threads (None: one
    per core, fewer for a small batch; compiled search only); collisions: a
    `CollisionChecker` of the model, or None: with one, every success is collision-free
    (the workers' answers are checked, and a colliding one is solved again by the avoiding
    search, in the calling thread).
    Raises InvalidInputError for malformed poses, seeds or options, UnknownFrameError.
    """
    start = time.perf_counter()
    solver = solver_of(robot)
    model = solver.model
    options = solver.options if options is None else options
    frame = model.tip_frames[0] if tip_frame is None else tip_frame
    poses = rigid_stack(poses, 'poses')
    seeds = _seeds(model, seeds, len(poses))
    search = solver.search_for(IKTarget(frame, poses[0]), options)  # UnknownFrameError first
    if isinstance(search, CompiledSearch):
        used = workers or os.cpu_count() or 1
        used = max(1, min(used, len(poses) // _PER_WORKER or 1))
        rows = _compiled_rows(solver, search, frame, poses, seeds, used)
    else:
        used = 1
        rows = _rows_of([solver.solve(IKTarget(frame, pose), seed, options)
                         for pose, seed in zip(poses, seeds)])
    if collisions is not None:
        _keep_clear(rows, solver, options, frame, poses, seeds, collisions)
    return BatchResult(*rows[:4], tuple(rows.reasons), rows.iterations, rows.restarts,
                       elapsed=time.perf_counter() - start, workers=used)
