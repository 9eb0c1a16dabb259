"""The interface every kinematics backend implements, and what follows from it alone."""

import abc

import numpy as np


class KinematicsBackend(abc.ABC):
    """
    Forward kinematics and geometric Jacobians of a `RobotModel`'s tip frames.

    Conventions, for every backend:
    - poses are homogeneous (4, 4) matrices `tip_in_base`, positions in [m];
    - Jacobians are geometric, (6, m), rows [v; w]: v the velocity of the tip ORIGIN [m/s per
      joint unit], w the angular velocity [rad/s per joint unit], both in BASE axes
      (Pinocchio's LOCAL_WORLD_ALIGNED, taken with the base as world); columns in the
      order of `model.joint_names`.
    An instance holds scratch data: use one instance per thread.
    `compiled` says whether the compiled search can mirror this backend's kinematics (it
    needs the Pinocchio model, frame ids and base transform that `PinocchioBackend` exposes).
    """

    compiled = False

    def __init__(self, model):
        """Keep the `RobotModel` this backend computes for."""
        self.model = model

    @abc.abstractmethod
    def tip_poses(self, theta):
        """Return (k, 4, 4) `tip_in_base` for each of the model's k tip frames."""

    @abc.abstractmethod
    def tip_jacobians(self, theta):
        """Return (k, 6, m) geometric Jacobians of the tip frames, in base axes."""

    @abc.abstractmethod
    def frame_pose(self, theta, frame):
        """Return (4, 4) `frame_in_base` for any link of the URDF."""

    def tip_kinematics(self, theta):
        """Return (tip_poses (k, 4, 4), tip_jacobians (k, 6, m)); backends may share the work."""
        return self.tip_poses(theta), self.tip_jacobians(theta)

    def solve_kinematics(self, theta, tips):
        """
        Return [(position (3,), rotation (3, 3), jacobian (6, m))] of tip indices `tips`.

        The hot path of a solve: theta (m,) must be valid (finite, of the model's length)
        and is not checked; positions [m] and rotations are tip_in_base, Jacobians in base
        axes as `tip_jacobians` gives them. The arrays belong to the caller. Backends
        override it with a faster pass; this one goes through `tip_kinematics`.
        """
        poses, jacobians = self.tip_kinematics(theta)
        return [(poses[i, :3, 3], poses[i, :3, :3], jacobians[i]) for i in tips]

    def verification_poses(self, theta, tips):
        """
        Return [(position (3,), rotation (3, 3))] tip_in_base of tip indices `tips`.

        The forward kinematics that decides success (`ik_service.solvers.result.verify`): a
        fresh pass at theta (m,, valid, not checked), on scratch data the solve loop never
        uses. This one goes through `tip_poses`.
        """
        poses = self.tip_poses(theta)
        return [(poses[i, :3, 3], poses[i, :3, :3]) for i in tips]

    def tip_jacobian_derivatives(self, theta):
        """
        Return dJ (k, 6, m, m), dJ[t, :, j, l] = d(column j of tip t's Jacobian) / d theta_l.

        From the Jacobian alone, with v_j, w_j the linear and angular parts of column j
        (w = 0 for a prismatic joint) and chain order = column order:
        - l upstream of j, or l == j: d col_j / d theta_l = [w_l x v_j ; w_l x w_j]
          (the whole column turns with joint l);
        - l downstream of j:          d col_j / d theta_l = [w_j x v_l ; 0]
          (only the tip moves relative to joint j).
        Columns of joints that do not move a tip are zero, so no mask is needed.
        """
        jacobians = self.tip_jacobians(theta)
        m = self.model.m
        derivatives = np.zeros(jacobians.shape + (m,))
        upstream = np.tril(np.ones((m, m), dtype=bool))[:, :, None]
        for t, jacobian in enumerate(jacobians):
            v, w = jacobian[:3].T, jacobian[3:].T
            turn_v = np.cross(w[None, :, :], v[:, None, :])
            turn_w = np.cross(w[None, :, :], w[:, None, :])
            stretch = np.cross(w[:, None, :], v[None, :, :])
            linear = np.where(upstream, turn_v, stretch)
            angular = np.where(upstream, turn_w, 0.0)
            derivatives[t, :3] = linear.transpose(2, 0, 1)
            derivatives[t, 3:] = angular.transpose(2, 0, 1)
        return derivatives
