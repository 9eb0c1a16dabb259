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
The attempt starts with lambda = damping (1 + max diag A) at its first state and nu = 2
(lambda never falls below 1e-12 (1 + max diag A)), and gives up when lambda exceeds 1e12,
or when E fell by less than 10% over the last 3 trials (the search's stall rule,
stall_window 3, stall_ratio 0.9). Damping is relative to the scale of A (the book's
tau, eq. 3.14): the same damping fits a small arm and a long one.
Reference: K. Madsen, H. B. Nielsen, O. Tingleff, "Methods for non-linear least squares
problems", 2004, section 3.2.

Two implementations: this step inside the reference search (`ik_service.solvers.search`),
and `LevenbergMarquardtStep` of the compiled search (src/compiled_search.cpp, through
`ik_service.solvers.compiled`), which runs the same search with this step in C++ and is
used by default; the constants below are read by both (`compiled.StepConstants`).
"""

import eigenpy
from ik_service.solvers.step import Step
import numpy as np

_SUCCESS = eigenpy.ComputationInfo.Success


class LevenbergMarquardt(Step):
    """
    Levenberg-Marquardt: damped Gauss-Newton steps, damping adapted to the step's quality.

    damping: the initial lambda of every attempt over the scale 1 + max diag J^T J of its
    first state (dimensionless): small (1e-3 .. 1e-1) starts near Gauss-Newton, large near
    gradient descent.
    """

    name = 'levenberg_marquardt'
    # An attempt whose energy fell by less than 10% over 3 trials is abandoned for a
    # restart: measured on the benchmark's arms (TRAC-IK protocol), this cuts the mean
    # iterations per solve by a third against 1% over 10, at the same success.
    stall_window = 3
    stall_ratio = 0.9
    # lambda >= lambda_floor (1 + max diag A); the attempt gives up once lambda > lambda_ceiling
    lambda_floor = 1e-12
    lambda_ceiling = 1e12
    # an accepted step shrinks lambda by at most this factor (Nielsen's 1/3)
    lambda_least_factor = 1.0 / 3.0
    # lambda's factor while J^T J + lambda I cannot be factored
    lambda_failed_factor = 10.0
    # nu: lambda's factor on a rejected step, nu_initial at first and after an accepted
    # step, times nu_growth after each rejected one
    nu_initial = 2.0
    nu_growth = 2.0

    def __init__(self, problem, options):
        """Prepare the Cholesky solver."""
        super().__init__(problem, options)
        self._llt = eigenpy.LLT(self.model.m)
        self._eye = np.eye(self.model.m)

    def reset(self, state):
        """Start at `state` with lambda = damping (1 + max diag J^T J), nu = 2."""
        self._normal_equations(state)
        self._lambda = self.damping * self._diagonal_scale
        self._nu = self.nu_initial

    def _normal_equations(self, state):
        """Compute A = J^T J, g = J^T e and the scale 1 + max diag A of `state` (kept)."""
        jacobian = state.J
        self._normal = jacobian.T @ jacobian
        self._gradient = jacobian.T @ state.e
        self._diagonal_scale = 1.0 + float(self._normal.diagonal().max())
        self._normal_state = state

    def propose(self, state):
        """Return the projected trial theta (m,), or None once lambda > 1e12."""
        if self._normal_state is not state:
            self._normal_equations(state)
        normal, gradient, llt = self._normal, self._gradient, self._llt
        while True:
            if self._lambda > self.lambda_ceiling:
                return None
            self._lambda = max(self._lambda, self.lambda_floor * self._diagonal_scale)
            damped = normal + self._lambda * self._eye
            llt.compute(damped)
            if llt.info() == _SUCCESS:
                break
            self._lambda *= self.lambda_failed_factor
        theta = state.theta
        trial = theta - llt.solve(gradient).reshape(-1)  # eigenpy gives (1, 1) at m = 1
        trial = self.hold_limits(damped, gradient, theta, trial, self._diagonal_scale, llt)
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
                self._lambda *= max(self.lambda_least_factor, 1.0 - (2.0 * rho - 1.0) ** 3)
            else:
                self._lambda *= self.lambda_least_factor
            self._nu = self.nu_initial
            return True
        self._lambda *= self._nu
        self._nu *= self.nu_growth
        return False
