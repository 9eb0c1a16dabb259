"""
The in-repo kinematics backend: numpy only, on the project's own URDF reader.

It reads ``model.urdf_xml`` with `ik_service.core.urdf` and never calls Pinocchio. From the
`RobotModel` it takes only the choice of the active joints (``joint_names``, also the column
order), the values of the locked ones (``locked_joints``), ``base_frame`` and ``tip_frames``;
it is the independent cross-check of `PinocchioBackend`.

Construction folds every fixed and locked joint into constant transforms, so that a call costs one
vectorised pass over the m active joints plus m small matrix products:

* each active joint ``a`` hangs below its nearest active ancestor ``parent(a)`` (or the base)
  through a constant (4, 4) ``C_a``, the pose of a's joint frame in parent(a)'s moving frame;
* ``joint_in_base[a] = joint_in_base[parent(a)] @ C_a @ motion_a(theta_a)``;
* every link ``L`` likewise is ``joint_in_base[anchor(L)] @ D_L`` with a constant ``D_L``
  (links off the base's subtree do not move relative to the base and only have ``D_L``).

Jacobian, as the team's notes derive it, in base axes: for a revolute or continuous joint with unit
axis ``w`` and origin ``p_j`` (both in the base frame), column ``[w x (p_tip - p_j); w]``; for a
prismatic joint, ``[w; 0]``; joints not upstream of a tip give exactly zero columns for that tip.
Floating and planar joints off the chains stay at their neutral (identity) placement.
"""

from ik_service.core.backend import KinematicsBackend
from ik_service.core.errors import URDFError
from ik_service.core.urdf import parse_urdf, SCALAR_JOINT_TYPES
import numpy as np

_BASE = -1


class NumpyBackend(KinematicsBackend):
    """FK and geometric Jacobians by chaining the URDF's joint transforms with numpy."""

    def __init__(self, model, tree=None):
        """
        Parse ``model.urdf_xml``; precompute the chains and constant transforms of `model`.

        tree: the URDFModel of ``model.urdf_xml`` if already parsed (saves the parse), or None.
        """
        super().__init__(model)
        self._tree = parse_urdf(model.urdf_xml) if tree is None else tree
        tree = self._tree
        base = tree.check_link(model.base_frame)
        for tip in model.tip_frames:
            tree.check_link(tip)
        self._m = len(model.joint_names)
        self._column = {name: i for i, name in enumerate(model.joint_names)}
        for name in model.joint_names:
            joint = tree.joint(name)
            if joint.kind not in SCALAR_JOINT_TYPES:
                raise URDFError(f"active joint '{name}' is of type '{joint.kind}'; only "
                                f"{', '.join(SCALAR_JOINT_TYPES)} joints can be active")
            if not tree.is_ancestor(base, joint.child):
                raise URDFError(f"active joint '{name}' is not below base frame '{base}'")
        self._locked = dict(model.locked_joints)
        self._compile(base)

    def _locked_motion(self, joint):
        """Return the (4, 4) motion of a non-active joint at its locked value."""
        if joint.kind not in SCALAR_JOINT_TYPES:
            return joint.motion(0.0)
        if joint.name not in self._locked:
            raise URDFError(f"joint '{joint.name}' is neither active nor locked in the model")
        return joint.motion(self._locked[joint.name])

    def _compile(self, base):
        """Precompute the active-joint tree, the per-joint constants and every link's anchor."""
        tree, m = self._tree, self._m
        order = []
        parents = np.full(m, _BASE)
        before_motion = np.empty((m, 4, 4))
        anchor = {base: (_BASE, np.eye(4))}
        stack = [base]
        while stack:
            link = stack.pop()
            link_anchor, link_in_anchor = anchor[link]
            for joint in reversed(tree.child_joints[link]):
                joint_in_anchor = link_in_anchor @ joint.origin
                column = self._column.get(joint.name)
                if column is None:
                    anchor[joint.child] = (link_anchor,
                                           joint_in_anchor @ self._locked_motion(joint))
                else:
                    order.append(column)
                    parents[column] = link_anchor
                    before_motion[column] = joint_in_anchor
                    anchor[joint.child] = (column, np.eye(4))
                stack.append(joint.child)
        base_in_root = self._constant_pose(base)
        root_in_base = _inverse(base_in_root)
        for link in tree.links:
            if link not in anchor:
                anchor[link] = (_BASE, root_in_base @ self._constant_pose(link))
        self._anchor = anchor
        self._parents = parents
        types = [tree.joint(name).kind for name in self.model.joint_names]
        revolute = np.array([kind != 'prismatic' for kind in types], dtype=bool)
        axes = np.array([tree.joint(name).axis for name in self.model.joint_names]).reshape(m, 3)
        self._local_basis = _local_basis(before_motion, axes, revolute)
        self._axes = axes[:, :, None]
        self._rotation_mask = revolute[:, None].astype(float)
        self._translation_mask = (~revolute)[:, None].astype(float)
        self._any_prismatic = not revolute.all()
        self._poses = np.empty((m + 1, 4, 4))
        self._poses[m] = np.eye(4)
        self._local = np.empty((m, 1, 16))
        local = self._local.reshape(m, 4, 4)
        self._steps = tuple((self._poses[parents[j]], local[j], self._poses[j]) for j in order)
        self._tip_anchors = tuple(anchor[tip][0] for tip in self.model.tip_frames)
        self._tip_steps = tuple((self._poses[anchor[tip][0]], anchor[tip][1])
                                for tip in self.model.tip_frames)
        self._upstream = self._upstream_mask()
        self._sparse = not self._upstream.all()

    def _constant_pose(self, link):
        """Return the (4, 4) pose of `link` in the root frame, for a link whose chain is locked."""
        pose = np.eye(4)
        for joint in self._tree.chain(link):
            pose = pose @ joint.origin @ self._locked_motion(joint)
        return pose

    def _upstream_mask(self):
        """Return (k, m) booleans: is joint column j upstream of tip t."""
        mask = np.zeros((len(self.model.tip_frames), self._m), dtype=bool)
        for t, anchor in enumerate(self._tip_anchors):
            while anchor != _BASE:
                mask[t, anchor] = True
                anchor = self._parents[anchor]
        return mask

    def _joint_poses(self, theta):
        """
        Return the (m + 1, 4, 4) scratch array of joint poses for `theta` (m,) [rad | m].

        Entry j is joint_in_base of active joint j after its motion; entry m (also -1, the
        `_BASE` anchor) is the base's identity. The array is reused by the next call.
        """
        theta = self.model.check_joint_vector(theta)
        coefficients = np.empty((theta.shape[0], 1, 4))
        coefficients[:, 0, 0] = np.cos(theta)
        coefficients[:, 0, 1] = np.sin(theta)
        coefficients[:, 0, 2] = 1.0
        coefficients[:, 0, 3] = theta
        np.matmul(coefficients, self._local_basis, out=self._local)
        for parent_pose, local, pose in self._steps:
            np.matmul(parent_pose, local, out=pose)
        return self._poses

    def _tips(self, poses):
        """Return (k, 4, 4) tip_in_base from the joint poses of `_joint_poses`."""
        tips = np.empty((len(self._tip_steps), 4, 4))
        for t, (anchor_pose, tip_in_anchor) in enumerate(self._tip_steps):
            np.matmul(anchor_pose, tip_in_anchor, out=tips[t])
        return tips

    def _jacobians(self, poses, tips):
        """
        Return (k, 6, m) tip Jacobians in base axes from joint and tip poses.

        With w_j the joint axis and p_j its origin in the base frame, a revolute column is
        [w_j x (p_tip - p_j); w_j] = [p_j x w_j - p_tip x w_j; w_j], a prismatic one [w_j; 0].
        """
        m = self._m
        axes = (poses[:m, :3, :3] @ self._axes)[:, :, 0]
        turning = axes * self._rotation_mask if self._any_prismatic else axes
        origins = poses[:m, :3, 3]
        moment = (origins[:, :, None] * turning[:, None, :]).reshape(m, 9) @ _LEVI_CIVITA
        if self._any_prismatic:
            moment += axes * self._translation_mask
        tip_skews = (tips[:, :3, 3] @ _SKEW_BASIS).reshape(-1, 3, 3)
        jacobians = np.empty((tips.shape[0], 6, m))
        jacobians[:, :3] = moment.T - tip_skews @ turning.T
        jacobians[:, 3:] = turning.T
        if self._sparse:
            jacobians = np.where(self._upstream[:, None, :], jacobians, 0.0)
        return jacobians

    def tip_poses(self, theta):
        """Return (k, 4, 4) tip_in_base for each tip frame; theta (m,) [rad | m]."""
        return self._tips(self._joint_poses(theta))

    def tip_jacobians(self, theta):
        """Return (k, 6, m) geometric Jacobians of the tip frames, in base axes."""
        poses = self._joint_poses(theta)
        return self._jacobians(poses, self._tips(poses))

    def tip_kinematics(self, theta):
        """Return (tip_poses (k, 4, 4), tip_jacobians (k, 6, m)) from one forward pass."""
        poses = self._joint_poses(theta)
        tips = self._tips(poses)
        return tips, self._jacobians(poses, tips)

    def frame_pose(self, theta, frame):
        """
        Return (4, 4) frame_in_base for any link of the URDF; theta (m,) [rad | m].

        Raise UnknownFrameError, listing the links, for an unknown `frame`.
        """
        anchor, frame_in_anchor = self._anchor[self._tree.check_link(frame)]
        poses = self._joint_poses(theta)
        return poses[anchor] @ frame_in_anchor

    def link_poses(self, theta, links):
        """
        Return (n, 4, 4) link_in_base of each of the n `links` from one forward pass.

        theta (m,) [rad | m]; UnknownFrameError, listing the links, for an unknown link.
        """
        anchors = [self._anchor[self._tree.check_link(link)] for link in links]
        poses = self._joint_poses(theta)
        result = np.empty((len(anchors), 4, 4))
        for i, (anchor, link_in_anchor) in enumerate(anchors):
            np.matmul(poses[anchor], link_in_anchor, out=result[i])
        return result


# (a x b)_i = sum_jk eps_ijk a_j b_k: the Levi-Civita symbol as a (9, 3) matrix, row 3 j + k.
_LEVI_CIVITA = np.zeros((9, 3))
_LEVI_CIVITA[[5, 6, 1], [0, 1, 2]] = 1.0
_LEVI_CIVITA[[7, 2, 3], [0, 1, 2]] = -1.0
# S(p) w = p x w with S(p) = (p @ _SKEW_BASIS).reshape(3, 3).
_SKEW_BASIS = -_LEVI_CIVITA.T


def _local_basis(before_motion, axes, revolute):
    """
    Return (m, 4, 16): joint j's local transform, flattened, is [cos, sin, 1, theta] @ basis[j].

    `before_motion` (m, 4, 4) is the joint frame in its anchor's frame, `axes` (m, 3) the unit
    axes in the joint frames, `revolute` (m,) False for prismatic joints. Revolute (Rodrigues):
    R = B (cos I + sin K + (1 - cos) a a^T) = cos B (I - a a^T) + sin B K + B a a^T, with B the
    rotation of `before_motion`; prismatic: R = B and translation t_B + theta B a.
    """
    m = axes.shape[0]
    rotation, translation = before_motion[:, :3, :3], before_motion[:, :3, 3]
    outer = axes[:, :, None] * axes[:, None, :]
    skew = (axes @ _SKEW_BASIS).reshape(m, 3, 3)
    basis = np.zeros((m, 4, 4, 4))
    basis[:, 2, 3, 3] = 1.0
    basis[:, 2, :3, 3] = translation
    for j in range(m):
        if revolute[j]:
            basis[j, 0, :3, :3] = rotation[j] @ (np.eye(3) - outer[j])
            basis[j, 1, :3, :3] = rotation[j] @ skew[j]
            basis[j, 2, :3, :3] = rotation[j] @ outer[j]
        else:
            basis[j, 2, :3, :3] = rotation[j]
            basis[j, 3, :3, 3] = rotation[j] @ axes[j]
    return basis.reshape(m, 4, 16)


def _inverse(pose):
    """Return the inverse (4, 4) of the rigid transform `pose` (4, 4)."""
    result = np.eye(4)
    rotation = pose[:3, :3].T
    result[:3, :3] = rotation
    result[:3, 3] = -rotation @ pose[:3, 3]
    return result
