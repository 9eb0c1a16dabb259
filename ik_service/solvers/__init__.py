"""
IK solvers (ROS-free): five methods, one search, on weighted pose targets.

Use::

    from ik_service.solvers import IKTarget, Solver, SolverOptions
    solver = Solver(PinocchioBackend(model), SolverOptions(method='levenberg_marquardt'))
    result = solver.solve(IKTarget('tool0', target_in_base), seed=theta0)
    batch = solve_batch(solver, poses, seeds, options)           # poses (N, 4, 4)
    path = solve_path(solver, waypoints, seed, options, max_step=0.01)
    free = solver.solve(target, seed, collisions=checker)  # ik_service.collision

Where each part of a solve lives, in one place each:

==========================  ==============================================================
solver.py                   `Solver`: validates a call, caches and runs its search
search.py                   `Search`, the reference search: attempts, restarts
                            (`RestartSequence`), the energy with its rest pull, the
                            convergence test (`Criterion`), unwrapping, solution choice
step.py and the methods     `Step`: what one iteration proposes and accepts, per method
problem.py                  `Problem`: the stacked weighted residual and its Jacobian
result.py                   `verify` (success, by the backend's verification FK) and
                            `IKResult`
compiled.py                 `CompiledSearch`: the same search with every method's step
                            in C++ (src/compiled_search.cpp), from a `CompiledSearchSpec`
options.py                  `OPTIONS`, the one table of options, and `SolverOptions`
batch.py, path.py           `solve_batch` (many targets, over worker threads) and
                            `solve_path` (a Cartesian path into a joint trajectory)
avoiding.py                 `AvoidingSearch`: any search's answers kept collision-free
                            by a `CollisionChecker` (new branches)
kinematics                  the backend (`ik_service.core.pinocchio_backend`), nothing here
==========================  ==============================================================

Every method minimises E = 1/2 e^T W e (+ 1/2 r |theta - rest|^2 while a rest pull is on)
with e the stacked pose errors of the targets (`ik_service.solvers.problem`), g = J^T e,
and accepts only steps that decrease E. What `damping` (the one knob) means per method:

====================  ==================================================================
method                damping
====================  ==================================================================
jacobian_transpose    mu of the first step length alpha = |g|^2 / (|J g|^2 + mu |g|^2)
                      along -g (bounding it by 1 / mu); later lengths are
                      alternating Barzilai-Borwein, with a nonmonotone Armijo
                      backtracking
gauss_newton          not used: the undamped pseudo-inverse step -J^+ e (QR at full
                      rank, else SVD with its cut-off at machine precision)
damped_least_squares  fixed lambda of d = -(J^T J + lambda^2 I)^-1 J^T e
levenberg_marquardt   initial lambda of (J^T J + lambda I) d = -g over 1 + max diag J^T J
                      (dimensionless), adapted every step (Nielsen); the DEFAULT method
newton                initial shift r of (H + r I) d = -g, H the full Hessian, raised
                      until the step descends
====================  ==================================================================

mu and r are in the units of J^T J (m^2/rad^2 for a revolute arm with unit weights),
damped_least_squares' lambda in their square root, and levenberg_marquardt's damping is
relative to its matrix's scale.

Every iterative method runs the compiled search by default, a rest-posture pull included
(`SolverOptions(compiled=False)` runs the reference search, with the same step).
Either way, success is decided by `verify`'s rule on a fresh forward-kinematics pass on
scratch data no iteration uses: in Python (`ik_service.solvers.result.verify`) or, for the
compiled search, in C++ on a Pinocchio Data of its own, which the tests hold to `verify`.
With a collision checker, a success is also collision-free by the checker's exact test on
the real geometry, on data of its own (`ik_service.solvers.avoiding`).
"""

from ik_service.solvers.batch import BatchResult, solve_batch
from ik_service.solvers.options import SolverOptions
from ik_service.solvers.path import PathResult, solve_path
from ik_service.solvers.registry import DEFAULT_METHOD, method_class, METHOD_NAMES
from ik_service.solvers.result import IKResult, REASONS
from ik_service.solvers.solver import solve, Solver
from ik_service.solvers.targets import IKTarget

__all__ = [
    'BatchResult',
    'DEFAULT_METHOD',
    'IKResult',
    'IKTarget',
    'METHOD_NAMES',
    'PathResult',
    'REASONS',
    'Solver',
    'SolverOptions',
    'method_class',
    'solve',
    'solve_batch',
    'solve_path',
]
