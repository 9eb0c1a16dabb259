"""
Benchmark: microseconds per FK + Jacobian call, for each kinematics backend and robot.

For every robot (the bundled 2-link arm, example-robot-data's UR5, Panda, xArm7, Kinova, Z1 and
two trees with several tips) and every backend, it times two ways of getting the tip poses and
the tip Jacobians at one configuration:

* ``poses + jacobians``: ``tip_poses(theta)`` then ``tip_jacobians(theta)``, two calls;
* ``tip_kinematics``: the one call that shares the forward pass.

Each figure is the median over `--repeats` timeit runs of `--number` calls, cycling through 64
random configurations (seeded), in microseconds per call. It prints a table and writes it to
benchmark/results/kinematics.md. Run: ``.venv/bin/python benchmark/kinematics_benchmark.py``.
"""

import argparse
import datetime
import itertools
import os
from pathlib import Path
import platform
import statistics
import timeit

from ik_service.core.model import RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import load_example_robot
from ik_service.reference.numpy_backend import NumpyBackend
import numpy as np
import pinocchio

REPO_ROOT = Path(__file__).resolve().parents[1]
RESULTS = REPO_ROOT / 'benchmark' / 'results' / 'kinematics.md'
ROBOTS = ('two_link', 'ur5', 'panda', 'xarm7', 'kinova', 'z1', 'allegro', 'talos_arms')
BACKENDS = (('numpy', NumpyBackend), ('pinocchio', PinocchioBackend))


def load_model(name):
    """Return the RobotModel of `name`: the bundled 2-link arm or an example robot."""
    if name == 'two_link':
        return RobotModel.from_urdf_file(str(REPO_ROOT / 'config' / 'two_link.urdf'))
    return load_example_robot(name)


def time_per_call(function, configurations, number, repeats):
    """Return the median over `repeats` of the time [us] per call of `function(theta)`."""
    cycle = itertools.cycle(configurations)
    timer = timeit.Timer(lambda: function(next(cycle)))
    return statistics.median(timer.repeat(repeat=repeats, number=number)) / number * 1e6


def measure(number, repeats):
    """Return one row per (robot, backend): (robot, m, k, backend, us two calls, us one call)."""
    rows = []
    for name in ROBOTS:
        model = load_model(name)
        rng = np.random.default_rng(0)
        configurations = [model.random_configuration(rng) for _ in range(64)]
        for backend_name, backend_class in BACKENDS:
            backend = backend_class(model)

            def two_calls(theta, backend=backend):
                return backend.tip_poses(theta), backend.tip_jacobians(theta)

            rows.append((
                name, model.m, len(model.tip_frames), backend_name,
                time_per_call(two_calls, configurations, number, repeats),
                time_per_call(backend.tip_kinematics, configurations, number, repeats),
            ))
    return rows


def table(rows):
    """Return the rows as a Markdown table, the numpy/pinocchio ratio beside numpy's figures."""
    lines = ['| robot | m | tips | backend | poses + jacobians [us] | tip_kinematics [us] |',
             '|---|---:|---:|---|---:|---:|']
    by_robot = {(row[0], row[3]): row for row in rows}
    for name, m, k, backend, two_calls, one_call in rows:
        note_two = note_one = ''
        if backend == 'numpy':
            reference = by_robot[(name, 'pinocchio')]
            note_two = f' ({two_calls / reference[4]:.1f}x)'
            note_one = f' ({one_call / reference[5]:.1f}x)'
        lines.append(f'| {name} | {m} | {k} | {backend} | {two_calls:.1f}{note_two} '
                     f'| {one_call:.1f}{note_one} |')
    return '\n'.join(lines)


def main():
    """Measure, print the table and write benchmark/results/kinematics.md."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--number', type=int, default=2000, help='calls per timeit run')
    parser.add_argument('--repeats', type=int, default=7, help='timeit runs; the median is kept')
    parser.add_argument('--output', type=Path, default=RESULTS, help='Markdown results file')
    arguments = parser.parse_args()
    rows = measure(arguments.number, arguments.repeats)
    text = table(rows)
    print(text)
    header = (
        '# Kinematics benchmark: microseconds per FK + Jacobian call\n\n'
        'Written by `benchmark/kinematics_benchmark.py` on '
        f'{datetime.date.today().isoformat()}: median of {arguments.repeats} timeit runs of '
        f'{arguments.number} calls, cycling through 64 seeded random configurations. '
        '"poses + jacobians" is `tip_poses(theta)` then `tip_jacobians(theta)`; '
        '`tip_kinematics` is the single call that shares the forward pass. In brackets: '
        "numpy's time over Pinocchio's. Every call validates theta "
        '(`RobotModel.check_joint_vector`).\n\n'
        f'Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; '
        f'Python {platform.python_version()}, numpy {np.__version__}, '
        f'pin {pinocchio.__version__}.\n\n')
    arguments.output.parent.mkdir(parents=True, exist_ok=True)
    arguments.output.write_text(header + text + '\n', encoding='utf-8')
    print(f'\nwritten to {arguments.output}')


if __name__ == '__main__':
    main()
