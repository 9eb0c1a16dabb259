"""Gauss-Newton: the pseudo-inverse step, by least squares (SVD), with backtracking."""

from ik_service.solvers.line_search import LeastSquaresMethod
import numpy as np


class GaussNewton(LeastSquaresMethod):
    """
    The pseudo-inverse step d = -J^+ e, solved as least squares min |J d + e|.

    np.linalg.lstsq (an SVD) drops singular values below machine precision * max(n, m)
    * sigma_max, so the step stays finite and minimal-norm at singularities (rank
    deficiency); it is never a plain inverse. Armijo backtracking along d keeps every
    accepted step a decrease. Joints the step pushes past a limit are held on it and the
    others solved again (see `ik_service.solvers.line_search`).
    damping: not used. Gauss-Newton is the undamped method; a larger singular-value
    cut-off would stall it near singular targets. Use damped_least_squares or
    levenberg_marquardt for a damped step.
    """

    name = 'gauss_newton'

    def free_step(self, block, residual):
        """Return the least-squares step of the free joints: -B^+ r."""
        return np.linalg.lstsq(block, -residual, rcond=None)[0]

    def direction(self, state, gradient):
        """Return -J^+ e by lstsq (rcond = machine precision)."""
        return -np.linalg.lstsq(state.J, state.e, rcond=None)[0]
