"""The named result of a solve, and the independent verification that decides success."""

import math
import time
import typing

import numpy as np
import pinocchio as pin

CONVERGED = 'converged'
UNREACHABLE = 'unreachable'
TIMED_OUT = 'timed_out'
INVALID_INPUT = 'invalid_input'
IN_COLLISION = 'in_collision'
REASONS = (CONVERGED, UNREACHABLE, TIMED_OUT, INVALID_INPUT, IN_COLLISION)


class IKResult(typing.NamedTuple):
    """
    What a solve returns; failure to converge is data, not an exception.

    An immutable named tuple (cheaper to build than a frozen dataclass: it is made on
    every solve of a 1 kHz stream); read it by field name.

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
        'invalid_input' (only from `Solver.try_solve`; the message says what was wrong) |
        'in_collision' (collision avoidance on: every pose-reaching answer found collides;
        the detail names a colliding pair).
    method: the method's name.
    tip_errors: (k, 6) raw error twists [m, m, m, rad, rad, rad] of the verification FK,
        one row per target, in the order given.
    detail: what was wrong with the input ('invalid_input'), or the colliding pair
        ('in_collision'), else ''.
    note: how the answer came about when it is not by `method` alone (method 'analytic'
        answered by the numerical fallback, and why; collision-free at which padding),
        else ''.
    `message` is the human-readable summary, built when it is read.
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
    detail: str = ''
    note: str = ''

    @property
    def message(self):
        """Return a one-line summary: the reason, the residuals and the search's counts."""
        if self.detail:
            return f'{self.reason}: {self.detail}'
        summary = (f'{self.reason}: position error {self.position_error:.3g} m, orientation '
                   f'error {self.orientation_error:.3g} rad after {self.iterations} '
                   f'iterations and {self.restarts} restarts')
        return f'{summary} ({self.note})' if self.note else summary


class Criterion:
    """
    The search's convergence test on the raw stacked error (6k,) [m | rad].

    Per target, on its weighted axes (`mask` (6k,): 1 weighted, 0 free): the position and
    rotation error norms within `norm_tolerance` (k, 2) [m, rad] (the options' tolerances,
    or inf for a target with per-axis tolerances), and every axis within `axis_tolerance`
    (6k,) (the target's own tolerances, inf elsewhere). The one tolerance rule: the loop's
    convergence test on its own error, and `verify`'s on a fresh FK's. The compiled
    search's `Search::meets` (src/compiled_search.cpp) is the same rule, from these arrays.
    """

    def __init__(self, problem, options):
        """Precompute the test's arrays from the targets' weights and tolerances."""
        constrained = problem.weights > 0
        self._simple = (problem.k == 1 and problem.targets[0].tolerances is None
                        and bool(np.all(constrained)))
        self._position_tolerance2 = options.position_tolerance ** 2
        self._orientation_tolerance2 = options.orientation_tolerance ** 2
        norm_tolerance = np.full((problem.k, 2), np.inf)
        axis_tolerance = np.full((problem.k, 6), np.inf)
        for t, target in enumerate(problem.targets):
            if target.tolerances is None:
                norm_tolerance[t] = (options.position_tolerance, options.orientation_tolerance)
            else:
                axis_tolerance[t] = target.tolerances
        self.mask = constrained.reshape(-1).astype(float)
        self.norm_tolerance = norm_tolerance
        self._norm_tolerance2 = norm_tolerance ** 2
        self.axis_tolerance = np.where(constrained, axis_tolerance, np.inf).reshape(-1)

    def met(self, raw):
        """Return whether the raw stacked error (6k,) meets every target's tolerances."""
        if self._simple:
            return (float(raw[:3] @ raw[:3]) <= self._position_tolerance2
                    and float(raw[3:] @ raw[3:]) <= self._orientation_tolerance2)
        masked = raw * self.mask
        squares = (masked * masked).reshape(-1, 2, 3).sum(axis=2)
        return bool(np.all(squares <= self._norm_tolerance2)
                    and np.all(np.abs(masked) <= self.axis_tolerance))


def _tip_errors(backend, targets, theta):
    """Return the (k, 6) pose error twists of the targets at a valid theta (m,), fresh FK."""
    tip_frames = backend.model.tip_frames
    poses = backend.verification_poses(theta, [tip_frames.index(t.frame) for t in targets])
    errors = np.empty((len(targets), 6))
    for t, (position, rotation) in enumerate(poses):
        target = targets[t].target_in_base
        errors[t, :3] = position - target[:3, 3]
        errors[t, 3:] = pin.log3(rotation @ target[:3, :3].T)
    return errors


def verify(backend, targets, theta, criterion):
    """
    Check theta against the targets with a fresh FK of the backend's model.

    backend: KinematicsBackend; targets: tuple of IKTarget; theta: (m,); criterion: the
    problem's `Criterion` (the tolerance rule, and its mask of the weighted axes).
    Returns (success, position_error [m], orientation_error [rad], tip_errors (k, 6)):
    success needs the criterion to hold on the fresh FK's error and theta finite, of the
    model's length and within the limits. The errors are the norms over the weighted axes,
    the largest over the targets. The FK is the backend's `verification_poses`: a fresh
    pass on scratch data of its own (on a PinocchioBackend, a Pinocchio Data no loop uses).
    """
    model = backend.model
    values = np.asarray(theta, dtype=np.float64).tolist()
    success = len(values) == model.m and all(
        low <= value <= high
        for low, high, value in zip(model.lower.tolist(), model.upper.tolist(), values))
    if not success:  # also keeps a non-finite or malformed theta away from the FK
        theta = model.check_joint_vector(theta)
    errors = _tip_errors(backend, targets, theta)
    success = success and criterion.met(errors.reshape(-1))
    position_error = orientation_error = 0.0
    mask = criterion.mask.tolist()
    for t in range(len(targets)):
        axis_mask = mask[6 * t:6 * t + 6]
        masked = errors[t].tolist()
        if min(axis_mask) <= 0:
            masked = [value if weighted > 0 else 0.0
                      for value, weighted in zip(masked, axis_mask)]
        position_error = max(position_error, math.sqrt(
            masked[0] * masked[0] + masked[1] * masked[1] + masked[2] * masked[2]))
        orientation_error = max(orientation_error, math.sqrt(
            masked[3] * masked[3] + masked[4] * masked[4] + masked[5] * masked[5]))
    return bool(success), position_error, orientation_error, errors


def reason_of(found, success, timed_out):
    """Return the reason of a search's answer: found or verified, timed out, or neither."""
    if found or success:
        return CONVERGED
    return TIMED_OUT if timed_out else UNREACHABLE


def search_result(start_time, theta, checked, found, timed_out, iterations, restarts, method):
    """
    Return the `IKResult` of a search that returns theta (m,).

    checked: `verify`'s (success, position_error, orientation_error, tip_errors) of theta;
    found: theta is a verified solution of the search (else its best effort); timed_out:
    the timeout stopped the search; iterations, restarts: its counts; method: the name.
    """
    success, position_error, orientation_error, tip_errors = checked
    reason = reason_of(found, success, timed_out)
    # positional: in IKResult's field order (half the cost of keywords, on every solve)
    return IKResult(success, theta, position_error, orientation_error, iterations, restarts,
                    time.perf_counter() - start_time, reason, method, tip_errors)
