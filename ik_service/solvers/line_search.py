"""
Backtracking (Armijo) line search over a direction: damped_least_squares' safeguard.

At a new state the method computes a direction d (m,), scaled down (keeping its
direction) so that no joint moves by more than largest_step = 1 [rad | m]: near a
singularity a least-squares step is huge, and halving it back costs a trial each time
(measured when gauss_newton backtracked too: UR5's median iterations per solve 57 -> 16).
jacobian_transpose takes the Armijo constants for its own nonmonotone test; gauss_newton
has a trust region instead (`gauss_newton`). If theta + d leaves
the limits, the joints it pushes out are held on their limit and the method may solve for
the others again (`held_direction`; kept only if it still descends, g^T d < 0; scaled the
same way). The loop then tries
    theta_trial = clamp(theta + s d),  s = 1, 1/2, 1/4, ... (backtrack_factor 1/2)
accepting the first trial with E(theta_trial) <= E(theta) + c g^T (theta_trial - theta),
c = armijo_c = 1e-4, g = J^T e (the Armijo condition on the projected step). The next state
starts again from s = 1; the attempt gives up when s falls below smallest_step = 1e-10 (no
decrease along d). The compiled search's `BacktrackingStep` (src/compiled_search.cpp) is
the same rule, with these constants.
"""

from ik_service.solvers.step import Step
import numpy as np


class BacktrackingMethod(Step):
    """A Step whose proposal is a direction with Armijo backtracking; see the module."""

    armijo_c = 1e-4
    smallest_step = 1e-10
    backtrack_factor = 0.5
    largest_step = 1.0

    def _bounded(self, direction):
        """Return direction (m,) scaled so that no joint moves by more than largest_step."""
        largest = float(np.abs(direction).max()) if direction.size else 0.0
        if largest > self.largest_step:
            return direction * (self.largest_step / largest)
        return direction

    def direction(self, state, gradient):
        """Return the direction d (m,) at state, given its gradient g = J^T e (m,)."""
        raise NotImplementedError

    def held_direction(self, state, gradient, held, held_step):
        """
        Return the direction with the joints `held` (bool (m,)) moving by held_step, or None.

        held_step: (number held,) the step that puts each held joint on its limit. The
        default keeps the plain direction (None).
        """
        return None

    def reset(self, state):
        """Forget the cached direction."""
        self._direction_state = None

    def propose(self, state):
        """Return clamp(theta + s d), or None once s < 1e-10 or d is not finite."""
        if self._direction_state is not state:
            self._gradient = state.J.T @ state.e
            self._direction = self.direction(state, self._gradient)
            self._step_length = 1.0
            self._direction_state = state
            if not np.all(np.isfinite(self._direction)):
                return None
            self._direction = self._bounded(self._direction)
            if self._has_limits:
                self._hold_limits(state)
                self._direction = self._bounded(self._direction)
        if self._step_length < self.smallest_step:
            return None
        trial = self.project(state.theta + self._step_length * self._direction)
        self._step = trial - state.theta
        return trial

    def _hold_limits(self, state):
        """Replace the direction by `held_direction` where theta + d leaves the limits."""
        theta = state.theta
        trial = theta + self._direction
        clamped = np.minimum(np.maximum(trial, self._lower), self._upper)
        held = clamped != trial
        if held.any():
            direction = self.held_direction(state, self._gradient, held,
                                            (clamped - theta)[held])
            if (direction is not None and np.all(np.isfinite(direction))
                    and float(self._gradient @ direction) < 0.0):
                self._direction = direction

    def accept(self, state, trial):
        """Accept on the Armijo condition, else halve s."""
        bound = state.energy + self.armijo_c * float(self._gradient @ self._step)
        if trial.energy <= bound and trial.energy < state.energy:
            return True
        self._step_length *= self.backtrack_factor
        return False
