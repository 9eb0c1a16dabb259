"""Forward kinematics and Jacobians through Pinocchio, on the model's reduced Pinocchio model."""

from ik_service.core.backend import KinematicsBackend
from ik_service.core.errors import UnknownFrameError
import numpy as np
import pinocchio as pin


class PinocchioBackend(KinematicsBackend):
    """The production backend: Pinocchio's FK and frame Jacobians (one Data per instance)."""

    def __init__(self, model):
        """Create Pinocchio Data for `model` and the fixed placement of its base frame."""
        super().__init__(model)
        self._pin_model = model.pinocchio_model
        self._data = self._pin_model.createData()
        self._tip_ids = [self._frame_id(tip) for tip in model.tip_frames]
        base_id = self._frame_id(model.base_frame)
        pin.framesForwardKinematics(self._pin_model, self._data, pin.neutral(self._pin_model))
        base_in_world = self._data.oMf[base_id]
        self._world_in_base = base_in_world.inverse()
        self._base_is_world = base_in_world.isIdentity()
        self._rotation_world_to_base = self._world_in_base.rotation.copy()

    def _frame_id(self, frame):
        """Return the Pinocchio frame id of link `frame`, or raise UnknownFrameError."""
        if frame not in self.model.frame_names:
            raise UnknownFrameError(frame, self.model.frame_names)
        return self._pin_model.getFrameId(frame, pin.BODY)

    def _q(self, theta):
        """Validate theta (m,) and map it to Pinocchio's q (nq,)."""
        return self.model.to_pinocchio_q(self.model.check_joint_vector(theta))

    def _in_base(self, frame_in_world):
        """Return (4, 4) frame_in_base from a Pinocchio SE3 frame_in_world."""
        if self._base_is_world:
            return frame_in_world.homogeneous
        return (self._world_in_base * frame_in_world).homogeneous

    def _tip_placements(self):
        """Update and return (k, 4, 4) tip_in_base after a forward-kinematics pass."""
        poses = np.empty((len(self._tip_ids), 4, 4))
        for i, frame_id in enumerate(self._tip_ids):
            poses[i] = self._in_base(pin.updateFramePlacement(self._pin_model, self._data,
                                                              frame_id))
        return poses

    def _tip_frame_jacobians(self):
        """Return (k, 6, m) tip Jacobians in base axes after computeJointJacobians."""
        jacobians = np.empty((len(self._tip_ids), 6, self.model.m))
        for i, frame_id in enumerate(self._tip_ids):
            # eigenpy returns a one-column matrix as a vector: keep (6, m) for m = 1
            jacobian = pin.getFrameJacobian(self._pin_model, self._data, frame_id,
                                            pin.LOCAL_WORLD_ALIGNED).reshape(6, -1)
            if not self._base_is_world:
                rotation = self._rotation_world_to_base
                jacobian = np.vstack((rotation @ jacobian[:3], rotation @ jacobian[3:]))
            jacobians[i] = jacobian
        return jacobians

    def tip_poses(self, theta):
        """Return (k, 4, 4) tip_in_base for each tip frame."""
        pin.forwardKinematics(self._pin_model, self._data, self._q(theta))
        return self._tip_placements()

    def tip_jacobians(self, theta):
        """Return (k, 6, m) geometric Jacobians of the tip frames, in base axes."""
        pin.computeJointJacobians(self._pin_model, self._data, self._q(theta))
        pin.updateFramePlacements(self._pin_model, self._data)
        return self._tip_frame_jacobians()

    def tip_kinematics(self, theta):
        """Return (tip_poses (k, 4, 4), tip_jacobians (k, 6, m)) from one kinematics pass."""
        pin.computeJointJacobians(self._pin_model, self._data, self._q(theta))
        return self._tip_placements(), self._tip_frame_jacobians()

    def frame_pose(self, theta, frame):
        """Return (4, 4) frame_in_base for any link of the URDF."""
        frame_id = self._frame_id(frame)
        pin.forwardKinematics(self._pin_model, self._data, self._q(theta))
        return self._in_base(pin.updateFramePlacement(self._pin_model, self._data, frame_id))
