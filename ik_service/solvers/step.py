"""
The step of a method: what one iteration proposes, and whether the search keeps it.

A `Step` owns only its step rule and its damping: `reset` at the start of an attempt,
`propose` a trial theta from the current state, `accept` or reject the evaluated trial
(adapting its step length or damping). Everything around it (attempts, restarts, the
energy and its rest pull, the convergence test, unwrapping, verification and the result)
is the search's: `ik_service.solvers.search.Search`.
"""

import numpy as np


def attempt_budget(step_class, options):
    """Return the trials one attempt of `step_class` may take under `options`."""
    return step_class.iteration_factor * options.max_iterations


def damping_of(step_class, options):
    """Return the damping `step_class` runs with: the options', or its default for -1."""
    return step_class.default_damping if options.damping < 0 else options.damping


class Step:
    """
    Base class of the methods' steps.

    A subclass sets `name` and implements `reset(state)`, `propose(state)` (a trial theta
    (m,) within the limits, or None to give up) and `accept(state, trial)`. `stall_window`
    and `stall_ratio` tune the search's stall rule for the method: an attempt whose energy
    fell by less than a factor stall_ratio over stall_window trials is abandoned.
    `iteration_factor`: an attempt's budget is iteration_factor * the options'
    max_iterations trials (`attempt_budget`). `default_damping`: the damping when the
    options' is -1 (`damping_of`).
    States are `ik_service.solvers.search.State`: theta (m,), e (n',) and J (n', m) the
    weighted residual and its Jacobian (rest rows included while the pull is on), energy E.
    """

    name = None
    stall_window = 10
    stall_ratio = 0.99
    iteration_factor = 1
    default_damping = 0.01
    # a joint held on its limit (`hold_limits`): penalty hold_penalty * scale on its diagonal
    hold_penalty = 1e10

    def __init__(self, problem, options):
        """Prepare steps on `problem` (a `Problem`) with `options` (its damping)."""
        self.problem = problem
        self.model = problem.model
        self.damping = damping_of(type(self), options)
        self._lower = self.model.lower
        self._upper = self.model.upper
        self._has_limits = bool(np.any(np.isfinite(self._lower) | np.isfinite(self._upper)))

    def project(self, theta):
        """Return theta (m,) clamped to the joint limits, in place (continuous untouched)."""
        np.minimum(theta, self._upper, out=theta)
        return np.maximum(theta, self._lower, out=theta)

    def hold_limits(self, matrix, gradient, theta, trial, scale, llt):
        """
        Return trial (m,) re-solved with the joints it moves past a limit held on that limit.

        For the steps that solve matrix d = -g: matrix (m, m) is the step's positive
        definite matrix (its damping or shift included; modified here), gradient g (m,),
        theta (m,) the current joints and trial (m,) = theta + d. Where trial leaves the
        limits, the step is solved again with a penalty P = hold_penalty * scale (scale: the
        step's 1 + max diag of its matrix) on the diagonal of each such joint, pulling it to
        its limit: (matrix + P) d = P (clamped - theta) - g, and the trial clamped again.
        The free joints then move knowing where the held ones stop, where clamping alone
        would leave them aiming past the limit. llt: an eigenpy.LLT(m) to factor with.
        Returns trial itself when every joint stays within its limits.
        """
        if not self._has_limits:
            return trial
        clamped = np.minimum(np.maximum(trial, self._lower), self._upper)
        held = clamped != trial
        if not held.any():
            return trial
        penalty = held * (self.hold_penalty * scale)
        matrix.flat[::self.model.m + 1] += penalty
        llt.compute(matrix)
        trial = theta + llt.solve(penalty * (clamped - theta) - gradient).reshape(-1)
        return np.minimum(np.maximum(trial, self._lower), self._upper)

    def reset(self, state):
        """Start an attempt at `state`; subclasses reset their damping or step here."""

    def propose(self, state):
        """Return a trial theta (m,) within the limits, or None when the method gives up."""
        raise NotImplementedError

    def accept(self, state, trial):
        """Return whether `trial` (a State) replaces `state`; adapt the step here."""
        raise NotImplementedError
