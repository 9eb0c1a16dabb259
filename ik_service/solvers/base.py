"""
The loop shared by every method: attempts, restarts, limits, stopping rules, verification.

A solve runs attempts: the first from the seed, then up to `max_restarts` from random
configurations (uniform within the limits, continuous joints in [-pi, pi], as
`RobotModel.random_configuration` draws them, from an RNG seeded with `random_seed`, so the
same inputs give the same output as long as the timeout does not cut the solve short).
Each attempt iterates on the energy
    E(theta) = 1/2 e^T e + 1/2 r |theta - rest|^2      (e: the weighted residual of `Problem`)
where the rest term is present only while `rest_weight` r > 0 and is dropped (the attempt
goes on from where it is) once the attempt stalls with it. One iteration = one trial
evaluation (one kinematics pass): the method proposes a trial theta from the current state,
projected onto the joint limits, and accepts or rejects it. An attempt stops when the loop's
own error meets the tolerances, after `max_iterations` trials, when it stalls (the method
gives up, or the energy fell by less than `stall_ratio` over `stall_window` iterations), or
at the timeout. A candidate solution is unwrapped (continuous joints toward the seed) and
verified by `ik_service.solvers.result.verify` with a fresh FK before it is returned as a
success; the best effort (smallest task energy) is returned otherwise.
"""

import math
import time

from ik_service.solvers.result import CONVERGED, IKResult, TIMED_OUT, UNREACHABLE, verify
import numpy as np

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_KEPT_RESTARTS = 256  # restart starts kept per method instance


class State:
    """One evaluated configuration: theta (m,), raw (6k,), e (n',), J (n', m), energy E."""

    __slots__ = ('theta', 'raw', 'e', 'J', 'energy', 'task_energy')

    def __init__(self, theta, raw, e, J, energy, task_energy):
        """Keep the arrays as given (no copies)."""
        self.theta = theta
        self.raw = raw
        self.e = e
        self.J = J
        self.energy = energy
        self.task_energy = task_energy


class IKMethod:
    """
    Base class of the methods: the shared loop; subclasses implement the step.

    A subclass sets `name` and implements `reset(state)` (start of an attempt),
    `propose(state)` (a trial theta (m,) within the limits, or None to give up) and
    `accept(state, trial)` (whether the trial replaces the state; the method adapts its
    step or damping here). `stall_window` and `stall_ratio` tune the stall rule.
    """

    name = None
    stall_window = 10
    stall_ratio = 0.99

    def __init__(self, problem, options):
        """Prepare solves of `problem` (a `Problem`) with `options`; `start` sets the seed."""
        self.problem = problem
        self.options = options
        self.damping = options.damping
        self.model = problem.model
        self.seed = None
        self._lower = self.model.lower
        self._upper = self.model.upper
        self._bounded = bool(np.all(np.isfinite(self._lower)) and np.all(
            np.isfinite(self._upper)))
        self._continuous = np.array([kind == 'continuous' for kind in self.model.joint_types])
        self._has_continuous = bool(self._continuous.any())
        self._continuous_indices = np.flatnonzero(self._continuous).tolist()
        bounded = np.isfinite(self._lower) & np.isfinite(self._upper)
        self._sample_low = np.where(bounded, self._lower, -_PI)
        self._sample_high = np.where(bounded, self._upper, _PI)
        self._restart_rows = np.empty((0, self.model.m))
        self._later_restarts = None  # [next restart index, its generator] past the kept rows
        self._rest_weight = options.rest_weight
        self._rest_active = False
        if options.rest_weight > 0:
            self._rest_sqrt = math.sqrt(options.rest_weight)
            self._rest_rows = self._rest_sqrt * np.eye(self.model.m)
        self._prepare_criterion()

    def start(self, seed):
        """
        Set the seed of the next `solve`, and the rest posture.

        seed: (m,) float64, not written to; kept clamped to the limits (a fresh array).
        Raises InvalidInputError if it is not finite.
        """
        values = seed.tolist()
        total = sum(values)
        if total - total != 0.0:  # a NaN or an infinity makes it NaN
            self.model.check_joint_vector(seed)
        seed = np.minimum(seed, self._upper)
        self.seed = np.maximum(seed, self._lower, out=seed)
        if self._rest_weight > 0:
            posture = self.options.rest_posture
            self._rest_posture = seed if posture is None else np.array(posture)

    def _prepare_criterion(self):
        """Precompute the loop's convergence test from the targets' weights and tolerances."""
        problem, options = self.problem, self.options
        constrained = problem.weights > 0
        self._simple = (problem.k == 1 and problem.targets[0].tolerances is None
                        and bool(np.all(constrained)))
        self._position_tolerance2 = options.position_tolerance ** 2
        self._orientation_tolerance2 = options.orientation_tolerance ** 2
        norm_tolerance = np.full((problem.k, 2), np.inf)  # [m], [rad] per target
        axis_tolerance = np.full((problem.k, 6), np.inf)
        for t, target in enumerate(problem.targets):
            if target.tolerances is None:
                norm_tolerance[t] = (options.position_tolerance, options.orientation_tolerance)
            else:
                axis_tolerance[t] = target.tolerances
        self._mask = constrained.reshape(-1).astype(float)
        self._norm_tolerance = norm_tolerance
        self._norm_tolerance2 = norm_tolerance ** 2
        self._axis_tolerance = np.where(constrained, axis_tolerance, np.inf).reshape(-1)

    def converged(self, raw):
        """Return whether the raw stacked error (6k,) meets every target's tolerances."""
        if self._simple:
            return (float(raw[:3] @ raw[:3]) <= self._position_tolerance2
                    and float(raw[3:] @ raw[3:]) <= self._orientation_tolerance2)
        masked = raw * self._mask
        squares = (masked * masked).reshape(-1, 2, 3).sum(axis=2)
        return bool(np.all(squares <= self._norm_tolerance2)
                    and np.all(np.abs(masked) <= self._axis_tolerance))

    def project(self, theta):
        """Return theta (m,) clamped to the joint limits, in place (continuous untouched)."""
        np.minimum(theta, self._upper, out=theta)
        return np.maximum(theta, self._lower, out=theta)

    def evaluate(self, theta):
        """Return the `State` at theta (m,), with the rest term while it is active."""
        raw, e, jacobian = self.problem.evaluate(theta)
        task_energy = 0.5 * float(e @ e)
        if not self._rest_active:
            return State(theta, raw, e, jacobian, task_energy, task_energy)
        pull = self._rest_sqrt * (theta - self._rest_posture)
        return State(theta, raw, np.concatenate((e, pull)),
                     np.vstack((jacobian, self._rest_rows)),
                     task_energy + 0.5 * float(pull @ pull), task_energy)

    def reset(self, state):
        """Start an attempt at `state`; subclasses reset their damping or step here."""

    def propose(self, state):
        """Return a trial theta (m,) within the limits, or None when the method gives up."""
        raise NotImplementedError

    def accept(self, state, trial):
        """Return whether `trial` (a State) replaces `state`; adapt the step here."""
        raise NotImplementedError

    def _attempt(self, theta, deadline):
        """Iterate from theta (m,); return (state, converged, iterations, timed_out)."""
        self._rest_active = self._rest_weight > 0
        state = self.evaluate(theta)
        self.reset(state)
        max_iterations = self.options.max_iterations
        window, ratio = self.stall_window, self.stall_ratio
        iterations = 0
        window_energy = state.energy
        clock = time.perf_counter
        while True:
            if self.converged(state.raw):
                return state, True, iterations, False
            if iterations >= max_iterations:
                return state, False, iterations, False
            if clock() >= deadline:
                return state, False, iterations, True
            trial_theta = self.propose(state)
            stalled = trial_theta is None
            if not stalled:
                iterations += 1
                trial = self.evaluate(trial_theta)
                if self.accept(state, trial):  # a NaN or inf energy is always rejected
                    state = trial
                if iterations % window == 0:
                    stalled = state.energy > ratio * window_energy
                    window_energy = state.energy
            if stalled:
                if not self._rest_active:
                    return state, False, iterations, False
                self._rest_active = False
                state = self.evaluate(state.theta)
                self.reset(state)
                window_energy = state.energy

    def unwrap(self, theta):
        """Return theta (m,) with continuous joints within pi of the seed."""
        if self._has_continuous:
            theta = theta.copy()
            seed = self.seed
            for i in self._continuous_indices:  # Python's float % is numpy's mod
                theta[i] = seed[i] + (theta[i] - seed[i] + _PI) % _TWO_PI - _PI
        return theta

    def restart_configuration(self, restart):
        """
        Return the start (m,) of restart `restart` (0-based), uniform within the limits.

        Row i is the i-th draw rng.uniform(sample_low, sample_high) of
        numpy.random.default_rng(options.random_seed): the same for every solve, so the
        first rows are drawn once and kept (the draws cost more than an attempt); later
        rows come from a generator that follows on, asked for in order.
        """
        rows = self._restart_rows
        if restart < len(rows):
            return rows[restart]
        low, high, m = self._sample_low, self._sample_high, self.model.m
        if restart < _KEPT_RESTARTS:
            count = min(max(2 * len(rows), 8, restart + 1), _KEPT_RESTARTS)
            rng = np.random.default_rng(self.options.random_seed)
            self._restart_rows = rng.uniform(low, high, size=(count, m))
            return self._restart_rows[restart]
        if self._later_restarts is None or self._later_restarts[0] != restart:
            rng = np.random.default_rng(self.options.random_seed)
            rng.uniform(low, high, size=(restart, m))  # the draws before this one
            self._later_restarts = [restart, rng]
        self._later_restarts[0] += 1
        return self._later_restarts[1].uniform(low, high)

    def candidate(self, theta):
        """Return (theta unwrapped, verify's tuple) for a converged attempt's theta (m,)."""
        problem, options = self.problem, self.options
        candidate = self.unwrap(theta)
        return candidate, verify(problem.backend, problem.targets, problem.weights, candidate,
                                 options.position_tolerance, options.orientation_tolerance)

    def solve(self, start_time):
        """Run the attempts and return the verified `IKResult` (time from start_time [s])."""
        options = self.options
        deadline = start_time + options.timeout
        closest = options.solution_choice == 'closest'
        best = None
        solution, solution_distance = None, math.inf
        iterations = restarts = 0
        timed_out = False
        theta = self.seed.copy()
        for attempt in range(options.max_restarts + 1):
            if attempt > 0:
                if time.perf_counter() >= deadline:
                    timed_out = True
                    break
                theta = self.restart_configuration(attempt - 1).copy()
                restarts += 1
            state, converged, attempt_iterations, timed_out = self._attempt(theta, deadline)
            iterations += attempt_iterations
            if best is None or state.task_energy < best.task_energy:
                best = state
            if converged:
                solution, solution_distance, done = self.keep_solution(
                    state.theta, solution, solution_distance, closest)
                if done:
                    break
            if timed_out:
                break
        return self.result(start_time, solution, best.theta, iterations, restarts, timed_out)

    def keep_solution(self, theta, solution, solution_distance, closest):
        """
        Verify a converged theta (m,) and keep it if it is the solution to return.

        solution: the kept (candidate, checked) or None; solution_distance: its distance to
        the seed; closest: solution_choice is 'closest'. Returns (solution, distance, done):
        done once a verified solution ends the search ('first').
        """
        candidate, checked = self.candidate(theta)
        if not checked[0]:
            return solution, solution_distance, False
        if not closest:
            return (candidate, checked), solution_distance, True
        distance = float(np.linalg.norm(candidate - self.seed))
        if distance < solution_distance:
            return (candidate, checked), distance, False
        return solution, solution_distance, False

    def result(self, start_time, solution, best_theta, iterations, restarts, timed_out):
        """
        Return the `IKResult` of a search.

        solution: None or (theta (m,), verify's tuple) of the chosen verified solution;
        best_theta: (m,) the attempts' smallest-energy theta (verified here when there is
        no solution); iterations, restarts: counts over the attempts; timed_out: whether
        the timeout stopped the search.
        """
        problem, options = self.problem, self.options
        if solution is not None:
            theta, checked = solution
        else:
            theta = self.unwrap(best_theta)
            checked = verify(problem.backend, problem.targets, problem.weights, theta,
                             options.position_tolerance, options.orientation_tolerance)
        return self.report(start_time, theta, checked, solution is not None, timed_out,
                           iterations, restarts)

    def report(self, start_time, theta, checked, found, timed_out, iterations, restarts):
        """
        Return the `IKResult` of theta (m,) and its verification.

        checked: verify's (success, position_error, orientation_error, tip_errors) of theta;
        found: theta is a verified solution of the search (else its best effort);
        timed_out, iterations, restarts: as for `result`.
        """
        success, position_error, orientation_error, tip_errors = checked
        if found or success:
            reason = CONVERGED
        else:
            reason = TIMED_OUT if timed_out else UNREACHABLE
        # positional: in IKResult's field order (half the cost of keywords, on every solve)
        return IKResult(success, theta, position_error, orientation_error, iterations,
                        restarts, time.perf_counter() - start_time, reason, self.name,
                        tip_errors)
