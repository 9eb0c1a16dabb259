"""
The problem a solve iterates on: the stacked, weighted pose residual of its targets.

For targets t = 1..k with raw errors e_t (6,) (`ik_service.core.pose` convention) and
square-root weights s_t = sqrt(weights_t), the loop works on the stacked residual
    e = [s_1 * e_1; ...; s_k * e_k] restricted to the rows of non-zero weight   (n,)
and its Jacobian de/dtheta (n, m): per target, rows [J_v; Jlog3(R R_t^T)^T J_w] of the tip's
geometric Jacobian (base axes), scaled like e. The stacked Jacobian is sparse: the block of
target t is exactly zero outside the columns of `model.tip_supports[t]` (the joints upstream
of that tip); it is kept as a dense (n, m) array with those exact zeros.

On a `PinocchioBackend` the evaluation calls Pinocchio directly (one computeJointJacobians,
then each tip's placement and frame Jacobian), with its own Pinocchio Data, to skip the
backend's per-call validation and copies: the inner loop's theta is always finite and of
the right length. That Data is kept per backend instance, so a Problem follows the backend's
threading rule: one backend (and its solvers) per thread. Any other backend goes through
`backend.tip_kinematics`. Success is never decided here: `ik_service.solvers.result.verify`
re-evaluates the returned theta with a fresh backend call.
"""

import weakref

from ik_service.core.pinocchio_backend import PinocchioBackend
import numpy as np
import pinocchio as pin

_LOCAL_WORLD_ALIGNED = pin.LOCAL_WORLD_ALIGNED
_PINOCCHIO_DATA = weakref.WeakKeyDictionary()


def _pinocchio_context(backend):
    """Return (Pinocchio Data, base_in_world SE3 or None) kept per backend instance."""
    context = _PINOCCHIO_DATA.get(backend)
    if context is None:
        model = backend.model
        pin_model = model.pinocchio_model
        data = pin_model.createData()
        base_id = pin_model.getFrameId(model.base_frame, pin.BODY)
        pin.framesForwardKinematics(pin_model, data, pin.neutral(pin_model))
        base_in_world = data.oMf[base_id].copy()
        context = (data, None if base_in_world.isIdentity() else base_in_world.inverse())
        _PINOCCHIO_DATA[backend] = context
    return context


class Problem:
    """
    The weighted residual and Jacobian of a set of targets, evaluated at theta.

    backend: the KinematicsBackend; targets: a tuple of `IKTarget` (validated);
    orientation_weight: the options' weight for targets without their own weights.
    Attributes: m joints, k targets, n weighted rows, tip_index (k,) into the model's
    tip frames, weights (k, 6), evaluations (kinematics passes so far). `set_targets`
    re-aims the problem at new poses of the same frames, so a solver can reuse it.
    """

    def __init__(self, backend, targets, orientation_weight):
        """Precompute the per-target constants and choose the evaluation path."""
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
        self._unit = bool(np.all(sqrt_weights == 1.0))
        self._scale = sqrt_weights[self.rows]
        self._scale_column = self._scale[:, None]
        self._supports = None
        if self.k > 1:
            self._supports = [model.tip_supports[i] for i in self.tip_index]
        self._continuous = 'continuous' in model.joint_types
        self.evaluations = 0
        if isinstance(backend, PinocchioBackend):
            self._pin_model = model.pinocchio_model
            self._data, self._world_in_base = _pinocchio_context(backend)
            self._frame_ids = [self._pin_model.getFrameId(t.frame, pin.BODY) for t in targets]
            self._kinematics = self._pinocchio_kinematics
        else:
            self._kinematics = self._backend_kinematics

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

    def _pinocchio_kinematics(self, theta):
        """Yield (position (3,), rotation (3, 3), jacobian (6, m)) per target, via Pinocchio."""
        q = self.model.to_pinocchio_q(theta) if self._continuous else theta
        pin_model, data = self._pin_model, self._data
        pin.computeJointJacobians(pin_model, data, q)
        result = []
        for frame_id in self._frame_ids:
            placement = pin.updateFramePlacement(pin_model, data, frame_id)
            jacobian = pin.getFrameJacobian(pin_model, data, frame_id,
                                            _LOCAL_WORLD_ALIGNED).reshape(6, -1)
            if self._world_in_base is not None:
                placement = self._world_in_base * placement
                rotation = self._world_in_base.rotation
                jacobian = np.vstack((rotation @ jacobian[:3], rotation @ jacobian[3:]))
            result.append((placement.translation, placement.rotation, jacobian))
        return result

    def _backend_kinematics(self, theta):
        """Return [(position (3,), rotation (3, 3), jacobian (6, m))] per target, any backend."""
        poses, jacobians = self.backend.tip_kinematics(theta)
        return [(poses[i, :3, 3], poses[i, :3, :3], jacobians[i]) for i in self.tip_index]

    def evaluate(self, theta):
        """
        Return (raw (6k,), e (n,), J (n, m)) at theta (m,); theta must be valid.

        raw is the unweighted stacked error [m | rad], zero on rotation rows of targets whose
        rotation weights are all zero (they are not computed); e and J are the weighted
        residual and its Jacobian (rows of zero weight dropped).
        """
        self.evaluations += 1
        kinematics = self._kinematics(theta)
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
                block[:, ~self._supports[t]] = 0.0
        if self._unit:
            return raw, raw, stacked
        return raw, raw[self.rows] * self._scale, stacked[self.rows] * self._scale_column
