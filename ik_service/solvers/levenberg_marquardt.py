"""
Levenberg-Marquardt with Nielsen's adaptive damping: the default method.

The algorithm, exactly (so that it can be ported):
    A = J^T J,  g = J^T e                          (J, e: the state's weighted Jacobian
                                                     and residual, rest rows included)
    solve (A + lambda I) d = -g by Cholesky         (m x m; lambda > 0 keeps it definite)
    t = theta + d; if t leaves the limits, the joints it pushes out are held on their limit
    (their step fixed to limit - theta by a penalty 1e10 (1 + max diag A) on the diagonal,
    one re-solve of the same system), then t is clamped to the limits
    s = t - theta,  predicted = -(g^T s + 1/2 s^T A s),  actual = E(theta) - E(t)
    accepted if actual > 0:  lambda *= max(1/3, 1 - (2 actual/predicted - 1)^3),  nu = 2
    rejected otherwise:      lambda *= nu,  nu *= 2
The attempt starts with lambda = damping and nu = 2 (lambda never falls below
1e-12 (1 + max diag A)) and gives up when lambda exceeds 1e12, or when E fell by less than
10% over the last 3 trials (the base loop's stall rule, stall_window 3, stall_ratio 0.9).
Reference: K. Madsen, H. B. Nielsen, O. Tingleff, "Methods for non-linear least squares
problems", 2004, section 3.2.

Two implementations of the same loop: this module's pure-Python one (`propose`, `accept` and
the search of `ik_service.solvers.base`), and the compiled one of src/lm_native.cpp
(`ik_service.solvers._lm_native`, built by setup.py), which runs the whole search of a solve
in C++ on a copy of the reduced Pinocchio model (holding the GIL for its first millisecond,
then releasing it, so a long search runs beside other threads): the attempts, the
unwrapping of continuous joints toward the seed and the verification of every candidate by
a fresh FK on a Pinocchio Data of its own (`verify`'s rule, which the tests check it
against). The compiled search is used when `options.native` is True (the default), the
backend is a `PinocchioBackend` and there is no rest-posture pull (`rest_weight` > 0 runs in
Python); `SolverOptions(native=False)` forces the Python loop. Either way Python draws the
restart configurations (the same seeded RNG: the first 256 are drawn once per method and
handed over together) and builds the `IKResult`.
"""

import time

import eigenpy
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.solvers.base import _KEPT_RESTARTS, IKMethod
import numpy as np

try:
    from ik_service.solvers import _lm_native
except ImportError:  # not built (a source tree without `pip install -e .`): Python loop
    _lm_native = None

_SUCCESS = eigenpy.ComputationInfo.Success
_HOLD = 1e10


class LevenbergMarquardt(IKMethod):
    """
    Levenberg-Marquardt: damped Gauss-Newton steps, damping adapted to the step's quality.

    damping: the initial lambda of every attempt, in the units of J^T J ([m^2/rad^2] for a
    revolute arm): small (1e-3 .. 1e-1) starts near Gauss-Newton, large near gradient descent.
    """

    name = 'levenberg_marquardt'
    # An attempt whose energy fell by less than 10% over 3 trials is abandoned for a
    # restart: measured on the benchmark's arms (TRAC-IK protocol), this cuts the mean
    # iterations per solve by a third against 1% over 10, at the same success.
    stall_window = 3
    stall_ratio = 0.9

    def __init__(self, problem, options):
        """Prepare the Cholesky solver and the limit arrays."""
        super().__init__(problem, options)
        self._llt = eigenpy.LLT(self.model.m)
        self._eye = np.eye(self.model.m)
        self._has_limits = bool(np.any(np.isfinite(self._lower) | np.isfinite(self._upper)))
        self.native = None
        self._kept = None
        if (options.native and _lm_native is not None and options.rest_weight == 0
                and isinstance(problem.backend, PinocchioBackend)):
            self.native = _lm_native.NativeLM(self.model.pinocchio_model, self._native_config())

    def _native_config(self):
        """Return the constants of the compiled loop: model maps, weights, tolerances."""
        problem, model = self.problem, self.model
        world_in_base = problem._world_in_base
        k, m = problem.k, model.m
        supports = np.ones((k, m))
        if k > 1:
            supports = np.array([model.tip_supports[i] for i in problem.tip_index], dtype=float)
        floats = np.ascontiguousarray
        return {
            'm': m, 'k': k, 'n': int(problem.n),
            'frame_ids': floats(problem._frame_ids, dtype=float),
            'scalar_theta': floats(model._scalar_theta, dtype=float),
            'scalar_q': floats(model._scalar_q, dtype=float),
            'cont_theta': floats(model._cont_theta, dtype=float),
            'cont_q': floats(model._cont_q, dtype=float),
            'lower': floats(self._lower, dtype=float),
            'upper': floats(self._upper, dtype=float),
            'has_limits': self._has_limits,
            'transform': world_in_base is not None,
            'world_in_base': floats(np.eye(4) if world_in_base is None
                                    else world_in_base.homogeneous, dtype=float),
            'supports': floats(supports),
            'has_rotation': floats(problem.has_rotation, dtype=float),
            'unit': problem._unit,
            'rows': floats(problem.rows, dtype=float),
            'scale': floats(problem._scale, dtype=float),
            'mask': floats(self._mask),
            'norm_tolerance': floats(self._norm_tolerance),
            'axis_tolerance': floats(self._axis_tolerance),
            'damping': float(self.damping),
            'closest': self.options.solution_choice == 'closest',
            'max_iterations': int(self.options.max_iterations),
            'stall_window': int(self.stall_window),
            'stall_ratio': float(self.stall_ratio),
        }

    def _kept_starts(self):
        """Return the kept restart rows (r, m) of a search, C-contiguous (drawn once)."""
        if self._kept is None:
            count = min(self.options.max_restarts, _KEPT_RESTARTS)
            if count > 0:
                self.restart_configuration(count - 1)
            self._kept = self._restart_rows[:count]
        return self._kept

    def start(self, seed):
        """Set the seed (m,); the compiled search checks and clamps it itself."""
        if self.native is None:
            super().start(seed)
        else:
            self.seed = seed

    def solve(self, start_time):
        """Run the search (compiled when `native` is set) and return the `IKResult`."""
        native = self.native
        if native is None:
            return super().solve(start_time)
        options, targets = self.options, self.problem.targets
        poses = (targets[0].target_in_base if len(targets) == 1
                 else np.stack([t.target_in_base for t in targets]))
        deadline = start_time + options.timeout
        theta, errors = np.empty(self.model.m), np.empty((len(targets), 6))
        clock = time.perf_counter
        try:
            outcome = native.search(poses, self.seed, self._kept_starts(),
                                    options.max_restarts + 1, deadline - clock(), theta, errors)
        except ValueError:
            self.model.check_joint_vector(self.seed)  # InvalidInputError for a NaN seed
            raise
        while not outcome[3]:  # past the kept rows: one restart at a time
            outcome = native.resume(self.restart_configuration(outcome[0] - 1).reshape(1, -1),
                                    deadline - clock(), theta, errors)
        started, iterations, timed_out, _, found, success, position, orientation = outcome
        return self.report(start_time, theta, (success, position, orientation, errors),
                           found, timed_out, iterations, started - 1)

    def reset(self, state):
        """Start with lambda = damping, nu = 2, and forget the cached normal equations."""
        self._lambda = self.damping
        self._nu = 2.0
        self._normal_state = None

    def propose(self, state):
        """Return the projected trial theta (m,), or None once lambda > 1e12."""
        if self._normal_state is not state:
            jacobian = state.J
            self._normal = jacobian.T @ jacobian
            self._gradient = jacobian.T @ state.e
            self._scale = 1.0 + float(self._normal.diagonal().max())
            self._normal_state = state
        normal, gradient, llt = self._normal, self._gradient, self._llt
        while True:
            if self._lambda > 1e12:
                return None
            self._lambda = max(self._lambda, 1e-12 * self._scale)
            damped = normal + self._lambda * self._eye
            llt.compute(damped)
            if llt.info() == _SUCCESS:
                break
            self._lambda *= 10.0
        theta = state.theta
        trial = theta - llt.solve(gradient).reshape(-1)  # eigenpy gives (1, 1) at m = 1
        if self._has_limits:
            clamped = np.minimum(np.maximum(trial, self._lower), self._upper)
            held = clamped != trial
            if held.any():
                penalty = held * (_HOLD * self._scale)
                damped.flat[::self.model.m + 1] += penalty
                llt.compute(damped)
                trial = theta + llt.solve(penalty * (clamped - theta) - gradient).reshape(-1)
                trial = np.minimum(np.maximum(trial, self._lower), self._upper)
        self._step = trial - theta
        return trial

    def accept(self, state, trial):
        """Accept a decrease of E and lower lambda by the gain ratio, else raise lambda."""
        actual = state.energy - trial.energy
        if actual > 0.0:
            step = self._step
            predicted = -(float(self._gradient @ step) + 0.5 * float(step @ self._normal @ step))
            if predicted > 0.0:
                rho = actual / predicted
                self._lambda *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            else:
                self._lambda /= 3.0
            self._nu = 2.0
            return True
        self._lambda *= self._nu
        self._nu *= 2.0
        return False
