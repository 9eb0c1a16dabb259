"""
Reliability of the ik_service node under bad input, load and faults: the long profiles.

Protocol (issue 6), every phase against real ik_node processes over loopback ROS:
- fuzz: hypothesis-generated SolveIK requests (ik_testing/reliability.py, the same
  strategies as the CI test, randomized with a fixed seed) on the 2-link arm and on Panda,
  and generated target poses on the topic; each answer judged (known code, message,
  the invalid field's code, every success checked by FK and joint limits);
- load: several concurrent clients, each its own rclpy node and thread, thousands of calls,
  replies counted; a 1 kHz target stream for --stream-seconds, every joint state matched
  by FK to the target it answers: latency p50/p99, first vs last 10 %, the node's VmRSS;
- faults: invalid parameter values (each rejected, the same answer afterwards), the robot
  swapped mid-stream between robots with other joint names (plus a broken URDF), broken
  URDFs on the topic, SIGKILL and restart while clients keep calling.
False successes are counted across every phase; the target is zero.

The nodes run with the solver timeout of their parameters (config/ik_service.yaml: 50 ms;
Panda's node the same), not the tests' generous one.

Hardening (issue 11, `--suite hardening`, results in reliability_hardening.md/json): the
load time and its cross-check share per robot; parameter replies while
robot_description_file names a FIFO, /dev/zero, a 64 MiB file, a Latin-1 file, a directory;
a PR2 node's RSS over 10,000 distinct tip combinations; a 1 kHz Panda stream under a CPU hog
the script starts and stops (latency first/last 10 %, split into the node's part and the
recorder's own queue); 4 client processes x 2,500 calls at the default reply QoS and at 100.

Usage: .venv/bin/python benchmark/reliability.py [--suite all|classic|hardening]
[--fuzz-cases 10000] [--stream-seconds 60] [--tip-combinations 10000] [--hog-seconds 30]
Writes benchmark/results/reliability.md and reliability.json (classic) and
reliability_hardening.md and .json (hardening). Loopback only, a private ROS domain.
"""

import argparse
import datetime
import itertools
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)  # the support package ik_testing

from geometry_msgs.msg import PoseStamped  # noqa: E402, I100 - the repository is on the path
from hypothesis import given  # noqa: E402
from ik_service.core import IKError  # noqa: E402
from ik_service.core.robots import (  # noqa: E402
    example_robot, example_robot_data_dir, EXAMPLE_ROBOTS,
)
from ik_service.core.urdf import read_urdf_file  # noqa: E402
from ik_service.session import RobotSession  # noqa: E402
from ik_service_interfaces.srv import SolveIK  # noqa: E402
from ik_testing import judge as checks  # noqa: E402
from ik_testing import reliability as support  # noqa: E402
from ik_testing.clients import CallingClient, KEEP_ALL_REPLIES  # noqa: E402
from ik_testing.numeric import percentiles  # noqa: E402
from ik_testing.processes import NodeProcess, topic_node  # noqa: E402
from ik_testing.robots import three_link_urdf, TWO_LINK_URDF, two_link_xml  # noqa: E402
import numpy as np  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
import rclpy  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from shared import machine_notes  # noqa: E402

RESULTS = os.path.join(REPO, 'benchmark', 'results')
PANDA_PATH, PANDA_BASE, PANDA_TIPS = example_robot('panda')


class Tally:
    """Counts shared by every phase: crashes, lost replies, false successes."""

    def __init__(self):
        """Start from zero."""
        self.crashes = []
        self.false_successes = 0
        self.examples = []

    def node_stopped(self, name, node, code):
        """Record a node whose exit was not the clean one."""
        if code != 0 or 'Traceback' in node.output:
            self.crashes.append(f'{name}: exit {code}; {node.output[-2000:]}')

    def node_alive(self, name, node):
        """Record a node that died while it should serve; return whether it is alive."""
        alive = node.process.poll() is None
        if not alive:
            self.crashes.append(f'{name}: died with {node.process.returncode}; '
                                f'{node.output[-2000:]}')
        return alive

    def problems(self, found, limit=20):
        """Count the false successes among judged problems; keep a few examples."""
        for problem in found:
            self.false_successes += 'false success' in problem
            if len(self.examples) < limit:
                self.examples.append(problem)


def rss_kib(pid):
    """Return VmRSS [KiB] of a process from /proc/<pid>/status."""
    with open(f'/proc/{pid}/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    raise RuntimeError(f'no VmRSS for {pid}')


def fuzz_service(client, service, check, cases, random_seed, tally, time_limit):
    """Run `cases` generated requests; return the phase's figures."""
    figures = {'cases': 0, 'replies': 0, 'lost': 0, 'judged_problems': 0, 'codes': {}}
    deadline = time.monotonic() + time_limit

    @support.long_profile(cases, random_seed)
    @given(case=support.solve_cases(check))
    def run(case):
        if time.monotonic() > deadline or not rclpy.ok():
            return
        figures['cases'] += 1
        response = client.call(SolveIK, service, case.request, timeout=30.0)
        if response is None:
            figures['lost'] += 1
            return
        figures['replies'] += 1
        name = checks.ERROR_CODES.get(response.error_code, str(response.error_code))
        figures['codes'][name] = figures['codes'].get(name, 0) + 1
        found = checks.judge(check, case, response)
        if found:
            figures['judged_problems'] += 1
            tally.problems([f'{p} <- {case!r}' for p in found])

    run()
    return figures


def fuzz_topic(client, namespace, check, cases, random_seed, time_limit):
    """Publish `cases` generated target poses; match every joint state published."""
    recorder = support.StreamRecorder(client.node, namespace)
    deadline = time.monotonic() + time_limit
    try:
        limit = time.monotonic() + 30.0
        while not recorder.connected() and time.monotonic() < limit:
            time.sleep(0.05)
        usable = support.publish_targets(
            recorder, check, support.long_profile(cases, random_seed), pause=0.001,
            stop=lambda: time.monotonic() > deadline or not rclpy.ok())
        time.sleep(1.0)
        sent, received = recorder.snapshot()
    finally:
        recorder.close()
    _, unmatched, _, problems = checks.match_joint_states([check], usable, received)
    if unmatched:  # which message, usable or not, did the unmatched joint states answer?
        _, _, _, everything = checks.match_joint_states([check], sent, received)
        problems.append(f'{len(everything)} unmatched even against every message sent')
        for arrival, names, joints in received:
            reached = check.fk(np.array(joints), check.tip_frame)[:3, 3]
            for _, message in sent:
                p = message.pose.position
                if np.linalg.norm(np.array([p.x, p.y, p.z]) - reached) < 1e-5:
                    if not any(m is message for _, m in usable):
                        problems.append(f'answered an unusable message: {message}')
                    break
    return {'published': len(sent), 'usable': len(usable), 'joint_states': len(received),
            'unmatched': unmatched, 'problems': problems[:10]}


def stream(client, node, check, rate_hz, seconds, rng_seed=3):
    """Stream unique planar targets at `rate_hz`; latency, backlog and RSS figures."""
    rng = np.random.default_rng(rng_seed)
    recorder = support.StreamRecorder(client.node, '/rrel_stream')
    rss = []
    try:
        limit = time.monotonic() + 30.0
        while not recorder.connected() and time.monotonic() < limit:
            time.sleep(0.05)
        for _ in range(200):  # warm-up, not measured
            recorder.publish(support.planar_target(rng))
            time.sleep(0.002)
        time.sleep(1.0)
        warm_sent, warm_received = recorder.snapshot()
        rss.append((0.0, rss_kib(node.process.pid)))
        count = int(rate_hz * seconds)
        start = time.perf_counter()
        next_sample = 5.0
        for index in range(count):
            delay = start + index / rate_hz - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            recorder.publish(support.planar_target(rng))
            elapsed = time.perf_counter() - start
            if elapsed >= next_sample:
                rss.append((round(elapsed, 1), rss_kib(node.process.pid)))
                next_sample += 5.0
        duration = time.perf_counter() - start
        time.sleep(1.0)
        rss.append((round(time.perf_counter() - start, 1), rss_kib(node.process.pid)))
        sent, received = recorder.snapshot()
    finally:
        recorder.close()
    sent, received = sent[len(warm_sent):], received[len(warm_received):]
    latencies, unmatched, _, problems = checks.match_joint_states([check], sent, received)
    tenth = max(1, len(latencies) // 10)
    figures = dict(percentiles(latencies), rate_hz=rate_hz, seconds=round(duration, 2),
                   published=len(sent), published_rate_hz=len(sent) / duration,
                   answered=len(received), answered_rate_hz=len(received) / duration,
                   unmatched=unmatched, problems=problems[:10], rss_kib=rss)
    if len(latencies):
        figures['first_10pct_p50_ms'] = float(np.median(latencies[:tenth]) * 1e3)
        figures['last_10pct_p50_ms'] = float(np.median(latencies[-tenth:]) * 1e3)
        figures['p50_by_tenth_ms'] = [round(float(np.median(chunk)) * 1e3, 3)
                                      for chunk in np.array_split(latencies, 10)]
        figures['queue_grows'] = bool(figures['last_10pct_p50_ms']
                                      > 1.5 * figures['first_10pct_p50_ms'] + 0.5)
    return figures


def parameter_rejections(client, service, node_name):
    """Set every bad value of the CI test; count rejections and unchanged answers."""
    figures = {'tried': 0, 'rejected_with_reason': 0, 'answer_unchanged': 0}

    def answer():
        response = client.call(SolveIK, service, support.reference_request(), timeout=30.0)
        return response and (response.message, tuple(response.positions),
                             response.iterations)

    before = answer()
    for name, value in support.BAD_PARAMETERS:
        request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
        response = client.call(SetParameters, f'{node_name}/set_parameters', request)
        figures['tried'] += 1
        result = response.results[0] if response else None
        figures['rejected_with_reason'] += bool(result and not result.successful
                                                and result.reason.strip())
        figures['answer_unchanged'] += answer() == before
    values = client.call(GetParameters, f'{node_name}/get_parameters',
                         GetParameters.Request(names=['solver.method']))
    figures['method_after'] = values.values[0].string_value if values else None
    return figures


def run_phase(tally, results, name, function):
    """Run one phase, timing it; keep its figures under `name`."""
    began = time.monotonic()
    print(f'== {name}', flush=True)
    figures = function()
    figures['wall_s'] = round(time.monotonic() - began, 1)
    results[name] = figures
    print(json.dumps({k: v for k, v in figures.items() if k not in ('problems', 'output')},
                     default=str)[:600], flush=True)


def main():
    """Run the suites asked for; each writes its results."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--fuzz-cases', type=int, default=10000,
                        help='generated service requests on the 2-link arm')
    parser.add_argument('--panda-cases', type=int, default=1500,
                        help='generated service requests on Panda')
    parser.add_argument('--topic-cases', type=int, default=3000)
    parser.add_argument('--clients', type=int, default=4)
    parser.add_argument('--calls', type=int, default=1000, help='per client')
    parser.add_argument('--rate', type=int, default=1000, help='target stream [Hz]')
    parser.add_argument('--stream-seconds', type=float, default=60.0)
    parser.add_argument('--kill-cycles', type=int, default=3)
    parser.add_argument('--domain-id', type=int,
                        default=random.Random(os.getpid()).randint(150, 200),
                        help='private ROS domain (the tests use 1-100)')
    parser.add_argument('--suite', choices=('all', 'classic', 'hardening'), default='all',
                        help='classic: the issue 6 phases (reliability.md); hardening: the '
                        'issue 11 profiles (reliability_hardening.md)')
    parser.add_argument('--tip-combinations', type=int, default=10000,
                        help='distinct tip combinations sent to the PR2 node')
    parser.add_argument('--hog-seconds', type=float, default=30.0,
                        help='1 kHz Panda stream under a CPU hog [s]')
    parser.add_argument('--qos-processes', type=int, default=4)
    parser.add_argument('--qos-calls', type=int, default=2500, help='per process')
    parser.add_argument('--client-worker', nargs=4, metavar=('SERVICE', 'CALLS', 'SEED',
                                                             'DEPTH'),
                        help=argparse.SUPPRESS)  # one client process of default_qos_clients
    arguments = parser.parse_args()
    if arguments.client_worker:
        print(json.dumps(client_worker(*arguments.client_worker)), flush=True)
        return
    # read by rclpy.init() here and inherited by every ik_node started below
    os.environ['ROS_DOMAIN_ID'] = str(arguments.domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if arguments.suite in ('all', 'hardening'):
        run_hardening(arguments)
    if arguments.suite in ('all', 'classic'):
        run_classic(arguments)


def run_classic(arguments):
    """Run the issue 6 phases, then write reliability.md and reliability.json."""
    rclpy.init()
    tally = Tally()
    results = {'date': datetime.datetime.now().isoformat(timespec='seconds'),
               'machine': machine_notes(), 'parameters': vars(arguments)}
    two_link = checks.RobotCheck.from_file(TWO_LINK_URDF, orientation_weight=0.0)
    panda = checks.RobotCheck.from_file(PANDA_PATH, PANDA_BASE, PANDA_TIPS[0],
                                        orientation_weight=1.0)
    three_link = checks.RobotCheck(three_link_urdf())
    two_link_text = two_link_xml()
    client = CallingClient(f'reliability_benchmark_{os.getpid()}')
    nodes = {}
    try:
        nodes['fuzz'] = NodeProcess(['-r', '__ns:=/rrel'], solver_timeout=None)
        nodes['panda'] = NodeProcess(['-r', '__ns:=/rrel_panda',
                                      '-p', f'robot_description_file:={PANDA_PATH}',
                                      '-p', f'base_frame:={PANDA_BASE}',
                                      '-p', f'tip_frame:={PANDA_TIPS[0]}',
                                      '-p', 'solver.orientation_weight:=1.0'],
                                     solver_timeout=None)
        nodes['stream'] = NodeProcess(['-r', '__ns:=/rrel_stream'], solver_timeout=None)
        time.sleep(2.0)
        fuzz_rss = rss_kib(nodes['fuzz'].process.pid)

        run_phase(tally, results, 'fuzz_service_two_link', lambda: fuzz_service(
            client, '/rrel/ik_service/solve', two_link, arguments.fuzz_cases, 2026, tally,
            900.0))
        results['fuzz_service_two_link']['rss_kib_start_end'] = [
            fuzz_rss, rss_kib(nodes['fuzz'].process.pid)]
        run_phase(tally, results, 'fuzz_service_panda', lambda: fuzz_service(
            client, '/rrel_panda/ik_service/solve', panda, arguments.panda_cases, 2027, tally,
            600.0))
        run_phase(tally, results, 'fuzz_topic_two_link', lambda: fuzz_topic(
            client, '/rrel', two_link, arguments.topic_cases, 2028, 300.0))
        for name in ('fuzz', 'panda'):
            tally.node_alive(name, nodes[name])
        run_phase(tally, results, 'concurrent_clients', lambda: support.concurrent_calls(
            two_link, '/rrel/ik_service/solve', arguments.clients, arguments.calls,
            timeout=30.0, time_limit=900.0))
        tally.problems([p for found in results['concurrent_clients'].pop('problems')
                        for p in found])
        run_phase(tally, results, 'stream', lambda: stream(
            client, nodes['stream'], two_link, arguments.rate, arguments.stream_seconds))
        tally.false_successes += results['stream']['unmatched']
        run_phase(tally, results, 'parameters_phase', lambda: parameter_rejections(
            client, '/rrel/ik_service/solve', '/rrel/ik_service'))
        for name in ('fuzz', 'panda', 'stream'):
            tally.node_alive(name, nodes[name])
            node = nodes.pop(name)
            tally.node_stopped(name, node, node.stop(signal.SIGINT))

        nodes['swap'] = topic_node('/rrel_swap', solver_timeout=None)
        run_phase(tally, results, 'swap_mid_stream', lambda: support.stream_during_swaps(
            client.node, '/rrel_swap', [two_link, three_link], [two_link_text,
                                                                three_link_urdf()],
            rate_hz=500, seconds=15.0, swap_period=0.5, broken=support.BROKEN_URDFS[:3]))
        tally.false_successes += results['swap_mid_stream']['unmatched']
        results['swap_mid_stream']['problems'] = results['swap_mid_stream']['problems'][:10]
        tally.node_alive('swap', nodes['swap'])
        node = nodes.pop('swap')
        tally.node_stopped('swap', node, node.stop(signal.SIGINT))

        nodes['broken'] = topic_node('/rrel_broken', solver_timeout=None)
        publisher = client.node.create_publisher(
            support.String, '/rrel_broken/robot_description', support.LATCHED)
        publisher.publish(support.String(data=two_link_text))
        time.sleep(3.0)
        client.node.destroy_publisher(publisher)
        run_phase(tally, results, 'broken_urdfs', lambda: support.broken_urdfs_keep_serving(
            client, '/rrel_broken', two_link, lambda: nodes['broken'].output))
        tally.problems(results['broken_urdfs']['problems'])
        tally.node_alive('broken', nodes['broken'])
        node = nodes.pop('broken')
        tally.node_stopped('broken', node, node.stop(signal.SIGINT))

        cycles = []
        for cycle in range(arguments.kill_cycles):
            figures = support.kill_and_restart(
                lambda: NodeProcess(['-r', '__ns:=/rrel_kill'], solver_timeout=None), two_link,
                '/rrel_kill/ik_service/solve', clients=3, seconds_before=3.0,
                seconds_down=1.0, seconds_after=3.0, rng_seed=100 * cycle)
            tally.problems([p for found in figures.pop('problems') for p in found])
            output = figures.pop('output')
            if 'Traceback' in output:
                tally.crashes.append(f'kill cycle {cycle}: {output[-2000:]}')
            cycles.append(figures)
        results['kill_and_restart'] = {
            key: sum(c[key] for c in cycles) for key in cycles[0] if key != 'kill_code'}
        results['kill_and_restart']['cycles'] = len(cycles)
        results['kill_and_restart']['kill_codes'] = [c['kill_code'] for c in cycles]
    finally:
        for name, node in nodes.items():
            tally.node_stopped(name, node, node.stop(signal.SIGINT))
        client.close()
        rclpy.try_shutdown()

    results['summary'] = summary(results, tally)
    results['crashes'] = tally.crashes
    results['problem_examples'] = tally.examples
    write_results(results)


def summary(results, tally):
    """Return the headline figures."""
    fuzz = [results['fuzz_service_two_link'], results['fuzz_service_panda']]
    topic = results['fuzz_topic_two_link']
    load = results['concurrent_clients']
    flow = results['stream']
    return {
        'cases_tried': sum(f['cases'] for f in fuzz) + topic['published'],
        'service_cases': sum(f['cases'] for f in fuzz),
        'topic_cases': topic['published'],
        'judged_problems': sum(f['judged_problems'] for f in fuzz) + topic['unmatched'],
        'crashes': len(tally.crashes),
        'internal_errors': sum(f['codes'].get('FAILURE', 0) for f in fuzz),
        'replies_lost': sum(f['lost'] for f in fuzz) + load['lost'],
        'concurrent_calls': load['calls'], 'concurrent_replies': load['replies'],
        'false_successes': tally.false_successes + topic['unmatched'],
        'stream_p50_ms': flow.get('p50_ms'), 'stream_p99_ms': flow.get('p99_ms'),
        'stream_first_10pct_p50_ms': flow.get('first_10pct_p50_ms'),
        'stream_last_10pct_p50_ms': flow.get('last_10pct_p50_ms'),
        'stream_queue_grows': flow.get('queue_grows'),
        'rss_start_kib': flow['rss_kib'][0][1], 'rss_end_kib': flow['rss_kib'][-1][1],
    }


def write_results(results):
    """Write reliability.json and reliability.md into benchmark/results."""
    os.makedirs(RESULTS, exist_ok=True)
    command = (f"ROS_DOMAIN_ID={results['machine']['ros_domain_id']} "
               'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python '
               'benchmark/reliability.py ' + ' '.join(
                   f'--{k.replace("_", "-")} {v}' for k, v in results['parameters'].items()))
    results['command'] = command
    with open(os.path.join(RESULTS, 'reliability.json'), 'w') as output:
        json.dump(results, output, indent=2, default=str)
    s, m = results['summary'], results['machine']
    flow, load = results['stream'], results['concurrent_clients']
    rows = [(name, results[name]) for name in ('fuzz_service_two_link', 'fuzz_service_panda')]
    fuzz_lines = '\n'.join(
        f"| {name} | {f['cases']} | {f['replies']} | {f['lost']} | {f['judged_problems']} | "
        + ', '.join(f'{k} {v}' for k, v in sorted(f['codes'].items())) + ' |'
        for name, f in rows)
    topic = results['fuzz_topic_two_link']
    kill = results['kill_and_restart']
    swap = results['swap_mid_stream']
    broken = results['broken_urdfs']
    params = results['parameters']
    rss = ', '.join(f'{t:g} s: {v / 1024:.1f}' for t, v in flow['rss_kib'])
    tried = f"{s['cases_tried']} ({s['service_cases']} + {s['topic_cases']})"
    latency = f"{s['stream_p50_ms']:.2f} / {s['stream_p99_ms']:.2f}"
    backlog = (f"{s['stream_first_10pct_p50_ms']:.2f} / {s['stream_last_10pct_p50_ms']:.2f}; "
               + ('yes' if s['stream_queue_grows'] else 'no'))
    memory = f"{s['rss_start_kib'] / 1024:.1f} / {s['rss_end_kib'] / 1024:.1f}"
    examples = '\n'.join(f'- {e[:400]}' for e in results['problem_examples']) or '- none'
    text = f"""# ik_service reliability (issue 6)

Date: {results['date']}. Machine: {m['cpu']}, {m['cores']} cores (shared by the client, the
nodes and any other work: load average at start {m['load_average_at_start']}), Python
{m['python']}, commit {m['commit']}. Loopback discovery, ROS domain {m['ros_domain_id']}.

## Headline

| figure | value |
|---|---|
| cases tried (service + topic fuzz) | {tried} |
| judged problems (wrong code, missing message, ...) | {s['judged_problems']} |
| crashes (a node died or did not exit cleanly) | {s['crashes']} |
| internal errors (FAILURE answers, caught by the node) | {s['internal_errors']} |
| replies lost (fuzz + concurrent clients) | {s['replies_lost']} |
| false successes (all phases) | {s['false_successes']} |
| concurrent clients: calls / replies | {s['concurrent_calls']} / {s['concurrent_replies']} |
| {flow['rate_hz']} Hz stream latency p50 / p99 [ms] | {latency} |
| stream latency first / last 10 % p50 [ms]; queue grows | {backlog} |
| node RSS start / end of the stream [MiB] | {memory} |

## Fuzz

Generated by ik_testing/reliability.py (hypothesis, fixed seeds): NaN/inf/huge
coordinates, zero, non-unit and huge quaternions, unknown frames and tips, seeds with missing,
duplicate, extra or non-finite joints, bad damping/timeout/orientation weight, unknown
methods, mismatched extra targets, mixed with valid reachable requests.

| node | cases | replies | lost | judged problems | codes |
|---|---|---|---|---|---|
{fuzz_lines}

Topic: {topic['published']} target poses published ({topic['usable']} usable),
{topic['joint_states']} joint states published by the node, {topic['unmatched']} not matching
a usable target.

## Load

- {params['clients']} concurrent clients (own node and thread each) x {params['calls']}
  calls: {load['calls']} calls, {load['replies']} replies, {load['lost']} lost,
  {load['successes']} successes, {load['false_successes']} false.
- Target stream at {flow['rate_hz']} Hz for {flow['seconds']} s: {flow['published']}
  published ({flow['published_rate_hz']:.0f} Hz), {flow['answered']} joint states
  ({flow['answered_rate_hz']:.0f} Hz; the node solves the newest target, depth 1, and
  drops the rest by design), {flow['unmatched']} not matching a target; latency p50
  {flow.get('p50_ms', float('nan')):.2f} ms, p99 {flow.get('p99_ms', float('nan')):.2f} ms,
  max {flow.get('max_ms', float('nan')):.1f} ms.
- Node VmRSS during the stream [MiB]: {rss}.

## Faults

- Invalid parameter values: {params_row(results['parameters_phase'])}.
- Robot swapped every 0.5 s during a 500 Hz stream (2-link joint1/joint2 <-> 3-link
  a/b/c, three broken URDFs in the cycle): {swap['swaps']} swaps, {swap['published']}
  targets, {swap['answered']} joint states ({swap['seen']}), {swap['unmatched']}
  not matching their robot's FK.
- Broken URDFs on the topic: {broken['published']} published,
  {broken['rejections_logged']} rejections logged, the old model served after
  {broken['served_after']}.
- SIGKILL and restart, {kill['cycles']} cycles, 3 clients: {kill['calls']} calls,
  {kill['successes_before']} successes before the kill, {kill['successes_after']} after the
  restart, {kill['failures']} error answers, {kill['no_reply']} calls without a reply
  (the node was down), {kill['false_successes']} false successes; exit codes
  {kill['kill_codes']}.

## Problems found (first few)

{examples}

## Command

```
{command}
```
"""
    with open(os.path.join(RESULTS, 'reliability.md'), 'w') as output:
        output.write(text)
    print(text)


def params_row(figures):
    """Return the parameter phase as one line."""
    return (f"{figures['tried']} tried, {figures['rejected_with_reason']} rejected with a "
            f"reason, the reference answer unchanged after {figures['answer_unchanged']}")


# ---------------------------------------------------------------- hardening (issue 11)

PR2_PATH = os.path.join(example_robot_data_dir(), 'pr2_description', 'urdf', 'pr2.urdf')
PR2_BASE, PR2_TIP = 'base_link', 'r_wrist_roll_link'


def usable_tips(check):
    """Return the links of `check`'s robot that make a solvable chain from its base alone."""
    tips = []
    for link in check.frame_names:
        try:
            check.model_for((link,))
        except IKError:
            continue
        tips.append(link)
    return tips


def judged_calls(client, service, check, count, rng_seed, tally):
    """Make `count` reachable calls; return how many were answered with a judged success."""
    rng = np.random.default_rng(rng_seed)
    good = 0
    for _ in range(count):
        request, case = support.reachable_request(check, rng)
        response = client.call(SolveIK, service, request, timeout=30.0)
        found = checks.judge(check, case, response) if response else ['no reply']
        tally.problems(found)
        good += bool(response and response.success and not found)
    return good


def tip_combinations(client, combinations, tally):
    """
    RSS of a PR2 node asked for `combinations` distinct (tip_frame, extra_tip_frames).

    Pairs, then triples, of the links that make a chain from base_link; each request has
    identity targets and a 1 ms timeout (building the model is what is measured). RSS is
    sampled every 500 combinations from a baseline taken after 100 solves on the default tip.
    """
    namespace, name = '/rrel_tips', 'tips'
    service = f'{namespace}/ik_service/solve'
    node = NodeProcess(['-r', f'__ns:={namespace}', '-p', f'robot_description_file:={PR2_PATH}',
                        '-p', f'base_frame:={PR2_BASE}', '-p', f'tip_frame:={PR2_TIP}',
                        '-p', 'solver.orientation_weight:=1.0'], solver_timeout=None)
    check = checks.RobotCheck.from_file(PR2_PATH, PR2_BASE, PR2_TIP, orientation_weight=1.0)
    tips = usable_tips(check)
    pool = itertools.chain(itertools.permutations(tips, 2), itertools.permutations(tips, 3))
    figures = {'usable_tips': len(tips), 'combinations': 0, 'replies': 0, 'lost': 0,
               'codes': {}}
    try:
        figures['judged_before'] = judged_calls(client, service, check, 100, 1, tally)
        baseline = rss_kib(node.process.pid)
        samples = [(0, baseline)]
        started = time.monotonic()
        for combination in itertools.islice(pool, combinations):
            request = SolveIK.Request()
            request.tip_frame = combination[0]
            request.extra_tip_frames = list(combination[1:])
            request.extra_targets = [PoseStamped() for _ in combination[1:]]
            request.timeout = 0.001
            response = client.call(SolveIK, service, request, timeout=30.0)
            figures['combinations'] += 1
            if response is None:
                figures['lost'] += 1
            else:
                figures['replies'] += 1
                code = checks.ERROR_CODES.get(response.error_code, str(response.error_code))
                figures['codes'][code] = figures['codes'].get(code, 0) + 1
            if figures['combinations'] % 500 == 0:
                samples.append((figures['combinations'], rss_kib(node.process.pid)))
        figures['seconds'] = round(time.monotonic() - started, 1)
        figures['judged_after'] = judged_calls(client, service, check, 100, 2, tally)
        samples.append((figures['combinations'], rss_kib(node.process.pid)))
        tally.node_alive(name, node)
    finally:
        tally.node_stopped(name, node, node.stop(signal.SIGINT))
    figures['rss_kib'] = samples
    figures['rss_growth_mib'] = round((samples[-1][1] - baseline) / 1024, 1)
    figures['rss_peak_growth_mib'] = round((max(v for _, v in samples) - baseline) / 1024, 1)
    return figures


def panda_target(check, index, rate_hz):
    """Return the PoseStamped of a smooth Panda trajectory at sample `index` (6-D, reachable)."""
    phase = 2 * np.pi * 0.2 * index / rate_hz
    theta = check.model.mid_configuration() + 0.4 * np.sin(phase + np.arange(check.model.m))
    pose = check.fk(theta, check.tip_frame)
    message = PoseStamped()
    position, orientation = message.pose.position, message.pose.orientation
    position.x, position.y, position.z = (float(v) for v in pose[:3, 3])
    orientation.x, orientation.y, orientation.z, orientation.w = (
        float(v) for v in checks.matrix_quaternion(pose[:3, :3]))
    return message


def tenths(values_s):
    """Return p50 [ms] of the first and last 10 % and of each tenth of `values_s` [s]."""
    values = np.asarray(values_s) * 1e3
    tenth = max(1, values.size // 10)
    return {'first_10pct_p50_ms': round(float(np.median(values[:tenth])), 3),
            'last_10pct_p50_ms': round(float(np.median(values[-tenth:])), 3),
            'p50_by_tenth_ms': [round(float(np.median(c)), 3)
                                for c in np.array_split(values, 10)],
            'max_ms': round(float(values.max()), 2)}


def stream_under_hog(client, rate_hz, seconds):
    """
    Panda (7 joints, 6-D targets) followed at `rate_hz` while a CPU hog spins one core.

    The hog (a busy Python process) starts after the warm-up and is killed after the stream.
    Latency = target sent -> its joint state received by DDS here; split into the node's
    part (its joint state's stamp - sent) and this process's callback lag (callback time -
    received), the queue that made the node look slow before (issue 11, item 7).
    """
    namespace = '/rrel_hog'
    node = NodeProcess(['-r', f'__ns:={namespace}', '-p', f'robot_description_file:={PANDA_PATH}',
                        '-p', f'base_frame:={PANDA_BASE}', '-p', f'tip_frame:={PANDA_TIPS[0]}',
                        '-p', 'solver.orientation_weight:=1.0'], solver_timeout=None)
    check = checks.RobotCheck.from_file(PANDA_PATH, PANDA_BASE, PANDA_TIPS[0],
                                        orientation_weight=1.0)
    recorder = support.StreamRecorder(client.node, namespace)
    hog = None
    try:
        limit = time.monotonic() + 30.0
        while not recorder.connected() and time.monotonic() < limit:
            time.sleep(0.05)
        for index in range(200):  # warm-up, not measured
            recorder.publish(panda_target(check, index, rate_hz))
            time.sleep(0.002)
        time.sleep(1.0)
        warm_sent, warm_received = recorder.snapshot()
        warm_timings = len(recorder.timings_snapshot())
        hog = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
        count = int(rate_hz * seconds)
        start = time.perf_counter()
        for index in range(count):
            delay = start + index / rate_hz - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            recorder.publish(panda_target(check, 200 + index, rate_hz))
        duration = time.perf_counter() - start
        time.sleep(1.0)
        sent, received = recorder.snapshot()
        timings = recorder.timings_snapshot()[warm_timings:]
        tally_alive = node.process.poll() is None
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
        recorder.close()
        code = node.stop(signal.SIGINT)
    sent, received = sent[len(warm_sent):], received[len(warm_received):]
    latencies, unmatched, _, problems = checks.match_joint_states([check], sent, received)
    figures = dict(percentiles(latencies), rate_hz=rate_hz, seconds=round(duration, 2),
                   published=len(sent), answered=len(received),
                   answered_rate_hz=round(len(received) / duration, 1), unmatched=unmatched,
                   problems=problems[:10], node_alive=tally_alive, exit_code=code,
                   clean_exit=code == 0 and 'Traceback' not in node.output)
    if len(latencies):
        figures['delivered'] = tenths(latencies)
        if unmatched == 0:  # every joint state matched: timings align with the latencies
            lag_node = [stamp - received_at for received_at, stamp, _ in timings]
            figures['node'] = tenths(latencies + np.array(lag_node))
            figures['callback_lag'] = tenths([called - received_at
                                              for received_at, _, called in timings])
        first = figures['delivered']['first_10pct_p50_ms']
        last = figures['delivered']['last_10pct_p50_ms']
        figures['last_over_first'] = round(last / first, 2)
    return figures


def client_worker(service, calls, rng_seed, depth):
    """
    One client process: `calls` sequential reachable calls on the 2-link arm, timed out at 10 s.

    depth 0 = the services default QoS (keep last 10), -1 = keep all. Returns {'calls',
    'replies', 'lost', 'successes', 'lost_at' [(call index, seconds into the run)],
    'slowest_s'}.
    """
    rclpy.init()
    depth = int(depth)
    reply_qos = (None if depth == 0 else KEEP_ALL_REPLIES if depth < 0
                 else QoSProfile(depth=depth))
    client = CallingClient(f'reliability_qos_{os.getpid()}', reply_qos=reply_qos)
    service_client = client.client(SolveIK, service)
    rng = np.random.default_rng(int(rng_seed))
    figures = {'calls': 0, 'replies': 0, 'lost': 0, 'successes': 0, 'lost_at': [],
               'slowest_s': 0.0}
    try:
        if not service_client.wait_for_service(timeout_sec=30.0):
            return dict(figures, error='no service')
        started = time.monotonic()
        for index in range(int(calls)):
            t1, t2 = rng.uniform(-3.0, 3.0), rng.uniform(-2.5, 2.5)
            request = SolveIK.Request()
            request.target.pose.position.x = math.cos(t1) + math.cos(t1 + t2)
            request.target.pose.position.y = math.sin(t1) + math.sin(t1 + t2)
            began = time.monotonic()
            response = client.send(service_client, request, timeout=10.0)
            figures['calls'] += 1
            if response is None:
                figures['lost'] += 1
                figures['lost_at'].append((index, round(time.monotonic() - started, 2)))
                continue
            figures['replies'] += 1
            figures['successes'] += bool(response.success)
            figures['slowest_s'] = max(figures['slowest_s'], time.monotonic() - began)
    finally:
        client.close()
        rclpy.try_shutdown()
    return figures


def default_qos_clients(processes, calls, depth):
    """Run `processes` client processes x `calls` calls on one 2-link node; count replies."""
    namespace = '/rrel_qos'
    service = f'{namespace}/ik_service/solve'
    node = NodeProcess(['-r', f'__ns:={namespace}'], solver_timeout=None)
    try:
        time.sleep(2.0)
        workers = [subprocess.Popen([sys.executable, os.path.abspath(__file__),
                                     '--client-worker', service, str(calls), str(k),
                                     str(depth)], stdout=subprocess.PIPE, text=True)
                   for k in range(processes)]
        outputs = [worker.communicate(timeout=calls * 0.5 + 120)[0] for worker in workers]
    finally:
        code = node.stop(signal.SIGINT)
    reports = [json.loads(output.strip().splitlines()[-1]) for output in outputs]
    return {'processes': processes, 'calls_per_process': calls,
            'reply_depth': {0: 'default (keep last 10)', -1: 'keep all'}.get(depth, depth),
            'calls': sum(r['calls'] for r in reports),
            'replies': sum(r['replies'] for r in reports),
            'lost': sum(r['lost'] for r in reports),
            'successes': sum(r['successes'] for r in reports),
            'lost_at': [r['lost_at'] for r in reports],
            'slowest_reply_s': round(max(r['slowest_s'] for r in reports), 3),
            'send_timeouts': node.output.count('failed to send response'),
            'node_exit': code, 'clean_exit': code == 0 and 'Traceback' not in node.output}


def file_reads(client, tally):
    """Time SetParameters / GetParameters while robot_description_file names bad files."""
    namespace, name = '/rrel_files', 'files'
    node_name, service = f'{namespace}/ik_service', f'{namespace}/ik_service/solve'
    node = NodeProcess(['-r', f'__ns:={namespace}'], solver_timeout=None)
    check = checks.RobotCheck.from_file(TWO_LINK_URDF, orientation_weight=0.0)
    folder = tempfile.mkdtemp(prefix='ik_reliability_')
    fifo = os.path.join(folder, 'fifo.urdf')
    os.mkfifo(fifo)
    huge = os.path.join(folder, 'huge.urdf')
    with open(huge, 'wb') as stream_file:
        stream_file.truncate(64 * 1024 * 1024)
    latin1 = os.path.join(folder, 'latin1.urdf')
    with open(TWO_LINK_URDF, encoding='utf-8') as stream_file:
        text = stream_file.read().replace('<robot ', '<!-- Gr\u00fc\u00dfe -->\n<robot ', 1)
    with open(latin1, 'wb') as stream_file:
        stream_file.write(text.encode('latin-1'))
    cases = {'fifo without a writer': fifo, '/dev/zero': '/dev/zero',
             '64 MiB file': huge, 'Latin-1 file': latin1, 'directory': folder}
    figures = {'cases': {}}
    try:
        judged_calls(client, service, check, 5, 3, tally)
        for label, path in cases.items():
            request = SetParameters.Request(parameters=[Parameter(
                name='robot_description_file', value=ParameterValue(
                    type=ParameterType.PARAMETER_STRING, string_value=path))])
            began = time.perf_counter()
            response = client.call(SetParameters, f'{node_name}/set_parameters', request,
                                   timeout=30.0)
            set_ms = (time.perf_counter() - began) * 1e3
            began = time.perf_counter()
            values = client.call(GetParameters, f'{node_name}/get_parameters',
                                 GetParameters.Request(names=['robot_description_file']),
                                 timeout=30.0)
            get_ms = (time.perf_counter() - began) * 1e3
            result = response.results[0] if response else None
            figures['cases'][label] = {
                'set_ms': round(set_ms, 2), 'get_ms': round(get_ms, 2),
                'refused': bool(result and not result.successful),
                'reason': result.reason if result else 'no reply',
                'parameter_kept': bool(values and values.values[0].string_value != path)}
        figures['served_after'] = judged_calls(client, service, check, 20, 4, tally)
        tally.node_alive(name, node)
    finally:
        try:
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        except OSError:
            pass
        tally.node_stopped(name, node, node.stop(signal.SIGINT))
        for path in (fifo, huge, latin1):
            os.remove(path)
        os.rmdir(folder)
    figures['slowest_ms'] = max(max(c['set_ms'], c['get_ms'])
                                for c in figures['cases'].values())
    return figures


def load_times(repeats=5):
    """Return each robot's load time [ms] (RobotSession, median of `repeats`) and the check's."""
    robots = {name: example_robot(name) for name in EXAMPLE_ROBOTS}
    robots['pr2'] = (PR2_PATH, PR2_BASE, (PR2_TIP,))
    figures = {}
    for name, (path, base, tips) in robots.items():
        text = read_urdf_file(path)
        totals, checks = [], []
        for _ in range(repeats):
            began = time.perf_counter()
            session = RobotSession(text, base, tips[0], path)
            totals.append(time.perf_counter() - began)
            checks.append(session.agreement.seconds)
        agreement = session.agreement
        figures[name] = {'load_ms': round(float(np.median(totals)) * 1e3, 2),
                         'cross_check_ms': round(float(np.median(checks)) * 1e3, 2),
                         'links': agreement.links, 'joints': session.model.m,
                         'fk_error': agreement.fk_error,
                         'jacobian_error': agreement.jacobian_error}
        figures[name]['cross_check_share'] = round(
            figures[name]['cross_check_ms'] / figures[name]['load_ms'], 3)
    return {'robots': figures}


def run_hardening(arguments):
    """Run the issue 11 profiles, then write reliability_hardening.md and .json."""
    rclpy.init()
    tally = Tally()
    results = {'date': datetime.datetime.now().isoformat(timespec='seconds'),
               'machine': machine_notes(), 'parameters': vars(arguments)}
    client = CallingClient(f'reliability_hardening_{os.getpid()}')
    try:
        run_phase(tally, results, 'load_times', load_times)
        run_phase(tally, results, 'file_reads', lambda: file_reads(client, tally))
        run_phase(tally, results, 'tip_combinations', lambda: tip_combinations(
            client, arguments.tip_combinations, tally))
        run_phase(tally, results, 'stream_under_hog', lambda: stream_under_hog(
            client, arguments.rate, arguments.hog_seconds))
        for depth, label in ((0, 'default'), (100, '100'), (-1, 'keep_all')):
            run_phase(tally, results, f'clients_reply_depth_{label}',
                      lambda depth=depth: default_qos_clients(
                          arguments.qos_processes, arguments.qos_calls, depth))
    finally:
        client.close()
        rclpy.try_shutdown()
    results['crashes'] = tally.crashes
    results['false_successes'] = tally.false_successes
    results['problem_examples'] = tally.examples
    write_hardening(results)


def write_hardening(results):
    """Write reliability_hardening.json and .md into benchmark/results."""
    os.makedirs(RESULTS, exist_ok=True)
    params = results['parameters']
    command = (f"ROS_DOMAIN_ID={results['machine']['ros_domain_id']} "
               'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python '
               'benchmark/reliability.py --suite hardening '
               f"--tip-combinations {params['tip_combinations']} "
               f"--hog-seconds {params['hog_seconds']} --rate {params['rate']} "
               f"--qos-processes {params['qos_processes']} --qos-calls {params['qos_calls']}")
    results['command'] = command
    with open(os.path.join(RESULTS, 'reliability_hardening.json'), 'w') as output:
        json.dump(results, output, indent=2, default=str)
    m = results['machine']
    loads = results['load_times']['robots']
    load_rows = '\n'.join(
        f"| {name} | {f['joints']} | {f['links']} | {f['load_ms']:.1f} | "
        f"{f['cross_check_ms']:.1f} | {100 * f['cross_check_share']:.0f} % | "
        f"{f['fk_error']:.1e} / {f['jacobian_error']:.1e} |" for name, f in loads.items())
    files = results['file_reads']
    file_rows = '\n'.join(
        f"| {label} | {c['set_ms']:.1f} | {c['get_ms']:.1f} | "
        f"{'yes' if c['refused'] and c['parameter_kept'] else 'NO'} | {c['reason'][:90]} |"
        for label, c in files['cases'].items())
    tips = results['tip_combinations']
    rss = ', '.join(f'{n}: {v / 1024:.1f}' for n, v in tips['rss_kib'])
    hog = results['stream_under_hog']
    qos = [results[f'clients_reply_depth_{label}'] for label in ('default', '100', 'keep_all')]

    def stream_row(label, key):
        figures = hog.get(key)
        if not figures:
            return f'| {label} | - | - | - |'
        return (f"| {label} | {figures['first_10pct_p50_ms']:.2f} | "
                f"{figures['last_10pct_p50_ms']:.2f} | {figures['max_ms']:.1f} |")

    qos_rows = '\n'.join(
        f"| {q['reply_depth']} | {q['processes']} x {q['calls_per_process']} | {q['calls']} | "
        f"{q['replies']} | {q['lost']} | {q['lost_at']} |" for q in qos)
    examples = '\n'.join(f'- {e[:400]}' for e in results['problem_examples']) or '- none'
    crashes = '\n'.join(f'- {c[:400]}' for c in results['crashes']) or '- none'
    text = f"""# ik_service hardening (issue 11)

Date: {results['date']}. Machine: {m['cpu']}, {m['cores']} cores (shared with other work:
load average at start {m['load_average_at_start']}), Python {m['python']}, commit
{m['commit']}. Loopback discovery, ROS domain {m['ros_domain_id']}.

## Load time and the cross-check (in process)

Every load reads the URDF once, builds the model and compares Pinocchio with the
reference kinematics on 3 random configurations (tip poses and Jacobians on each, every
link's pose on the first). Median of 5 loads.

| robot | joints | links | load [ms] | of it cross-check [ms] | share | worst FK / Jacobian |
|---|---|---|---|---|---|---|
{load_rows}

## Bad files: parameter services stay responsive

robot_description_file set to each, then get_parameters; time of each reply.

| file | set [ms] | get [ms] | refused, old kept | reason |
|---|---|---|---|---|
{file_rows}

Slowest reply {files['slowest_ms']:.1f} ms; the old robot then served
{files['served_after']} / 20 judged calls.

## Memory over distinct tip combinations (PR2)

{tips['combinations']} distinct (tip_frame, extra_tip_frames) combinations of
{tips['usable_tips']} usable links (pairs, then triples), 1 ms timeout each:
{tips['replies']} replies, {tips['lost']} lost, codes {tips['codes']}, {tips['seconds']} s.
Node VmRSS [MiB] by combinations sent (baseline after 100 solves on the default tip):
{rss}. **Growth {tips['rss_growth_mib']} MiB** (peak {tips['rss_peak_growth_mib']} MiB).
Judged successes on the default tip before / after: {tips['judged_before']} /
{tips['judged_after']} of 100.

## Following under a CPU hog (Panda, 7 joints, 6-D targets)

{hog['rate_hz']} Hz for {hog['seconds']} s with one busy process started after the warm-up
and killed after the stream: {hog['published']} targets, {hog['answered']} joint states
({hog['answered_rate_hz']} Hz; newest-only by design), {hog['unmatched']} not matching a
target. **Last 10 % / first 10 % p50 of the delivered latency: {hog.get('last_over_first')}.**

| latency | first 10 % p50 [ms] | last 10 % p50 [ms] | max [ms] |
|---|---|---|---|
{stream_row('target sent -> joint state received (DDS, here)', 'delivered')}
{stream_row("of it: target sent -> the node's stamp", 'node')}
{stream_row("this process's callback after reception (its own queue)", 'callback_lag')}

Delivered p50 by tenth of the run [ms]: {hog.get('delivered', {}).get('p50_by_tenth_ms')}.
Callback lag by tenth [ms]: {hog.get('callback_lag', {}).get('p50_by_tenth_ms')}.

## Replies at the default client QoS

Client processes, each one rclpy node calling one at a time (10 s timeout).

| client reply queue | processes x calls | calls | replies | lost | lost at (call, s) per process |
|---|---|---|---|---|---|
{qos_rows}

rmw_fastrtps hands every reply of a service to the reply reader of every client; each
takes them one per executor wake-up and keeps its own. A client whose executor does not run
while `depth` other replies arrive finds its own pushed out of its keep-last reader (one
client left running alone answers about 400 calls/s, so a 0.3 s stall of the others is
enough at depth 100): the node wrote the reply (test_reliability_hardening shows a deeper
reader receiving the very reply a default one loses). A keep-all reply queue loses none.

## Crashes and false successes

False successes: {results['false_successes']}. Crashes:
{crashes}

Problems (first few):
{examples}

## Command

```
{command}
```
"""
    with open(os.path.join(RESULTS, 'reliability_hardening.md'), 'w') as output:
        output.write(text)
    print(text)


if __name__ == '__main__':
    main()
