"""The Jacobian-transpose method: gradient descent on E, since grad E = J^T e."""

from ik_service.solvers.line_search import BacktrackingMethod


class JacobianTranspose(BacktrackingMethod):
    """
    Gradient descent d = -alpha g, g = J^T e, with Armijo backtracking from alpha.

    alpha = |g|^2 / (|J g|^2 + damping |g|^2) is the exact minimiser of the linearised
    energy along -g (the Cauchy step), regularised by `damping` so that it stays bounded
    (alpha <= 1 / damping) where J g vanishes; backtracking then guarantees decrease.
    damping: >= 0, in the units of J^T J ([m^2/rad^2] for a revolute arm).
    Convergence is linear and can be slow on ill-conditioned arms: restarts and the
    iteration budget matter more here than for the other methods.
    """

    name = 'jacobian_transpose'
    stall_window = 50
    stall_ratio = 0.999

    def direction(self, state, gradient):
        """Return -alpha g with the regularised Cauchy step alpha."""
        gradient_norm2 = float(gradient @ gradient)
        if gradient_norm2 == 0.0:
            return gradient * 0.0
        moved = state.J @ gradient
        alpha = gradient_norm2 / (float(moved @ moved) + self.damping * gradient_norm2
                                  + 1e-300)
        return -alpha * gradient
