"""
The second-order term of the Hessian of E, analytic, through the Jacobian and the log map.

For E = 1/2 sum_i w_i raw_i(theta)^2 (the weighted pose errors of the targets),
    grad^2 E = J_e^T W J_e + S,   S = sum_i u_i grad^2 raw_i,   u = W raw   (m, m)
Per target, with the tip's geometric Jacobian [J_v; J_w] and its derivative
dJ[:, j, l] = d(column j)/d theta_l (`KinematicsBackend.tip_jacobian_derivatives`):
- position rows, raw_p = p - p_t, grad raw_p = J_v:  S_p[j, l] = sum_a u_a dJ_v[a, j, l];
- rotation rows, raw_r = r = log3(R R_t^T), grad raw_r = L(r) J_w with L = Jl^-1(r) the
  inverse left Jacobian of SO(3) (= pinocchio.Jlog3(R R_t^T)^T):
      S_r[j, l] = sum_{a,b,c} u_a dL[a, b, c] J_w[b, j] (L J_w)[c, l]
                + sum_b (L^T u)_b dJ_w[b, j, l],
  dL[a, b, c] = d L[a, b] / d r_c, from the closed form
      L(r) = I - 1/2 [r]x + c(t) [r]x^2,   t = |r|,   c(t) = 1/t^2 - cot(t/2) / (2 t),
      dL/dr_c = -1/2 [e_c]x + (c'(t)/t) r_c [r]x^2 + c(t) ([e_c]x [r]x + [r]x [e_c]x),
      c'(t)/t = -2/t^4 + cot(t/2) / (2 t^3) + 1 / (4 t^2 sin^2(t/2)),
  with Taylor series below t = 0.1 (c = 1/12 + t^2/720 + t^4/30240 + t^6/1209600,
  c'/t = 1/360 + t^2/7560 + t^4/201600). S is symmetric; it is symmetrised for round-off.
"""

import math

import numpy as np
import pinocchio as pin

_AXES = np.eye(3)


def skew(vector):
    """Return the (3, 3) cross-product matrix [v]x of a (3,) vector."""
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _c_and_derivative(angle):
    """Return (c(t), c'(t)/t) of the inverse left Jacobian at angle t in [0, pi]."""
    if angle < 0.1:
        t2 = angle * angle
        return (1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2 ** 3 / 1209600.0,
                1.0 / 360.0 + t2 / 7560.0 + t2 * t2 / 201600.0)
    half = 0.5 * angle
    cot = math.cos(half) / math.sin(half)
    c = 1.0 / angle ** 2 - cot / (2.0 * angle)
    dc = (-2.0 / angle ** 4 + cot / (2.0 * angle ** 3)
          + 1.0 / (4.0 * angle ** 2 * math.sin(half) ** 2))
    return c, dc


def left_jacobian_inverse(rotation_vector):
    """Return L(r) (3, 3), the inverse left Jacobian of SO(3) at r (3,) [rad]."""
    c, _ = _c_and_derivative(float(np.linalg.norm(rotation_vector)))
    cross = skew(rotation_vector)
    return np.eye(3) - 0.5 * cross + c * cross @ cross


def left_jacobian_inverse_derivative(rotation_vector):
    """Return dL (3, 3, 3), dL[a, b, c] = d L[a, b] / d r_c, at r (3,) [rad]."""
    c, dc = _c_and_derivative(float(np.linalg.norm(rotation_vector)))
    cross = skew(rotation_vector)
    cross2 = cross @ cross
    derivative = np.empty((3, 3, 3))
    for axis in range(3):
        unit = skew(_AXES[axis])
        derivative[:, :, axis] = (-0.5 * unit + dc * rotation_vector[axis] * cross2
                                  + c * (unit @ cross + cross @ unit))
    return derivative


def energy_hessian_term(problem, theta, u):
    """
    Return S (m, m) = sum_i u_i grad^2 raw_i at theta (m,); u (6k,) = W raw of the targets.

    problem: the `Problem` (backend, targets, tip indices); computed with the backend's
    tip_kinematics and tip_jacobian_derivatives (both in base axes).
    """
    backend = problem.backend
    poses, jacobians = backend.tip_kinematics(theta)
    derivatives = backend.tip_jacobian_derivatives(theta)
    term = np.zeros((problem.m, problem.m))
    for t, tip in enumerate(problem.tip_index):
        weighted = u[6 * t:6 * t + 6]
        term += np.tensordot(weighted[:3], derivatives[tip, :3], axes=1)
        if not problem.has_rotation[t]:
            continue
        rotation_error = poses[tip, :3, :3] @ problem.rotations_t[t]
        rotation_vector = pin.log3(rotation_error)
        inverse_left = pin.Jlog3(rotation_error).T
        angular = jacobians[tip, 3:]
        contracted = np.tensordot(weighted[3:], left_jacobian_inverse_derivative(
            rotation_vector), axes=1)
        term += angular.T @ contracted @ (inverse_left @ angular)
        term += np.tensordot(inverse_left.T @ weighted[3:], derivatives[tip, 3:], axes=1)
    return 0.5 * (term + term.T)
