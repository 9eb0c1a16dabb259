"""
Benchmark of collision-aware IK (issue 12): success, colliding answers and time, on and off.

Protocol: Panda of example-robot-data with its SRDF; the scene is a table (2 x 2 x 0.05 m box,
top 25 mm under the base) and one 0.15 m box obstacle in the workspace at (0.45, 0, 0.35) in
the base frame. N targets are the tcp poses of random configurations (uniform in the limits)
that are collision-free in that scene; each is solved from the mid-range seed with
levenberg_marquardt, orientation_weight 1, a 5 ms timeout, padding 0, restarts until the
timeout (max_restarts 100000, the node's default):
- full pose, avoidance off: `Solver.solve(target, mid, options)`;
- full pose, avoidance on: the same with `collisions=CollisionChecker(...)`
  (ik_service.solvers.avoiding);
- position only (orientation_weight 0), off and on.
The rows take turns chunk by chunk of 100 targets, so the machine's load weighs on both
alike; times are the wall clock around each call (median, p95). Every success is judged by
an independent check: Pinocchio's model of the whole URDF, its own GeometryModel from the
URDF and SRDF, the obstacles on the world, coal's computeCollisions (no ik_service code).

Usage: .venv/bin/python benchmark/collision_benchmark.py [--n 1000]
Writes benchmark/results/collision.md and collision.json.
"""

import argparse
import json
import os
import time

import coal
from ik_service.collision import CollisionChecker, Obstacle, RobotGeometry, Scene, Shape
from ik_service.core.model import build_full_model, RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import example_robot_data_dir
from ik_service.core.urdf import parse_urdf
from ik_service.solvers import Solver, SolverOptions
import numpy as np
import pinocchio as pin
from shared import machine_notes

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(REPO, 'benchmark', 'results')
ROBOTS = example_robot_data_dir()
URDF = os.path.join(ROBOTS, 'panda_description', 'urdf', 'panda.urdf')
SRDF = os.path.join(ROBOTS, 'panda_description', 'srdf', 'panda.srdf')
CHUNK = 100
OBSTACLES = (('table', (0.0, 0.0, -0.05), (2.0, 2.0, 0.05)),
             ('box', (0.45, 0.0, 0.35), (0.15, 0.15, 0.15)))


def placement(position):
    """Return the (4, 4) translation to `position` (3,) [m]."""
    pose = np.eye(4)
    pose[:3, 3] = position
    return pose


class Judge:
    """The independent collision check of Panda in the scene (see the module)."""

    def __init__(self, joint_names):
        """Build the whole-URDF model, its geometry, the SRDF pairs and the obstacles."""
        self.full = pin.buildModelFromUrdf(URDF)
        share = os.path.dirname(os.path.dirname(ROBOTS))
        self.geometry = pin.buildGeomFromUrdf(self.full, URDF, pin.COLLISION,
                                              package_dirs=[share])
        self.geometry.addAllCollisionPairs()
        pin.removeCollisionPairs(self.full, self.geometry, SRDF)
        robot = self.geometry.ngeoms
        for name, position, size in OBSTACLES:
            index = self.geometry.addGeometryObject(pin.GeometryObject(
                name, 0, 0, pin.SE3(placement(position)), coal.Box(*size)))
            for r in range(robot):
                self.geometry.addCollisionPair(pin.CollisionPair(r, index))
        self.data, self.geometry_data = self.full.createData(), self.geometry.createData()
        self.index = [self.full.joints[self.full.getJointId(n)].idx_q for n in joint_names]

    def collides(self, theta):
        """Return whether Panda is in collision at theta (m,), its fingers at 0."""
        q = pin.neutral(self.full)
        q[self.index] = theta
        return pin.computeCollisions(self.full, self.data, self.geometry, self.geometry_data,
                                     q, True)


def main():
    """Run the protocol, print the table, write the results."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--n', type=int, default=1000)
    n = parser.parse_args().n
    xml = open(URDF).read()
    tree = parse_urdf(xml)
    full = build_full_model(xml, tree)
    model = RobotModel(xml, tree=tree, full=full)
    geometry = RobotGeometry(tree, full, URDF, (), open(SRDF).read())
    scene = Scene(model.frame_names)
    for name, position, size in OBSTACLES:
        scene = scene.add(Obstacle.of(name, 'panda_link0', placement(position),
                                      [Shape.of('box', size)]))
    checker = CollisionChecker(model, geometry.for_model(model), scene, 0.0)
    judge = Judge(model.joint_names)
    backend = PinocchioBackend(model)
    solver = Solver(backend)
    full_pose = SolverOptions(orientation_weight=1.0, timeout=0.005, max_restarts=100000)
    position_only = full_pose.replace(orientation_weight=0.0)
    rng = np.random.default_rng(0)
    targets = []
    while len(targets) < n:
        theta = model.random_configuration(rng)
        if not judge.collides(theta):
            targets.append(backend.tip_poses(theta)[0])
    mid = model.mid_configuration()
    rows = {'full pose, avoidance off': (full_pose, None),
            'full pose, avoidance on': (full_pose, checker),
            'position only, avoidance off': (position_only, None),
            'position only, avoidance on': (position_only, checker)}
    figures = {name: {'times': [], 'success': 0, 'colliding': 0, 'reasons': {}}
               for name in rows}
    for chunk in range(0, n, CHUNK):
        for name, (options, collisions) in rows.items():
            entry = figures[name]
            for target in targets[chunk:chunk + CHUNK]:
                start = time.perf_counter()
                result = solver.solve(target, mid, options, collisions=collisions)
                entry['times'].append(time.perf_counter() - start)
                if result.success:
                    entry['success'] += 1
                    entry['colliding'] += int(judge.collides(result.theta))
                else:
                    entry['reasons'][result.reason] = entry['reasons'].get(result.reason, 0) + 1
    summary = {}
    for name, entry in figures.items():
        times = np.array(entry['times']) * 1e6
        summary[name] = {'success_percent': 100.0 * entry['success'] / n,
                         'colliding_successes': entry['colliding'],
                         'failures': entry['reasons'],
                         'median_us': float(np.median(times)),
                         'p95_us': float(np.percentile(times, 95))}
    ratios = {kind: summary[f'{kind}, avoidance on']['median_us']
              / summary[f'{kind}, avoidance off']['median_us']
              for kind in ('full pose', 'position only')}
    notes = machine_notes()
    lines = ['# Collision-aware IK (benchmark/collision_benchmark.py)', '',
             f'Panda with its SRDF, a table and a box; N = {n} collision-free targets, '
             'mid-range seed, 5 ms timeout, restarts until the timeout, '
             'levenberg_marquardt, padding 0. Successes judged by an independent coal '
             'check.', '',
             '| row | success | colliding successes | failures | median [us] | p95 [us] |',
             '|---|---|---|---|---|---|']
    for name, row in summary.items():
        lines.append(f"| {name} | {row['success_percent']:.1f} % | "
                     f"{row['colliding_successes']} | {row['failures'] or '-'} | "
                     f"{row['median_us']:.0f} | {row['p95_us']:.0f} |")
    plain = summary['full pose, avoidance off']['colliding_successes']
    lines += ['', 'Median with avoidance / without: '
              + ', '.join(f'{kind} **{ratio:.2f}x**' for kind, ratio in ratios.items())
              + ' (target <= 5x).',
              f'Full-pose answers without avoidance that collide: {plain} of {n} '
              f'({100.0 * plain / n:.1f} %): what avoidance is for.', '',
              f"Machine: {notes['cpu']}, {notes['cores']} cores, load average at start "
              f"{notes['load_average_at_start']}, commit {notes['commit']}."]
    text = '\n'.join(lines) + '\n'
    print(text)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, 'collision.md'), 'w') as handle:
        handle.write(text)
    with open(os.path.join(RESULTS, 'collision.json'), 'w') as handle:
        json.dump({'n': n, 'rows': summary, 'median_ratios': ratios, 'machine': notes}, handle,
                  indent=2)


if __name__ == '__main__':
    main()
