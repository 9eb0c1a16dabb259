"""Regularised Newton: the full Hessian of E, shifted by r I until the step descends."""

import eigenpy
from ik_service.solvers.second_order import energy_hessian_term
from ik_service.solvers.step import Step
import numpy as np

_SUCCESS = eigenpy.ComputationInfo.Success


class Newton(Step):
    """
    Newton steps on H = J^T J + S (S from `second_order`), regularised as H + r I.

    For each state: starting from the current r, solve (H + r I) d = -g by Cholesky; while
    the factorisation fails (H + r I not positive definite) or g^T d >= 0, raise r
    (r <- max(shift_up r, shift_floor (1 + max |diag H|))). Where theta + d leaves the
    limits, the joints it pushes out are held on them (`Step.hold_limits`, the scale
    1 + max |diag H|), as Levenberg-Marquardt's are; a clamp alone leaves the free joints
    aiming past the limit, and an attempt that meets one stalls (on the Panda, the two
    targets of 1000 that took 100 to 175 restarts took 20 with the hold). The trial is
    accepted if E decreases (then r <- r / shift_down); otherwise r is raised the same way
    and the step is recomputed, so the step tends to -g / r (gradient descent) until it
    decreases E. The rest pull's Hessian is r_rest I (already in J^T J through the rest
    rows). The attempt gives up when r > shift_ceiling.
    damping: >= 0, the initial r of every attempt, in the units of J^T J.
    The compiled search's `NewtonStep` (src/compiled_search.cpp) is this step, with these
    constants and the same Hessian.
    """

    name = 'newton'
    # 7% over 4 trials, measured with the limit hold on the benchmark's arms (1000 targets,
    # mid seed, no timeout): the same median trials per solve as LM's 10% over 3, a shorter
    # tail (the worst target of UR5 1435 -> 682 trials, of z1 1353 -> 289): on that UR5
    # target, 1 single attempt in 300 random starts converged under 10% over 3, 12 do now
    stall_window = 4
    stall_ratio = 0.93
    # measured on the benchmark's arms (1000 targets, mid seed, no timeout): UR5's worst
    # target took 3,173 trials at 0.01 and 1,450 at 0.003
    default_damping = 0.003
    shift_floor = 1e-9
    shift_ceiling = 1e12
    shift_up = 4.0
    shift_down = 3.0

    def reset(self, state):
        """Start with r = damping and forget the cached Hessian."""
        self._shift = self.damping
        self._hessian_state = None
        self._llt = eigenpy.LLT(self.model.m)

    def hessian(self, state):
        """Return (H (m, m), g (m,)) of the energy at state, computed once per state."""
        if self._hessian_state is not state:
            problem = self.problem
            u = problem.weights.reshape(-1) * state.raw
            hessian = state.J.T @ state.J + energy_hessian_term(problem, state.theta, u)
            self._hessian = (hessian, state.J.T @ state.e)
            self._scale = 1.0 + float(np.abs(hessian.diagonal()).max())
            self._floor = self.shift_floor * self._scale
            self._hessian_state = state
        return self._hessian

    def direction(self, state):
        """
        Return (d (m,), H + r I): the regularised Newton step and its shifted Hessian.

        r is the shift that made the step descend; returns (None, None) when r exceeds
        shift_ceiling or g = 0.
        """
        hessian, gradient = self.hessian(state)
        if not np.any(gradient):
            return None, None
        while self._shift <= self.shift_ceiling:
            shifted = hessian.copy()
            shifted.flat[::self.model.m + 1] += self._shift
            self._llt.compute(shifted)
            if self._llt.info() == _SUCCESS:
                step = -self._llt.solve(gradient).reshape(-1)  # (1, 1) at m = 1
                if np.all(np.isfinite(step)) and float(gradient @ step) < 0.0:
                    return step, shifted
            self._shift = max(self.shift_up * self._shift, self._floor)
        return None, None

    def propose(self, state):
        """Return theta + d, joints past a limit held on it, within the limits; or None."""
        step, shifted = self.direction(state)
        if step is None:
            return None
        gradient = self.hessian(state)[1]
        trial = self.hold_limits(shifted, gradient, state.theta, state.theta + step,
                                 self._scale, self._llt)
        return self.project(trial)

    def accept(self, state, trial):
        """Accept a decrease of E (r <- r / 3), else raise r (r <- 4 r)."""
        if trial.energy < state.energy:
            self._shift /= self.shift_down
            return True
        self._shift = max(self.shift_up * self._shift, self._floor)
        return False
