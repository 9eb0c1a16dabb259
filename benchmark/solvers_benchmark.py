"""
Benchmark of the IK solvers against TRAC-IK and roboticstoolbox's ik_LM (TRAC-IK's protocol).

Protocol (issue 4): per robot, N configurations uniform within the joint limits; FK gives the
target pose; every solver starts from the mid-range seed (the midpoint of the limits) with a
5 ms timeout. Success: every component of the pose error twist e = [p - p_t; log3(R R_t^T)]
below 1e-5 (weighted axes: position only on the planar 2-link arm) and every joint within its
limits; strict success: the position and rotation error norms below 1e-5. Both are checked
here, on the returned joints, with a fresh Pinocchio FK: no solver's own verdict is trusted.
Time is wall-clock around each call, median and p95 over all queries.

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
import numpy as np

ROBOTS = ('two_link', 'ur5', 'panda', 'xarm7', 'kinova', 'z1')
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(REPO, 'benchmark', 'results')
TOLERANCE = 1e-5
TIMEOUT = 0.005
# levenberg_marquardt runs its compiled loop; this row is the same method in pure Python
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


def run_ours(backend, targets, seed, method, position_only, checker, native=True):
    """Run one of our methods over the targets (native: LM's compiled loop); its figures."""
    options = SolverOptions(method=method, timeout=TIMEOUT, max_restarts=10 ** 6,
                            position_tolerance=TOLERANCE, orientation_tolerance=TOLERANCE,
                            orientation_weight=0.0 if position_only else 1.0, native=native)
    solver = Solver(backend, options)
    frame = backend.model.tip_frames[0]
    solver.solve(IKTarget(frame, targets[0]), seed)  # warm the cache, as a node would
    times, successes, stricts, iterations = [], [], [], []
    clock = time.perf_counter
    for target in targets:
        start = clock()
        result = solver.solve(IKTarget(frame, target), seed)
        times.append(clock() - start)
        success, strict = checker(result.theta, target)
        successes.append(success)
        stricts.append(strict)
        iterations.append(result.iterations)
    return summarise(times, successes, stricts, iterations)


def run_tracik(urdf, base, tip, model, targets, seed, checker):
    """Run pytracik (TRAC-IK, Speed) over the targets; return its figures."""
    import pytracik

    with open(urdf, encoding='utf-8') as stream:
        solver = pytracik.TRAC_IK(base, tip, stream.read(), TIMEOUT, TOLERANCE,
                                  pytracik.SolveType.Speed)
    if pytracik.get_num_joints(solver) != model.m:
        raise RuntimeError('TRAC-IK chain does not match the model')
    times, successes, stricts = [], [], []
    clock = time.perf_counter
    for target in targets:
        start = clock()
        x, y, z, w = matrix_to_quaternion(target[:3, :3])
        answer = pytracik.ik(solver, seed, target[0, 3], target[1, 3], target[2, 3], x, y, z, w)
        times.append(clock() - start)
        theta = answer[1:] if answer[0] >= 0 else np.full(model.m, np.nan)
        success, strict = checker(theta, target)
        successes.append(success)
        stricts.append(strict)
    return summarise(times, successes, stricts, None)


def run_ik_lm(urdf, base, tip, backend, targets, seed, position_only, checker):
    """Run roboticstoolbox's C++ ik_LM over the targets; return its figures."""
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
    times, successes, stricts, iterations = [], [], [], []
    clock = time.perf_counter
    for target in targets:
        goal = offset @ target
        start = clock()
        answer = ets.ik_LM(goal, q0=seed, ilimit=30, slimit=100, tol=1e-11, mask=mask,
                           joint_limits=True, method='chan')
        times.append(clock() - start)
        theta = answer.q if answer.success else np.full(backend.model.m, np.nan)
        success, strict = checker(theta, target)
        successes.append(success)
        stricts.append(strict)
        iterations.append(answer.iterations)
    return summarise(times, successes, stricts, iterations)


def convergence_traces(robot='panda', seed=3):
    """Return {method: [|e| per iteration]} on one typical target of `robot`."""
    model = load_example_robot(robot)
    backend = PinocchioBackend(model)
    target = backend.tip_poses(model.random_configuration(np.random.default_rng(seed)))[0]
    traces = {}
    for method in METHOD_NAMES:
        solver = Solver(backend, SolverOptions(method=method, max_restarts=0, native=False,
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
             'levenberg_marquardt runs its whole search in C++ (src/lm_native.cpp, against '
             'the pin wheel: attempts, unwrapping, verification by a fresh FK on its own '
             'Data), one call per solve from Python (validation, restart draws by numpy, the '
             'result); `levenberg_marquardt (python)` is the same '
             'method on its pure-Python loop (`SolverOptions(native=False)`); the other '
             'methods are pure Python (numpy + Pinocchio calls); the peers are C++. '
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

        results[robot] = {}
        for method in args.methods:
            results[robot][method] = run_ours(backend, targets, seed, method, position_only,
                                              checker)
            print(robot, method, results[robot][method], flush=True)
            if method == 'levenberg_marquardt':
                results[robot][PYTHON_LM] = run_ours(backend, targets, seed, method,
                                                     position_only, checker, native=False)
                print(robot, PYTHON_LM, results[robot][PYTHON_LM], flush=True)
        if args.no_peers:
            continue
        plain = stripped_urdf(urdf, directory)
        if position_only:
            results[robot]['trac_ik'] = {'error': 'the binding takes full poses only'}
        else:
            try:
                results[robot]['trac_ik'] = run_tracik(plain, base, tip, model, targets,
                                                       seed, checker)
            except (ImportError, RuntimeError) as error:
                results[robot]['trac_ik'] = {'error': str(error)}
        print(robot, 'trac_ik', results[robot]['trac_ik'], flush=True)
        try:
            results[robot]['rtb_ik_LM'] = run_ik_lm(plain, base, tip, backend, targets, seed,
                                                    position_only, checker)
        except (ImportError, RuntimeError) as error:
            results[robot]['rtb_ik_LM'] = {'error': str(error)}
        print(robot, 'rtb_ik_LM', results[robot]['rtb_ik_LM'], flush=True)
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
