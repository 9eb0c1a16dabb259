"""
The Jacobian-transpose method: gradient descent on E, since grad E = J^T e.

The step is d = -alpha g, g = J^T e, and its length alpha is the alternating
Barzilai-Borwein one: with s = theta_k - theta_(k-1), y = g_k - g_(k-1) the secant of the
last accepted step (s^T y > 0: E curves up along it), the i-th such secant of the attempt
gives
    alpha = s^T s / s^T y  (i odd, BB1),   alpha = s^T y / y^T y  (i even, BB2)
(both the inverse of a curvature of E along the step); where there is no last step or
s^T y <= 0, the exact minimiser of the linearised energy along -g (the Cauchy step),
regularised by `damping` mu:
    alpha = |g|^2 / (|J g|^2 + mu |g|^2 + tiny),
clamped to [bb_floor, bb_ceiling]. The trial clamp(theta + s d) (s = 1, 1/2, 1/4, ...) is
accepted on a nonmonotone Armijo test against the largest energy of the last `memory`
accepted states (Grippo-Lampariello-Lucidi, as Raydan's global Barzilai-Borwein method):
    E(trial) <= max(E_(k-memory+1) .. E_k) + armijo_c g^T (trial - theta).
The attempt gives up when s < smallest_step or g = 0.

Measured (benchmark/results/solvers.md): on the benchmark's arms the Barzilai-Borwein
length needs a few hundred iterations where the exact line search along -g needs
thousands; alternating BB1 and BB2 solved more targets within 1,500 iterations than
either alone (50-60 targets from the mid seed: UR5 87 % against 72 % with BB1 and 88 %
with BB2, Panda 92 % against 84 % and 86 %). Gradient descent still converges linearly,
at a rate set by the conditioning of J^T J at the solution, so an attempt gets
iteration_factor (50) times the options' max_iterations trials (5000 by default) where
the other methods get max_iterations.
References: J. Barzilai, J. M. Borwein, "Two-point step size gradient methods", IMA J.
Numer. Anal. 8, 1988; M. Raydan, "The Barzilai and Borwein gradient method for the large
scale unconstrained minimization problem", SIAM J. Optim. 7, 1997.

The compiled search's `JacobianTransposeStep` (src/compiled_search.cpp) is this step, with
these constants.
"""

import collections
import math

from ik_service.solvers.line_search import BacktrackingMethod
from ik_service.solvers.step import Step


class JacobianTranspose(Step):
    """
    Gradient descent d = -alpha J^T e with alternating Barzilai-Borwein lengths; see the module.

    damping: mu >= 0 of the first step's length 1 / (|J g|^2 / |g|^2 + mu), in the units of
    J^T J ([m^2/rad^2] for a revolute arm); it bounds that length by 1 / mu.
    """

    name = 'jacobian_transpose'
    stall_window = 50
    stall_ratio = 0.999
    # linear convergence: an attempt takes up to 50 * max_iterations trials (5000 by default)
    iteration_factor = 50
    memory = 10
    bb_floor = 1e-10
    bb_ceiling = 1e10
    tiny = 1e-300
    armijo_c = BacktrackingMethod.armijo_c
    smallest_step = BacktrackingMethod.smallest_step
    backtrack_factor = BacktrackingMethod.backtrack_factor

    def reset(self, state):
        """Start at `state`: no last step, the energies of the nonmonotone test [E]."""
        self._direction_state = None
        self._previous = None
        self._secants = 0
        self._energies = collections.deque([state.energy], maxlen=self.memory)

    def _length(self, state, gradient):
        """Return alpha at state for its gradient g (m,); 0 when g = 0."""
        gradient_norm2 = float(gradient @ gradient)
        if gradient_norm2 == 0.0:
            return 0.0
        length = 0.0
        if self._previous is not None:
            theta, previous_gradient = self._previous
            s = state.theta - theta
            y = gradient - previous_gradient
            curvature = float(s @ y)
            if curvature > 0.0:
                self._secants += 1
                length = (float(s @ s) / curvature if self._secants % 2
                          else curvature / float(y @ y))
        if not length > 0.0:
            moved = state.J @ gradient
            length = gradient_norm2 / (float(moved @ moved) + self.damping * gradient_norm2
                                       + self.tiny)
        return min(max(length, self.bb_floor), self.bb_ceiling)

    def propose(self, state):
        """Return clamp(theta - s alpha g), or None once s < smallest_step or g = 0."""
        if self._direction_state is not state:
            self._direction_state = state
            self._gradient = state.J.T @ state.e
            self._alpha = self._length(state, self._gradient)
            self._step_length = 1.0
            self._reference = max(self._energies)
            if not (self._alpha > 0.0 and math.isfinite(self._alpha)):
                return None
        if self._step_length < self.smallest_step:
            return None
        trial = self.project(state.theta - (self._step_length * self._alpha) * self._gradient)
        self._step = trial - state.theta
        return trial

    def accept(self, state, trial):
        """Accept on the nonmonotone Armijo test (keeping the step's secant), else shorten."""
        bound = self._reference + self.armijo_c * float(self._gradient @ self._step)
        if trial.energy <= bound and math.isfinite(trial.energy):
            self._previous = (state.theta, self._gradient)
            self._energies.append(trial.energy)
            return True
        self._step_length *= self.backtrack_factor
        return False
