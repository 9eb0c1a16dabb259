"""
Benchmark of the closed-form IK (ik_service.analytic) against EAIK and ik-geo, and our LM.

Protocol (issue 15): per arm (UR5, UR10, Z1 of example-robot-data), N configurations uniform
within the joint limits; Pinocchio's FK gives the target pose. Timed per pose, wall clock
around each call, median and p95:
- ours, all: `ClosedForm.solve_all(target, limits=False)`, one solution per branch, each
  verified by FK (and Newton-polished where needed): the set EAIK and ik-geo return;
- ours, all in limits: `solve_all(target, seed=mid)`, every in-limit solution with every
  2 pi equivalent (up to 256 on a UR), sorted by distance to the seed (what
  /ik_service/solve_all serves);
- ours, closest: `closest(target, mid)`, the in-limit solution nearest the mid-range seed;
- EAIK (eaik.IK_HP.HPRobot, built from the same joint axes and offsets): all solutions;
- ik-geo: all solutions; `Robot.ur5()` (its own UR5 parameters, targets from its own FK of
  the same configurations) on UR5; `Robot.three_parallel_two_intersecting` with our axes
  and offsets on UR10 and Z1 (its `three_parallel` returns no exact solution on these, and
  this one's do not hold the original configuration either: its time only);
- our levenberg_marquardt: `Solver(PinocchioBackend(model))` with default SolverOptions,
  5 ms timeout, mid-range seed; the same seeded by the analytic closest solution (LM time
  only), and closest + LM timed together (does an analytic seed help the numerical method?).
The rows take turns, chunk by chunk of 50 poses, so the machine's load weighs on all rows
alike. "found" is the share of poses whose solutions include the original configuration
(modulo 2 pi, to 1e-6); for the LM rows it is the verified success rate.

Usage: .venv/bin/python benchmark/analytic_benchmark.py [--n 1000]
Writes benchmark/results/analytic.md and analytic.json. Requires requirements-benchmark.txt.
"""

import argparse
import json
import os
import time

from ik_service.analytic import closed_form_for
from ik_service.analytic.chain import Chain
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import load_example_robot
from ik_service.solvers import Solver, SolverOptions
import numpy as np
from shared import machine_notes

ROBOTS = ('ur5', 'ur10', 'z1')
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(REPO, 'benchmark', 'results')
TIMEOUT = 0.005
FOUND = 1e-6
CHUNK = 50
ROWS = ('ours, all', 'ours, all in limits', 'ours, closest', 'EAIK, all', 'ik-geo, all',
        'levenberg_marquardt, mid seed', 'levenberg_marquardt, analytic seed',
        'closest, then levenberg_marquardt from it')


def wrapped(theta):
    """Return angles wrapped into (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(theta, dtype=float), 2 * np.pi)


def contains(solutions, theta):
    """Return whether one of the joint vectors `solutions` equals theta modulo 2 pi."""
    return any(np.abs(wrapped(np.asarray(q) - theta)).max() < FOUND for q in solutions)


def summary(times, found):
    """Return the figures of one row: median and p95 [us] and the found share."""
    micro = np.array(times) * 1e6
    return {'median_us': float(np.median(micro)), 'p95_us': float(np.percentile(micro, 95)),
            'found': float(np.mean(found))}


def eaik_solver(chain):
    """Return EAIK's solve(target) -> joint vectors, on the chain's axes and offsets."""
    from eaik.IK_HP import HPRobot

    robot = HPRobot(chain.axes, offsets(chain))
    home_rotation = chain.home[:3, :3]

    def solve(target):
        goal = target.copy()
        goal[:3, :3] = target[:3, :3] @ home_rotation.T   # EAIK's tool: R = I at zero
        answer = robot.IK(goal)
        return [q for q, approximate in zip(answer.Q, answer.is_LS) if not approximate]

    return solve


def offsets(chain):
    """Return the (n + 1, 3) offsets between consecutive axis points (IK-Geo's P)."""
    return np.vstack([chain.points[0], np.diff(chain.points, axis=0),
                      chain.home[:3, 3] - chain.points[-1]])


def ik_geo_solver(name, chain, thetas, targets):
    """Return (solve(i) -> joint vectors of pose i, note) of ik-geo."""
    import ik_geo

    if name == 'ur5':
        robot, note = ik_geo.Robot.ur5(), 'Robot.ur5(), its own parameters and FK'
        goals = [robot.forward_kinematics(theta.tolist()) for theta in thetas]
    else:
        robot = ik_geo.Robot.three_parallel_two_intersecting(chain.axes.tolist(),
                                                             offsets(chain).tolist())
        note = 'three_parallel_two_intersecting, our axes and offsets'
        # ik-geo's rotation lists are column-major: pass R^T (of R home^T) as rows
        goals = [((target[:3, :3] @ chain.home[:3, :3].T).T.tolist(),
                  target[:3, 3].tolist()) for target in targets]

    def solve(i):
        return [q for q, approximate in robot.get_ik(*goals[i]) if not approximate]

    return solve, note


def run_robot(name, n, seed):
    """
    Return the rows of one arm.

    In turns: every row solves a chunk of CHUNK poses (warm, as in a loop), then the next
    row the same chunk, so that the load of this shared machine weighs on every row alike.
    """
    model = load_example_robot(name)
    backend = PinocchioBackend(model)
    ik = closed_form_for(model)
    chain = Chain.of_model(model, backend)
    rng = np.random.default_rng(seed)
    thetas = [model.random_configuration(rng) for _ in range(n)]
    targets = [backend.tip_poses(theta)[0] for theta in thetas]
    mid = model.mid_configuration()
    lm = Solver(PinocchioBackend(model), SolverOptions(timeout=TIMEOUT))
    lm.solve(targets[0], mid)   # warm the cache, as a node would
    closest = {}

    def nearest(i):
        closest[i] = ik.closest(targets[i], mid)
        return closest[i]

    def seed_of(i):
        return mid if closest[i] is None else closest[i].theta

    def holds(i):
        return lambda solutions: contains([getattr(s, 'theta', s) for s in solutions],
                                          thetas[i])

    calls = {   # label: (call(i), found(answer, i), figure(answer) or None)
        'ours, all': (lambda i: ik.solve_all(targets[i], limits=False),
                      lambda a, i: holds(i)(a), len),
        'ours, all in limits': (lambda i: ik.solve_all(targets[i], seed=mid),
                                lambda a, i: holds(i)(a), len),
        'ours, closest': (nearest, lambda a, i: a is not None, None),
        'levenberg_marquardt, mid seed': (lambda i: lm.solve(targets[i], mid),
                                          lambda a, i: a.success, lambda a: a.iterations),
        'levenberg_marquardt, analytic seed': (lambda i: lm.solve(targets[i], seed_of(i)),
                                               lambda a, i: a.success,
                                               lambda a: a.iterations),
        'closest, then levenberg_marquardt from it': (
            lambda i: lm.solve(targets[i], _theta_or(ik.closest(targets[i], mid), mid)),
            lambda a, i: a.success, None),
    }
    errors, notes = {}, {}
    try:
        solve = eaik_solver(chain)
        calls['EAIK, all'] = (lambda i: solve(targets[i]), lambda a, i: holds(i)(a), len)
    except ImportError as error:
        errors['EAIK, all'] = str(error)
    try:
        solve_geo, notes['ik-geo, all'] = ik_geo_solver(name, chain, thetas, targets)
        calls['ik-geo, all'] = (solve_geo, lambda a, i: holds(i)(a), len)
    except ImportError as error:
        errors['ik-geo, all'] = str(error)

    clock = time.perf_counter
    times = {label: [] for label in calls}
    found = {label: [] for label in calls}
    figures = {label: [] for label in calls}
    for first in range(0, n, CHUNK):
        for label, (call, judge, figure) in calls.items():
            for i in range(first, min(first + CHUNK, n)):
                start = clock()
                answer = call(i)
                times[label].append(clock() - start)
                found[label].append(judge(answer, i))
                if figure is not None:
                    figures[label].append(figure(answer))
    rows = {'family': ik.family}
    for label in ROWS:
        if label in errors:
            rows[label] = {'error': errors[label]}
            continue
        rows[label] = summary(times[label], found[label])
        if figures[label]:
            key = 'mean_solutions' if 'levenberg' not in label else 'median_iterations'
            average = np.mean if key == 'mean_solutions' else np.median
            rows[label][key] = float(average(figures[label]))
        if label in notes:
            rows[label]['note'] = notes[label]
    lm_median = rows['levenberg_marquardt, mid seed']['median_us']
    rows['ratio closest / LM (medians)'] = rows['ours, closest']['median_us'] / lm_median
    if 'median_us' in rows['EAIK, all']:
        eaik = rows['EAIK, all']['median_us']
        rows['ratio all / EAIK (medians)'] = rows['ours, all']['median_us'] / eaik
    return rows


def _theta_or(solution, default):
    """Return a Solution's theta, or `default` when there is none."""
    return default if solution is None else solution.theta


def markdown(results, args, notes):
    """Return the results as a markdown report."""
    lines = ['# Closed-form IK benchmark (issue 15)', '',
             f'N = {args.n} poses per arm (FK of configurations uniform in the limits), '
             'mid-range seed. Times are wall clock per pose from Python, median and p95 '
             f"[us]. Machine: {notes['cpu']}, {notes['cores']} cores, Python "
             f"{notes['python']}, load average at start {notes['load_average_at_start']} "
             '(the machine is shared by several developers: compare rows of one run, as '
             f"ratios). Commit {notes['commit']}. Command: `.venv/bin/python "
             f'benchmark/analytic_benchmark.py --n {args.n}`.', '',
             f'Rows take turns, chunk by chunk of {CHUNK} poses (warm within a chunk), so '
             'that the load weighs on all alike. '
             '"found": share of poses whose returned solutions include the original '
             'configuration (mod 2 pi, 1e-6); for the LM rows, the verified success rate. '
             'The "analytic seed" LM row is seeded by `closest` (its time excludes the '
             'analytic solve; the "closest, then" row times both).', '',
             '| arm | family | row | median [us] | p95 [us] | found | solutions / pose |',
             '|---|---|---|---|---|---|---|']
    for robot, rows in results.items():
        for label, row in rows.items():
            if not isinstance(row, dict):
                continue
            if 'error' in row:
                lines.append(f"| {robot} | {rows['family']} | {label} | n/a ({row['error']})"
                             ' | | | |')
                continue
            extra = row.get('mean_solutions', row.get('median_iterations'))
            extra = '' if extra is None else (f'{extra:.1f}' if 'mean_solutions' in row
                                              else f'{extra:.0f} iterations')
            lines.append(f"| {robot} | {rows['family']} | {label} | {row['median_us']:.1f} | "
                         f"{row['p95_us']:.1f} | {100 * row['found']:.1f}% | {extra} |")
    lines += ['', '| arm | ours all / EAIK all | ours closest / our LM (target <= 0.5) |',
              '|---|---|---|']
    for robot, rows in results.items():
        eaik = rows.get('ratio all / EAIK (medians)')
        lines.append(f"| {robot} | {'n/a' if eaik is None else f'{eaik:.2f}'} | "
                     f"{rows['ratio closest / LM (medians)']:.2f} |")
    notes_ik_geo = {robot: rows['ik-geo, all'].get('note') for robot, rows in results.items()}
    lines += ['', 'ik-geo rows: ' + '; '.join(f'{robot}: {note}'
                                              for robot, note in notes_ik_geo.items())
              + '. Where its "found" is 0 %, its solutions do not reach the pose: its time '
              'only.', '']
    return '\n'.join(lines)


def main():
    """Run the benchmark and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    parser.add_argument('--n', type=int, default=1000, help='poses per arm')
    parser.add_argument('--robots', nargs='+', default=list(ROBOTS), choices=ROBOTS)
    parser.add_argument('--seed', type=int, default=0, help='seed of the pose sampling')
    parser.add_argument('--output', default=RESULTS, help='results directory')
    args = parser.parse_args()
    os.makedirs(args.output, exist_ok=True)
    notes = machine_notes()
    results = {}
    for robot in args.robots:
        results[robot] = run_robot(robot, args.n, args.seed)
        print(robot, json.dumps(results[robot], indent=1), flush=True)
    notes['load_average_at_end'] = [round(value, 2) for value in os.getloadavg()]
    report = markdown(results, args, notes)
    print(report)
    with open(os.path.join(args.output, 'analytic.md'), 'w', encoding='utf-8') as stream:
        stream.write(report)
    with open(os.path.join(args.output, 'analytic.json'), 'w', encoding='utf-8') as stream:
        json.dump({'n': args.n, 'timeout_s': TIMEOUT, 'machine': notes, 'results': results},
                  stream, indent=1)


if __name__ == '__main__':
    main()
