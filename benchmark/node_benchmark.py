"""
Benchmark of the ik_service node over real ROS: service round trip and target following.

Protocol (issue 5):
- Round trip: a sync-style client (call_async, then wait on an event set by the future;
  its node spins in a SingleThreadedExecutor in a background thread) calls the node's
  /ik_service/solve on the bundled 2-link arm and on Panda (a second node under /panda),
  and an empty std_srvs/srv/Empty service served by a tiny separate rclpy process with the
  executor kind that serves the node's solve service (a SingleThreadedExecutor). Targets
  are FK of random configurations, seeds empty. Calls run in interleaved blocks, after a
  warm-up, all in the same run.
- Following: one unique reachable target at a time on ~/target_pose, latency until the
  JointState whose FK matches it arrives (ping-pong); then streams at 100, 500, 1000 and
  2000 Hz for a few seconds each: published vs answered, answered rate, and the latency of
  the first and last 10 % of the answered targets (a growing backlog makes the last larger).
- Success through the service (issue 14): every 6-7-DOF example arm, one node at a time,
  started with the shipped arm YAML (config/panda.yaml, its robot, base and tip overridden
  for the other arms, as `params_file:=` with `urdf:=` would), 2000 full 6-D targets from FK
  of random configurations, no seed (the node starts from its last solution), each checked
  by our own FK; with the first call's solve_time after start (the warm-up's effect).

The node processes, the client and the percentiles are ik_testing's (ik_testing.processes,
ik_testing.clients, ik_testing.numeric), as the tests use them.

Usage: .venv/bin/python benchmark/node_benchmark.py [--calls 2000] [--stream-seconds 3]
       [--success-calls 2000] [--only success]
       .venv/bin/python benchmark/node_benchmark.py --only solve_all [--solve-all-calls 500]
Writes benchmark/results/node.md and node.json (--only solve_all: node_solve_all.md and
node_solve_all.json). Loopback only, a private ROS domain.
"""

import argparse
import datetime
import json
import os
import signal
import sys
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)  # the support package ik_testing

from geometry_msgs.msg import PoseStamped  # noqa: E402, I100 - the repository is on the path
from ik_service.core.model import RobotModel  # noqa: E402
from ik_service.core.pinocchio_backend import PinocchioBackend  # noqa: E402
from ik_service.core.pose import pose_error  # noqa: E402
from ik_service.core.robots import example_robot, example_robot_data_dir  # noqa: E402
from ik_service.ros.conversions import CODE_NAMES, matrix_to_pose  # noqa: E402
from ik_service_interfaces.srv import SolveIK  # noqa: E402
from ik_testing.clients import CallingClient  # noqa: E402
from ik_testing.numeric import percentiles  # noqa: E402
from ik_testing.processes import ChildProcess, NodeProcess  # noqa: E402
from ik_testing.robots import CONFIG, TWO_LINK_URDF  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from shared import (  # noqa: E402
    command_block,
    machine_notes,
    private_ros_domain,
    relative_commands,
    target_lines,
)
from std_srvs.srv import Empty  # noqa: E402

RESULTS = os.path.join(REPO, 'benchmark', 'results')
ARM_CONFIG = os.path.join(REPO, 'config', 'panda.yaml')
EMPTY_SERVICE = '/node_benchmark/empty'
RATES = (100, 500, 1000, 2000)
MATCH_TOLERANCE = 1e-5  # [m] FK of a published solution vs its target (solver: 1e-6)


def run_empty_server():
    """Serve std_srvs/srv/Empty until SIGINT, spun like the node's solve service."""
    rclpy.init()
    node = None
    try:
        node = rclpy.create_node('empty_service')
        node.create_service(Empty, EMPTY_SERVICE, lambda request, response: response)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


class Robot:
    """A benchmark robot: its node's namespace, its model and FK for targets and checks."""

    def __init__(self, name, namespace, path, base, tip, extra_arguments=(), config=CONFIG):
        """Load the model of the base->tip chain."""
        self.name, self.namespace = name, namespace
        self.model = RobotModel.from_urdf_file(path, base, (tip,))
        self.backend = PinocchioBackend(self.model)
        self.config = config
        self.arguments = ['-r', f'__ns:={namespace}'] if namespace else []
        self.arguments += list(extra_arguments)

    def start(self, env):
        """Start this robot's ik_node (the solver timeout of its YAML) with `env`."""
        return NodeProcess(self.arguments, params_file=self.config, solver_timeout=None,
                           env=env)

    def random_tip_pose(self, rng):
        """Return the (4, 4) tip_in_base of a random configuration."""
        return self.backend.tip_poses(self.model.random_configuration(rng))[0]

    def tip_position(self, names, positions):
        """Return the tip position (3,) [m] of a JointState's names and positions."""
        by_name = dict(zip(names, positions))
        theta = np.array([by_name[joint] for joint in self.model.joint_names])
        return self.backend.tip_poses(theta)[0][:3, 3]


class BenchmarkClient(CallingClient):
    """The spinning CallingClient, with an inbox of joint states and calls that must answer."""

    def __init__(self):
        """Create the node and start spinning it."""
        super().__init__('node_benchmark')
        self.received = []
        self.answer = threading.Event()

    def ask(self, service, request, timeout=10.0):
        """Call through the rclpy service client `service`; return the response or raise."""
        response = self.send(service, request, timeout)
        if response is None:
            raise RuntimeError(f'{service.srv_name} did not answer within {timeout} s')
        return response

    def on_joint_state(self, message):
        """Keep the arrival time [s] and the joints of a JointState."""
        self.received.append((time.perf_counter(), tuple(message.name),
                              tuple(message.position)))
        self.answer.set()


def ik_request(tip_in_base):
    """Return a SolveIK request for a target pose, everything else left to the node."""
    request = SolveIK.Request()
    request.target.pose = matrix_to_pose(tip_in_base)
    return request


def round_trips(client, robots, calls, warmup, rng):
    """Time interleaved blocks of empty and IK calls; return the figures per service."""
    services = [('empty', client.node.create_client(Empty, EMPTY_SERVICE), None)]
    for robot in robots:
        services.append((robot.name, client.node.create_client(
            SolveIK, f'{robot.namespace}/ik_service/solve'), robot))
    for name, service, _ in services:
        if not service.wait_for_service(timeout_sec=30.0):
            raise RuntimeError(f'service of {name} not available')
    times = {name: [] for name, _, _ in services}
    failures = {name: 0 for name, _, _ in services}
    solve_times = {name: [] for name, _, _ in services}
    block = 100
    for start in range(-warmup, calls, block):
        for name, service, robot in services:
            count = min(block, calls - start)
            # built before the block, so every timed call has the same loop around it
            requests = [Empty.Request() if robot is None else ik_request(
                robot.random_tip_pose(rng)) for _ in range(count)]
            for request in requests:
                begin = time.perf_counter()
                response = client.ask(service, request)
                elapsed = time.perf_counter() - begin
                if start < 0:
                    continue
                times[name].append(elapsed)
                if robot is not None:
                    solve_times[name].append(response.solve_time)
                    failures[name] += not response.success
    empty_p50 = percentiles(times['empty'])['p50_ms']
    figures = {}
    for name, _, robot in services:
        figures[name] = percentiles(times[name])
        figures[name]['failures'] = failures[name]
        if solve_times[name]:
            figures[name]['node_solve_time_p50_ms'] = float(
                np.median(solve_times[name]) * 1e3)
        figures[name]['ratio_p50_to_empty'] = figures[name]['p50_ms'] / empty_p50
    return figures


def match_latencies(robot, sent, received):
    """
    Match each received JointState to the published target its FK reaches.

    sent: list of (time [s], target position (3,)); received: list of (time, names,
    positions). Returns the latencies [s] in arrival order and the count of unmatched.
    """
    if not sent or not received:
        return np.zeros(0), len(received)
    sent_times = np.array([t for t, _ in sent])
    sent_positions = np.array([p for _, p in sent])
    latencies, unmatched = [], 0
    for arrival, names, positions in received:
        reached = robot.tip_position(names, positions)
        distance = np.linalg.norm(sent_positions - reached, axis=1)
        candidates = np.flatnonzero((distance < MATCH_TOLERANCE) & (sent_times < arrival))
        if candidates.size:
            latencies.append(arrival - sent_times[candidates[-1]])
        else:
            unmatched += 1
    return np.array(latencies), unmatched


def wait_for_connection(client, publisher, topic, timeout=30.0):
    """Wait until the node subscribes to the target topic and publishes joint states."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if publisher.get_subscription_count() and client.node.count_publishers(topic):
            time.sleep(0.5)
            return
        time.sleep(0.05)
    raise RuntimeError(f'no connection on {topic}')


def publish_target(publisher, tip_in_base, sent):
    """Publish one target pose and keep (send time, target position)."""
    message = PoseStamped()
    message.pose = matrix_to_pose(tip_in_base)
    sent.append((time.perf_counter(), tip_in_base[:3, 3].copy()))
    publisher.publish(message)


def following(client, robot, pings, stream_seconds, rng):
    """Measure ping-pong target latency and streams at RATES; return the figures."""
    topic = f'{robot.namespace}/joint_states'
    publisher = client.node.create_publisher(
        PoseStamped, f'{robot.namespace}/ik_service/target_pose', 10)
    subscription = client.node.create_subscription(JointState, topic,
                                                   client.on_joint_state, 1000)
    wait_for_connection(client, publisher, topic)
    figures = {}
    try:
        sent = []
        client.received.clear()
        for _ in range(pings):
            client.answer.clear()
            publish_target(publisher, robot.random_tip_pose(rng), sent)
            client.answer.wait(1.0)
        time.sleep(0.2)
        latencies, unmatched = match_latencies(robot, sent, list(client.received))
        figures['ping'] = dict(percentiles(latencies), published=len(sent),
                               unmatched=unmatched)
        for rate in RATES:
            sent = []
            client.received.clear()
            count = int(rate * stream_seconds)
            poses = [robot.random_tip_pose(rng) for _ in range(count)]
            start = time.perf_counter()
            for index, pose in enumerate(poses):
                delay = start + index / rate - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                publish_target(publisher, pose, sent)
            duration = time.perf_counter() - start
            time.sleep(0.5)
            latencies, unmatched = match_latencies(robot, sent, list(client.received))
            tenth = max(1, len(latencies) // 10)
            first = float(np.median(latencies[:tenth]) * 1e3) if len(latencies) else None
            last = float(np.median(latencies[-tenth:]) * 1e3) if len(latencies) else None
            figures[f'stream_{rate}'] = dict(
                percentiles(latencies), rate_hz=rate, published=len(sent),
                published_rate_hz=len(sent) / duration, answered=int(len(latencies)),
                answered_rate_hz=len(latencies) / duration, unmatched=unmatched,
                first_10pct_p50_ms=first, last_10pct_p50_ms=last,
                growing_backlog=bool(first is None or last > 1.5 * first + 0.5))
    finally:
        client.node.destroy_subscription(subscription)
        client.node.destroy_publisher(publisher)
    return figures


# The 6-7-DOF example arms: (name, URDF path inside example-robot-data's robots/, base, tip).
ARMS = (
    ('panda', 'panda_description/urdf/panda.urdf', 'panda_link0', 'panda_hand_tcp'),
    ('ur5', 'ur_description/urdf/ur5_robot.urdf', 'base_link', 'ee_link'),
    ('xarm7', 'xarm_description/urdf/xarm7.urdf', 'link_base', 'link_eef'),
    ('kinova', 'kinova_description/robots/kinova.urdf', 'j2s6s200_link_base',
     'j2s6s200_end_effector'),
    ('z1', 'z1_description/urdf/z1.urdf', 'link00', 'gripperStator'),
    ('baxter', 'baxter_description/urdf/baxter.urdf', 'torso', 'right_gripper'),
    ('pr2', 'pr2_description/urdf/pr2.urdf', 'torso_lift_link', 'r_gripper_tool_frame'),
)


def arm_robot(name, relative, base, tip, restarts=None, namespace=None):
    """Return the Robot of an arm, its node started with the shipped arm YAML (in namespace)."""
    path = os.path.join(example_robot_data_dir(), relative)
    overrides = [] if name == 'panda' else [
        '-p', f'robot_description_file:={path}', '-p', f'base_frame:={base}',
        '-p', f'tip_frame:={tip}']
    if restarts is not None:
        overrides += ['-p', f'solver.max_restarts:={restarts}']
    return Robot(name, namespace or f'/success_{name}', path, base, tip, overrides,
                 config=ARM_CONFIG)


def success_rates(client, calls, rng, env, commands, restarts=None):
    """
    Solve `calls` reachable 6-D targets per arm through the service; return the figures.

    restarts: None for the shipped defaults, else the solver.max_restarts to compare with.
    """
    figures = {}
    for arm in ARMS:
        robot = arm_robot(*arm, restarts=restarts)
        process = robot.start(env)
        commands.append('  child: ' + ' '.join(process.command))
        try:
            service = client.node.create_client(SolveIK,
                                                f'{robot.namespace}/ik_service/solve')
            if not service.wait_for_service(timeout_sec=60.0):
                raise RuntimeError(f'{robot.name}: no service:\n{process.output}')
            # first: a target the mid-range seed already reaches (no iteration: the fixed
            # cost of a call), on the fresh node, then again warm
            home = robot.backend.tip_poses(robot.model.mid_configuration())[0]
            first, again = (client.ask(service, ik_request(home)).solve_time
                            for _ in range(2))
            targets = [robot.random_tip_pose(rng) for _ in range(calls)]
            codes, times, wrong = {}, [], 0
            for target in targets:
                response = client.ask(service, ik_request(target))
                times.append(response.solve_time)
                codes[response.error_code] = codes.get(response.error_code, 0) + 1
                if response.success:
                    theta = np.array(response.positions)
                    error = pose_error(robot.backend.tip_poses(theta)[0], target)
                    wrong += not (np.linalg.norm(error[:3]) <= MATCH_TOLERANCE
                                  and np.linalg.norm(error[3:]) <= MATCH_TOLERANCE)
            solved = codes.get(SolveIK.Response.SUCCESS, 0)
            figures[robot.name] = dict(
                percentiles(times), joints=robot.model.m, calls=calls, solved=solved,
                success_percent=100.0 * solved / calls, false_successes=wrong,
                failures={CODE_NAMES.get(code, str(code)): count
                          for code, count in codes.items() if code != SolveIK.Response.SUCCESS},
                first_call_solve_time_ms=first * 1e3, second_call_solve_time_ms=again * 1e3)
            print(f"{robot.name}: {figures[robot.name]['success_percent']:.2f} % of {calls}")
        finally:
            client.node.destroy_client(service)
            code = process.stop()
            if code not in (0, -signal.SIGINT):
                print(f'{robot.name} node exit code {code}:\n{process.output[-2000:]}')
    return figures


def success_table(figures):
    """Return the success figures as a Markdown table."""
    lines = ['| arm | joints | calls | solved | success | false successes | failures | '
             'solve_time p50 [ms] | p99 [ms] | max [ms] | first / second call [ms] |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for name, row in figures.items():
        failures = ', '.join(f'{code} {count}' for code, count in row['failures'].items())
        lines.append(f"| {name} | {row['joints']} | {row['calls']} | {row['solved']} | "
                     f"{row['success_percent']:.2f} % | {row['false_successes']} | "
                     f"{failures or '-'} | {row['p50_ms']:.3f} | {row['p99_ms']:.3f} | "
                     f"{row['max_ms']:.2f} | {row['first_call_solve_time_ms']:.2f} / "
                     f"{row['second_call_solve_time_ms']:.2f} |")
    return '\n'.join(lines)


def table(results):
    """Return the figures as Markdown tables."""
    lines = ['| service | calls | p50 [ms] | p99 [ms] | max [ms] | p50 / empty p50 | '
             'failures | solve_time p50 [ms] |', '|---|---|---|---|---|---|---|---|']
    for name, row in results['round_trip'].items():
        lines.append(f"| {name} | {row['n']} | {row['p50_ms']:.3f} | {row['p99_ms']:.3f} | "
                     f"{row['max_ms']:.2f} | {row['ratio_p50_to_empty']:.2f} | "
                     f"{row['failures']} | {row.get('node_solve_time_p50_ms', 0.0):.3f} |")
    lines += ['', '| robot | run | published | pub. rate [Hz] | answered | answered rate [Hz] '
              '| p50 [ms] | p99 [ms] | first 10% p50 [ms] | last 10% p50 [ms] | '
              'growing backlog |', '|---|---|---|---|---|---|---|---|---|---|---|']
    for robot, runs in results['following'].items():
        ping = runs['ping']
        lines.append(f"| {robot} | ping-pong | {ping['published']} | - | {ping.get('n', 0)} "
                     f"| - | {ping.get('p50_ms', float('nan')):.3f} | "
                     f"{ping.get('p99_ms', float('nan')):.3f} | - | - | - |")
        for rate in RATES:
            row = runs[f'stream_{rate}']
            lines.append(
                f"| {robot} | {rate} Hz | {row['published']} | {row['published_rate_hz']:.0f} "
                f"| {row['answered']} | {row['answered_rate_hz']:.0f} | "
                f"{row.get('p50_ms', float('nan')):.3f} | "
                f"{row.get('p99_ms', float('nan')):.3f} | "
                f"{row['first_10pct_p50_ms'] or float('nan'):.3f} | "
                f"{row['last_10pct_p50_ms'] or float('nan'):.3f} | "
                f"{'yes' if row['growing_backlog'] else 'no'} |")
    return '\n'.join(lines)


def verdicts(results):
    """Return the targets of issues 5 and 14 as {name: bool}."""
    round_trip = results['round_trip']
    return {
        'success_ge_99.9_percent_every_6_7_dof_arm': all(
            row['success_percent'] >= 99.9 and row['false_successes'] == 0
            for row in results['success'].values()),
        'round_trip_p50_le_1.5x_empty': all(
            row['ratio_p50_to_empty'] <= 1.5 for name, row in round_trip.items()
            if name != 'empty'),
        '1khz_stream_no_growing_backlog': all(
            not runs['stream_1000']['growing_backlog'] for runs in
            results['following'].values()),
    }


def solve_all_figures(client, calls, rng, env, commands):
    """
    Return the solve_all figures on UR5: the service's own time and the round trip per call.

    A UR5 node (6-D, the arm YAML), `calls` FK targets of random configurations, mid-range
    seed; against ClosedForm.solve_all of the same targets in this process (the core's own
    time), taking turns call by call. Medians over every call, and over the calls with 200
    or more in-limit solutions (the issue's pose had 229).
    """
    from ik_service.analytic import closed_form_for
    from ik_service_interfaces.srv import SolveAll

    path, base, tips = example_robot('ur5')
    robot = arm_robot('ur5', os.path.relpath(path, example_robot_data_dir()), base, tips[0],
                      namespace='/solve_all_ur5')
    closed_form = closed_form_for(robot.model)
    mid = robot.model.mid_configuration()
    process = robot.start(env)
    commands.append('  child: ' + ' '.join(process.command))
    rows = []
    try:
        service = client.client(SolveAll, f'{robot.namespace}/ik_service/solve_all')
        if not service.wait_for_service(timeout_sec=60.0):
            raise RuntimeError(f'no solve_all service:\n{process.output}')
        for index in range(calls + 20):
            pose = robot.random_tip_pose(rng)
            request = SolveAll.Request(seed_names=list(robot.model.joint_names),
                                       seed_positions=mid.tolist())
            request.target.pose = matrix_to_pose(pose)
            start = time.perf_counter()
            solutions = closed_form.solve_all(pose, seed=mid)
            inside = time.perf_counter() - start
            start = time.perf_counter()
            response = client.ask(service, request)
            trip = time.perf_counter() - start
            if index >= 20:  # warm-up
                rows.append((response.count, len(solutions), response.solve_time, inside,
                             trip))
    finally:
        process.stop()
    rows = np.array(rows)
    figures = {'calls': calls}
    for name, chosen in (('every call', rows), ('200+ solutions', rows[rows[:, 0] >= 200])):
        figures[name] = {
            'calls': len(chosen), 'solutions': float(np.median(chosen[:, 0])),
            'same_count_in_process': bool(np.all(chosen[:, 0] == chosen[:, 1])),
            'service_ms': 1e3 * float(np.median(chosen[:, 2])),
            'in_process_ms': 1e3 * float(np.median(chosen[:, 3])),
            'round_trip_ms': 1e3 * float(np.median(chosen[:, 4]))}
    return figures


def solve_all_table(figures):
    """Return the markdown table of `solve_all_figures`."""
    lines = ['| calls | n | solutions (median) | service solve_time ms | in process ms | '
             'service - in process ms | round trip ms |', '|---|---|---|---|---|---|---|']
    for name in ('every call', '200+ solutions'):
        row = figures[name]
        lines.append(f"| {name} | {row['calls']} | {row['solutions']:.0f} | "
                     f"{row['service_ms']:.3f} | {row['in_process_ms']:.3f} | "
                     f"{row['service_ms'] - row['in_process_ms']:.3f} | "
                     f"{row['round_trip_ms']:.3f} |")
    return '\n'.join(lines)


def write_solve_all(figures, commands):
    """Write node_solve_all.md and node_solve_all.json into benchmark/results."""
    with open(os.path.join(RESULTS, 'node_solve_all.json'), 'w') as output:
        json.dump(dict(figures, machine=machine_notes(), commands=relative_commands(commands)),
                  output, indent=2)
    with open(os.path.join(RESULTS, 'node_solve_all.md'), 'w') as output:
        output.write(f"""# solve_all through the node (UR5)

A UR5 node with the arm YAML (6-D), {figures['calls']} targets (FK of random configurations),
the mid-range seed; the service's own time is the response's solve_time (the request's
stages, the closed form with its FK verification, the response built), against
ClosedForm.solve_all of the same target in the client's process (taking turns call by call),
and the client's round trip (with rclpy's serialisation of the JointState[] both ways).
Medians. Machine: {machine_notes()['cpu']}, {os.cpu_count()} cores, shared.

{solve_all_table(figures)}

{command_block(commands)}""")


def write_results(results, commands):
    """Write node.json and node.md into benchmark/results."""
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, 'node.json'), 'w') as output:
        json.dump(dict(results, commands=relative_commands(commands)), output, indent=2)
    machine = results['machine']
    targets = target_lines(results['targets'])
    text = f"""# ik_service node benchmark

Date: {results['date']}. Machine: {machine['cpu']}, {machine['cores']} cores (shared by the
client, both ik nodes and the empty server), Python {machine['python']}, {machine['system']},
RMW {machine['rmw']}, commit {machine['commit']}, load average at start
{machine['load_average_at_start']}. Loopback discovery, private ROS domain.

Round trip: a sync-style client (call_async, wait on the future; its node spun by a
SingleThreadedExecutor in a thread), {results['parameters']['calls']} calls per service after
{results['parameters']['warmup']} warm-up calls, interleaved in blocks of 100 (a block's requests
are built before it is timed). Targets are
FK of random configurations; seeds are empty (the node starts from its last solution).
The empty service is std_srvs/srv/Empty in a separate rclpy process, spun as the node spins
its solve service (a SingleThreadedExecutor, no wait timeout).

Following: ping-pong = one target at a time, latency from publish to the JointState whose FK
matches it (within {MATCH_TOLERANCE} m). Streams of random reachable targets for
{results['parameters']['stream_seconds']} s per rate; the node keeps only the newest target
(depth 1), so answered < published is expected. Growing backlog: the median latency of the
last 10 % of answered targets exceeds 1.5 x that of the first 10 % plus 0.5 ms.

{table(results)}

Success through the service with the shipped arm defaults (config/panda.yaml: 0.05 s timeout,
restarts until the timeout, 6-D), {results['parameters']['success_calls']} reachable targets
per arm (FK of random configurations), no seed: the node starts from its last solution. A
success is checked by our own FK (within {MATCH_TOLERANCE} m and rad). First / second call:
the solve_time of the first call after start and of the same call again, a target the
mid-range seed already reaches (the fixed cost of a call; the node warms its solving
threads when it loads a robot, so the first is not slower).

{success_table(results['success'])}

Targets:
{targets}

{command_block(commands)}"""
    with open(os.path.join(RESULTS, 'node.md'), 'w') as output:
        output.write(text)


def main():
    """Start the servers, run the measurements, print and write the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--calls', type=int, default=2000)
    parser.add_argument('--warmup', type=int, default=200)
    parser.add_argument('--pings', type=int, default=500)
    parser.add_argument('--stream-seconds', type=float, default=3.0)
    parser.add_argument('--success-calls', type=int, default=2000)
    parser.add_argument('--only', choices=('success', 'solve_all'),
                        help='run one section and print it, writing no results')
    parser.add_argument('--solve-all-calls', type=int, default=500)
    parser.add_argument('--restarts', type=int, default=None,
                        help='with --only success: solver.max_restarts instead of the '
                        'shipped default (10 was the former one)')
    parser.add_argument('--empty-server', action='store_true', help=argparse.SUPPRESS)
    arguments = parser.parse_args()
    if arguments.empty_server:
        run_empty_server()
        return
    commands = [private_ros_domain()]
    rng = np.random.default_rng(0)
    panda_path, panda_base, panda_tips = example_robot('panda')
    robots = [
        Robot('two_link', '', TWO_LINK_URDF, 'base_link', 'tool0'),
        Robot('panda', '/panda', panda_path, panda_base, panda_tips[0], config=ARM_CONFIG),
    ]
    env = dict(os.environ)
    processes = []
    client = None
    rclpy.init()
    failed = True
    if arguments.only == 'success':
        client = BenchmarkClient()
        try:
            print(success_table(success_rates(client, arguments.success_calls, rng, env,
                                              commands, arguments.restarts)))
        finally:
            client.close()
            rclpy.try_shutdown()
        return
    if arguments.only == 'solve_all':
        client = BenchmarkClient()
        try:
            figures = solve_all_figures(client, arguments.solve_all_calls, rng, env, commands)
            print(solve_all_table(figures))
            write_solve_all(figures, commands)
        finally:
            client.close()
            rclpy.try_shutdown()
        return
    try:
        for robot in robots:
            processes.append(robot.start(env))
        processes.append(ChildProcess([sys.executable, os.path.abspath(__file__),
                                       '--empty-server'], env))
        commands += ['  child: ' + ' '.join(process.command) for process in processes]
        client = BenchmarkClient()
        results = {'date': datetime.datetime.now().astimezone().isoformat(timespec='seconds'),
                   'machine': machine_notes(), 'parameters': {
                       'calls': arguments.calls, 'warmup': arguments.warmup,
                       'pings': arguments.pings, 'stream_seconds': arguments.stream_seconds,
                       'success_calls': arguments.success_calls}}
        results['round_trip'] = round_trips(client, robots, arguments.calls,
                                            arguments.warmup, rng)
        results['following'] = {robot.name: following(client, robot, arguments.pings,
                                                      arguments.stream_seconds, rng)
                                for robot in robots}
        for process in processes:
            if process.process.poll() is not None:
                raise RuntimeError(f'{process.command[0]} exited with '
                                   f'{process.process.returncode}:\n{process.output}')
        for process in processes:
            process.stop()
        results['success'] = success_rates(client, arguments.success_calls, rng, env,
                                           commands)
        results['targets'] = verdicts(results)
        print(table(results))
        print(success_table(results['success']))
        for name, met in results['targets'].items():
            print(f"{name}: {'met' if met else 'NOT met'}")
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
