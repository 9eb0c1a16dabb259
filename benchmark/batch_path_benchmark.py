"""
Benchmark of `solve_batch` and `solve_path` (issue 13), against single solves and ik_LM.

Batch: N targets from FK of uniform random configurations, mid-range seed, 5 ms timeout,
tolerance 1e-5; throughput [solves/s] of solve_batch on every core, of a loop of our single
solves (`Solver.solve`), and of a Python loop of roboticstoolbox's C++ ik_LM (its default
settings but the tolerance: E = 1/2 |e|^2 < 1/2 tolerance^2, the loosest E that keeps both
error norms within the tolerance), in the same run, the same targets and seed, taking turns
chunk by chunk (so the load of a shared machine falls on all alike), for R rounds; the
ratio of two runners is given over all rounds and as the median of their ratios on each
chunk (robust to a busy spell of the machine). Every answer is checked here with an
independent FK; only those count as successes. Each runner's CPU time over its wall time
says how many cores it had (the machine's other users take the rest).
Path: a path of P interpolated points on Panda (a square in a plane in front of the arm,
0.25 m sides, points 1 mm apart), time per point, against the single-solve median of the
same poses from the mid-range seed, in the same run, the two taking turns.

Usage: .venv/bin/python benchmark/batch_path_benchmark.py [--n 10000] [--points 1000]
    [--rounds 3] [--path-only]
--path-only runs the path part alone and keeps the batch figures of the last full run
(batch_path.json; --n and --rounds must be that run's).
Writes benchmark/results/batch_path.md and batch_path.json. Requires
requirements-benchmark.txt (roboticstoolbox).
"""

import argparse
import json
import os
import platform
import signal
import tempfile
import time
import warnings

from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import pose_error
from ik_service.core.robots import example_robot, load_example_robot
from ik_service.solvers import IKTarget, solve_batch, solve_path, Solver, SolverOptions
from ik_service.solvers.timing import joint_limits, time_path
import numpy as np
from solvers_benchmark import stripped_urdf

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(REPO, 'benchmark', 'results')
TIMEOUT = 0.005
TOLERANCE = 1e-5
CHUNK = 1000
PATH_ROUNDS = 9
IK_LM_TOL = 0.5 * TOLERANCE ** 2  # ik_LM's E = 1/2 e^T e below it: both norms < TOLERANCE


def options():
    """Return the solver options of every run here."""
    return SolverOptions(timeout=TIMEOUT, max_restarts=10 ** 6, position_tolerance=TOLERANCE,
                         orientation_tolerance=TOLERANCE)


def successes(backend, thetas, poses):
    """Return how many joint vectors (N, m) reach their poses (N, 4, 4), checked by FK."""
    model = backend.model
    count = 0
    for theta, pose in zip(thetas, poses):
        if np.all(np.isfinite(theta)) and model.within_limits(theta):
            error = pose_error(backend.tip_poses(theta)[0], pose)
            count += bool(np.linalg.norm(error[:3]) < TOLERANCE
                          and np.linalg.norm(error[3:]) < TOLERANCE)
    return count


def random_targets(robot, n, random_seed):
    """Return (model, backend, poses (n, 4, 4)): FK of n random configurations of `robot`."""
    model = load_example_robot(robot)
    backend = PinocchioBackend(model)
    rng = np.random.default_rng(random_seed)
    return model, backend, np.array([backend.tip_poses(model.random_configuration(rng))[0]
                                     for _ in range(n)])


def batch_runs(robot, n, rounds):
    """Return the batch, single-loop and ik_LM-loop figures of one robot over `rounds` rounds."""
    model, backend, poses = random_targets(robot, n, 0)
    checking = PinocchioBackend(model)
    seed = model.mid_configuration()
    solver = Solver(backend, options())
    frame = model.tip_frames[0]
    path, base, tips = example_robot(robot)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        import roboticstoolbox

        ets = roboticstoolbox.Robot.URDF(stripped_urdf(path, tempfile.mkdtemp())).ets(
            start=base, end=tips[0])
    zero = np.zeros(model.m)
    offset = ets.eval(zero) @ np.linalg.inv(backend.tip_poses(zero)[0])

    batcher = Solver(backend, options())  # kept, as a node keeps its solver

    def batch(chunk):
        return solve_batch(batcher, chunk, seed).theta

    def single(chunk):
        return np.array([solver.solve(IKTarget(frame, pose), seed).theta for pose in chunk])

    def ik_lm(chunk):
        rows = []
        for pose in chunk:
            answer = ets.ik_LM(offset @ pose, q0=seed, tol=IK_LM_TOL)
            rows.append(answer.q if answer.success else np.full(model.m, np.nan))
        return np.array(rows)

    runners = {'solve_batch': batch, 'single solves': single, 'ik_LM loop': ik_lm}
    chunk_seconds = {name: [] for name in runners}
    cpu = dict.fromkeys(runners, 0.0)
    solved = dict.fromkeys(runners, 0)
    for name, run in runners.items():
        run(poses[:20])  # warm
    names = list(runners)
    turn = 0
    for round_ in range(rounds):
        for first in range(0, n, CHUNK):
            chunk = poses[first:first + CHUNK]
            for offset_ in range(len(names)):
                name = names[(turn + offset_) % len(names)]
                start, start_cpu = time.perf_counter(), time.process_time()
                thetas = runners[name](chunk)
                chunk_seconds[name].append(time.perf_counter() - start)
                cpu[name] += time.process_time() - start_cpu
                if round_ == 0:
                    solved[name] += successes(checking, thetas, chunk)
            turn += 1
    figures = {}
    batch_seconds = np.array(chunk_seconds['solve_batch'])
    for name in runners:
        seconds = np.array(chunk_seconds[name])
        ratios = seconds / batch_seconds  # the same chunk, one after the other
        figures[name] = {'solves_per_s': rounds * n / seconds.sum(), 'success': solved[name] / n,
                         'cores_used': cpu[name] / seconds.sum(),
                         'chunk_ratio_quartiles': np.percentile(ratios, [25, 50, 75]).tolist()}
    return figures


def _flat_and_poses(poses):
    """Return SolveBatch's two layouts of poses (N, 4, 4): target_values and Pose[]."""
    from array import array

    from ik_service.core.pose import matrix_to_quaternion
    from ik_service.ros.conversions import matrix_to_pose

    rows = np.array([tuple(pose[:3, 3]) + tuple(matrix_to_quaternion(pose[:3, :3]))
                     for pose in poses])
    return array('d', rows.tobytes()), [matrix_to_pose(pose) for pose in poses]


def ros_batch_runs(robot, n, rounds):
    """
    Return SolveBatch's throughput through ROS (flat, Pose[]) against in-process solve_batch.

    The same N targets, seed and options (5 ms timeout, tolerance 1e-5, restarts until the
    timeout) in a node on `robot` and in this process, taking turns round by round; each
    answer checked by FK. A call's time is the client's, from sending to the answer; the
    node's solve_time (its own time) and the batch's solve (its message) split it.
    """
    import re
    import sys

    sys.path.insert(0, REPO)  # the support package ik_testing
    from ik_service_interfaces.srv import SolveBatch
    from ik_testing.clients import CallingClient
    from ik_testing.processes import example_node
    import rclpy

    model, backend, poses = random_targets(robot, n, 1)
    seed = model.mid_configuration()
    namespace = f'/batch_bench_{robot}'
    node = example_node(robot, namespace, (
        '-p', f'solver.timeout:={TIMEOUT}', '-p', 'solver.max_restarts:=1000000',
        '-p', f'solver.position_tolerance:={TOLERANCE}',
        '-p', f'solver.orientation_tolerance:={TOLERANCE}', '-p', f'batch.max_targets:={n}'))
    rclpy.init()
    client = CallingClient('batch_bench_client')
    try:
        service = client.client(SolveBatch, f'{namespace}/ik_service/solve_batch')
        assert service.wait_for_service(timeout_sec=60.0), node.output
        flat, pose_list = _flat_and_poses(poses)
        requests = {}
        for layout in ('flat', 'Pose[]'):
            request = SolveBatch.Request(seed_names=list(model.joint_names),
                                         seed_positions=seed.tolist(), timeout=TIMEOUT)
            if layout == 'flat':
                request.target_values = flat
            else:
                request.targets = pose_list
            requests[layout] = request
        solver = Solver(backend, options())
        checking = PinocchioBackend(model)
        runs = {name: {'seconds': [], 'node_seconds': [], 'solve_seconds': [], 'solved': 0}
                for name in ('in process', 'flat', 'Pose[]')}
        for _ in range(2):  # warm both sides
            solve_batch(solver, poses[:200], seed)
            client.send(service, SolveBatch.Request(
                seed_names=list(model.joint_names), seed_positions=seed.tolist(),
                target_values=flat[:1400], timeout=TIMEOUT), timeout=60.0)
        names = list(runs)
        for round_ in range(rounds):
            for offset in range(len(names)):
                name = names[(round_ + offset) % len(names)]
                start = time.perf_counter()
                if name == 'in process':
                    result = solve_batch(solver, poses, seed)
                    seconds, thetas = time.perf_counter() - start, result.theta
                    node_seconds = solve_seconds = result.elapsed
                else:
                    response = client.send(service, requests[name], timeout=600.0)
                    seconds = time.perf_counter() - start
                    assert response is not None, f'{name}: no answer'
                    thetas = np.array(response.positions).reshape(n, model.m)
                    node_seconds = response.solve_time
                    solve_seconds = float(re.search(r' in ([0-9.e+-]+) s',
                                                    response.message).group(1))
                runs[name]['seconds'].append(seconds)
                runs[name]['node_seconds'].append(node_seconds)
                runs[name]['solve_seconds'].append(solve_seconds)
                if round_ == 0:
                    runs[name]['solved'] = successes(checking, thetas, poses)
    finally:
        client.close()
        rclpy.try_shutdown()
        node.stop(signal.SIGINT)
    figures = {}
    inside = np.median(runs['in process']['seconds'])
    for name, run in runs.items():
        median = float(np.median(run['seconds']))
        figures[name] = {'solves_per_s': n / median, 'seconds': run['seconds'],
                         'node_seconds': run['node_seconds'],
                         'solve_seconds': run['solve_seconds'], 'success': run['solved'] / n,
                         'ratio_to_in_process': float(inside / median)}
    return figures


def ros_report(n, rounds, figures):
    """Return the markdown lines of the ROS batch figures {robot: ros_batch_runs(...)}."""
    lines = ['# SolveBatch through ROS against the in-process solve_batch', '',
             f'{n} targets per call (FK of random configurations), the mid-range seed, '
             f'{TIMEOUT * 1e3:g} ms timeout, tolerance {TOLERANCE:g}, restarts until the '
             'timeout, in a node (its own process, every core) and in this process, taking '
             f"turns, {rounds} rounds; medians. Call: the client's time from sending to "
             "the answer; node: the service's own solve_time (conversion, solve, response "
             "built); solve: the batch's solve alone. Successes checked by an independent FK. "
             f'Machine: {os.cpu_count()} cores, shared (load average '
             f'{os.getloadavg()[0]:.2f} at the end). Command: `.venv/bin/python '
             f'benchmark/batch_path_benchmark.py --ros --n {n} --rounds {rounds}`.', '',
             '| robot | layout | call s | node s | solve s | solves/s | success '
             '| / in process |', '|---|---|---|---|---|---|---|---|']
    for robot, runs in figures.items():
        for name, run in runs.items():
            lines.append(
                f'| {robot} | {name} | {np.median(run["seconds"]):.3f} | '
                f'{np.median(run["node_seconds"]):.3f} | {np.median(run["solve_seconds"]):.3f}'
                f' | {run["solves_per_s"]:.0f} | {100 * run["success"]:.2f}% | '
                f'{run["ratio_to_in_process"]:.2f}x |')
    return lines + ['']


def low_median_high(quartiles):
    """Return '2.00x [1.90, 2.10]' for quartiles (3,): the median and the others."""
    low, median, high = quartiles
    return f'{median:.2f}x [{low:.2f}, {high:.2f}]'


def square_path(backend, seed, side=0.25, spacing=0.001):
    """Return the waypoints (4, 4, 4) of a square in front of the tip at seed, and P."""
    start = backend.tip_poses(seed)[0]
    corners = [(0.0, side, 0.0), (0.0, side, side), (0.0, 0.0, side), (0.0, 0.0, 0.0)]
    waypoints = []
    for corner in corners:
        pose = start.copy()
        pose[:3, 3] += corner
        waypoints.append(pose)
    return np.array(waypoints), int(round(4 * side / spacing))


def path_run(points, rounds=PATH_ROUNDS):
    """
    Return the path's figures on Panda and the single-solve median of the same poses.

    The path and the single solves of its poses take turns for `rounds` rounds (each
    round's first runner alternating), on one kept Solver; the path's time per point is
    its median round's, and each round also gives the ratio of its path's time per point
    to its single solves' median (the two run one after the other).
    """
    model = load_example_robot('panda')
    backend = PinocchioBackend(model)
    seed = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    side = 0.25 * points / 1000
    waypoints, _ = square_path(backend, seed, side=side)
    solver = Solver(backend, options())
    solve_path(solver, waypoints[:1], seed)  # warm
    frame = model.tip_frames[0]
    path_seconds, times, round_medians, poses = [], [], [], None
    cpu = {'path': 0.0, 'single': 0.0}

    limits = joint_limits(model)
    timing_seconds = []

    def path_round():
        start, start_cpu = time.perf_counter(), time.process_time()
        answer = solve_path(solver, waypoints, seed, max_step=0.001, max_rotation_step=0.05,
                            jump_threshold=0.2)
        path_seconds.append(time.perf_counter() - start)
        cpu['path'] += time.process_time() - start_cpu
        start = time.perf_counter()  # its TOPP-RA timing (part of the path's time), again
        time_path(answer.theta, limits)
        timing_seconds.append(time.perf_counter() - start)
        return answer

    def single_round():
        start_cpu = time.process_time()
        these = []
        for pose in poses:
            begin = time.perf_counter()
            solver.solve(IKTarget(frame, pose), model.mid_configuration())
            these.append(time.perf_counter() - begin)
        cpu['single'] += time.process_time() - start_cpu
        times.extend(these)
        round_medians.append(float(np.median(these)))

    path = path_round()
    poses = [backend.tip_poses(theta)[0] for theta in path.theta[1:]]
    single_round()
    for index in range(1, rounds):
        for run in ((single_round, path_round) if index % 2 else (path_round, single_round)):
            run()
    ratios = np.array(path_seconds) / path.points / np.array(round_medians)
    return {'points': path.points, 'fraction': path.fraction, 'reason': path.reason,
            'rounds': rounds, 'us_per_point': float(np.median(path_seconds)) / path.points * 1e6,
            'single_median_us': float(np.median(times) * 1e6),
            'round_ratio_quartiles': np.percentile(ratios, [25, 50, 75]).tolist(),
            'path_cpu_us_per_point': cpu['path'] / (rounds * path.points) * 1e6,
            'single_cpu_us_per_solve': cpu['single'] / len(times) * 1e6,
            'max_jump_rad': path.max_jump, 'duration_s': float(path.times[-1]),
            'timing_us_per_point': float(np.median(timing_seconds)) / path.points * 1e6}


def main():
    """Run both benchmarks and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    parser.add_argument('--n', type=int, default=10000)
    parser.add_argument('--points', type=int, default=1000)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--robots', nargs='+', default=['panda', 'ur5'])
    parser.add_argument('--path-only', action='store_true',
                        help="run the path part alone; keep the last run's batch figures")
    parser.add_argument('--ros', action='store_true',
                        help='only SolveBatch through ROS against solve_batch '
                        '(writes batch_ros.md and batch_ros.json)')
    args = parser.parse_args()
    if args.ros:
        figures = {}
        for robot in args.robots:
            figures[robot] = ros_batch_runs(robot, args.n, args.rounds)
            print(robot, figures[robot], flush=True)
        report = '\n'.join(ros_report(args.n, args.rounds, figures))
        print(report)
        with open(os.path.join(RESULTS, 'batch_ros.md'), 'w', encoding='utf-8') as stream:
            stream.write(report)
        with open(os.path.join(RESULTS, 'batch_ros.json'), 'w', encoding='utf-8') as stream:
            json.dump(figures, stream, indent=1)
        return
    if args.path_only:
        with open(os.path.join(RESULTS, 'batch_path.json'), encoding='utf-8') as stream:
            results = json.load(stream)
    else:
        results = {'batch': {}, 'machine': {'machine': platform.machine(),
                                            'cores': os.cpu_count(),
                                            'load_average_start': os.getloadavg()[0]}}
        for robot in args.robots:
            results['batch'][robot] = batch_runs(robot, args.n, args.rounds)
            print(robot, results['batch'][robot], flush=True)
    load_start = os.getloadavg()[0]
    results['path'] = path_run(args.points)
    results['path']['load_average'] = [load_start, os.getloadavg()[0]]
    print('path', results['path'], flush=True)
    if not args.path_only:
        results['machine']['load_average_end'] = os.getloadavg()[0]
    lines = ['# Batch and path benchmark', '',
             f'Batch: {args.n} targets per robot (FK of random configurations), mid-range '
             f'seed, {TIMEOUT * 1e3:g} ms timeout, tolerance {TOLERANCE:g}, checked by an '
             f'independent FK (only those count as successes); ik_LM with its default settings '
             f'but tol = 1/2 tolerance^2 = {IK_LM_TOL:g} (its E = 1/2 |e|^2, so both norms '
             f'are within the tolerance); runners take turns in chunks of {CHUNK} (the first '
             'rotating), solve_batch called once per chunk with one Solver kept for all (as '
             'the node keeps its own; the set-up of each call counted), over '
             f'{args.rounds} rounds of all the targets (successes: the first round). '
             "solves/s: over all rounds; per chunk: the runner's time over solve_batch's "
             'on the same chunk, run one after the other, median [quartiles] over the '
             f'{args.rounds * args.n // CHUNK} chunks (the machine is shared: a busy spell '
             'falls on few chunks). Cores used: the '
             "runner's CPU time over its wall time (the machine's other users take the rest); "
             'solves per CPU s: solves/s over cores used. Machine: '
             f'{os.cpu_count()} cores, load average {results["machine"]["load_average_start"]:.2f}'
             f' at the start, {results["machine"]["load_average_end"]:.2f} at the end. '
             'Command: `.venv/bin/python benchmark/batch_path_benchmark.py '
             f'--n {args.n} --points {args.points} --rounds {args.rounds}`.', '',
             '| robot | runner | solves/s | success | cores used | solves per CPU s '
             '| solve_batch / runner | per chunk |', '|---|---|---|---|---|---|---|---|']
    for robot, runners in results['batch'].items():
        batch = runners['solve_batch']['solves_per_s']
        for name, figures in runners.items():
            lines.append(f'| {robot} | {name} | {figures["solves_per_s"]:.0f} | '
                         f'{100 * figures["success"]:.2f}% | {figures["cores_used"]:.2f} | '
                         f'{figures["solves_per_s"] / figures["cores_used"]:.0f} | '
                         f'{batch / figures["solves_per_s"]:.2f}x | '
                         f'{low_median_high(figures["chunk_ratio_quartiles"])} |')
    path = results['path']
    lines += ['', f'Path (Panda, a square of {path["points"]} points 1 mm apart): '
              f'{path["us_per_point"]:.0f} us per point (the median of {path["rounds"]} runs) '
              f'against a single-solve median of {path["single_median_us"]:.0f} us for the '
              'same poses from the mid-range seed, taking turns with the path '
              f'({path["us_per_point"] / path["single_median_us"]:.2f}x; round by round '
              f'{low_median_high(path["round_ratio_quartiles"])}); in CPU time '
              f'{path["path_cpu_us_per_point"]:.0f} us per point against '
              f'{path["single_cpu_us_per_solve"]:.0f} us per single solve (a mean) '
              f'({path["path_cpu_us_per_point"] / path["single_cpu_us_per_solve"]:.2f}x); '
              f'fraction {path["fraction"]:.3f}, largest joint step '
              f'{path["max_jump_rad"]:.3g} rad, '
              f'trajectory {path["duration_s"]:.2f} s. Of the path\'s time per point, its '
              f'time-optimal timing (TOPP-RA, toppra) takes {path["timing_us_per_point"]:.0f}'
              f' us ({path["timing_us_per_point"] / path["single_median_us"]:.2f}x the '
              'single-solve median), timed again on the same points.'
              + (' The path part was run alone (`--path-only`), load average '
                 f'{path["load_average"][0]:.2f} at its start, {path["load_average"][1]:.2f} '
                 'at its end; the batch figures are those of the full run.'
                 if args.path_only else ''), '']
    report = '\n'.join(lines)
    print(report)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, 'batch_path.md'), 'w', encoding='utf-8') as stream:
        stream.write(report)
    with open(os.path.join(RESULTS, 'batch_path.json'), 'w', encoding='utf-8') as stream:
        json.dump(results, stream, indent=1)


if __name__ == '__main__':
    main()
