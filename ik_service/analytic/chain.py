"""
A chain of revolute joints as screws in the base frame at zero: its reading and its FK.

Product of exponentials, every quantity in the BASE frame at theta = 0:
    tip_in_base(theta) = exp([S_1] theta_1) ... exp([S_n] theta_n) home
joint i turns about the unit axis `axes[i]` (3,) through the point `points[i]` (3,) [m];
`home` (4, 4) is tip_in_base at zero. exp([S] theta) is the rotation R = rot(axis, theta)
with translation (I - R) point. The chain is read from the model's kinematics backend at
zero, so it is the model's kinematics, not a second description of the robot.
"""

import math

from ik_service.core.errors import NoClosedFormError
import numpy as np
import pinocchio as pin


class Chain:
    """n revolute joints as (axes (n, 3), points (n, 3)) and home (4, 4), all in the base."""

    def __init__(self, axes, points, home, names):
        """Keep the screws (float arrays), the home pose and the joint names (n,)."""
        self.axes = np.asarray(axes, dtype=float)
        self.points = np.asarray(points, dtype=float)
        self.home = np.asarray(home, dtype=float)
        self.names = tuple(names)
        self.n = len(self.names)

    @classmethod
    def of_model(cls, model, backend):
        """
        Read the chain of a one-tip RobotModel at theta = 0 from its kinematics backend.

        At zero, the tip Jacobian's column i is [w_i x (tip - p_i); w_i] (base axes), so
        w_i x v_i = -(tip - p_i) normal to w_i, and tip + w_i x v_i is a point of axis i.
        Raises NoClosedFormError for several tips or a prismatic joint.
        """
        if len(model.tip_frames) != 1:
            raise NoClosedFormError(
                f'closed forms solve one tip frame; the model has {len(model.tip_frames)}: '
                f'{list(model.tip_frames)}')
        prismatic = [name for name, kind in zip(model.joint_names, model.joint_types)
                     if kind == 'prismatic']
        if prismatic:
            raise NoClosedFormError(
                f'closed forms solve revolute joints; prismatic joints {prismatic}')
        zero = np.zeros(model.m)
        home = backend.tip_poses(zero)[0]
        jacobian = backend.tip_jacobians(zero)[0]
        axes = jacobian[3:].T
        points = home[:3, 3] + np.cross(axes, jacobian[:3].T)
        return cls(axes, points, home, model.joint_names)

    def locked(self, index, value):
        """
        Return the chain without joint `index`, held at `value` [rad].

        exp(S_k v) moves to the right of the joints after it: they turn about their screws
        carried by exp(S_k v), and the home becomes exp(S_k v) home.
        """
        held = screw_transform(self.axes[index], self.points[index], value)
        rotation, shift = held[:3, :3], held[:3, 3]
        axes, points = self.axes.copy(), self.points.copy()
        axes[index + 1:] = axes[index + 1:] @ rotation.T
        points[index + 1:] = points[index + 1:] @ rotation.T + shift
        keep = [i for i in range(self.n) if i != index]
        return Chain(axes[keep], points[keep], held @ self.home,
                     [self.names[i] for i in keep])

    def inverted(self):
        """
        Return the chain of base_in_tip: joints in reverse order, same angles.

        inv(tip_in_base) = exp(-S'_n theta_n) ... exp(-S'_1 theta_1) inv(home), where S'
        is S seen from the tip at zero (carried by inv(home)); -S' keeps theta's sign.
        """
        inverse = np.linalg.inv(self.home)
        rotation, shift = inverse[:3, :3], inverse[:3, 3]
        return Chain(-(self.axes @ rotation.T)[::-1], (self.points @ rotation.T + shift)[::-1],
                     inverse, self.names[::-1])

    def tip_pose(self, theta):
        """Return (4, 4) tip_in_base of theta (n,) by the product of exponentials."""
        pose = np.eye(4)
        for axis, point, angle in zip(self.axes, self.points, theta):
            pose = pose @ screw_transform(axis, point, angle)
        return pose @ self.home


def screw_transform(axis, point, angle):
    """Return the (4, 4) pose of a rotation by `angle` [rad] about a line (unit axis, point)."""
    rotation = pin.AngleAxis(float(angle), np.asarray(axis, dtype=float)).matrix()
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = point - rotation @ point
    return transform


def parallel(a, b, tolerance):
    """Return whether the unit axes a and b (3,) are parallel or opposite, within tolerance."""
    return float(np.linalg.norm(np.cross(a, b))) <= tolerance


def meeting_point(axes, points, tolerance):
    """
    Return the point (3,) where the lines (axes[i], points[i]) all meet, or None.

    The least-squares point (the one nearest every line) is accepted when its distance to
    each line is within `tolerance` [m] and no two consecutive lines are parallel (others
    may be: a wrist's first and last axes are often the same line at zero).
    """
    for i in range(len(axes) - 1):
        if parallel(axes[i], axes[i + 1], tolerance):
            return None
    normal = np.zeros((3, 3))
    right = np.zeros(3)
    for axis, point in zip(axes, points):
        projector = np.eye(3) - np.outer(axis, axis)
        normal += projector
        right += projector @ point
    meet = np.linalg.solve(normal, right)
    for axis, point in zip(axes, points):
        offset = meet - point
        if np.linalg.norm(offset - np.dot(offset, axis) * axis) > tolerance:
            return None
    return meet


def unit_normal(axis):
    """Return a unit vector (3,) normal to the unit `axis` (3,)."""
    other = np.eye(3)[int(np.argmin(np.abs(axis)))]
    normal = np.cross(axis, other)
    return normal / math.sqrt(float(normal @ normal))
