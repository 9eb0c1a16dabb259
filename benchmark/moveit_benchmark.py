"""
Benchmark of MoveIt's /compute_ik on the ik_service node, against an empty GetPositionIK.

Protocol (issue 22):
- Round trip: a sync-style client (call_async, then wait on an event set by the future; its
  node spun by a SingleThreadedExecutor in a thread, ik_testing's CallingClient) calls
  the node's /compute_ik (moveit_msgs/srv/GetPositionIK: group arm, ik_link_name
  panda_hand_tcp, no robot_state, avoid_collisions false) on example-robot-data's Panda
  with its SRDF and the shipped arm defaults (config/panda.yaml), the node's own
  ~/solve (SolveIK) on the same targets, and an empty GetPositionIK service (answering
  at once) served by a tiny separate rclpy process spun as the node spins its solve
  service (a SingleThreadedExecutor). Targets are FK of random configurations. Calls run
  in interleaved blocks of 100 after a warm-up, all in the same run; the figure is the
  ratio of the medians, /compute_ik over the empty service (target <= 1.5).
- Success: the same reachable 6-D targets through /compute_ik and through SolveIK, each
  answer judged by an independent FK (ik_testing.judge.RobotCheck, Pinocchio's whole
  URDF): successes and false successes of each (target: the same success, 0 false).

Usage: .venv/bin/python benchmark/moveit_benchmark.py [--calls 2000] [--success-calls 1000]
Writes benchmark/results/moveit.md and moveit.json. Loopback only, a private ROS domain.
"""

import argparse
import datetime
import json
import os
import signal
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)  # the support package ik_testing

from geometry_msgs.msg import PoseStamped  # noqa: E402, I100 - the repository is on the path
from ik_service.core.robots import example_robot_data_dir  # noqa: E402
from ik_service.ros.conversions import matrix_to_pose  # noqa: E402
from ik_service_interfaces.srv import SolveIK  # noqa: E402
from ik_testing.clients import CallingClient  # noqa: E402
from ik_testing.judge import RobotCheck  # noqa: E402
from ik_testing.numeric import percentiles  # noqa: E402
from ik_testing.processes import ChildProcess, NodeProcess  # noqa: E402
from moveit_msgs.msg import MoveItErrorCodes  # noqa: E402
from moveit_msgs.srv import GetPositionIK  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from shared import (  # noqa: E402
    command_block,
    machine_notes,
    private_ros_domain,
    relative_commands,
    target_lines,
)

RESULTS = os.path.join(REPO, 'benchmark', 'results')
ARM_CONFIG = os.path.join(REPO, 'config', 'panda.yaml')
PANDA = os.path.join(example_robot_data_dir(), 'panda_description')
URDF = os.path.join(PANDA, 'urdf', 'panda.urdf')
SRDF = os.path.join(PANDA, 'srdf', 'panda.srdf')
NAMESPACE = '/moveit_benchmark'
EMPTY_SERVICE = f'{NAMESPACE}/empty_compute_ik'
TIP = 'panda_hand_tcp'
ARM = tuple(f'panda_joint{i}' for i in range(1, 8))
BLOCK = 100


def run_empty_server():
    """Serve an empty GetPositionIK until SIGINT, spun like the node's solve service."""
    rclpy.init()
    node = None
    try:
        node = rclpy.create_node('empty_compute_ik')
        node.create_service(GetPositionIK, EMPTY_SERVICE, lambda request, response: response)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def compute_ik_request(tip_in_base):
    """Return a GetPositionIK request of the arm's tip at a pose, as a MoveIt client sends it."""
    request = GetPositionIK.Request()
    ik = request.ik_request
    ik.group_name, ik.ik_link_name, ik.avoid_collisions = 'arm', TIP, False
    ik.pose_stamped = PoseStamped(pose=matrix_to_pose(tip_in_base))
    ik.pose_stamped.header.frame_id = 'panda_link0'
    return request


def solve_ik_request(tip_in_base):
    """Return the SolveIK request of the same pose."""
    request = SolveIK.Request()
    request.target.pose = matrix_to_pose(tip_in_base)
    return request


def ask(client, service, request):
    """Return the response of one call; raise if there is none within 10 s."""
    response = client.send(service, request, 10.0)
    if response is None:
        raise RuntimeError(f'{service.srv_name} did not answer within 10 s')
    return response


def round_trips(client, check, calls, warmup, rng):
    """Time interleaved blocks of the three services; return the figures per service."""
    services = {
        'empty GetPositionIK': (client.node.create_client(GetPositionIK, EMPTY_SERVICE),
                                compute_ik_request),
        '/compute_ik': (client.node.create_client(GetPositionIK, '/compute_ik'),
                        compute_ik_request),
        'SolveIK ~/solve': (client.node.create_client(SolveIK,
                                                      f'{NAMESPACE}/ik_service/solve'),
                            solve_ik_request),
    }
    for name, (service, _) in services.items():
        if not service.wait_for_service(timeout_sec=60.0):
            raise RuntimeError(f'{name} is not available')
    times = {name: [] for name in services}
    for start in range(-warmup, calls, BLOCK):
        count = min(BLOCK, calls - start)
        targets = [check.fk(check.random_theta(rng), TIP) for _ in range(count)]
        for name, (service, make) in services.items():
            requests = [make(target) for target in targets]  # built before the block
            for request in requests:
                begin = time.perf_counter()
                ask(client, service, request)
                if start >= 0:
                    times[name].append(time.perf_counter() - begin)
    empty = percentiles(times['empty GetPositionIK'])['p50_ms']
    figures = {}
    for name in services:
        figures[name] = percentiles(times[name])
        figures[name]['ratio_p50_to_empty'] = figures[name]['p50_ms'] / empty
    return figures


def _stamped(target):
    """Return the PoseStamped of a tip_in_base pose (the judge's input)."""
    stamped = PoseStamped(pose=matrix_to_pose(target))
    stamped.header.frame_id = 'panda_link0'
    return stamped


def success(client, check, calls, rng):
    """Solve the same targets through /compute_ik and SolveIK; judge every success."""
    compute_ik = client.node.create_client(GetPositionIK, '/compute_ik')
    solve = client.node.create_client(SolveIK, f'{NAMESPACE}/ik_service/solve')
    targets = [check.fk(check.random_theta(rng), TIP) for _ in range(calls)]
    figures = {name: {'calls': calls, 'solved': 0, 'false_successes': 0, 'codes': {}}
               for name in ('/compute_ik', 'SolveIK ~/solve')}
    for target in targets:
        answer = ask(client, compute_ik, compute_ik_request(target))
        row = figures['/compute_ik']
        code = answer.error_code.val
        row['codes'][str(code)] = row['codes'].get(str(code), 0) + 1
        if code == MoveItErrorCodes.SUCCESS:
            row['solved'] += 1
            by_name = dict(zip(answer.solution.joint_state.name,
                               answer.solution.joint_state.position))
            positions = [by_name.get(name, np.nan) for name in ARM]
            row['false_successes'] += bool(check.reaches(ARM, positions,
                                                         [(TIP, _stamped(target))]))
        answer = ask(client, solve, solve_ik_request(target))
        row = figures['SolveIK ~/solve']
        row['codes'][str(answer.error_code)] = row['codes'].get(str(answer.error_code), 0) + 1
        if answer.success:
            row['solved'] += 1
            row['false_successes'] += bool(check.reaches(answer.joint_names, answer.positions,
                                                         [(TIP, _stamped(target))]))
    for row in figures.values():
        row['success_percent'] = 100.0 * row['solved'] / calls
    return figures


def write_results(results, commands):
    """Write moveit.json and moveit.md into benchmark/results."""
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, 'moveit.json'), 'w') as output:
        json.dump(dict(results, commands=relative_commands(commands)), output, indent=2)
    machine = results['machine']
    rows = '\n'.join(
        f"| {name} | {row['n']} | {row['p50_ms']:.3f} | {row['p99_ms']:.3f} | "
        f"{row['max_ms']:.2f} | {row['ratio_p50_to_empty']:.2f} |"
        for name, row in results['round_trip'].items())
    judged = '\n'.join(
        f"| {name} | {row['calls']} | {row['solved']} | {row['success_percent']:.2f} % | "
        f"{row['false_successes']} | {row['codes']} |"
        for name, row in results['success'].items())
    targets = target_lines(results['targets'])
    text = f"""# MoveIt's /compute_ik on the ik_service node

Date: {results['date']}. Machine: {machine['cpu']}, {machine['cores']} cores (shared by the
client, the node and the empty server, and other work), Python {machine['python']},
{machine['system']}, RMW {machine['rmw']}, commit {machine['commit']}, load average at start
{machine['load_average_at_start']}. Loopback discovery, private ROS domain.

Round trip: {results['parameters']['calls']} calls per service after
{results['parameters']['warmup']} warm-up calls, interleaved in blocks of {BLOCK} on the same
targets (FK of random Panda configurations), no seed; the empty GetPositionIK answers at
once from a separate rclpy process spun as the node spins its solve service.

| service | calls | p50 [ms] | p99 [ms] | max [ms] | p50 / empty p50 |
|---|---|---|---|---|---|
{rows}

Success: {results['parameters']['success_calls']} reachable 6-D targets through both
interfaces, the shipped arm defaults (config/panda.yaml: 0.05 s, restarts until the
timeout), no seed, every success judged by an independent FK (1e-5 m and rad). Codes: MoveIt's
values for /compute_ik, the node's for SolveIK.

| interface | calls | solved | success | false successes | codes |
|---|---|---|---|---|---|
{judged}

Targets:
{targets}

{command_block(commands)}"""
    with open(os.path.join(RESULTS, 'moveit.md'), 'w') as output:
        output.write(text)


def main():
    """Start the node and the empty server, run the measurements, print and write them."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--calls', type=int, default=2000)
    parser.add_argument('--warmup', type=int, default=200)
    parser.add_argument('--success-calls', type=int, default=1000)
    parser.add_argument('--empty-server', action='store_true', help=argparse.SUPPRESS)
    arguments = parser.parse_args()
    if arguments.empty_server:
        run_empty_server()
        return
    commands = [private_ros_domain()]
    env = dict(os.environ)
    rng = np.random.default_rng(22)
    check = RobotCheck.from_file(URDF, 'panda_link0', TIP, orientation_weight=1.0)
    processes = [
        NodeProcess(['-r', f'__ns:={NAMESPACE}', '-p', f'robot_description_semantic_file:={SRDF}',
                     '-p', 'moveit.require:=true'], params_file=ARM_CONFIG, solver_timeout=None,
                    env=env),
        ChildProcess([sys.executable, os.path.abspath(__file__), '--empty-server'], env)]
    commands += ['  child: ' + ' '.join(process.command) for process in processes]
    rclpy.init()
    client = None
    failed = True
    try:
        client = CallingClient('moveit_benchmark')
        results = {'date': datetime.datetime.now().astimezone().isoformat(timespec='seconds'),
                   'machine': machine_notes(),
                   'parameters': {'calls': arguments.calls, 'warmup': arguments.warmup,
                                  'success_calls': arguments.success_calls}}
        results['round_trip'] = round_trips(client, check, arguments.calls, arguments.warmup,
                                            rng)
        results['success'] = success(client, check, arguments.success_calls, rng)
        moveit, ours = results['success']['/compute_ik'], results['success']['SolveIK ~/solve']
        results['targets'] = {
            'compute_ik_round_trip_p50_le_1.5x_empty':
                results['round_trip']['/compute_ik']['ratio_p50_to_empty'] <= 1.5,
            'compute_ik_same_success_as_solve_ik_and_0_false':
                moveit['solved'] == ours['solved'] and moveit['false_successes'] == 0
                and ours['false_successes'] == 0,
        }
        print(json.dumps({k: results[k] for k in ('round_trip', 'success', 'targets')},
                         indent=2))
        write_results(results, commands)
        failed = False
    finally:
        if client is not None:
            client.close()
        for process in processes:
            code = process.stop()
            if code not in (0, -signal.SIGINT) or failed:
                print(f'{process.command[0]} exit code {code}:\n{process.output[-2000:]}')
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
