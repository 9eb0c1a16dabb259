"""
Forward kinematics and Jacobians through Pinocchio, on the model's reduced Pinocchio model.

This is the one owner of the Pinocchio fast path: the solve loop's kinematics
(`solve_kinematics`), the verification's forward kinematics on a Data of its own
(`verification_poses`), and what the compiled search copies (`pinocchio_model`,
`frame_id`, `world_in_base`). Nothing else in ik_service computes kinematics.
"""

from ik_service.core.backend import KinematicsBackend
from ik_service.core.errors import UnknownFrameError
import numpy as np
import pinocchio as pin

_LOCAL_WORLD_ALIGNED = pin.LOCAL_WORLD_ALIGNED


class PinocchioBackend(KinematicsBackend):
    """
    The production backend: Pinocchio's FK and frame Jacobians.

    Two Pinocchio Data per instance: one for the loop's and the public calls' kinematics,
    one for the verification alone, so a verification never reads what an iteration left.
    Attributes: pinocchio_model (the model's reduced pinocchio.Model), tip_frame_ids (k,)
    Pinocchio frame ids of the model's tip frames, base_in_world (pinocchio.SE3, the base
    frame's placement in the reduced model's world at any configuration: the joints above
    the base are locked), world_in_base (its inverse, or None when the base is the world).
    """

    compiled = True

    def __init__(self, model):
        """Create the two Data, the tip frame ids and the fixed placement of the base."""
        super().__init__(model)
        self.pinocchio_model = model.pinocchio_model
        self._data = self.pinocchio_model.createData()
        self._verification_data = self.pinocchio_model.createData()
        self.tip_frame_ids = tuple(self.frame_id(tip) for tip in model.tip_frames)
        base_id = self.frame_id(model.base_frame)
        pin.framesForwardKinematics(self.pinocchio_model, self._data,
                                    pin.neutral(self.pinocchio_model))
        self.base_in_world = self._data.oMf[base_id].copy()
        self.world_in_base = (None if self.base_in_world.isIdentity()
                              else self.base_in_world.inverse())
        self._continuous = 'continuous' in model.joint_types

    def frame_id(self, frame):
        """Return the Pinocchio frame id of link `frame`, or raise UnknownFrameError."""
        if frame not in self.model.frame_names:
            raise UnknownFrameError(frame, self.model.frame_names)
        return self.pinocchio_model.getFrameId(frame, pin.BODY)

    def _q(self, theta):
        """Validate theta (m,) and map it to Pinocchio's q (nq,)."""
        return self.model.to_pinocchio_q(self.model.check_joint_vector(theta))

    def _unchecked_q(self, theta):
        """Map a valid theta (m,) to q (nq,); theta itself when no joint is continuous."""
        return self.model.to_pinocchio_q(theta) if self._continuous else theta

    def _in_base(self, frame_in_world):
        """Return the pinocchio.SE3 frame_in_base of a frame_in_world placement."""
        if self.world_in_base is None:
            return frame_in_world
        return self.world_in_base * frame_in_world

    def _jacobian_in_base(self, data, frame_id):
        """Return the (6, m) Jacobian of a frame in base axes, after computeJointJacobians."""
        # eigenpy returns a one-column matrix as a vector: keep (6, m) for m = 1
        jacobian = pin.getFrameJacobian(self.pinocchio_model, data, frame_id,
                                        _LOCAL_WORLD_ALIGNED).reshape(6, -1)
        if self.world_in_base is None:
            return jacobian
        rotation = self.world_in_base.rotation
        return np.vstack((rotation @ jacobian[:3], rotation @ jacobian[3:]))

    def _tip_placements(self):
        """Return (k, 4, 4) tip_in_base after a forward-kinematics pass on the loop's Data."""
        poses = np.empty((len(self.tip_frame_ids), 4, 4))
        for i, frame_id in enumerate(self.tip_frame_ids):
            poses[i] = self._in_base(pin.updateFramePlacement(
                self.pinocchio_model, self._data, frame_id)).homogeneous
        return poses

    def _tip_frame_jacobians(self):
        """Return (k, 6, m) tip Jacobians in base axes after computeJointJacobians."""
        jacobians = np.empty((len(self.tip_frame_ids), 6, self.model.m))
        for i, frame_id in enumerate(self.tip_frame_ids):
            jacobians[i] = self._jacobian_in_base(self._data, frame_id)
        return jacobians

    def tip_poses(self, theta):
        """Return (k, 4, 4) tip_in_base for each tip frame."""
        pin.forwardKinematics(self.pinocchio_model, self._data, self._q(theta))
        return self._tip_placements()

    def tip_jacobians(self, theta):
        """Return (k, 6, m) geometric Jacobians of the tip frames, in base axes."""
        pin.computeJointJacobians(self.pinocchio_model, self._data, self._q(theta))
        pin.updateFramePlacements(self.pinocchio_model, self._data)
        return self._tip_frame_jacobians()

    def tip_kinematics(self, theta):
        """Return (tip_poses (k, 4, 4), tip_jacobians (k, 6, m)) from one kinematics pass."""
        pin.computeJointJacobians(self.pinocchio_model, self._data, self._q(theta))
        return self._tip_placements(), self._tip_frame_jacobians()

    def frame_pose(self, theta, frame):
        """Return (4, 4) frame_in_base for any link of the URDF."""
        frame_id = self.frame_id(frame)
        pin.forwardKinematics(self.pinocchio_model, self._data, self._q(theta))
        return self._in_base(pin.updateFramePlacement(self.pinocchio_model, self._data,
                                                      frame_id)).homogeneous

    def solve_kinematics(self, theta, tips):
        """
        Return [(position (3,), rotation (3, 3), jacobian (6, m))] of tip indices `tips`.

        One computeJointJacobians pass on the loop's Data at a valid, unchecked theta (m,);
        tip_in_base placements and base-axes Jacobians (see `KinematicsBackend`).
        """
        pin_model, data = self.pinocchio_model, self._data
        pin.computeJointJacobians(pin_model, data, self._unchecked_q(theta))
        result = []
        for i in tips:
            frame_id = self.tip_frame_ids[i]
            placement = self._in_base(pin.updateFramePlacement(pin_model, data, frame_id))
            result.append((placement.translation, placement.rotation,
                           self._jacobian_in_base(data, frame_id)))
        return result

    def verification_poses(self, theta, tips):
        """Return [(position (3,), rotation (3, 3))] tip_in_base by a fresh FK on its own Data."""
        pin_model, data = self.pinocchio_model, self._verification_data
        pin.forwardKinematics(pin_model, data, self._unchecked_q(theta))
        result = []
        for i in tips:
            placement = self._in_base(pin.updateFramePlacement(pin_model, data,
                                                               self.tip_frame_ids[i]))
            result.append((placement.translation, placement.rotation))
        return result
