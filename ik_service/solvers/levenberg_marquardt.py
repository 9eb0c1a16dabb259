"""
Levenberg-Marquardt with Nielsen's adaptive damping: the default method.

The algorithm, exactly (so that it can be ported):
    A = J^T J,  g = J^T e                          (J, e: the state's weighted Jacobian
                                                     and residual, rest rows included)
    solve (A + lambda I) d = -g by Cholesky         (m x m; lambda > 0 keeps it definite)
    s = clamp(theta + d) - theta                    (the step, projected on the limits)
    predicted = -(g^T s + 1/2 s^T A s),  actual = E(theta) - E(theta + s)
    accepted if actual > 0:  lambda *= max(1/3, 1 - (2 actual/predicted - 1)^3),  nu = 2
    rejected otherwise:      lambda *= nu,  nu *= 2
The attempt starts with lambda = damping (a floor of 1e-12 (1 + max diag A) applies when
damping is 0 or lambda has shrunk below it) and nu = 2; it gives up when lambda exceeds 1e12.
Reference: K. Madsen, H. B. Nielsen, O. Tingleff, "Methods for non-linear least squares
problems", 2004, section 3.2.
"""

import eigenpy
from ik_service.solvers.base import IKMethod
import numpy as np

_SUCCESS = eigenpy.ComputationInfo.Success


class LevenbergMarquardt(IKMethod):
    """
    Levenberg-Marquardt: damped Gauss-Newton steps, damping adapted to the step's quality.

    damping: the initial lambda of every attempt, in the units of J^T J ([m^2/rad^2] for a
    revolute arm): small (1e-3 .. 1e-1) starts near Gauss-Newton, large near gradient descent.
    """

    name = 'levenberg_marquardt'
    stall_window = 10
    stall_ratio = 0.99

    def reset(self, state):
        """Start with lambda = damping, nu = 2, and forget the cached normal equations."""
        self._lambda = self.damping
        self._nu = 2.0
        self._normal_state = None
        self._llt = eigenpy.LLT(self.model.m)
        self._bounded_any = bool(np.any(np.isfinite(self._lower) | np.isfinite(self._upper)))

    def _normal_equations(self, state):
        """Return (A (m, m), g (m,)) of state, computed once per state."""
        if self._normal_state is not state:
            jacobian = state.J
            self._normal = (jacobian.T @ jacobian, jacobian.T @ state.e)
            self._floor = 1e-12 * (1.0 + float(self._normal[0].diagonal().max()))
            self._normal_state = state
        return self._normal

    def propose(self, state):
        """Return clamp(theta + d) with (A + lambda I) d = -g, or None once lambda > 1e12."""
        normal, gradient = self._normal_equations(state)
        while True:
            if self._lambda > 1e12:
                return None
            self._lambda = max(self._lambda, self._floor)
            damped = normal.copy()
            damped.flat[::self.model.m + 1] += self._lambda
            self._llt.compute(damped)
            if self._llt.info() == _SUCCESS:
                break
            self._lambda *= 10.0
        theta = state.theta
        trial = theta - self._llt.solve(gradient)
        if self._bounded_any:
            outside = (trial > self._upper) | (trial < self._lower)
            if outside.any():
                trial = self._bounded_step(theta, trial, outside, damped, gradient)
        self._step = trial - theta
        return trial

    def _bounded_step(self, theta, trial, outside, damped, gradient):
        """
        Return the trial with the joints it pushes past a limit held there (active set).

        Joints whose step leaves the limits are put on their limit; the step of the others
        is solved again from the same damped system with those joints fixed (their rows and
        columns replaced by the identity), at most m times (a joint fixed once stays
        fixed). Returns the projected trial (m,).
        """
        fixed = outside
        lower, upper = self._lower, self._upper
        for _ in range(self.model.m):
            held = np.flatnonzero(fixed)
            step_held = np.minimum(np.maximum(trial[held], lower[held]), upper[held]) \
                - theta[held]
            system = damped.copy()
            rhs = -gradient - damped[:, held] @ step_held
            system[held, :] = 0.0
            system[:, held] = 0.0
            system[held, held] = 1.0
            rhs[held] = step_held
            self._llt.compute(system)
            trial = theta + self._llt.solve(rhs)
            outside = (trial > upper) | (trial < lower)
            outside[held] = False
            if not outside.any():
                break
            fixed = fixed | outside
        return self.project(trial)

    def accept(self, state, trial):
        """Accept a decrease of E and lower lambda by the gain ratio, else raise lambda."""
        actual = state.energy - trial.energy
        if actual > 0.0:
            normal, gradient = self._normal
            step = self._step
            predicted = -(float(gradient @ step) + 0.5 * float(step @ normal @ step))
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
