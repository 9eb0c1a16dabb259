"""
Targets of a solve: a tip frame, its desired pose in the base frame, weights and tolerances.

The pose error of a target is the twist e = [p - p_t; log3(R R_t^T)] (6,) of
`ik_service.core.pose`, in base axes, position [m] then rotation [rad]. Its weights multiply
the error axis by axis inside the energy E = 1/2 sum_t e_t^T W_t e_t (W_t = diag(weights));
an axis of weight 0 is free: it is neither minimised nor checked.
"""

import math

from ik_service.core.errors import InvalidInputError, UnknownFrameError
from ik_service.core.pose import pose_matrix
import numpy as np


def _vector6(name, value, frame):
    """Return value as a finite (6,) float array >= 0, or raise InvalidInputError."""
    try:
        array = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} of target '{frame}' must be 6 numbers") from None
    if array.size == 1:
        array = np.repeat(array, 6)
    if array.shape != (6,) or not np.all(np.isfinite(array)) or np.any(array < 0):
        raise InvalidInputError(
            f"{name} of target '{frame}' must be 6 finite numbers >= 0 "
            f'(x, y, z [m], rx, ry, rz [rad]), got {array.tolist()}')
    array.setflags(write=False)
    return array


def _check_frame(frame):
    """Raise InvalidInputError unless `frame` is a non-empty string."""
    if not isinstance(frame, str) or not frame:
        raise InvalidInputError(f'the frame of a target must be a non-empty string, '
                                f'got {frame!r}')


def _is_rigid(pose):
    """
    Return whether a (4, 4) pose is finite with an orthonormal, proper rotation (to 1e-6).

    Plain Python on the 16 values: faster than numpy on arrays this small.
    """
    a, b, c, x, d, e, f, y, g, h, i, z, p, q, r, s = pose.ravel().tolist()
    if not math.isfinite(a + b + c + d + e + f + g + h + i + x + y + z):
        return False
    if p != 0.0 or q != 0.0 or r != 0.0 or s != 1.0:
        return False
    if (abs(a * a + d * d + g * g - 1.0) > 1e-6 or abs(b * b + e * e + h * h - 1.0) > 1e-6
            or abs(c * c + f * f + i * i - 1.0) > 1e-6 or abs(a * b + d * e + g * h) > 1e-6
            or abs(a * c + d * f + g * i) > 1e-6 or abs(b * c + e * f + h * i) > 1e-6):
        return False
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0.0


def rigid_poses(poses):
    """
    Return (N,) bools: which of poses (N, 4, 4) are rigid, by `_is_rigid`'s rule.

    The same rule on a stack at once, for batches: `_is_rigid`'s sums and products, in its
    order, on (N,) columns of the 12 values (numpy). The tests hold the two to each other.
    """
    (a, b, c, x), (d, e, f, y), (g, h, i, z) = poses[:, :3, :].transpose(1, 2, 0).copy()
    with np.errstate(invalid='ignore', over='ignore'):
        finite = np.isfinite(a + b + c + d + e + f + g + h + i + x + y + z)
        last = np.all(poses[:, 3, :] == (0.0, 0.0, 0.0, 1.0), axis=1)
        orthonormal = ((np.abs(a * a + d * d + g * g - 1.0) <= 1e-6)
                       & (np.abs(b * b + e * e + h * h - 1.0) <= 1e-6)
                       & (np.abs(c * c + f * f + i * i - 1.0) <= 1e-6)
                       & (np.abs(a * b + d * e + g * h) <= 1e-6)
                       & (np.abs(a * c + d * f + g * i) <= 1e-6)
                       & (np.abs(b * c + e * f + h * i) <= 1e-6))
        proper = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0.0
    return finite & last & orthonormal & proper


def rigid_stack(poses, name):
    """
    Return poses as an (N, 4, 4) float64 array of rigid poses, N >= 1.

    Raises InvalidInputError naming `name` for anything else: not numbers, another shape,
    none, or a pose that is not finite and rigid (`rigid_poses`; the first bad index said).
    """
    try:
        array = np.array(poses, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} must be an (N, 4, 4) array of numbers') from None
    if array.ndim != 3 or array.shape[1:] != (4, 4) or len(array) == 0:
        raise InvalidInputError(f'{name} must be an (N, 4, 4) array with N >= 1, not shape '
                                f'{array.shape}')
    bad = np.flatnonzero(~rigid_poses(array))
    if bad.size:
        raise InvalidInputError(
            f'{bad.size} of {name} are not finite rigid transforms (a rotation orthonormal '
            f'to 1e-6 with determinant 1, a last row [0, 0, 0, 1]), the first {name}[{bad[0]}]')
    return array


class IKTarget:
    """
    The desired pose of one tip frame.

    frame: a tip frame of the model (one of `model.tip_frames`).
    target_in_base: (4, 4) homogeneous pose of the tip in the base frame, position [m];
        its rotation must be orthonormal (to 1e-6) and its last row [0, 0, 0, 1].
    weights: None or (6,) >= 0 (a scalar is repeated): per-axis weights of the error
        [x, y, z, rx, ry, rz]; None = [1, 1, 1, w, w, w], w = options.orientation_weight.
    tolerances: None or (6,) > 0 (a scalar is repeated): success needs |e_i| <= tolerances[i]
        on every weighted axis, in [m] and [rad]; None = the norm criteria of the options
        (|e_position| <= position_tolerance, |e_rotation| <= orientation_tolerance, over the
        weighted axes).
    Raises InvalidInputError on a non-finite or malformed pose, weight or tolerance.
    """

    __slots__ = ('frame', 'target_in_base', 'weights', 'tolerances')

    def __init__(self, frame, target_in_base, weights=None, tolerances=None):
        """Validate and keep read-only copies of the arrays."""
        _check_frame(frame)
        try:
            pose = np.array(target_in_base, dtype=np.float64)
        except (TypeError, ValueError):
            raise InvalidInputError(f"the pose of target '{frame}' is not numeric") from None
        if pose.shape != (4, 4):
            raise InvalidInputError(
                f"the pose of target '{frame}' must be a (4, 4) matrix, got shape {pose.shape}")
        if not _is_rigid(pose):
            if not np.isfinite(pose).all():
                raise InvalidInputError(f"the pose of target '{frame}' is not finite")
            raise InvalidInputError(
                f"the pose of target '{frame}' is not a rigid transform (its rotation must "
                'be orthonormal to 1e-6 with determinant 1 and its last row [0, 0, 0, 1])')
        pose.setflags(write=False)
        self.frame = frame
        self.target_in_base = pose
        self.weights = None if weights is None else _vector6('weights', weights, frame)
        self.tolerances = None
        if tolerances is not None:
            self.tolerances = _vector6('tolerances', tolerances, frame)
            if np.any(self.tolerances <= 0):
                raise InvalidInputError(f"tolerances of target '{frame}' must be > 0")

    @classmethod
    def from_pose(cls, frame, position, quaternion, weights=None, tolerances=None):
        """
        Return the target of `frame` at a position (3,) [m] and a quaternion (x, y, z, w).

        The quaternion is normalised (`ik_service.core.pose.pose_matrix`), so the rotation is
        rigid by construction and is not checked again. Raises InvalidInputError for a
        position that is not 3 finite numbers, a zero or non-finite quaternion, or bad
        weights or tolerances.
        """
        if weights is not None or tolerances is not None:
            return cls(frame, pose_matrix(position, quaternion), weights, tolerances)
        return cls.of_rigid(frame, pose_matrix(position, quaternion))

    @classmethod
    def of_rigid(cls, frame, target_in_base):
        """
        Return the target of `frame` at a (4, 4) float64 pose that is rigid by construction.

        For poses the caller made rigid (a normalised quaternion, a product of SE(3)
        transforms): the pose is kept as given (made read-only), not checked again.
        """
        _check_frame(frame)
        target = cls.__new__(cls)
        target_in_base.setflags(write=False)
        target.frame, target.target_in_base = frame, target_in_base
        target.weights = target.tolerances = None
        return target

    def resolved_weights(self, orientation_weight):
        """Return the (6,) weights, with the options' orientation weight if none were given."""
        if self.weights is not None:
            return self.weights
        return np.array([1.0, 1.0, 1.0, orientation_weight, orientation_weight,
                         orientation_weight])

    def __repr__(self):
        """Return a readable one-line description."""
        return (f'IKTarget({self.frame!r}, position={self.target_in_base[:3, 3].tolist()}, '
                f'weights={None if self.weights is None else self.weights.tolist()})')


def as_targets(model, targets):
    """
    Return a tuple of IKTarget from an IKTarget, a sequence of them, or a (4, 4) pose.

    A bare (4, 4) pose targets the model's first tip frame. Frames must be tip frames of
    `model` (UnknownFrameError lists them) and appear once each (InvalidInputError).
    """
    if isinstance(targets, IKTarget):
        targets = (targets,)
    elif isinstance(targets, np.ndarray) and targets.shape == (4, 4):
        targets = (IKTarget(model.tip_frames[0], targets),)
    elif isinstance(targets, (list, tuple)):
        targets = tuple(targets)
    else:
        raise InvalidInputError('targets must be an IKTarget, a sequence of IKTarget or a '
                                f'(4, 4) pose, got {type(targets).__name__}')
    if not targets:
        raise InvalidInputError('at least one target is needed')
    frames = []
    for target in targets:
        if not isinstance(target, IKTarget):
            raise InvalidInputError(f'a target must be an IKTarget, got {type(target).__name__}')
        if target.frame not in model.tip_frames:
            raise UnknownFrameError(target.frame, model.tip_frames, kind='tip frame')
        if target.frame in frames:
            raise InvalidInputError(f"tip frame '{target.frame}' has two targets")
        frames.append(target.frame)
    return targets
