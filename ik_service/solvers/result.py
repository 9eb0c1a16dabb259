"""The named result of a solve, and the independent verification that decides success."""

import dataclasses
import math

from ik_service.core.pose import pose_error
import numpy as np

CONVERGED = 'converged'
UNREACHABLE = 'unreachable'
TIMED_OUT = 'timed_out'
INVALID_INPUT = 'invalid_input'
REASONS = (CONVERGED, UNREACHABLE, TIMED_OUT, INVALID_INPUT)


@dataclasses.dataclass(frozen=True, eq=False)
class IKResult:
    """
    What a solve returns; failure to converge is data, not an exception.

    success: True only if an independent FK of `theta` meets every target's tolerances
        and theta is within the joint limits (see `verify`).
    theta: (m,) joint vector in `model.joint_names` order [rad | m]: the solution, or the
        best effort (smallest energy found) when success is False; continuous joints are
        unwrapped toward the seed. Empty (0,) when reason is 'invalid_input'.
    position_error: [m] largest over targets of the position error norm (weighted axes).
    orientation_error: [rad] largest over targets of the rotation error norm (weighted
        axes; 0 for position-only targets).
    iterations: trial evaluations (kinematics passes) over all attempts.
    restarts: attempts started from random configurations.
    elapsed: [s] wall-clock time of the solve, verification included.
    reason: 'converged' | 'unreachable' (every attempt allowed ran and none met the
        tolerances) | 'timed_out' (the timeout stopped the search first) |
        'invalid_input' (only from `Solver.try_solve`; the message says what was wrong).
    method: the method's name.
    tip_errors: (k, 6) raw error twists [m, m, m, rad, rad, rad] of the verification FK,
        one row per target, in the order given.
    message: a human-readable summary.
    """

    success: bool
    theta: np.ndarray
    position_error: float
    orientation_error: float
    iterations: int
    restarts: int
    elapsed: float
    reason: str
    method: str
    tip_errors: np.ndarray
    message: str = ''


def verify(backend, targets, weights, theta, position_tolerance, orientation_tolerance):
    """
    Check theta against the targets with a fresh FK of the backend.

    backend: KinematicsBackend; targets: tuple of IKTarget; weights: (k, 6) resolved weights;
    theta: (m,); tolerances [m] and [rad] for targets without per-axis tolerances.
    Returns (success, position_error [m], orientation_error [rad], tip_errors (k, 6)):
    success needs every weighted axis within tolerance and theta within the limits. The
    errors are the norms over the weighted axes, the largest over the targets.
    """
    model = backend.model
    poses = backend.tip_poses(theta)
    errors = np.empty((len(targets), 6))
    success = model.within_limits(theta)
    position_error = orientation_error = 0.0
    for t, target in enumerate(targets):
        error = errors[t] = pose_error(poses[model.tip_frames.index(target.frame)],
                                       target.target_in_base)
        masked = error * (weights[t] > 0)
        position = math.sqrt(float(masked[:3] @ masked[:3]))
        rotation = math.sqrt(float(masked[3:] @ masked[3:]))
        if target.tolerances is not None:
            success = success and bool((abs(masked) <= target.tolerances).all())
        else:
            success = (success and position <= position_tolerance
                       and rotation <= orientation_tolerance)
        position_error = max(position_error, position)
        orientation_error = max(orientation_error, rotation)
    return bool(success), position_error, orientation_error, errors
