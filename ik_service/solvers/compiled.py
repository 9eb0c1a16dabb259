"""
The compiled search: `Search` with any iterative method's step, in C++ (src/compiled_search*).

A second implementation of the reference search of `ik_service.solvers.search`, for the five
iterative methods (`CompiledSearch.supports`): the attempts, the rest pull, the
method's step (src/compiled_search.cpp mirrors each named Python step), the stall rule, the
unwrapping of continuous joints toward the seed, the verification of every candidate by a
fresh FK on a Pinocchio Data of its own (`verify`'s rule) and the solution choice all run in
one C++ call per solve, on a copy of the backend's reduced Pinocchio model. Python draws the
restarts (the same `RestartSequence`: the first `KEPT_RESTARTS` are handed over together,
later ones one at a time through `resume`) and builds the `IKResult`. The search holds the
GIL for its first millisecond, then releases it, so a long search runs beside other threads.
`search_many` prepares the search of many targets by worker threads (the jobs
`ik_service.solvers.batch` runs). test/test_solvers_compiled.py holds it to the reference.

Its interface is named on both sides: the C++ kernel (src/compiled_search.hpp, no Python in
it) runs on a plain spec struct, which the bindings (src/compiled_search_bindings.cpp) fill
field by field from a `CompiledSearchSpec`; the answer is the tuple of the C++
`SearchOutcome`'s fields, in the order their names (`OUTCOME_FIELDS`) give; a batch answers
with one row of those fields per target. Every constant of a step (`StepConstants`) is read
from the Python step classes, so each is written once.
"""

import dataclasses
import functools
import time

from ik_service.solvers.gauss_newton import GaussNewton, GRAM_RCOND
from ik_service.solvers.jacobian_transpose import JacobianTranspose
from ik_service.solvers.levenberg_marquardt import LevenbergMarquardt
from ik_service.solvers.line_search import BacktrackingMethod
from ik_service.solvers.newton import Newton
from ik_service.solvers.registry import method_class
from ik_service.solvers.result import Criterion, search_result
from ik_service.solvers.search import RestartSequence
from ik_service.solvers.step import attempt_budget, damping_of, Step
import numpy as np

try:
    from ik_service.solvers import _compiled
except ImportError:  # not built (a source tree without `pip install -e .`): Python search
    _compiled = None


def _floats(values):
    """Return values as a C-contiguous float64 array (what the C++ side reads)."""
    return np.ascontiguousarray(values, dtype=np.float64)


@dataclasses.dataclass(frozen=True)
class StepConstants:
    """
    The constants of the steps, read from the Python step classes (written there only).

    hold_penalty: `Step`'s (the limit hold of levenberg_marquardt and newton);
    lambda_floor, lambda_ceiling, lambda_least_factor, lambda_failed_factor, nu_initial,
    nu_growth: `LevenbergMarquardt`'s; armijo_c, smallest_step, backtrack_factor,
    largest_step: `BacktrackingMethod`'s (`JacobianTranspose` uses the first three);
    gram_rcond: `gauss_newton.GRAM_RCOND`; radius_initial,
    radius_floor, radius_shrink, radius_growth, poor_ratio, good_ratio, accept_ratio:
    `GaussNewton`'s;
    shift_floor, shift_ceiling, shift_up, shift_down: `Newton`'s; memory, bb_floor,
    bb_ceiling, tiny: `JacobianTranspose`'s.
    """

    hold_penalty: float
    lambda_floor: float
    lambda_ceiling: float
    lambda_least_factor: float
    lambda_failed_factor: float
    nu_initial: float
    nu_growth: float
    armijo_c: float
    smallest_step: float
    backtrack_factor: float
    gram_rcond: float
    radius_initial: float
    radius_floor: float
    radius_shrink: float
    radius_growth: float
    poor_ratio: float
    good_ratio: float
    accept_ratio: float
    largest_step: float
    shift_floor: float
    shift_ceiling: float
    shift_up: float
    shift_down: float
    memory: int
    bb_floor: float
    bb_ceiling: float
    tiny: float

    @classmethod
    def of_steps(cls):
        """Return the constants of the step classes."""
        lm, line, newton, jt = LevenbergMarquardt, BacktrackingMethod, Newton, JacobianTranspose
        gn = GaussNewton
        return cls(hold_penalty=Step.hold_penalty, lambda_floor=lm.lambda_floor,
                   lambda_ceiling=lm.lambda_ceiling, lambda_least_factor=lm.lambda_least_factor,
                   lambda_failed_factor=lm.lambda_failed_factor, nu_initial=lm.nu_initial,
                   nu_growth=lm.nu_growth, armijo_c=line.armijo_c,
                   smallest_step=line.smallest_step, backtrack_factor=line.backtrack_factor,
                   gram_rcond=GRAM_RCOND, radius_initial=gn.radius_initial,
                   radius_floor=gn.radius_floor, radius_shrink=gn.radius_shrink,
                   radius_growth=gn.radius_growth, poor_ratio=gn.poor_ratio,
                   good_ratio=gn.good_ratio, accept_ratio=gn.accept_ratio,
                   largest_step=line.largest_step,
                   shift_floor=newton.shift_floor, shift_ceiling=newton.shift_ceiling,
                   shift_up=newton.shift_up, shift_down=newton.shift_down,
                   memory=int(jt.memory), bb_floor=jt.bb_floor, bb_ceiling=jt.bb_ceiling,
                   tiny=jt.tiny)


@dataclasses.dataclass(frozen=True)
class CompiledSearchSpec:
    """
    Everything the compiled search needs, from public properties of model, problem, options.

    Sizes: m joints, k targets, n weighted rows. frame_ids (k,): the Pinocchio frame ids of
    the targets' tips. q_index (m,): each joint's first index in Pinocchio's q; continuous
    (m,) bools: the joint is (cos, sin) there. lower, upper (m,) [rad | m] (inf: unbounded).
    world_in_base: (4, 4) homogeneous, or None when the base is the reduced model's world.
    supports (k, m): 1 where a joint moves target t's tip. has_rotation (k,): 1 where target
    t has a rotation weight. unit_weights: every weight is 1; rows (n,) the weighted rows of
    the stacked (6k,) error, row_scale (n,) their square-root weights. mask (6k,),
    norm_tolerance (k, 2), axis_tolerance (6k,): the `Criterion`. method: the step's
    registry name; damping: the options'; max_iterations: the attempt's budget of trials
    (`attempt_budget`); stall_window, stall_ratio: the method's step class's; closest:
    solution_choice is 'closest'; rest_weight: the options' rest pull (0: none),
    rest_posture: its (m,) posture [rad | m], or None for the seed; constants: the
    `StepConstants`. Arrays are C-contiguous float64; index tuples are ints.
    """

    m: int
    k: int
    n: int
    frame_ids: tuple
    q_index: tuple
    continuous: tuple
    lower: np.ndarray
    upper: np.ndarray
    world_in_base: np.ndarray
    supports: np.ndarray
    has_rotation: np.ndarray
    unit_weights: bool
    rows: tuple
    row_scale: np.ndarray
    mask: np.ndarray
    norm_tolerance: np.ndarray
    axis_tolerance: np.ndarray
    method: str
    damping: float
    max_iterations: int
    stall_window: int
    stall_ratio: float
    closest: bool
    rest_weight: float
    rest_posture: np.ndarray
    constants: StepConstants

    @classmethod
    def of(cls, problem, options, criterion):
        """Return the spec of `problem` (on a PinocchioBackend) solved with `options`."""
        backend, model = problem.backend, problem.model
        pin_model = backend.pinocchio_model
        world_in_base = backend.world_in_base
        step = method_class(options.method)
        return cls(
            m=model.m, k=problem.k, n=int(problem.n),
            frame_ids=tuple(backend.tip_frame_ids[i] for i in problem.tip_index),
            q_index=tuple(pin_model.joints[pin_model.getJointId(name)].idx_q
                          for name in model.joint_names),
            continuous=tuple(kind == 'continuous' for kind in model.joint_types),
            lower=_floats(model.lower), upper=_floats(model.upper),
            world_in_base=None if world_in_base is None else _floats(world_in_base.homogeneous),
            supports=_floats(problem.supports), has_rotation=_floats(problem.has_rotation),
            unit_weights=problem.unit_weights, rows=tuple(int(r) for r in problem.rows),
            row_scale=_floats(problem.row_scale), mask=_floats(criterion.mask),
            norm_tolerance=_floats(criterion.norm_tolerance),
            axis_tolerance=_floats(criterion.axis_tolerance),
            method=options.method, damping=float(damping_of(step, options)),
            max_iterations=int(attempt_budget(step, options)),
            stall_window=int(step.stall_window), stall_ratio=float(step.stall_ratio),
            closest=options.solution_choice == 'closest',
            rest_weight=float(options.rest_weight),
            rest_posture=(None if options.rest_posture is None
                          else _floats(options.rest_posture)),
            constants=StepConstants.of_steps())


class CompiledSearch:
    """
    The compiled search of one problem; the same `run` as `Search`.

    Attributes: problem, options, spec (the `CompiledSearchSpec`), restarts (the
    `RestartSequence`), kept_starts (its first rows, handed over to every search),
    kernel (the C++ search, whose `check`, `stacked_kinematics` and `frame_kinematics`
    the tests call), name (the method's). One per thread, like its backend
    (`search_many` makes the C++ searches of its other threads).
    """

    @staticmethod
    def supports(backend, options):
        """Return whether the compiled search can run `options` on `backend`."""
        return (_compiled is not None and options.compiled and backend.compiled
                and options.method in _compiled.METHODS)

    def __init__(self, problem, options):
        """Build the spec and the C++ search on a copy of the reduced Pinocchio model."""
        self.problem = problem
        self.options = options
        self.spec = CompiledSearchSpec.of(problem, options, Criterion(problem, options))
        self.restarts = RestartSequence(problem.model, options.random_seed)
        self.name = options.method
        self.kernel = _compiled.Search(problem.backend.pinocchio_model, self.spec)
        self.kept_starts = self.restarts.first(options.max_restarts)  # drawn once, here
        self._copies = []  # search_many's searches of its other threads

    def run(self, seed, start_time=None):
        """
        Search from seed (m,); return the verified `IKResult`.

        start_time: [s] (perf_counter) the timeout runs from; None: from the kernel's own
        start, so no wait before it (for the GIL, on a busy process) counts.
        """
        options, targets = self.options, self.problem.targets
        poses = (targets[0].target_in_base if len(targets) == 1
                 else np.stack([t.target_in_base for t in targets]))
        theta, errors = np.empty(self.spec.m), np.empty((len(targets), 6))
        clock = time.perf_counter
        kernel = self.kernel
        began = clock()
        start_time = began if start_time is None else start_time
        deadline = start_time + options.timeout
        try:
            outcome = kernel.search(poses, seed, self.kept_starts, options.max_restarts + 1,
                                    deadline - began, theta, errors)
        except ValueError:
            self.problem.model.check_joint_vector(seed)  # InvalidInputError for a NaN seed
            raise
        # OUTCOME_FIELDS, in their order
        started, iterations, timed_out, complete, found, success, position, rotation = outcome
        while not complete:  # past the kept rows: one restart at a time
            row = self.restarts.row(started - 1).reshape(1, -1)
            (started, iterations, timed_out, complete, found, success, position,
             rotation) = kernel.resume(row, deadline - clock(), theta, errors)
        return search_result(start_time, theta, (success, position, rotation, errors), found,
                             timed_out, iterations, started - 1, self.name)

    def search_many(self, poses, seeds, workers):
        """
        Prepare the search of each of poses (N, 4, 4) from its seed (N, m) by `workers` threads.

        Returns (jobs, theta, errors, outcomes). jobs: `workers` callables without arguments,
        to run at once, one per thread (the first on `kernel`, the others each on a copy of
        it: their own Pinocchio model and Data, kept for later calls); each takes the
        targets one at a time from a queue they share, with the GIL released until the queue
        is empty, and searches each as `run` would, its timeout from its own start. Once
        every job has returned, theta (N, m) [rad | m], errors (N, k, 6) and outcomes (each
        `SearchOutcome` field mapped to its (N,) float column, flags 0 or 1) hold the
        answers. A target whose search is not complete (it needs more restarts than the kept
        ones) has complete 0 and its theta and errors unwritten: solve it with `run`.
        """
        count, spec = len(poses), self.spec
        theta, errors = np.empty((count, spec.m)), np.empty((count, spec.k, 6))
        rows = np.empty((count, len(_compiled.OUTCOME_FIELDS)))
        arguments = (_compiled.TargetQueue(), _floats(poses), _floats(seeds), self.kept_starts,
                     self.options.max_restarts + 1, self.options.timeout, theta, errors, rows)
        model = self.problem.backend.pinocchio_model
        while len(self._copies) < workers - 1:  # kept for the next batch
            self._copies.append(_compiled.Search(model, spec))
        kernels = [self.kernel] + self._copies[:workers - 1]
        jobs = [functools.partial(kernel.search_many, *arguments) for kernel in kernels]
        return jobs, theta, errors, dict(zip(_compiled.OUTCOME_FIELDS, rows.T))
