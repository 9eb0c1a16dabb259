"""
The search of a solve: attempts, restarts, convergence, unwrapping, verification, the result.

This is the reference implementation; the compiled search (`ik_service.solvers.compiled`,
src/compiled_search.cpp) is a second implementation of the same search, with a compiled
mirror of every method's step, and the parity tests (test/test_solvers_compiled.py) hold it
to this one.

A solve runs attempts: the first from the seed (clamped to the limits), then up to
`max_restarts` from random configurations (`RestartSequence`: uniform within the limits,
continuous joints in [-pi, pi], from an RNG seeded with `random_seed`, so the same inputs
give the same output as long as the timeout does not cut the solve short). Each attempt
iterates a method's `Step` on the energy
    E(theta) = 1/2 e^T e + 1/2 r |theta - rest|^2      (e: the weighted residual of `Problem`)
where the rest term is present only while `rest_weight` r > 0 and is dropped (the attempt
goes on from where it is) once the attempt stalls with it. One iteration = one trial
evaluation (one kinematics pass): the step proposes a trial theta from the current state,
projected onto the joint limits, and accepts or rejects it. An attempt stops when the
`Criterion` holds on its raw error, after its budget of trials (`attempt_budget`: the
options' max_iterations times the step's iteration_factor), when it stalls (the step
gives up, or the energy fell by less than the step's `stall_ratio` over `stall_window`
iterations), or at the timeout. A converged attempt's theta is unwrapped (continuous joints
within pi of the seed) and verified by `ik_service.solvers.result.verify` (a fresh FK)
before it can be returned as a success: the first one, or with solution_choice 'closest'
the one nearest the seed among those the timeout allows. Without one, the best effort
(smallest task energy, unwrapped and verified) is returned.
"""

import math
import time

from ik_service.solvers.result import Criterion, search_result, verify
from ik_service.solvers.step import attempt_budget
import numpy as np

_PI = math.pi
_TWO_PI = 2.0 * math.pi
KEPT_RESTARTS = 256  # restart starts kept by a RestartSequence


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


class RestartSequence:
    """
    The start configurations of the restarts of a model: row i is restart i (0-based).

    Row i is the i-th draw rng.uniform(low, high) (m,) of numpy.random.default_rng(seed),
    low/high the limits (-pi/pi for unbounded joints), as `RobotModel.random_configuration`
    draws them: the same for every solve, so the first `KEPT_RESTARTS` rows are drawn once
    and kept (the draws cost more than an attempt); later rows come from a generator that
    follows on, asked for in order (out of order, they are drawn again from the start).
    """

    def __init__(self, model, seed):
        """Prepare the draws for `model` (its limits) from RNG seed `seed`."""
        bounded = np.isfinite(model.lower) & np.isfinite(model.upper)
        self._low = np.where(bounded, model.lower, -_PI)
        self._high = np.where(bounded, model.upper, _PI)
        self._m = model.m
        self._seed = seed
        self._rows = np.empty((0, model.m))
        self._later = None  # [next restart index, its generator] past the kept rows

    def row(self, restart):
        """Return the start (m,) of restart `restart` (0-based); do not write to it."""
        rows = self._rows
        if restart < len(rows):
            return rows[restart]
        if restart < KEPT_RESTARTS:
            count = min(max(2 * len(rows), 8, restart + 1), KEPT_RESTARTS)
            rng = np.random.default_rng(self._seed)
            self._rows = rng.uniform(self._low, self._high, size=(count, self._m))
            return self._rows[restart]
        if self._later is None or self._later[0] != restart:
            rng = np.random.default_rng(self._seed)
            rng.uniform(self._low, self._high, size=(restart, self._m))  # the draws before
            self._later = [restart, rng]
        self._later[0] += 1
        return self._later[1].uniform(self._low, self._high)

    def first(self, count):
        """Return the first min(count, KEPT_RESTARTS) rows (r, m), C-contiguous, kept."""
        count = min(count, KEPT_RESTARTS)
        if count > 0:
            self.row(count - 1)
        return self._rows[:count]


class Search:
    """
    The reference search of one problem with one method's step; see the module.

    problem: the `Problem`; options: the `SolverOptions`; step: the method's `Step` on that
    problem. Holds per-solve state: one Search per thread, like its backend.
    """

    def __init__(self, problem, options, step):
        """Prepare the criterion, the restart sequence, the unwrapping and the rest pull."""
        self.problem = problem
        self.options = options
        self.step = step
        self.model = model = problem.model
        self.criterion = Criterion(problem, options)
        self.restarts = RestartSequence(model, options.random_seed)
        self.seed = None
        self._lower, self._upper = model.lower, model.upper
        self._continuous = [i for i, kind in enumerate(model.joint_types)
                            if kind == 'continuous']
        self._rest_weight = options.rest_weight
        self._rest_active = False
        if options.rest_weight > 0:
            self._rest_sqrt = math.sqrt(options.rest_weight)
            self._rest_rows = self._rest_sqrt * np.eye(model.m)

    def start(self, seed):
        """
        Set the seed of the next `run`, and the rest posture.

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

    def attempt(self, theta, deadline):
        """Iterate from theta (m,); return (state, converged, iterations, timed_out)."""
        step, met = self.step, self.criterion.met
        self._rest_active = self._rest_weight > 0
        state = self.evaluate(theta)
        step.reset(state)
        max_iterations = attempt_budget(type(step), self.options)
        window, ratio = step.stall_window, step.stall_ratio
        iterations = 0
        window_energy = state.energy
        clock = time.perf_counter
        while True:
            if met(state.raw):
                return state, True, iterations, False
            if iterations >= max_iterations:
                return state, False, iterations, False
            if clock() >= deadline:
                return state, False, iterations, True
            trial_theta = step.propose(state)
            stalled = trial_theta is None
            if not stalled:
                iterations += 1
                trial = self.evaluate(trial_theta)
                if step.accept(state, trial):  # a NaN or inf energy is always rejected
                    state = trial
                if iterations % window == 0:
                    stalled = state.energy > ratio * window_energy
                    window_energy = state.energy
            if stalled:
                if not self._rest_active:
                    return state, False, iterations, False
                self._rest_active = False
                state = self.evaluate(state.theta)
                step.reset(state)
                window_energy = state.energy

    def unwrap(self, theta):
        """Return theta (m,) with continuous joints within pi of the seed."""
        if self._continuous:
            theta = theta.copy()
            seed = self.seed
            for i in self._continuous:  # Python's float % is numpy's mod
                theta[i] = seed[i] + (theta[i] - seed[i] + _PI) % _TWO_PI - _PI
        return theta

    def verify(self, theta):
        """Return `verify`'s (success, position_error, orientation_error, tip_errors) of theta."""
        problem = self.problem
        return verify(problem.backend, problem.targets, theta, self.criterion)

    def keep_solution(self, theta, solution, solution_distance, closest):
        """
        Unwrap and verify a converged theta (m,); keep it if it is the solution to return.

        solution: the kept (candidate, checked) or None; solution_distance: its distance to
        the seed; closest: solution_choice is 'closest'. Returns (solution, distance, done):
        done once a verified solution ends the search ('first').
        """
        candidate = self.unwrap(theta)
        checked = self.verify(candidate)
        if not checked[0]:
            return solution, solution_distance, False
        if not closest:
            return (candidate, checked), solution_distance, True
        distance = float(np.linalg.norm(candidate - self.seed))
        if distance < solution_distance:
            return (candidate, checked), distance, False
        return solution, solution_distance, False

    def run(self, seed, start_time=None):
        """
        Search from seed (m,); return the verified `IKResult`.

        start_time: [s] (perf_counter) the timeout runs from; None: from now.
        """
        self.start(seed)
        start_time = time.perf_counter() if start_time is None else start_time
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
                theta = self.restarts.row(attempt - 1).copy()
                restarts += 1
            state, converged, attempt_iterations, timed_out = self.attempt(theta, deadline)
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
        if solution is not None:
            theta, checked = solution
        else:
            theta = self.unwrap(best.theta)
            checked = self.verify(theta)
        return search_result(start_time, theta, checked, solution is not None, timed_out,
                             iterations, restarts, self.step.name)
