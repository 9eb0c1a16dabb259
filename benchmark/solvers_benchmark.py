"""
Benchmark of the IK solvers against TRAC-IK and roboticstoolbox's ik_LM (TRAC-IK's protocol).

Protocol (issue 4): per robot, N configurations uniform within the joint limits; FK gives the
target pose; every solver starts from the mid-range seed (the midpoint of the limits) with a
5 ms timeout. Success: every component of the pose error twist e = [p - p_t; log3(R R_t^T)]
below 1e-5 (weighted axes: position only on the planar 2-link arm) and every joint within its
limits; strict success: the position and rotation error norms below 1e-5. Both are checked
here, on the returned joints, with a fresh Pinocchio FK: no solver's own verdict is trusted.
Time is wall-clock around each call, median and p95 over all queries. Our methods (each on
the compiled search) and the peers take turns, chunk by chunk of 100 targets, in a rotating
order (`measure`), so that the load of a shared machine falls on all of them alike and
their ratios hold within one run; each chunk runs back to back and is checked after it;
the pure-Python levenberg_marquardt runs after them.
Every method runs with the options' defaults but for the protocol's timeout, tolerances
and unbounded restarts (jacobian_transpose's attempts take up to 50 x max_iterations
trials, 5000, by the method's own rule).

Peers, same targets in the same run: pytracik (TRAC-IK, Speed mode, eps 1e-5, 5 ms) and
roboticstoolbox-python's C++ ik_LM (Chan's damping, its default 30 iterations x 100 searches,
tol 1e-11 on E = 1/2 e^T W e so that a success is within 1e-5; it has no timeout). URDF
meshes and safety controllers are stripped for them (see `stripped_urdf`).

Usage: .venv/bin/python benchmark/solvers_benchmark.py [--n 1000] [--robots ...]
Writes benchmark/results/solvers.md, solvers.json and solvers_convergence.png.
Requires requirements-benchmark.txt.
"""

import argparse
import json
import os
import platform
import tempfile
import time
import warnings
import xml.etree.ElementTree as ElementTree

from ik_service.core.model import RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import matrix_to_quaternion, pose_error
from ik_service.core.robots import example_robot, load_example_robot
from ik_service.solvers import IKTarget, METHOD_NAMES, Solver, SolverOptions
from ik_service.solvers.registry import STEP_METHODS
import numpy as np

ROBOTS = ('two_link', 'ur5', 'panda', 'xarm7', 'kinova', 'z1')
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(REPO, 'benchmark', 'results')
TOLERANCE = 1e-5
TIMEOUT = 0.005
# levenberg_marquardt's reference search: the same method in pure Python
PYTHON_LM = 'levenberg_marquardt (python)'


def robot_setup(name):
    """Return (model, urdf_path, base_frame, tip_frame, position_only) of a benchmark robot."""
    if name == 'two_link':
        path = os.path.join(REPO, 'config', 'two_link.urdf')
        return (RobotModel.from_urdf_file(path, 'base_link', 'tool0'), path, 'base_link',
                'tool0', True)
    path, base, tips = example_robot(name)
    return load_example_robot(name), path, base, tips[0], False


def stripped_urdf(path, directory):
    """
    Write a copy of the URDF for the peers; return its path.

    Visual and collision elements go (their loaders resolve package:// mesh paths), and so
    do safety_controller elements: pytracik then reads every limit as 0 (Panda's soft limits
    equal its hard limits, so nothing else changes).
    """
    root = ElementTree.parse(path).getroot()
    for link in root.findall('link'):
        for tag in ('visual', 'collision'):
            for element in link.findall(tag):
                link.remove(element)
    for joint in root.findall('joint'):
        for element in joint.findall('safety_controller'):
            joint.remove(element)
    out = os.path.join(directory, os.path.basename(path))
    ElementTree.ElementTree(root).write(out)
    return out


def check(backend, theta, target, position_only):
    """Return (success, strict_success) of joints theta (m,) for target (4, 4), independently."""
    model = backend.model
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (model.m,) or not np.all(np.isfinite(theta)):
        return False, False
    error = pose_error(backend.tip_poses(theta)[0], target)
    if position_only:
        error = error[:3]
    within = model.within_limits(theta)
    component = bool(np.all(np.abs(error) < TOLERANCE))
    strict = bool(np.linalg.norm(error[:3]) < TOLERANCE
                  and np.linalg.norm(error[3:]) < TOLERANCE)
    return within and component, within and strict


def summarise(times, successes, stricts, iterations):
    """Return the figures of one solver on one robot."""
    times = np.array(times)
    return {
        'success': float(np.mean(successes)),
        'strict_success': float(np.mean(stricts)),
        'median_us': float(np.median(times) * 1e6),
        'p95_us': float(np.percentile(times, 95) * 1e6),
        'mean_iterations': None if iterations is None else float(np.mean(iterations)),
        'n': int(times.size),
    }


def ours(backend, seed, method, position_only, compiled=True):
    """Return solve(target) -> (theta, iterations) of one of our methods (compiled or not)."""
    options = SolverOptions(method=method, timeout=TIMEOUT, max_restarts=10 ** 6,
                            position_tolerance=TOLERANCE, orientation_tolerance=TOLERANCE,
                            orientation_weight=0.0 if position_only else 1.0,
                            compiled=compiled)
    solver = Solver(backend, options)
    frame = backend.model.tip_frames[0]

    def solve(target):
        result = solver.solve(IKTarget(frame, target), seed)
        return result.theta, result.iterations

    return solve


def tracik(urdf, base, tip, model, seed):
    """Return the solve function of TRAC-IK, Speed mode, by pytracik: target -> (theta, None)."""
    import pytracik

    with open(urdf, encoding='utf-8') as stream:
        solver = pytracik.TRAC_IK(base, tip, stream.read(), TIMEOUT, TOLERANCE,
                                  pytracik.SolveType.Speed)
    if pytracik.get_num_joints(solver) != model.m:
        raise RuntimeError('TRAC-IK chain does not match the model')
    failed = np.full(model.m, np.nan)

    def solve(target):
        x, y, z, w = matrix_to_quaternion(target[:3, :3])
        answer = pytracik.ik(solver, seed, target[0, 3], target[1, 3], target[2, 3], x, y, z, w)
        return (answer[1:] if answer[0] >= 0 else failed), None

    return solve


def ik_lm(urdf, base, tip, backend, seed, position_only):
    """Return solve(target) -> (theta, iterations) of roboticstoolbox's C++ ik_LM."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        import roboticstoolbox

        robot = roboticstoolbox.Robot.URDF(urdf)
    ets = robot.ets(start=base, end=tip)
    if ets.n != backend.model.m:
        raise RuntimeError('roboticstoolbox chain does not match the model')
    # its chain may start with the base link's own joint transform: measure that offset
    rng = np.random.default_rng(0)
    zero = np.zeros(backend.model.m)
    offset = ets.eval(zero) @ np.linalg.inv(backend.tip_poses(zero)[0])
    probe = backend.model.random_configuration(rng)
    if np.abs(ets.eval(probe) - offset @ backend.tip_poses(probe)[0]).max() > 1e-9:
        raise RuntimeError('roboticstoolbox FK differs from Pinocchio beyond a base offset')
    mask = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0] if position_only else [1.0] * 6)
    failed = np.full(backend.model.m, np.nan)

    def solve(target):
        answer = ets.ik_LM(offset @ target, q0=seed, ilimit=30, slimit=100, tol=1e-11,
                           mask=mask, joint_limits=True, method='chan')
        return (answer.q if answer.success else failed), answer.iterations

    return solve


def measure(solvers, targets, checker, chunk=100):
    """
    Run every solver {name: solve} on every target, taking turns; return {name: figures}.

    The targets are split in chunks of `chunk`; each solver runs a whole chunk in turn, in
    an order that rotates from chunk to chunk, so that a change of the machine's load
    during the run falls on all of them alike (their ratios stay comparable), while each
    solver still runs back to back on warm caches, as a node serving a stream would: the
    answers of a chunk are checked after it, not between its calls (a check between calls
    evicts the caches each solve then starts from, and the more so the more of the solve
    is Python). Each solver is warmed on the first target first.
    """
    names = list(solvers)
    records = {name: ([], [], [], []) for name in names}
    for name in names:
        solvers[name](targets[0])
    clock = time.perf_counter
    for index, first in enumerate(range(0, len(targets), chunk)):
        for offset in range(len(names)):
            name = names[(index + offset) % len(names)]
            solve = solvers[name]
            times, successes, stricts, counts = records[name]
            answers = []
            for target in targets[first:first + chunk]:
                start = clock()
                answers.append(solve(target))
                times.append(clock() - start)
            for target, (theta, iterations) in zip(targets[first:first + chunk], answers):
                success, strict = checker(theta, target)
                successes.append(success)
                stricts.append(strict)
                counts.append(iterations)
    return {name: summarise(times, successes, stricts,
                            None if counts[0] is None else counts)
            for name, (times, successes, stricts, counts) in records.items()}


def convergence_traces(robot='panda', seed=3):
    """Return {method: [|e| per iteration]} on one typical target, for each iterative method."""
    model = load_example_robot(robot)
    backend = PinocchioBackend(model)
    target = backend.tip_poses(model.random_configuration(np.random.default_rng(seed)))[0]
    traces = {}
    for method in STEP_METHODS:  # the closed form has no iterations
        solver = Solver(backend, SolverOptions(method=method, max_restarts=0, compiled=False,
                                               max_iterations=300, timeout=10.0))
        target_of = IKTarget(model.tip_frames[0], target)
        search = solver.search_for(target_of)
        trace = []
        accept = search.step.accept

        def recording(state, trial, accept=accept, trace=trace):
            accepted = accept(state, trial)
            trace.append(np.sqrt(2 * (trial.task_energy if accepted else state.task_energy)))
            return accepted

        search.step.accept = recording
        result = solver.solve(target_of)
        first = np.sqrt(2 * search.evaluate(model.mid_configuration()).task_energy)
        traces[method] = {'errors': [float(first)] + [float(v) for v in trace],
                          'success': result.success}
    return robot, traces


def plot(robot, traces, path):
    """Draw the convergence plot: |e| against iteration for each method, log scale."""
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib import pyplot

    figure, axes = pyplot.subplots(figsize=(7, 4.5))
    for method, trace in traces.items():
        axes.semilogy(np.maximum(trace['errors'], 1e-17), label=method)
    axes.axhline(TOLERANCE, color='grey', linestyle=':', label='1e-5')
    axes.set_xlabel('iteration (trial evaluations)')
    axes.set_ylabel('|e| (weighted pose error, m and rad)')
    axes.set_title(f'Convergence from the mid-range seed, one random {robot} target')
    axes.legend()
    axes.set_xlim(0, 120)
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def markdown(results, args):
    """Return the results as a markdown report."""
    lines = ['# IK solvers benchmark (TRAC-IK protocol)', '',
             f'N = {args.n} targets per robot (FK of configurations uniform in the limits), '
             f'mid-range seed, {TIMEOUT * 1e3:g} ms timeout; success = every twist component '
             f'< {TOLERANCE:g} and within limits; strict = position and rotation norms '
             f'< {TOLERANCE:g}. Checked with an independent FK. '
             f'Machine: {platform.machine()}, {os.cpu_count()} cores, '
             f'Python {platform.python_version()}; load average at the end '
             f'{os.getloadavg()[0]:.2f} (the machine is shared: times are noisy); '
             'every iterative method runs its whole search in C++ (src/compiled_search.cpp, '
             'against the pin wheel: attempts, the step, unwrapping, verification by a fresh '
             'FK on its own Data), one call per solve from Python (validation, restart draws '
             'by numpy, the result); `levenberg_marquardt (python)` is the same '
             'method on its pure-Python loop (`SolverOptions(compiled=False)`); analytic is '
             'the closed form where the arm has one (else levenberg_marquardt); the peers are '
             'C++. The solvers take turns chunk by chunk (100 targets), each chunk timed '
             'back to back and its answers checked after it. '
             'Command: `.venv/bin/python benchmark/solvers_benchmark.py --n '
             f'{args.n}`.', '',
             '| robot | solver | success | strict | median [us] | p95 [us] | mean iterations |',
             '|---|---|---|---|---|---|---|']
    for robot, solvers in results.items():
        for solver, figures in solvers.items():
            if 'error' in figures:
                lines.append(f'| {robot} | {solver} | n/a ({figures["error"]}) | | | | |')
                continue
            iterations = figures['mean_iterations']
            lines.append(
                f'| {robot} | {solver} | {100 * figures["success"]:.1f}% | '
                f'{100 * figures["strict_success"]:.1f}% | {figures["median_us"]:.0f} | '
                f'{figures["p95_us"]:.0f} | '
                f'{"" if iterations is None else f"{iterations:.1f}"} |')
    lines.append('')
    lines.append('![convergence](solvers_convergence.png)')
    return '\n'.join(lines) + '\n'


def main():
    """Run the benchmark and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    parser.add_argument('--n', type=int, default=1000, help='targets per robot')
    parser.add_argument('--robots', nargs='+', default=list(ROBOTS), choices=ROBOTS)
    parser.add_argument('--methods', nargs='+', default=list(METHOD_NAMES),
                        choices=METHOD_NAMES)
    parser.add_argument('--no-peers', action='store_true', help='skip TRAC-IK and ik_LM')
    parser.add_argument('--no-python', action='store_true',
                        help='skip the pure-Python levenberg_marquardt')
    parser.add_argument('--seed', type=int, default=0, help='seed of the target sampling')
    parser.add_argument('--output', default=RESULTS, help='results directory')
    args = parser.parse_args()
    os.makedirs(args.output, exist_ok=True)
    directory = tempfile.mkdtemp()
    results = {}
    for robot in args.robots:
        model, urdf, base, tip, position_only = robot_setup(robot)
        backend = PinocchioBackend(model)
        checking = PinocchioBackend(model)
        rng = np.random.default_rng(args.seed)
        targets = [backend.tip_poses(model.random_configuration(rng))[0] for _ in range(args.n)]
        seed = model.mid_configuration()

        def checker(theta, target, checking=checking, position_only=position_only):
            return check(checking, theta, target, position_only)

        # compared with the peers: every method (compiled), taking turns with them; the
        # pure-Python levenberg_marquardt (up to 5 ms of Python each) after them
        compared, python = {}, {}
        for method in args.methods:
            compared[method] = ours(backend, seed, method, position_only)
            if method == 'levenberg_marquardt' and not args.no_python:
                python[PYTHON_LM] = ours(backend, seed, method, position_only, compiled=False)
        errors = {}
        if not args.no_peers:
            plain = stripped_urdf(urdf, directory)
            if position_only:
                errors['trac_ik'] = {'error': 'the binding takes full poses only'}
            else:
                try:
                    compared['trac_ik'] = tracik(plain, base, tip, model, seed)
                except (ImportError, RuntimeError) as error:
                    errors['trac_ik'] = {'error': str(error)}
            try:
                compared['rtb_ik_LM'] = ik_lm(plain, base, tip, backend, seed, position_only)
            except (ImportError, RuntimeError) as error:
                errors['rtb_ik_LM'] = {'error': str(error)}
        results[robot] = measure(compared, targets, checker) if compared else {}
        results[robot].update(measure(python, targets, checker) if python else {})
        results[robot].update(errors)
        for name, figures in results[robot].items():
            print(robot, name, figures, flush=True)
    plot_robot, traces = convergence_traces()
    plot(plot_robot, traces, os.path.join(args.output, 'solvers_convergence.png'))
    report = markdown(results, args)
    print(report)
    with open(os.path.join(args.output, 'solvers.md'), 'w', encoding='utf-8') as stream:
        stream.write(report)
    with open(os.path.join(args.output, 'solvers.json'), 'w', encoding='utf-8') as stream:
        json.dump({'n': args.n, 'timeout_s': TIMEOUT, 'tolerance': TOLERANCE,
                   'results': results, 'convergence': {'robot': plot_robot,
                                                       'traces': traces}}, stream, indent=1)


if __name__ == '__main__':
    main()
