"""
The problem a solve iterates on: the stacked, weighted pose residual of its targets.

For targets t = 1..k with raw errors e_t (6,) (`ik_service.core.pose` convention) and
square-root weights s_t = sqrt(weights_t), the loop works on the stacked residual
    e = [s_1 * e_1; ...; s_k * e_k] restricted to the rows of non-zero weight   (n,)
and its Jacobian de/dtheta (n, m): per target, rows [J_v; Jlog3(R R_t^T)^T J_w] of the tip's
geometric Jacobian (base axes), scaled like e. The stacked Jacobian is sparse: the block of
target t is exactly zero outside the columns of `model.tip_supports[t]` (the joints upstream
of that tip); it is kept as a dense (n, m) array with those exact zeros.

The kinematics come from the backend's hot path, `backend.solve_kinematics` (on a
PinocchioBackend: one computeJointJacobians pass on its own Data, unchecked: the loop's
theta is always finite and of the right length), so a Problem follows the backend's
threading rule: one backend (and its solvers) per thread. Success is never decided here:
`ik_service.solvers.result.verify` re-evaluates the returned theta with the backend's
verification pass.
"""

import numpy as np
import pinocchio as pin


class Problem:
    """
    The weighted residual and Jacobian of a set of targets, evaluated at theta.

    backend: the KinematicsBackend; targets: a tuple of `IKTarget` (validated);
    orientation_weight: the options' weight for targets without their own weights.
    Attributes: m joints, k targets, n weighted rows, tip_index (k,) into the model's
    tip frames, weights (k, 6), has_rotation (k,) bools (some rotation weight > 0), rows
    (n,) the indices of the weighted rows in the stacked (6k,) error, row_scale (n,) their
    square-root weights, unit_weights (every weight is 1: e is the raw error), supports
    (k, m) bools, the joints that move each target's tip, evaluations (kinematics passes
    so far). `set_targets` re-aims the problem at new poses of the same frames, so a
    solver can reuse it.
    """

    def __init__(self, backend, targets, orientation_weight):
        """Precompute the per-target constants."""
        model = backend.model
        self.backend = backend
        self.model = model
        self.m = model.m
        self.k = len(targets)
        self.tip_index = tuple(model.tip_frames.index(t.frame) for t in targets)
        self.weights = np.array([t.resolved_weights(orientation_weight) for t in targets])
        self.set_targets(targets)
        self.has_rotation = [bool(np.any(w[3:] > 0)) for w in self.weights]
        sqrt_weights = np.sqrt(self.weights).reshape(-1)
        self.rows = np.flatnonzero(sqrt_weights > 0)
        self.n = self.rows.size
        self.unit_weights = bool(np.all(sqrt_weights == 1.0))
        self.row_scale = sqrt_weights[self.rows]
        self._row_scale_column = self.row_scale[:, None]
        self.supports = np.array([model.tip_supports[i] for i in self.tip_index])
        self.evaluations = 0

    def set_targets(self, targets):
        """Aim at new target poses with the same frames, weights and tolerances (in order)."""
        self.targets = targets
        self._aim = None

    def _aimed(self):
        """Return (positions [(3,)], rotations_t [(3, 3)]) of the targets, built on first use."""
        if self._aim is None:
            self._aim = ([t.target_in_base[:3, 3] for t in self.targets],
                         [t.target_in_base[:3, :3].T.copy() for t in self.targets])
        return self._aim

    @property
    def rotations_t(self):
        """Return the transposed target rotations [(3, 3)] in the base frame."""
        return self._aimed()[1]

    def evaluate(self, theta):
        """
        Return (raw (6k,), e (n,), J (n, m)) at theta (m,); theta must be valid.

        raw is the unweighted stacked error [m | rad], zero on rotation rows of targets whose
        rotation weights are all zero (they are not computed); e and J are the weighted
        residual and its Jacobian (rows of zero weight dropped).
        """
        self.evaluations += 1
        kinematics = self.backend.solve_kinematics(theta, self.tip_index)
        positions, rotations_t = self._aimed()
        if self.k == 1:
            position, rotation, jacobian = kinematics[0]
            raw = np.empty(6)
            raw[:3] = position - positions[0]
            if self.has_rotation[0]:
                rotation_error = rotation @ rotations_t[0]
                raw[3:] = pin.log3(rotation_error)
                jacobian[3:] = pin.Jlog3(rotation_error).T @ jacobian[3:]
            else:
                raw[3:] = 0.0
            stacked = jacobian
        else:
            raw = np.zeros(6 * self.k)
            stacked = np.empty((6 * self.k, self.m))
            for t, (position, rotation, jacobian) in enumerate(kinematics):
                rows = slice(6 * t, 6 * t + 6)
                raw[6 * t:6 * t + 3] = position - positions[t]
                block = stacked[rows]
                block[:3] = jacobian[:3]
                if self.has_rotation[t]:
                    rotation_error = rotation @ rotations_t[t]
                    raw[6 * t + 3:6 * t + 6] = pin.log3(rotation_error)
                    block[3:] = pin.Jlog3(rotation_error).T @ jacobian[3:]
                else:
                    block[3:] = jacobian[3:]
                block[:, ~self.supports[t]] = 0.0
        if self.unit_weights:
            return raw, raw, stacked
        return raw, raw[self.rows] * self.row_scale, stacked[self.rows] * self._row_scale_column
