"""Gauss-Newton: the pseudo-inverse step, by least squares (QR, else SVD), with backtracking."""

from ik_service.solvers.line_search import LeastSquaresMethod
import numpy as np

# The QR's rank test: R's diagonal within this factor of its largest entry, else the SVD
QR_RCOND = 1e-10


def minimum_norm_solution(matrix, rhs):
    """
    Return the minimal-norm least-squares solution x of matrix (n, m) x = rhs (n,).

    By a Householder QR where it has full rank: of matrix^T for n <= m (x = Q R^-T rhs),
    of matrix for n > m (x = R^-1 Q^T rhs); where R's diagonal has an entry at most
    QR_RCOND times its largest (rank deficient or nearly), by np.linalg.lstsq (an SVD,
    singular values below machine precision * max(n, m) * the largest dropped). The
    compiled search's `minimum_norm_solution` (src/compiled_search.cpp) is the same rule.
    """
    rows, columns = matrix.shape
    q, r = np.linalg.qr(matrix.T if rows <= columns else matrix)
    diagonal = np.abs(np.diagonal(r))
    if diagonal.size and diagonal.min() > QR_RCOND * diagonal.max():
        if rows <= columns:
            return q @ np.linalg.solve(r.T, rhs)
        return np.linalg.solve(r, q.T @ rhs)
    return np.linalg.lstsq(matrix, rhs, rcond=None)[0]


class GaussNewton(LeastSquaresMethod):
    """
    The pseudo-inverse step d = -J^+ e, solved as least squares min |J d + e|.

    `minimum_norm_solution`: a QR where J has full rank, else np.linalg.lstsq (an SVD that
    drops singular values below machine precision * max(n, m) * sigma_max), so the step
    stays finite and minimal-norm at singularities (rank deficiency); it is never a plain
    inverse. Armijo backtracking along d keeps every
    accepted step a decrease. Joints the step pushes past a limit are held on it and the
    others solved again (see `ik_service.solvers.line_search`).
    damping: not used. Gauss-Newton is the undamped method; a larger singular-value
    cut-off would stall it near singular targets. Use damped_least_squares or
    levenberg_marquardt for a damped step.
    """

    name = 'gauss_newton'
    # LM's stall rule (10% over 3 trials): measured on the benchmark's arms, it halves the
    # median iterations per solve against 1% over 10 (UR5 72 -> 49) at the same success
    stall_window = 3
    stall_ratio = 0.9

    def free_step(self, block, residual):
        """Return the least-squares step of the free joints: -B^+ r."""
        return minimum_norm_solution(block, -residual)

    def direction(self, state, gradient):
        """Return -J^+ e (`minimum_norm_solution`)."""
        return -minimum_norm_solution(state.J, state.e)
