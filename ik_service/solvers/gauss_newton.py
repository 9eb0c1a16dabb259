"""Gauss-Newton: the pseudo-inverse step (QR, else SVD) in a trust region (Powell's dogleg)."""

import math

from ik_service.solvers.step import Step
import numpy as np

# The Gram matrix's test: its Cholesky pivots within this factor of the largest (the
# matrix's condition number below about 1e3, where the normal equations lose at most
# 1e-10 of the step), else the SVD
GRAM_RCOND = 1e-6


def minimum_norm_solution(matrix, rhs):
    """
    Return the minimal-norm least-squares solution x of matrix (n, m) x = rhs (n,).

    Where the matrix is well conditioned, by the Cholesky factor L of its Gram matrix G
    (matrix matrix^T for n <= m, x = matrix^T G^-1 rhs; matrix^T matrix for n > m,
    x = G^-1 matrix^T rhs): every pivot L_ii^2 above GRAM_RCOND times the largest. This is
    nearly every step (on the benchmark's arms all but those near a singularity, where the
    mid seed of a UR5 is). Else by np.linalg.lstsq: an SVD that drops the singular values
    below machine precision * max(n, m) * the largest, so the step stays finite and
    minimal-norm at a singularity. The compiled search's `MinimumNorm`
    (src/compiled_search.cpp) is the same rule. Its Cholesky is an L D L^T, whose pivots
    D_i are the L_ii^2 here. Its other branch takes a complete orthogonal decomposition
    with that cut-off on the pivots: the same solution of the same numerical rank, at less
    cost.
    """
    rows, columns = matrix.shape
    wide = rows <= columns
    gram = matrix @ matrix.T if wide else matrix.T @ matrix
    try:
        lower = np.linalg.cholesky(gram)
    except np.linalg.LinAlgError:  # not positive definite: rank deficient
        lower = None
    if lower is not None:
        pivots = np.diagonal(lower) ** 2
        if pivots.min() > GRAM_RCOND * pivots.max():
            right = rhs if wide else matrix.T @ rhs
            solved = np.linalg.solve(lower.T, np.linalg.solve(lower, right))
            return matrix.T @ solved if wide else solved
    return np.linalg.lstsq(matrix, rhs, rcond=None)[0]


class GaussNewton(Step):
    """
    Gauss-Newton in a trust region: the pseudo-inverse step, Powell's dogleg its safeguard.

    At a state, the Gauss-Newton step d_gn = -J^+ e (`minimum_norm_solution`: the normal
    equations where J is well conditioned, else an SVD, so it stays finite and
    minimal-norm at singularities; never a plain inverse) and the Cauchy
    step d_c = -(|g|^2 / |J g|^2) g (the minimiser of the linearised energy along the
    gradient g = J^T e). The trial is clamp(theta + d) with
        d = d_gn                       where |d_gn| <= radius (the plain Gauss-Newton step),
        d = radius d_c / |d_c|         where |d_c| >= radius,
        d = d_c + tau (d_gn - d_c)     otherwise, tau in [0, 1] so that |d| = radius.
    The gain ratio rho = (E - E_trial) / (-(g^T s + 1/2 |J s|^2)) of the projected step
    s = trial - theta adapts the radius: below poor_ratio it becomes radius_shrink *
    min(radius, |d|), above good_ratio at least radius_growth * |d|. The trial is accepted
    when E decreases and rho > accept_ratio. The attempt starts with radius_initial and
    gives up once the radius is below radius_floor.

    Why a trust region rather than backtracking along d_gn: near a singular target J^+
    amplifies the error along the smallest singular vector by 1 / sigma_min, so d_gn points
    almost only there; halving it keeps that direction, and the attempt stalls. Measured on
    Panda's hardest benchmark target (sigma_min 8e-4 at the solution, mid seed): 12,500
    trials over 1,114 restarts with Armijo backtracking, 51 trials from the seed with the
    dogleg.

    damping: not used. Gauss-Newton is the undamped method: the dogleg bounds the step, it
    never changes J^+. Use damped_least_squares or levenberg_marquardt for a damped step.
    The compiled search's `GaussNewtonStep` (src/compiled_search.cpp) is this step, with
    these constants.
    """

    name = 'gauss_newton'
    # LM's stall rule (10% over 3 trials)
    stall_window = 3
    stall_ratio = 0.9
    # measured on the benchmark's arms (1000 targets, mid seed, no timeout): Panda's worst
    # target took 3,137 trials from a radius of 1, 734 from 0.5 (UR5: 808 and 799)
    radius_initial = 0.5  # [rad | m] the step's 2-norm bound at an attempt's start
    radius_floor = 1e-10  # the attempt gives up below this radius
    radius_shrink = 0.25
    radius_growth = 2.0
    poor_ratio = 0.25
    good_ratio = 0.75
    accept_ratio = 1e-4

    def reset(self, state):
        """Start an attempt with radius_initial; forget the cached steps."""
        self._radius = self.radius_initial
        self._steps_state = None

    def _steps(self, state):
        """Compute g, the Gauss-Newton step and the Cauchy step of `state` (kept)."""
        jacobian, e = state.J, state.e
        gradient = jacobian.T @ e
        along = jacobian @ gradient
        curvature = float(along @ along)
        squared = float(gradient @ gradient)
        self._gradient = gradient
        self._newton_step = -minimum_norm_solution(jacobian, e)
        self._cauchy_step = -(squared / curvature if curvature > 0.0 else 0.0) * gradient
        self._steps_state = state

    def propose(self, state):
        """Return clamp(theta + d) of the dogleg step d, or None (radius_floor, not finite)."""
        if self._steps_state is not state:
            self._steps(state)
        newton, cauchy, radius = self._newton_step, self._cauchy_step, self._radius
        newton_norm = float(np.sqrt(newton @ newton))
        if radius < self.radius_floor or not np.isfinite(newton_norm):
            return None
        if newton_norm <= radius:
            step = newton
        else:
            cauchy_norm = float(np.sqrt(cauchy @ cauchy))
            if cauchy_norm >= radius:
                step = cauchy * (radius / cauchy_norm)
            else:
                between = newton - cauchy
                a = float(between @ between)
                b = 2.0 * float(cauchy @ between)
                c = cauchy_norm * cauchy_norm - radius * radius
                tau = (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
                step = cauchy + tau * between
        self._length = float(np.sqrt(step @ step))
        trial = self.project(state.theta + step)
        self._step = trial - state.theta
        self._jacobian = state.J
        return trial

    def accept(self, state, trial):
        """Adapt the radius by the gain ratio; accept a decrease with rho > accept_ratio."""
        step = self._step
        moved = self._jacobian @ step
        predicted = -(float(self._gradient @ step) + 0.5 * float(moved @ moved))
        actual = state.energy - trial.energy
        rho = actual / predicted if predicted > 0.0 else -math.inf
        if rho < self.poor_ratio:
            self._radius = self.radius_shrink * min(self._radius, self._length)
        elif rho > self.good_ratio:
            self._radius = max(self._radius, self.radius_growth * self._length)
        return actual > 0.0 and rho > self.accept_ratio
