"""
The canonical geometric subproblems of closed-form IK, on plain Python floats.

Vectors are 3-tuples of floats; axes `k` are unit vectors; angles are in [rad] and follow
the right-hand rule about their axis. `rotate(k, theta, p)` is Rodrigues' formula:
    rot(k, theta) p = (k.p) k + cos(theta) (p - (k.p) k) + sin(theta) (k x p).
Each subproblem returns every solution it has, as a tuple of (angle, sign) pairs: the two
roots of a quadratic carry signs +1 and -1 (the sign of the square root taken), a double
root (the two branches meet, e.g. an arm stretched out) carries sign 0. A subproblem with
no real solution returns (); `ROOT_TOLERANCE` is how far outside the real range a cosine
may be and still count as the double root (rounding, not geometry).
Plain floats, not numpy: at this size numpy's call overhead costs more than the arithmetic.
"""

import math

ROOT_TOLERANCE = 1e-9

# Below this norm a vector is taken as zero (a point on the axis, parallel axes) [m or 1].
DEGENERATE = 1e-12


def dot(a, b):
    """Return a . b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    """Return a x b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def sub(a, b):
    """Return a - b."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def norm(a):
    """Return |a|."""
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def rotate(k, theta, p):
    """Return rot(k, theta) p for a unit axis k (3,), by Rodrigues' formula."""
    c, s = math.cos(theta), math.sin(theta)
    along = (k[0] * p[0] + k[1] * p[1] + k[2] * p[2]) * (1.0 - c)
    return (c * p[0] + s * (k[1] * p[2] - k[2] * p[1]) + along * k[0],
            c * p[1] + s * (k[2] * p[0] - k[0] * p[2]) + along * k[1],
            c * p[2] + s * (k[0] * p[1] - k[1] * p[0]) + along * k[2])


def rotation_onto(k, p, q):
    """
    Subproblem 1: the angle theta with rot(k, theta) p = q, or None if any angle does.

    p and q are taken by their components normal to k (the least-squares angle when
    |p| != |q| or k.p != k.q). None when either component is zero (p or q on the axis).
    """
    kp, kq = dot(k, p), dot(k, q)
    p_normal = (p[0] - kp * k[0], p[1] - kp * k[1], p[2] - kp * k[2])
    q_normal = (q[0] - kq * k[0], q[1] - kq * k[1], q[2] - kq * k[2])
    if norm(p_normal) < DEGENERATE or norm(q_normal) < DEGENERATE:
        return None
    return math.atan2(dot(k, cross(p_normal, q_normal)), dot(p_normal, q_normal))


def cosine_roots(a, b, c):
    """
    Return the (angle, sign) roots of a cos(theta) + b sin(theta) = c.

    None when a = b = 0 (every angle solves c = 0, or none does: the caller decides).
    """
    r = math.hypot(a, b)
    if r < DEGENERATE:
        return None
    x = c / r
    phi = math.atan2(b, a)
    if x > 1.0 or x < -1.0:
        if abs(x) > 1.0 + ROOT_TOLERANCE:
            return ()
        return ((phi if x > 0 else phi + math.pi, 0),)
    delta = math.acos(x)
    if delta == 0.0 or delta == math.pi:
        return ((phi + delta, 0),)
    return ((phi + delta, 1), (phi - delta, -1))


def rotation_to_height(k, h, p, d):
    """
    Subproblem 4: the angles theta with h . rot(k, theta) p = d, as (angle, sign) pairs.

    h (3,) is any direction (not necessarily unit). Up to two roots; None when the height
    does not depend on theta (h . (k x p) = 0 and h . p = (h.k)(k.p)).
    """
    kp = dot(k, p)
    along = dot(h, k) * kp
    return cosine_roots(dot(h, p) - along, dot(h, cross(k, p)), d - along)


def rotation_to_distance(k, p, q, d):
    """
    Subproblem 3: the angles theta with |rot(k, theta) p - q| = d (d >= 0), as (angle, sign).

    |rot p - q|^2 = |p|^2 + |q|^2 - 2 q . rot p, so this is subproblem 4 with h = q.
    None when the distance does not depend on theta (p or q on the axis).
    """
    return rotation_to_height(k, q, p, 0.5 * (dot(p, p) + dot(q, q) - d * d))


def rotation_about_two_axes(k1, k2, p, q, free=0.0):
    """
    Subproblem 2: the (theta1, theta2, sign) with rot(k1, theta1) rot(k2, theta2) p = q.

    k1, k2 unit and not parallel; |p| = |q| for an exact solution. The intermediate point
    c = rot(k2, theta2) p = rot(k1, -theta1) q lies on both cones: k1.c = k1.q, k2.c = k2.p,
    |c| = |p|; written c = a k1 + b k2 + g (k1 x k2), g = +-sqrt(...) gives the two
    solutions (sign +1, -1; 0 when they meet). When q lies on k1, theta1 is arbitrary: it
    takes `free` [rad]; when p lies on k2, theta2 takes `free`.
    """
    k12 = dot(k1, k2)
    n = cross(k1, k2)
    n2 = 1.0 - k12 * k12
    a1, a2 = dot(k1, q), dot(k2, p)
    a = (a1 - k12 * a2) / n2
    b = (a2 - k12 * a1) / n2
    g2 = (dot(p, p) - a * a - b * b - 2.0 * a * b * k12) / n2
    scale = max(dot(p, p), DEGENERATE)
    if g2 < 0.0:
        if g2 < -ROOT_TOLERANCE * scale:
            return ()
        g2 = 0.0
    g = math.sqrt(g2)
    roots = ((g, 1), (-g, -1)) if g2 > ROOT_TOLERANCE * scale else ((0.0, 0),)
    solutions = []
    for gamma, sign in roots:
        c = (a * k1[0] + b * k2[0] + gamma * n[0], a * k1[1] + b * k2[1] + gamma * n[1],
             a * k1[2] + b * k2[2] + gamma * n[2])
        theta1 = rotation_onto(k1, c, q)
        theta2 = rotation_onto(k2, p, c)
        if theta1 is None and theta2 is None:
            theta1, theta2 = free, free
        elif theta1 is None:
            theta1 = free
            theta2 = rotation_onto(k2, p, rotate(k1, -free, q))
        elif theta2 is None:
            theta2 = free
        solutions.append((theta1, theta2, sign))
    return tuple(solutions)


def wrap(theta):
    """Return theta wrapped into (-pi, pi]."""
    theta = math.fmod(theta, 2.0 * math.pi)
    if theta > math.pi:
        return theta - 2.0 * math.pi
    if theta <= -math.pi:
        return theta + 2.0 * math.pi
    return theta
