"""
`ClosedForm`: every IK solution of one tip pose, verified, polished and within the limits.

Conventions: poses are (4, 4) `tip_in_base` (positions [m]); theta is the model's joint
vector (m,) [rad], in `model.joint_names` order, locked joints at their held value.
"""

from collections.abc import Sequence
import itertools
import math
from typing import NamedTuple

from ik_service.analytic import _compiled
from ik_service.analytic.chain import Chain
from ik_service.analytic.families import (
    classify,
    FAMILY_NAMES,
    GEOMETRY_TOLERANCE,
    ThreeParallel,
)
from ik_service.analytic.subproblems import wrap
from ik_service.core.errors import InvalidInputError, NoClosedFormError
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import pose_error
import numpy as np

TWO_PI = 2.0 * math.pi

# A solution is returned when its FK is within these of the target [m], [rad].
POSITION_TOLERANCE = 1e-10
ORIENTATION_TOLERANCE = 1e-10

# Below these a solution is at the floating-point floor: a Newton step cannot improve it.
POLISHED = 1e-13

NEWTON_STEPS = 2


class Branch(NamedTuple):
    """
    The branch of a solution: the root each subproblem took, +1 or -1 (0 where two met).

    shoulder: joint 1's root (three_parallel, spherical_wrist; the wrist's for the families
    solved from the tip); elbow: joint 3's (the arm folded one way or the other); wrist:
    joint 5's. The signs are those of the square roots in the subproblems, so they stay
    the same along a path that does not cross a singularity.
    """

    shoulder: int
    elbow: int
    wrist: int

    def __str__(self):
        """Return e.g. 'shoulder+ elbow- wrist+' (0 for a branch point)."""
        marks = {1: '+', -1: '-', 0: '0'}
        return ' '.join(f'{name}{marks[sign]}' for name, sign in zip(self._fields, self))


# Every Branch, made once, in the order solve_all gives them: + before 0 before -, shoulder
# first; a branch's index here is its rank (src/analytic_compiled.cpp computes the same).
BRANCHES = tuple(Branch(*signs) for signs in itertools.product((1, 0, -1), repeat=3))
_RANK = {tuple(branch): rank for rank, branch in enumerate(BRANCHES)}


class Solution(NamedTuple):
    """
    One verified IK solution.

    theta: (m,) joint vector [rad] (read-only from solve_all: rows of one array);
    branch: its `Branch`; position_error [m] and orientation_error [rad]: of its FK to the
    target; singular: the pose is singular for this branch (branches meet, or an angle is
    free and took the seed's or 0).
    """

    theta: np.ndarray
    branch: Branch
    position_error: float
    orientation_error: float
    singular: bool


class Solutions(Sequence):
    """
    The solutions of one pose: a read-only sequence of `Solution`, held as arrays.

    thetas: (k, m) [rad], read-only; ranks: (k,) each row's branch rank (its index in
    BRANCHES); position_errors [m], orientation_errors [rad]: (k,) of each row's FK to the
    target; singular: (k,) bool. An item is the `Solution` of a row, built when read.
    """

    __slots__ = ('thetas', 'ranks', 'position_errors', 'orientation_errors', 'singular')

    def __init__(self, thetas, ranks, position_errors, orientation_errors, singular):
        """Hold the arrays (thetas (k, m) and four of (k,)), made read-only."""
        fields = (np.asarray(thetas, dtype=np.float64), np.asarray(ranks, dtype=np.int64),
                  np.asarray(position_errors, dtype=np.float64),
                  np.asarray(orientation_errors, dtype=np.float64),
                  np.asarray(singular, dtype=bool))
        for name, array in zip(self.__slots__, fields):
            array.flags.writeable = False
            setattr(self, name, array)

    def __len__(self):
        """Return the number of solutions k."""
        return len(self.ranks)

    def __getitem__(self, index):
        """Return the `Solution` of row `index` (a slice: the `Solutions` of those rows)."""
        if isinstance(index, slice):
            return Solutions(*(getattr(self, name)[index] for name in self.__slots__))
        return Solution(self.thetas[index], BRANCHES[self.ranks[index]],
                        float(self.position_errors[index]),
                        float(self.orientation_errors[index]), bool(self.singular[index]))

    def __repr__(self):
        """Return e.g. 'Solutions(8 of 6 joints)'."""
        return f'Solutions({len(self)} of {self.thetas.shape[1]} joints)'


class ClosedForm:
    """
    The closed-form IK of one tip of a RobotModel (see `closed_form_for`).

    Attributes: model; family (str, see ik_service.analytic.families); locked ({joint
    name: value [rad]}); solved_joints (the 6 joint names the closed form solves).
    An instance holds scratch data (its own PinocchioBackend): use one per thread.
    """

    def __init__(self, model, locked=None, tolerance=GEOMETRY_TOLERANCE, compiled=True):
        """Read and classify the chain; see `closed_form_for`."""
        self.model = model
        self._backend = PinocchioBackend(model)
        full = Chain.of_model(model, self._backend)
        self.locked = dict(locked or {})
        self._theta_locked = np.zeros(model.m)
        chain = full
        for name, value in self.locked.items():
            index = model.joint_index(name)
            value = float(value)
            if not (math.isfinite(value) and model.lower[index] <= value <= model.upper[index]):
                raise InvalidInputError(
                    f"locked joint '{name}' = {value}: must be finite and within its limits "
                    f'[{model.lower[index]}, {model.upper[index]}]')
            self._theta_locked[index] = value
            chain = chain.locked(chain.names.index(name), value)
        if chain.n != 6 and full.n > 6 and not self.locked:
            raise NoClosedFormError(
                f'no closed form for {full.n} joints without a locked one: the closed forms '
                f'solve 6 revolute joints; lock {full.n - 6} with locked={{joint: value}}, '
                f'one of {list(full.names)}')
        self._solver, self._inverted = classify(chain, tolerance)
        self._compiled = None
        self.family = FAMILY_NAMES[type(self._solver), self._inverted]
        order = chain.names[::-1] if self._inverted else chain.names
        self.solved_joints = tuple(chain.names)
        self._columns = [model.joint_index(name) for name in order]
        self._in_order = self._columns == list(range(model.m))
        if compiled and isinstance(self._solver, ThreeParallel) and self._in_order:
            self._compiled = _compiled.three_parallel(
                self._solver.compiled_spec(chain, model.lower, model.upper))
        self._free = [i for i in range(model.m) if model.joint_names[i] not in self.locked]
        home = chain.inverted().home if self._inverted else chain.home
        self._home_inverse = np.linalg.inv(home).tolist()
        self._lower = model.lower.tolist()
        self._upper = model.upper.tolist()
        self._continuous = [kind == 'continuous' for kind in model.joint_types]
        self._fixed = [name in self.locked for name in model.joint_names]
        self._continuous_column = np.array(self._continuous) & ~np.array(self._fixed, bool)
        self._bounded_column = ~np.array(self._continuous) & ~np.array(self._fixed, bool)
        self._lower_bound = np.where(self._bounded_column, model.lower, 0.0)
        self._upper_bound = np.where(self._bounded_column, model.upper, 0.0)
        self._grids = {}

    # -- the public calls -------------------------------------------------------------

    def solve_all(self, target_in_base, seed=None, limits=True):
        """
        Return every solution of `target_in_base` (4, 4) as `Solutions` (of `Solution`).

        limits=True: every solution within the joint limits; a joint whose limits span
        more than 2 pi gives one solution per in-limit equivalent angle (theta + 2 pi k);
        a continuous joint gives one angle, the equivalent nearest the seed, else in
        (-pi, pi]. Sorted by distance |theta - seed| to `seed` (m,) when given, else by
        branch (shoulder, elbow, wrist signs; + before 0 before -), ties as found.
        limits=False: one solution per branch, angles in (-pi, pi], limits not applied
        (the set other closed-form solvers return), in branch order.
        Every solution's FK is within POSITION_TOLERANCE, ORIENTATION_TOLERANCE of the
        target. An unreachable pose gives no solution (an empty `Solutions`).
        """
        target, seed = self._check(target_in_base, seed)
        thetas, meta, worst = self._candidates(target, seed)
        if not limits and worst <= POLISHED:     # the candidates as they are
            rank, singular, position, orientation = zip(*meta) if meta else ((),) * 4
            return Solutions(thetas, rank, position, orientation, singular)
        rows, kinds = [], []
        for theta, (rank, singular, position, orientation) in zip(thetas, meta):
            errors = (position, orientation)
            if position is None or position > POLISHED or orientation > POLISHED:
                theta, errors = self._verified(theta, target, errors)
                if theta is None:
                    continue
                theta = self._wrapped(theta)
            rows.append(theta)
            kinds.append((rank, *errors, singular))
        rank, position, orientation, singular = zip(*kinds) if kinds else ((),) * 4
        rows = np.array(rows).reshape(-1, self.model.m)
        if not limits:
            return Solutions(rows, rank, position, orientation, singular)
        rows, origin = self._equivalents(rows, seed)
        return Solutions(rows, np.take(rank, origin), np.take(position, origin),
                         np.take(orientation, origin), np.take(singular, origin))

    def closest(self, target_in_base, seed):
        """
        Return the in-limit `Solution` nearest `seed` (m,) [rad] (Euclidean), or None.

        Candidates are verified nearest first, so usually one FK is computed. A free angle
        of a singular pose takes the seed's value. None: the pose is unreachable, or no
        solution is within the limits (`solve_all(target, limits=False)` tells which).
        """
        target, seed = self._check(target_in_base, seed)
        if self._compiled is not None:
            ranked = _compiled.ranked(self._compiled, target, seed)
        else:
            ranked = []
            thetas, meta, _ = self._candidates(target, seed)
            for theta, (rank, singular, *errors) in zip(thetas.tolist(), meta):
                nearest = self._nearest(theta, seed)
                if nearest is not None:
                    ranked.append((nearest, rank, singular, *errors))
            ranked.sort(key=lambda entry: _distance(entry[0], seed))
        for theta, rank, singular, *errors in ranked:
            verified, errors = self._verified(theta, target, errors)
            if verified is None:
                continue
            nearest = self._nearest(verified, seed) if verified is not theta else theta
            if nearest is not None:
                return Solution(np.array(nearest), BRANCHES[rank], *errors, singular)
        return None

    # -- candidates, verification, limits ------------------------------------------------

    def _check(self, target_in_base, seed):
        """
        Return (target rows as nested lists (4, 4), seed list or None), validated.

        The target's last row is not read; a target that is not a rigid pose has no
        solution (no FK matches it).
        """
        try:
            target = np.asarray(target_in_base, dtype=np.float64)
        except (TypeError, ValueError):
            raise InvalidInputError('the target is not a (4, 4) matrix of numbers') from None
        if target.shape != (4, 4):
            raise InvalidInputError(f'the target must be a (4, 4) pose, not shape '
                                    f'{target.shape}')
        rows = target.tolist()
        if not all(map(math.isfinite, rows[0] + rows[1] + rows[2])):
            raise InvalidInputError('the target is not finite')
        if seed is None:
            return rows, None
        if isinstance(seed, np.ndarray) and seed.shape == (self.model.m,):
            values = seed.tolist()
            if all(map(math.isfinite, values)):
                return rows, values
        return rows, self.model.check_joint_vector(seed).tolist()

    def _candidates(self, target, seed):
        """
        Return the candidates as (thetas (k, m) read-only, meta, worst), in branch order.

        thetas: angles [rad] in (-pi, pi] (locked joints at their value); meta: one
        (branch rank, singular, position, orientation) per row, position and orientation
        the errors [m], [rad] of the compiled path's own FK check, or None from the Python
        path (not checked yet: `_verified` does it); worst: the largest error (inf when
        not checked).
        """
        columns = self._columns
        hint = [0.0] * 6 if seed is None else [seed[c] for c in columns]
        if self._compiled is not None:
            thetas, meta, worst = _compiled.candidates(self._compiled, target, hint)
            return np.frombuffer(thetas).reshape(-1, 6), meta, worst
        if self._inverted:
            target = _rigid_inverse(target)
        e = _product(target, self._home_inverse)
        found = []
        rows = (tuple(e[0][:3]), tuple(e[1][:3]), tuple(e[2][:3]))
        for angles, signs, singular in self._solver.solve(rows, (e[0][3], e[1][3], e[2][3]),
                                                          hint):
            theta = self._theta_locked.tolist()
            for column, angle in zip(columns, angles):
                theta[column] = wrap(angle)
            if self._inverted:
                signs = signs[::-1]
            found.append((_RANK[signs], theta, singular or 0 in signs))
        found.sort(key=lambda entry: entry[0])
        thetas = np.array([theta for _, theta, _ in found]).reshape(-1, self.model.m)
        thetas.flags.writeable = False
        return thetas, [(rank, singular, None, None) for rank, _, singular in found], math.inf

    def _wrapped(self, theta):
        """Return theta (m,) as an array, solved joints wrapped into (-pi, pi]."""
        return np.array([value if fixed else wrap(value)
                         for value, fixed in zip(theta, self._fixed)])

    def _verified(self, theta, target, errors=None):
        """
        Return (theta, (position_error, orientation_error)) after polishing, or (None, None).

        errors: those of the compiled path's own FK check (product of exponentials), or None:
        then the backend's fresh FK of the whole model (Pinocchio) gives them. A solution
        off the floating-point floor takes up to NEWTON_STEPS Newton steps on the solved
        joints, each checked by that FK.
        """
        if errors is None or errors[0] is None:
            errors = _pose_errors(self._tip_pose(theta), target)
        steps = 0
        while (errors[0] > POLISHED or errors[1] > POLISHED) and steps < NEWTON_STEPS:
            if not all(math.isfinite(v) for v in errors):
                return None, None
            theta = self._newton_step(theta, target)
            errors = _pose_errors(self._tip_pose(theta), target)
            steps += 1
        if errors[0] <= POSITION_TOLERANCE and errors[1] <= ORIENTATION_TOLERANCE:
            return theta, errors
        return None, None

    def _tip_pose(self, theta):
        """Return tip_in_base (3 rows of 4 floats) of theta (m,) by the backend's fresh FK."""
        position, rotation = self._backend.verification_poses(
            np.asarray(theta, dtype=np.float64), (0,))[0]
        (x, y, z), rows = position.tolist(), rotation.tolist()
        return (rows[0] + [x], rows[1] + [y], rows[2] + [z])

    def _newton_step(self, theta, target):
        """Return theta (m,) after one Newton step on the solved joints (least squares)."""
        theta = np.array(theta)
        poses, jacobians = self._backend.tip_kinematics(theta)
        error = pose_error(poses[0], np.array(target))
        free = self._free
        theta[free] -= np.linalg.lstsq(jacobians[0][:, free], error, rcond=None)[0]
        return theta.tolist()

    def _equivalents(self, thetas, seed):
        """
        Return (rows (k, m), origin (k,)): every in-limit equivalent of the rows of thetas.

        thetas: (c, m) [rad], solved joints in (-pi, pi]. A bounded joint takes every
        angle + 2 pi n within its limits; a continuous one the equivalent nearest the seed
        (list or None: 0); a locked one its value. Per row, the combinations in
        itertools.product order (first joint slowest); then, given a seed, nearest it first
        (a stable sort by the squared distance). origin: the row of thetas each came from.
        The compiled path runs src/analytic_compiled.cpp's `equivalents`, the same rule.
        """
        values = np.array(thetas, dtype=np.float64).reshape(-1, self.model.m)
        if self._compiled is not None:
            rows, origin = _compiled.equivalents(self._compiled, values, seed)
            return np.frombuffer(rows).reshape(-1, 6), np.frombuffer(origin, dtype=np.int64)
        for i in np.flatnonzero(self._continuous_column):
            centre = 0.0 if seed is None else seed[i]
            values[:, i] = [centre + wrap(angle - centre) for angle in values[:, i].tolist()]
        first, last = turns_within(values, self._lower_bound, self._upper_bound)
        counts = np.where(self._bounded_column, last - first + 1.0, 1.0).astype(np.int64)
        first = np.where(self._bounded_column, first, 0.0)
        offsets = self._grid(tuple(counts.max(axis=0, initial=0).tolist()))
        inside = np.all(offsets[None, :, :] < counts[:, None, :], axis=2)   # (c, g)
        origin, combination = np.nonzero(inside)
        rows = values[origin] + TWO_PI * (first[origin] + offsets[combination])
        if seed is not None:
            order = np.argsort(np.sum((rows - seed) ** 2, axis=1), kind='stable')
            rows, origin = rows[order], origin[order]
        return rows, origin

    def _grid(self, widest):
        """
        Return every offset combination (g, m) int below `widest` (m ints), C order.

        Made once per `widest` and kept (a few shapes per robot: most joints give one or two
        equivalents).
        """
        grid = self._grids.get(widest)
        if grid is None:
            grid = np.indices(np.maximum(widest, 0)).reshape(len(widest), -1).T
            grid.flags.writeable = False
            self._grids[widest] = grid
        return grid

    def _in_limits(self, i, angle):
        """Return the angles angle + 2 pi n within joint i's limits, ascending (`turns_within`)."""
        first, last = turns_within(angle, self._lower[i], self._upper[i])
        return tuple(angle + TWO_PI * n for n in np.arange(first, last + 1.0).tolist())

    def _nearest(self, theta, seed):
        """Return the in-limit equivalent of theta nearest the seed (list), or None."""
        nearest = []
        for i, angle in enumerate(theta):
            lower, upper, fixed = self._lower[i], self._upper[i], self._fixed[i]
            if fixed:
                nearest.append(angle)
                continue
            near = seed[i] + wrap(angle - seed[i])
            if lower <= near <= upper:      # continuous joints too: their limits are inf
                nearest.append(near)
                continue
            values = self._in_limits(i, near)
            if not values:
                return None
            nearest.append(min(values, key=lambda value: abs(value - seed[i])))
        return nearest


def turns_within(angles, lower, upper):
    """
    Return (first, last): angles + 2 pi n lie within [lower, upper] for n in [first, last].

    angles, lower, upper: floats or arrays (broadcast) [rad], finite; first and last are
    floats (arrays) of whole numbers, last < first where no turn fits. The ratios' rounding
    is corrected both ways, so an equivalent exactly on a limit is kept. The one in-limit
    rule of the closed form: its equivalents (`ClosedForm._equivalents`) and the nearest
    in-limit angle (`ClosedForm._nearest`); src/analytic_compiled.cpp's `turns_within` is
    this rule, in the same order of operations.
    """
    first = np.ceil((lower - angles) / TWO_PI)
    first -= angles + TWO_PI * (first - 1.0) >= lower     # a ratio rounded above n
    first += angles + TWO_PI * first < lower
    last = np.floor((upper - angles) / TWO_PI)
    last += angles + TWO_PI * (last + 1.0) <= upper
    last -= angles + TWO_PI * last > upper
    return first, last


def closed_form_for(model, locked=None, tolerance=GEOMETRY_TOLERANCE, compiled=True):
    """
    Return the `ClosedForm` of a one-tip RobotModel, or raise NoClosedFormError saying why.

    locked: {joint name: value [rad]} held fixed (one joint of a 7-DOF arm), within its
    limits; the solutions still give it, at that value. tolerance: how far from parallel
    [1] or from meeting [m] axes may be and count as parallel or meeting. compiled: whether
    the three_parallel family runs its compiled hot path (src/analytic_compiled.cpp, the
    default); False runs the Python reference (same candidates, see the parity test).
    """
    return ClosedForm(model, locked, tolerance, compiled)


def _product(a, b):
    """Return the rigid product a b of 3x4 (or 4x4) row lists, as 3 rows of 4 floats."""
    b0, b1, b2 = b[0], b[1], b[2]
    rows = []
    for row in a[:3]:
        x, y, z, w = row[0], row[1], row[2], row[3]
        rows.append((x * b0[0] + y * b1[0] + z * b2[0], x * b0[1] + y * b1[1] + z * b2[1],
                     x * b0[2] + y * b1[2] + z * b2[2], x * b0[3] + y * b1[3] + z * b2[3] + w))
    return rows


def _rigid_inverse(pose):
    """Return the inverse of a rigid pose (3 or 4 rows of 4 floats), as 3 rows of 4."""
    (a, b, c, x), (d, e, f, y), (g, h, i, z) = pose[0], pose[1], pose[2]
    return ((a, d, g, -(a * x + d * y + g * z)), (b, e, h, -(b * x + e * y + h * z)),
            (c, f, i, -(c * x + f * y + i * z)))


def _pose_errors(pose, target):
    """
    Return (position error [m], orientation error [rad]) of two rigid poses (rows).

    The angle of R R_t^T as atan2(|skew part|, (trace - 1) / 2): exact near zero, where
    acos of the trace alone loses half the digits.
    """
    (a, b, c, x), (d, e, f, y), (g, h, i, z) = pose[0], pose[1], pose[2]
    (ta, tb, tc, tx), (td, te, tf, ty), (tg, th, ti, tz) = target[0], target[1], target[2]
    position = math.sqrt((x - tx) ** 2 + (y - ty) ** 2 + (z - tz) ** 2)
    # D = R R_t^T: D[i][j] = row i of R . row j of R_t
    d01 = a * td + b * te + c * tf
    d10 = d * ta + e * tb + f * tc
    d02 = a * tg + b * th + c * ti
    d20 = g * ta + h * tb + i * tc
    d12 = d * tg + e * th + f * ti
    d21 = g * td + h * te + i * tf
    trace = (a * ta + b * tb + c * tc) + (d * td + e * te + f * tf) + (g * tg + h * th + i * ti)
    sine = 0.5 * math.sqrt((d21 - d12) ** 2 + (d02 - d20) ** 2 + (d10 - d01) ** 2)
    return position, math.atan2(sine, 0.5 * (trace - 1.0))


def _distance(theta, seed):
    """Return |theta - seed| (Euclidean, [rad]) of two sequences."""
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(theta, seed)))
