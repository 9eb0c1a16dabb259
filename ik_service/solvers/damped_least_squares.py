"""Damped least squares: a fixed damping lambda, the step of min |J d + e|^2 + lambda^2 |d|^2."""

import eigenpy
from ik_service.solvers.line_search import BacktrackingMethod
import numpy as np

_SUCCESS = eigenpy.ComputationInfo.Success


class DampedLeastSquares(BacktrackingMethod):
    """
    d = -(J^T J + lambda^2 I)^-1 J^T e with lambda = damping, fixed for the whole solve.

    This is the m x m form; it equals J^T (J J^T + lambda^2 I)^-1 e (the n x n form of the
    same step), and is used because the rest pull appends m rows to J. Cholesky solves it;
    where it cannot (lambda = 0 and a singular J^T J) the least-squares step does.
    Armijo backtracking along d keeps every accepted step a decrease. Joints the step pushes
    past a limit are held on it and the others solved again with the same lambda (see
    `ik_service.solvers.line_search`).
    damping: >= 0, lambda [m/rad for a revolute arm]; lambda^2 enters the matrix.
    A fixed lambda converges linearly, at the rate lambda^2 / (sigma^2 + lambda^2) along a
    singular value sigma of J: near singular targets it needs many iterations. Its stall
    rule is LM's (10% over 3 trials): measured on the benchmark's arms, an attempt that slow
    is better given up for a restart (UR5: median iterations per solve 73 -> 27 against
    0.1% over 50, p99 881 -> 264).
    """

    name = 'damped_least_squares'
    stall_window = 3
    stall_ratio = 0.9
    # measured on the benchmark's arms (1000 targets, mid seed, no timeout): at 0.01 the
    # worst UR5 target took 26,051 trials and 5 took over 1,500; at 0.003, 2,975 and 1;
    # at 0.002, 231 and none (Panda at 0.003: 1,531 and 1); 0.03 failed 4 within 1 s
    default_damping = 0.003

    def reset(self, state):
        """Forget the cached direction and make the Cholesky solver."""
        super().reset(state)
        self._llt = eigenpy.LLT(self.model.m)

    def held_direction(self, state, gradient, held, held_step):
        """Return the direction with the held joints on their limit, the others re-solved."""
        direction = np.empty(self.model.m)
        direction[held] = held_step
        free = ~held
        if free.any():
            jacobian = state.J
            residual = state.e + jacobian[:, held] @ held_step
            direction[free] = self._free_step(jacobian[:, free], residual)
        return direction

    def _free_step(self, block, residual):
        """
        Return the step (number free,) of the free joints: min |B d + r|^2 + lambda^2 |d|^2.

        block: B (n, number free), the Jacobian columns of the free joints; residual: r (n,),
        the error once the held joints have moved onto their limits. The step is
        (B^T B + lambda^2 I)^-1 (-B^T r).
        """
        damped = block.T @ block
        damped.flat[::damped.shape[0] + 1] += self.damping ** 2
        llt = eigenpy.LLT(damped)
        if llt.info() == _SUCCESS:
            return -llt.solve(block.T @ residual).reshape(-1)
        return np.linalg.lstsq(damped, -block.T @ residual, rcond=None)[0]

    def direction(self, state, gradient):
        """Return the damped least-squares step."""
        damped = state.J.T @ state.J
        damped.flat[::self.model.m + 1] += self.damping ** 2
        self._llt.compute(damped)
        if self._llt.info() == _SUCCESS:
            return -self._llt.solve(gradient).reshape(-1)  # eigenpy gives (1, 1) at m = 1
        return -np.linalg.lstsq(state.J, state.e, rcond=None)[0]
