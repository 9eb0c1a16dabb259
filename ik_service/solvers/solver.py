"""The entry points: a reusable `Solver` bound to a backend, and the one-shot `solve`."""

import time

from ik_service.core.errors import InvalidInputError
from ik_service.solvers.avoiding import AvoidingSearch
from ik_service.solvers.closed_form import ClosedFormSearch
from ik_service.solvers.compiled import CompiledSearch
from ik_service.solvers.options import SolverOptions
from ik_service.solvers.problem import Problem
from ik_service.solvers.registry import ANALYTIC, DEFAULT_METHOD, method_class
from ik_service.solvers.result import IKResult, INVALID_INPUT
from ik_service.solvers.search import Search
from ik_service.solvers.targets import as_targets
import numpy as np

_CACHE_SIZE = 16


class Solver:
    """
    Solves IK on one backend; keep one per thread, like the backend itself.

    backend: a KinematicsBackend (PinocchioBackend is the fast path); options: the default
    `SolverOptions` of every call (a call may pass its own). The problem and method state
    for a given set of tip frames, weights, tolerances and options is built once and reused
    by later calls (a few of them are cached), which is what makes a 1 kHz stream cheap.
    That search is the compiled one (`ik_service.solvers.compiled`) where it supports the
    options and the backend, else the reference `ik_service.solvers.search.Search` with
    the method's step; method 'analytic' is `ik_service.solvers.closed_form`, which falls
    back on the default method's search.
    """

    def __init__(self, backend, options=None):
        """Bind the backend and the default options."""
        if options is not None and not isinstance(options, SolverOptions):
            raise InvalidInputError('options must be a SolverOptions')
        self.backend = backend
        self.model = backend.model
        self.options = options or SolverOptions()
        self._searches = {}
        self._avoiding_search = None
        self._mid = self.model.mid_configuration()
        self._mid.flags.writeable = False

    def solve(self, targets, seed=None, options=None, collisions=None):
        """
        Solve for `targets`; return an `IKResult` (success verified by a fresh FK).

        targets: an IKTarget, a sequence of IKTarget (several tips at once), or a (4, 4)
            tip_in_base pose of the model's first tip frame.
        seed: (m,) [rad | m] start of the first attempt; None = the mid-range configuration.
            It must be finite; it is clamped to the limits (by the method, which never
            writes to it); continuous joints of the result unwrap toward it.
        options: SolverOptions for this call; None = the solver's.
        collisions: a `CollisionChecker` of this solver's model (the scene and the padding),
            or None to ignore collisions; with one, a success is also collision-free by its
            exact check (`ik_service.solvers.avoiding`).
        Raises InvalidInputError (malformed targets, seed or options), UnknownFrameError.
        """
        start = time.perf_counter()
        options = self.options if options is None else self._options_of(options)
        model = self.model
        targets = as_targets(model, targets)
        if seed is None:
            seed = self._mid
        elif not (isinstance(seed, np.ndarray) and seed.shape == (model.m,)
                  and seed.dtype == np.float64):
            seed = model.check_joint_vector(seed)
        if options.rest_posture is not None and len(options.rest_posture) != model.m:
            raise InvalidInputError(
                f'rest_posture has {len(options.rest_posture)} values; the model has '
                f'{model.m} joints: {list(model.joint_names)}')
        search = (self._plain_search(targets, options) if collisions is None
                  else self._search(targets, options, collisions))
        return search.run(seed, start)

    def search_for(self, targets, options=None, collisions=None):
        """
        Return the search `solve` runs for these targets, options and collisions (cached).

        A `Search`, `CompiledSearch` or `ClosedFormSearch` aimed at the targets, inside an
        `AvoidingSearch` when `collisions` (a CollisionChecker) is given; for paths, tests
        and tools.
        """
        return self._search(as_targets(self.model, targets), self._options_of(options),
                            collisions)

    def _options_of(self, options):
        """Return options (a SolverOptions) or, for None, the solver's; else raise."""
        options = self.options if options is None else options
        if not isinstance(options, SolverOptions):
            raise InvalidInputError('options must be a SolverOptions')
        return options

    def _search(self, targets, options, collisions=None):
        """Return the search of these targets and options, avoiding with `collisions`."""
        search = self._plain_search(targets, options)
        if collisions is None:
            return search
        if collisions.model is not self.model:
            raise InvalidInputError('the collision checker is of another robot model')
        kept = self._avoiding_search  # the last one: a stream solves with one checker
        if kept is None or kept.search is not search or kept.checker is not collisions:
            kept = self._avoiding_search = AvoidingSearch(search, collisions, options)
        return kept

    def _plain_search(self, targets, options):
        """Return the search for these target frames, weights and options (cached)."""
        if len(targets) == 1 and targets[0].weights is None and targets[0].tolerances is None:
            key = (options, targets[0].frame)
        else:
            key = (options, tuple((t.frame, None if t.weights is None else t.weights.tobytes(),
                                   None if t.tolerances is None else t.tolerances.tobytes())
                                  for t in targets))
        search = self._searches.get(key)
        if search is None:
            problem = Problem(self.backend, targets, options.orientation_weight)
            if problem.n == 0:
                raise InvalidInputError('every weight of every target is zero: nothing to solve')
            if options.method == ANALYTIC:
                fallback = self._iterative(problem, options.replace(method=DEFAULT_METHOD))
                search = ClosedFormSearch(problem, options, fallback)
            else:
                search = self._iterative(problem, options)
            if len(self._searches) >= _CACHE_SIZE:
                self._searches.clear()
            self._searches[key] = search
        else:
            search.problem.set_targets(targets)
        return search

    def _iterative(self, problem, options):
        """Return the search of an iterative method: compiled where it can be."""
        if CompiledSearch.supports(self.backend, options):
            return CompiledSearch(problem, options)
        return Search(problem, options, method_class(options.method)(problem, options))

    def try_solve(self, targets, seed=None, options=None):
        """Like `solve`, but an InvalidInputError becomes a result with reason 'invalid_input'."""
        start = time.perf_counter()
        try:
            return self.solve(targets, seed, options)
        except InvalidInputError as error:
            method = (options or self.options).method if isinstance(
                options or self.options, SolverOptions) else ''
            return IKResult(success=False, theta=np.zeros(0), position_error=float('nan'),
                            orientation_error=float('nan'), iterations=0, restarts=0,
                            elapsed=time.perf_counter() - start, reason=INVALID_INPUT,
                            method=method, tip_errors=np.zeros((0, 6)), detail=str(error))


def solver_of(robot):
    """
    Return `robot` if it is a Solver, else a new Solver of it (a KinematicsBackend).

    For `solve_batch` and `solve_path`: given the caller's Solver they reuse its cached
    searches (and their worker copies) from call to call.
    """
    return robot if isinstance(robot, Solver) else Solver(robot)


def solve(backend, targets, seed=None, options=None):
    """Solve once on `backend`; see `Solver.solve` (a Solver reused across calls is as fast)."""
    return Solver(backend).solve(targets, seed, options)
