"""
IK solvers (ROS-free): five methods over one shared loop, on weighted pose targets.

Use::

    from ik_service.solvers import IKTarget, Solver, SolverOptions
    solver = Solver(PinocchioBackend(model), SolverOptions(method='levenberg_marquardt'))
    result = solver.solve(IKTarget('tool0', target_in_base), seed=theta0)

Every method minimises E = 1/2 e^T W e (+ 1/2 r |theta - rest|^2 while a rest pull is on)
with e the stacked pose errors of the targets (`ik_service.solvers.problem`), g = J^T e,
and accepts only steps that decrease E. What `damping` (the one knob) means per method:

====================  ==================================================================
method                damping
====================  ==================================================================
jacobian_transpose    mu of the step alpha = |g|^2 / (|J g|^2 + mu |g|^2) along -g
                      (then Armijo backtracking); bounds alpha by 1 / mu
gauss_newton          not used: the undamped pseudo-inverse step -J^+ e (SVD, cut-off
                      at machine precision, rank-robust)
damped_least_squares  fixed lambda of d = -(J^T J + lambda^2 I)^-1 J^T e
levenberg_marquardt   initial lambda of (J^T J + lambda I) d = -g, adapted every step
                      (Nielsen); the DEFAULT method
newton                initial shift r of (H + r I) d = -g, H the full Hessian, raised
                      until the step descends
====================  ==================================================================

lambda, mu and r are in the units of J^T J (m^2/rad^2 for a revolute arm with unit weights),
except damped_least_squares' lambda, whose square enters the matrix.

levenberg_marquardt runs its attempts in a compiled loop (src/lm_native.cpp, built by
setup.py against the pin wheel) when it can, and in pure Python with
`SolverOptions(native=False)` or a rest-posture pull; see
`ik_service.solvers.levenberg_marquardt`. Either way the result is verified in Python.
"""

from ik_service.solvers.options import SolverOptions
from ik_service.solvers.registry import DEFAULT_METHOD, method_class, METHOD_NAMES
from ik_service.solvers.result import IKResult, REASONS
from ik_service.solvers.solver import solve, Solver
from ik_service.solvers.targets import IKTarget

__all__ = [
    'DEFAULT_METHOD',
    'IKResult',
    'IKTarget',
    'METHOD_NAMES',
    'REASONS',
    'Solver',
    'SolverOptions',
    'method_class',
    'solve',
]
