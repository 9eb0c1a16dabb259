"""
Pose errors on SO(3) x R^3 through the SO(3) log map, and quaternion conversions.

Convention: for a tip pose (p, R) and a target (p_t, R_t), both in base axes,
    e = [p - p_t ; log3(R R_t^T)]    (6,), position [m], rotation [rad]
The rotation error is the rotation vector that takes the target orientation to the tip's,
expressed in base axes. Under a geometric Jacobian J = [J_v; J_w] (base axes, see
`KinematicsBackend`), R moves as dR = [J_w dtheta]x R, so
    de/dtheta = [J_v ; Jlog3(R R_t^T)^T J_w]    (6, m)
where Jlog3 is Pinocchio's right Jacobian of log3 and its transpose the left one.
"""

import math

from ik_service.core.errors import InvalidInputError
import numpy as np
import pinocchio as pin

#: A quaternion whose largest component is below this is zero: it has no orientation.
ZERO_QUATERNION = 1e-9


def quaternion_rows(x, y, z, w):
    """
    Return the rows ((3,), (3,), (3,)) of the rotation of quaternion (x, y, z, w), as floats.

    A non-unit quaternion is normalised. Plain Python: a service converts one per request,
    and numpy costs more than it saves at this size.
    Raises InvalidInputError for a zero or non-finite quaternion.
    """
    try:
        x, y, z, w = float(x), float(y), float(z), float(w)
    except (TypeError, ValueError):
        raise InvalidInputError('the quaternion is not 4 numbers') from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(w)):
        raise InvalidInputError(f'the quaternion {[x, y, z, w]} is not finite')
    largest = max(abs(x), abs(y), abs(z), abs(w))
    if largest < ZERO_QUATERNION:
        raise InvalidInputError('the quaternion is zero; it has no orientation')
    x, y, z, w = x / largest, y / largest, z / largest, w / largest
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return _rotation_rows(x, y, z, w)


def _rotation_rows(x, y, z, w):
    """Return the rotation rows of a unit quaternion: of floats, or of arrays (N,) alike."""
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def quaternion_to_matrix(x, y, z, w):
    """
    Return the (3, 3) rotation of quaternion (x, y, z, w); a non-unit one is normalised.

    Raises InvalidInputError for a zero or non-finite quaternion.
    """
    return np.array(quaternion_rows(x, y, z, w))


def matrix_to_quaternion(rotation):
    """Return (x, y, z, w) of a (3, 3) rotation matrix, with w >= 0."""
    x, y, z, w = pin.Quaternion(np.asarray(rotation, dtype=np.float64)).coeffs()
    sign = -1.0 if w < 0 else 1.0
    return sign * x, sign * y, sign * z, sign * w


def pose_matrix(position, quaternion):
    """
    Return the (4, 4) pose of a position (3,) [m] and a quaternion (x, y, z, w).

    Raises InvalidInputError for a position that is not 3 finite numbers or a bad quaternion.
    """
    try:
        x, y, z = (float(value) for value in position)
    except (TypeError, ValueError):
        raise InvalidInputError(f'the position {position!r} is not 3 finite numbers') from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise InvalidInputError(f'the position {[x, y, z]} is not 3 finite numbers')
    (a, b, c), (d, e, f), (g, h, i) = quaternion_rows(*quaternion)
    return np.array((a, b, c, x, d, e, f, y, g, h, i, z, 0.0, 0.0, 0.0, 1.0)).reshape(4, 4)


def pose_matrices(values):
    """
    Return (poses (N, 4, 4), {row: why}) of rows (N, 7) of x y z [m] qx qy qz qw, at once.

    Each row as `pose_matrix` reads it (a non-unit quaternion normalised); a bad row (not
    finite, or a zero quaternion) is the identity, and `why` is pose_matrix's reason.
    """
    values = np.asarray(values, dtype=np.float64).reshape(-1, 7)
    columns = np.ascontiguousarray(values.T)  # (7, N): each step below on whole columns
    magnitudes = np.abs(columns[3:])
    largest = np.maximum(np.maximum(magnitudes[0], magnitudes[1]),
                         np.maximum(magnitudes[2], magnitudes[3]))
    good = np.isfinite(columns).all(axis=0) & (largest >= ZERO_QUATERNION)
    bad = {}
    for row in np.flatnonzero(~good):
        try:
            pose_matrix(values[row, :3], values[row, 3:])
        except InvalidInputError as exc:
            bad[int(row)] = str(exc)
    if not good.all():
        columns[:, ~good] = ((0.0,), (0.0,), (0.0,), (0.0,), (0.0,), (0.0,), (1.0,))
        largest[~good] = 1.0
    quaternions = columns[3:] / largest
    quaternions /= np.sqrt(np.einsum('ij,ij->j', quaternions, quaternions))
    poses = np.zeros((len(values), 4, 4))
    for row, entries in enumerate(_rotation_rows(*quaternions)):
        for column, entry in enumerate(entries):
            poses[:, row, column] = entry
        poses[:, row, 3] = columns[row]
    poses[:, 3, 3] = 1.0
    return poses, bad


def pose_error(tip_in_base, target_in_base):
    """Return e (6,) = [p - p_t [m]; log3(R R_t^T) [rad]] of two (4, 4) poses in base axes."""
    error = np.empty(6)
    error[:3] = tip_in_base[:3, 3] - target_in_base[:3, 3]
    error[3:] = pin.log3(tip_in_base[:3, :3] @ target_in_base[:3, :3].T)
    return error


def pose_error_jacobian(tip_in_base, target_in_base, jacobian):
    """Return de/dtheta (6, m) of `pose_error` from the tip's geometric Jacobian (6, m)."""
    left_jlog = pin.Jlog3(tip_in_base[:3, :3] @ target_in_base[:3, :3].T).T
    return np.vstack((jacobian[:3], left_jlog @ jacobian[3:]))
