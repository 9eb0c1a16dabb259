"""
The kinematic families with a closed form, each a chain of subproblems, and the classifier.

A family solver works on a 6R `Chain` (joints 1..6 below are its indices 0..5) and the
product of its exponentials E = tip_in_base home^-1 (rotation rows (3 x (3,)), translation
(3,)): `solve(rows, t, hint)` returns every candidate as (theta (6,) in chain order,
(shoulder, elbow, wrist) signs, singular). Candidates are not verified here: the caller
checks each by FK. Where the pose leaves an angle free (a singular pose: wrist axes
aligned, wrist centre on the first axis), that angle takes hint's value and the
candidate is marked singular.

Families (with the tolerances of `classify`):
- three_parallel: axes 2, 3, 4 parallel, axes 5 and 6 meet (UR3/5/10, Unitree Z1).
  The height along the parallel axes of the point where axes 5 and 6 meet fixes joint 1
  (subproblem 4), the same height of axis 6 fixes joint 5 (subproblem 4), then joint 6
  (subproblem 1), the sum 2 + 3 + 4, and a planar two-link arm for 2 and 3 (subproblems 3
  and 1).
- spherical_wrist: axes 4, 5, 6 meet in a point (the wrist centre) and either axes 1 and 2
  meet (joint 3 by subproblem 3, joints 1 and 2 by subproblem 2) or axes 2 and 3 are
  parallel (joint 1 by subproblem 4, joint 3 by subproblem 3, joint 2 by subproblem 1);
  the wrist then by subproblems 2 and 1.
- spherical_shoulder, three_parallel_reversed: the two above for the inverted chain
  (base_in_tip), e.g. axes 1, 2, 3 meeting in a point.
"""

import dataclasses
import math

from ik_service.analytic.chain import meeting_point, parallel, unit_normal
from ik_service.analytic.subproblems import (
    cosine_roots,
    cross,
    dot,
    norm,
    rotate,
    rotation_about_two_axes,
    rotation_onto,
    rotation_to_distance,
    rotation_to_height,
    sub,
)
from ik_service.core.errors import NoClosedFormError
import numpy as np

# How far axes may be from parallel [1] or from meeting [m] and still count as such.
GEOMETRY_TOLERANCE = 1e-8


def _vector(array):
    """Return a numpy (3,) as a tuple of Python floats."""
    return tuple(float(value) for value in array)


def _apply(rows, v):
    """Return R v for R given by its rows."""
    return (dot(rows[0], v), dot(rows[1], v), dot(rows[2], v))


def _roots(found, free):
    """Return the (angle, sign) roots of a subproblem, or the free angle when it had None."""
    if found is None:
        return ((free, 0),), True
    return found, False


# The constants of ThreeParallel that its compiled spec carries, by attribute name.
THREE_PARALLEL_CONSTANTS = (
    'w0', 'w4', 'w5', 'u', 'v', 'q', 'p0', 'sign2', 'sign3', 'omega_along0', 'omega_normal0',
    'w0_x_omega', 'height', 'p0_u', 'p0_v', 'cos4', 'sin4', 'const4', 'omega_along4',
    'omega_normal4', 'w4_x_omega', 'p1_2d', 'upper', 'lower', 'wrist_2d', 'elbow_cos',
    'elbow_sin', 'elbow_const')


def _rows(pose):
    """Return the first 3 rows of a (4, 4) pose as 12 floats, row by row."""
    return tuple(float(x) for x in np.asarray(pose)[:3].ravel())


@dataclasses.dataclass(frozen=True)
class ThreeParallelSpec:
    """
    What the compiled three_parallel closed form reads, by field name (src/analytic_compiled.cpp).

    The `ThreeParallel` constants of THREE_PARALLEL_CONSTANTS (3-tuples, 2-tuples of the
    planar arm, floats), then home_inverse and home (12 floats: 3 rows of 4 of the chain's
    home^-1 and home), axes and points (18 floats: the 6 screws' unit axes and points, in
    chain order, base frame [m]) and low, high (6 floats: the joint limits [rad], +-inf for
    continuous joints).
    """

    w0: tuple
    w4: tuple
    w5: tuple
    u: tuple
    v: tuple
    q: tuple
    p0: tuple
    sign2: float
    sign3: float
    omega_along0: float
    omega_normal0: tuple
    w0_x_omega: tuple
    height: float
    p0_u: float
    p0_v: float
    cos4: float
    sin4: float
    const4: float
    omega_along4: float
    omega_normal4: tuple
    w4_x_omega: tuple
    p1_2d: tuple
    upper: tuple
    lower: tuple
    wrist_2d: tuple
    elbow_cos: float
    elbow_sin: float
    elbow_const: float
    home_inverse: tuple
    home: tuple
    axes: tuple
    points: tuple
    low: tuple
    high: tuple


class ThreeParallel:
    """
    Axes 2, 3, 4 parallel and axes 5, 6 meeting: up to 8 solutions.

    The hot path of UR-like arms, so the subproblems are taken with their constant parts
    precomputed: subproblem 4 as a cos(theta) + b sin(theta) = c (`cosine_roots`), and the
    joints about the parallel axes as a planar arm in the plane normal to them (basis u, v;
    v = omega x u), where subproblems 1 and 3 are atan2 and one cosine law.
    """

    family = 'three_parallel'

    def __init__(self, chain, wrist_point):
        """Precompute the chain's constants and the point q where axes 5 and 6 meet."""
        w = [_vector(a) for a in chain.axes]
        p = [_vector(point) for point in chain.points]
        q = _vector(wrist_point)
        omega = w[1]
        self.w0, self.w4, self.w5, self.q = w[0], w[4], w[5], q
        self.sign2 = 1.0 if dot(omega, w[2]) > 0 else -1.0
        self.sign3 = 1.0 if dot(omega, w[3]) > 0 else -1.0
        self.u = _vector(unit_normal(chain.axes[1]))
        self.v = cross(omega, self.u)
        # joint 1: (R0 omega) . (y - p0) = omega . (q - p0)   (subproblem 4)
        k = dot(w[0], omega)
        self.omega_along0, self.omega_normal0 = k, _minus(omega, k, w[0])
        self.w0_x_omega = cross(w[0], omega)
        self.height = dot(omega, sub(q, p[0]))
        self.p0 = p[0]
        self.p0_u, self.p0_v = dot(p[0], self.u), dot(p[0], self.v)
        # joint 5: omega . R4 w5 = (R0 omega) . R_e w5   (subproblem 4, all constant)
        k = dot(w[4], w[5])
        self.cos4 = dot(omega, _minus(w[5], k, w[4]))
        self.sin4 = dot(omega, cross(w[4], w[5]))
        self.const4 = k * dot(omega, w[4])
        k = dot(w[4], omega)
        self.omega_along4, self.omega_normal4 = k, _minus(omega, k, w[4])
        self.w4_x_omega = cross(w[4], omega)
        # the planar arm: e = rot(phi) A + L must reach T (2D, in the u, v basis)
        plane = [(dot(point, self.u), dot(point, self.v)) for point in p]
        self.p1_2d = plane[1]
        self.upper = (plane[3][0] - plane[2][0], plane[3][1] - plane[2][1])
        self.lower = (plane[2][0] - plane[1][0], plane[2][1] - plane[1][1])
        wrist = sub(q, p[3])
        self.wrist_2d = (dot(wrist, self.u), dot(wrist, self.v))
        a, b = self.upper, self.lower
        self.elbow_cos = b[0] * a[0] + b[1] * a[1]
        self.elbow_sin = b[1] * a[0] - b[0] * a[1]
        self.elbow_const = 0.5 * (a[0] * a[0] + a[1] * a[1] + b[0] * b[0] + b[1] * b[1])

    def compiled_spec(self, chain, lower, upper):
        """
        Return the `ThreeParallelSpec` src/analytic_compiled.cpp's `three_parallel` reads.

        This family's constants, home^-1 and home of `chain`, the chain it was built on (the
        compiled FK checks on it), its screws, and the joint limits lower, upper (6,) [rad]
        (+-inf for continuous joints).
        """
        fields = {name: getattr(self, name) for name in THREE_PARALLEL_CONSTANTS}
        fields = {name: tuple(float(x) for x in value) if isinstance(value, tuple)
                  else float(value) for name, value in fields.items()}
        return ThreeParallelSpec(
            **fields, home_inverse=_rows(np.linalg.inv(chain.home)), home=_rows(chain.home),
            axes=tuple(float(x) for axis in chain.axes for x in axis),
            points=tuple(float(x) for point in chain.points for x in point),
            low=tuple(float(x) for x in lower), high=tuple(float(x) for x in upper))

    @staticmethod
    def matches(chain, tolerance):
        """Return the point where axes 5, 6 meet if the chain is of this family, else None."""
        a = chain.axes
        if not (parallel(a[1], a[2], tolerance) and parallel(a[1], a[3], tolerance)):
            return None
        if parallel(a[0], a[1], tolerance) or parallel(a[4], a[1], tolerance):
            return None
        return meeting_point(a[4:6], chain.points[4:6], tolerance)

    def solve(self, rows, t, hint):
        """Return the candidates (theta (6,), (shoulder, elbow, wrist), singular)."""
        w0, w4, w5, u, v = self.w0, self.w4, self.w5, self.u, self.v
        y = _apply(rows, self.q)
        arm = (y[0] + t[0] - self.p0[0], y[1] + t[1] - self.p0[1], y[2] + t[2] - self.p0[2])
        along = self.omega_along0 * dot(arm, w0)
        roots0 = cosine_roots(dot(arm, self.omega_normal0), dot(arm, self.w0_x_omega),
                              self.height - along)
        roots0, free0 = _roots(roots0, hint[0])
        candidates = []
        for theta0, shoulder in roots0:
            c0, s0 = math.cos(theta0), math.sin(theta0)
            a = _turned(self.omega_along0, w0, c0, self.omega_normal0, s0, self.w0_x_omega)
            g = (rows[0][0] * a[0] + rows[1][0] * a[1] + rows[2][0] * a[2],
                 rows[0][1] * a[0] + rows[1][1] * a[1] + rows[2][1] * a[2],
                 rows[0][2] * a[0] + rows[1][2] * a[1] + rows[2][2] * a[2])
            turned_u, turned_v = rotate(w0, theta0, u), rotate(w0, theta0, v)
            z_u = dot(arm, turned_u) + self.p0_u - self.p1_2d[0]
            z_v = dot(arm, turned_v) + self.p0_v - self.p1_2d[1]
            g5 = dot(g, w5)
            roots4, free4 = _roots(cosine_roots(self.cos4, self.sin4, g5 - self.const4),
                                   hint[4])
            for theta4, wrist in roots4:
                c4, s4 = math.cos(theta4), math.sin(theta4)
                h = _turned(self.omega_along4, w4, c4, self.omega_normal4, -s4,
                            self.w4_x_omega)
                gh = dot(g, h)
                free5 = 1.0 - g5 * g5 < 1e-24
                theta5 = hint[5] if free5 else math.atan2(dot(w5, cross(g, h)),
                                                          gh - g5 * dot(w5, h))
                e = _apply(rows, rotate(w5, -theta5, rotate(w4, -theta4, u)))
                total = math.atan2(dot(e, turned_v), dot(e, turned_u))
                ct, st = math.cos(total), math.sin(total)
                wx, wy = self.wrist_2d
                tx, ty = z_u - (ct * wx - st * wy), z_v - (st * wx + ct * wy)
                roots2 = cosine_roots(self.elbow_cos, self.elbow_sin,
                                      0.5 * (tx * tx + ty * ty) - self.elbow_const)
                roots2, free2 = _roots(roots2, self.sign2 * hint[2])
                for phi, elbow in roots2:
                    c2, s2 = math.cos(phi), math.sin(phi)
                    ax, ay = self.upper
                    ex = c2 * ax - s2 * ay + self.lower[0]
                    ey = s2 * ax + c2 * ay + self.lower[1]
                    free1 = ex * ex + ey * ey < 1e-24
                    theta1 = hint[1] if free1 else math.atan2(ty, tx) - math.atan2(ey, ex)
                    theta3 = self.sign3 * (total - theta1 - phi)
                    candidates.append((
                        (theta0, theta1, self.sign2 * phi, theta3, theta4, theta5),
                        (shoulder, elbow, wrist),
                        free0 or free4 or free5 or free2 or free1))
        return candidates


def _minus(a, k, b):
    """Return a - k b."""
    return (a[0] - k * b[0], a[1] - k * b[1], a[2] - k * b[2])


def _turned(along, axis, c, normal, s, side):
    """Return along axis + c normal + s side: Rodrigues' formula with its parts precomputed."""
    return (along * axis[0] + c * normal[0] + s * side[0],
            along * axis[1] + c * normal[1] + s * side[1],
            along * axis[2] + c * normal[2] + s * side[2])


class SphericalWrist:
    """Axes 4, 5, 6 meeting in a point, and axes 1, 2 meeting or 2, 3 parallel: up to 8."""

    family = 'spherical_wrist'

    def __init__(self, chain, centre, shoulder_point):
        """Precompute the wrist centre and the shoulder point (None: axes 2, 3 parallel)."""
        self.w = [_vector(a) for a in chain.axes]
        self.p = [_vector(p) for p in chain.points]
        self.c = _vector(centre)
        self.normal = _vector(unit_normal(chain.axes[5]))
        self.forearm = sub(self.c, self.p[2])
        self.s = None if shoulder_point is None else _vector(shoulder_point)
        if self.s is None:
            self.height = dot(self.w[1], sub(self.c, self.p[0]))
            self.shoulder_to_elbow = sub(self.p[1], self.p[2])
        else:
            self.shoulder_to_elbow = sub(self.s, self.p[2])

    @staticmethod
    def matches(chain, tolerance):
        """Return (wrist centre, shoulder point or None) if of this family, else None."""
        a, points = chain.axes, chain.points
        centre = meeting_point(a[3:6], points[3:6], tolerance)
        if centre is None:
            return None
        shoulder = meeting_point(a[0:2], points[0:2], tolerance)
        if shoulder is not None:
            return centre, shoulder
        if parallel(a[1], a[2], tolerance) and not parallel(a[0], a[1], tolerance):
            return centre, None
        return None

    def _arm(self, y, hint):
        """Return the (theta0, theta1, theta2, shoulder, elbow, singular) placing the centre."""
        w, p = self.w, self.p
        arms = []
        if self.s is not None:
            reach = sub(y, self.s)
            roots2, free2 = _roots(rotation_to_distance(
                w[2], self.forearm, self.shoulder_to_elbow, norm(reach)), hint[2])
            for theta2, elbow in roots2:
                e = sub(rotate(w[2], theta2, self.forearm), self.shoulder_to_elbow)
                for theta0, theta1, shoulder in rotation_about_two_axes(
                        w[0], w[1], e, reach, free=hint[0]):
                    arms.append((theta0, theta1, theta2, shoulder, elbow, free2))
            return arms
        v = sub(y, p[0])
        roots0, free0 = _roots(rotation_to_height(w[0], v, w[1], self.height), hint[0])
        for theta0, shoulder in roots0:
            z = rotate(w[0], -theta0, v)
            reach = (z[0] + p[0][0] - p[1][0], z[1] + p[0][1] - p[1][1],
                     z[2] + p[0][2] - p[1][2])
            roots2, free2 = _roots(rotation_to_distance(
                w[2], self.forearm, self.shoulder_to_elbow, norm(reach)), hint[2])
            for theta2, elbow in roots2:
                e = sub(rotate(w[2], theta2, self.forearm), self.shoulder_to_elbow)
                theta1 = rotation_onto(w[1], e, reach)
                free1 = theta1 is None
                arms.append((theta0, hint[1] if free1 else theta1, theta2, shoulder, elbow,
                             free0 or free2 or free1))
        return arms

    def solve(self, rows, t, hint):
        """Return the candidates (theta (6,), (shoulder, elbow, wrist), singular)."""
        w = self.w
        y = _apply(rows, self.c)
        y = (y[0] + t[0], y[1] + t[1], y[2] + t[2])
        axis_out = _apply(rows, w[5])
        normal_out = _apply(rows, self.normal)
        candidates = []
        for theta0, theta1, theta2, shoulder, elbow, singular in self._arm(y, hint):
            u = rotate(w[2], -theta2, rotate(w[1], -theta1, rotate(w[0], -theta0, axis_out)))
            x = rotate(w[2], -theta2, rotate(w[1], -theta1, rotate(w[0], -theta0, normal_out)))
            for theta3, theta4, wrist in rotation_about_two_axes(w[3], w[4], w[5], u,
                                                                 free=hint[3]):
                theta5 = rotation_onto(w[5], self.normal,
                                       rotate(w[4], -theta4, rotate(w[3], -theta3, x)))
                free5 = theta5 is None
                candidates.append((
                    (theta0, theta1, theta2, theta3, theta4, hint[5] if free5 else theta5),
                    (shoulder, elbow, wrist), singular or free5 or wrist == 0))
        return candidates


def classify(chain, tolerance=GEOMETRY_TOLERANCE):
    """
    Return (family solver, inverted) for a 6R chain, or raise NoClosedFormError.

    inverted: the solver solves the inverted chain (base_in_tip). The error names what
    each family needs.
    """
    if chain.n != 6:
        raise NoClosedFormError(f'the closed forms solve 6 revolute joints; the chain has '
                                f'{chain.n}: {list(chain.names)}')
    for inverted, candidate in ((False, chain), (True, chain.inverted())):
        found = ThreeParallel.matches(candidate, tolerance)
        if found is not None:
            return ThreeParallel(candidate, found), inverted
        found = SphericalWrist.matches(candidate, tolerance)
        if found is not None:
            return SphericalWrist(candidate, *found), inverted
    raise NoClosedFormError(
        f'no closed form for the chain {list(chain.names)}: it has neither axes 2-4 '
        'parallel with axes 5, 6 meeting (three_parallel), nor axes 4-6 meeting in a point '
        'with axes 1, 2 meeting or 2, 3 parallel (spherical_wrist), nor either of these '
        f'from the tip (tolerance {tolerance:g})')


FAMILY_NAMES = {
    (ThreeParallel, False): 'three_parallel',
    (ThreeParallel, True): 'three_parallel_reversed',
    (SphericalWrist, False): 'spherical_wrist',
    (SphericalWrist, True): 'spherical_shoulder',
}
