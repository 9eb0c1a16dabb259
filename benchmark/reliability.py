"""
Reliability of the ik_service node under bad input, load and faults: the long profiles.

Protocol (issue 6), every phase against real ik_node processes over loopback ROS:
- fuzz: hypothesis-generated SolveIK requests (test/reliability_support.py, the same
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

Usage: .venv/bin/python benchmark/reliability.py [--fuzz-cases 10000] [--stream-seconds 60]
Writes benchmark/results/reliability.md and reliability.json. Loopback only, a private
ROS domain.
"""

import argparse
import datetime
import json
import os
import random
import signal
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, 'test'))

from conftest import NodeProcess, TWO_LINK_URDF  # noqa: E402, I100 - test/ is on the path
from hypothesis import given, HealthCheck, Phase, seed, settings  # noqa: E402
from ik_service.core.robots import example_robot  # noqa: E402
from ik_service_interfaces.srv import SolveIK  # noqa: E402
import numpy as np  # noqa: E402
from rcl_interfaces.msg import Parameter  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
import rclpy  # noqa: E402
import reliability_support as support  # noqa: E402
from shared import machine_notes  # noqa: E402
from test_node_topics import three_link_urdf  # noqa: E402
from test_reliability_faults import BAD_PARAMETERS, reference_request  # noqa: E402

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


def percentiles(values_s):
    """Return count, p50, p99 and max of durations [s], in [ms]."""
    if not len(values_s):
        return {'n': 0}
    values = np.asarray(values_s) * 1e3
    return {'n': int(values.size), 'p50_ms': float(np.percentile(values, 50)),
            'p99_ms': float(np.percentile(values, 99)), 'max_ms': float(values.max())}


def fuzz_service(client, service, check, cases, random_seed, tally, time_limit):
    """Run `cases` generated requests; return the phase's figures."""
    figures = {'cases': 0, 'replies': 0, 'lost': 0, 'judged_problems': 0, 'codes': {}}
    deadline = time.monotonic() + time_limit

    @seed(random_seed)
    @settings(max_examples=cases, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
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
        name = support.ERROR_CODES.get(response.error_code, str(response.error_code))
        figures['codes'][name] = figures['codes'].get(name, 0) + 1
        found = support.judge(check, case, response)
        if found:
            figures['judged_problems'] += 1
            tally.problems([f'{p} <- {case!r}' for p in found])

    run()
    return figures


def fuzz_topic(client, namespace, check, cases, random_seed, time_limit):
    """Publish `cases` generated target poses; match every joint state published."""
    recorder = support.StreamRecorder(client.node, namespace)
    usable = []
    deadline = time.monotonic() + time_limit
    try:
        limit = time.monotonic() + 30.0
        while not recorder.connected() and time.monotonic() < limit:
            time.sleep(0.05)

        @seed(random_seed)
        @settings(max_examples=cases, deadline=None, database=None, phases=[Phase.generate],
                  suppress_health_check=list(HealthCheck))
        @given(item=support.target_messages(check))
        def run(item):
            if time.monotonic() > deadline or not rclpy.ok():
                return
            message, good = item
            sent_at = recorder.publish(message)
            if good:
                usable.append((sent_at, message))
            time.sleep(0.001)

        run()
        time.sleep(1.0)
        sent, received = recorder.snapshot()
    finally:
        recorder.close()
    _, unmatched, _, problems = support.match_joint_states([check], usable, received)
    if unmatched:  # which message, usable or not, did the unmatched joint states answer?
        _, _, _, everything = support.match_joint_states([check], sent, received)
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
    latencies, unmatched, _, problems = support.match_joint_states([check], sent, received)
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
        response = client.call(SolveIK, service, reference_request(), timeout=30.0)
        return response and (response.message, tuple(response.positions),
                             response.iterations)

    before = answer()
    for name, value in BAD_PARAMETERS:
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


def topic_node(namespace):
    """Start a node reading `namespace`/robot_description, no robot named."""
    return NodeProcess(['-r', f'__ns:={namespace}',
                        '-p', f'robot_description_topic:={namespace}/robot_description',
                        '-p', 'solver.orientation_weight:=0.0'], params_file=None,
                       solver_timeout=None)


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
    """Run every phase, then write the results."""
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
    arguments = parser.parse_args()
    # read by rclpy.init() here and inherited by every ik_node started below
    os.environ['ROS_DOMAIN_ID'] = str(arguments.domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    rclpy.init()
    tally = Tally()
    results = {'date': datetime.datetime.now().isoformat(timespec='seconds'),
               'machine': machine_notes(), 'parameters': vars(arguments)}
    two_link = support.RobotCheck.from_file(TWO_LINK_URDF, orientation_weight=0.0)
    panda = support.RobotCheck.from_file(PANDA_PATH, PANDA_BASE, PANDA_TIPS[0],
                                         orientation_weight=1.0)
    three_link = support.RobotCheck(three_link_urdf())
    with open(TWO_LINK_URDF, encoding='utf-8') as stream_file:
        two_link_xml = stream_file.read()
    client = support.CallingClient(f'reliability_benchmark_{os.getpid()}')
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

        nodes['swap'] = topic_node('/rrel_swap')
        run_phase(tally, results, 'swap_mid_stream', lambda: support.stream_during_swaps(
            client.node, '/rrel_swap', [two_link, three_link], [two_link_xml,
                                                                three_link_urdf()],
            rate_hz=500, seconds=15.0, swap_period=0.5, broken=support.BROKEN_URDFS[:3]))
        tally.false_successes += results['swap_mid_stream']['unmatched']
        results['swap_mid_stream']['problems'] = results['swap_mid_stream']['problems'][:10]
        tally.node_alive('swap', nodes['swap'])
        node = nodes.pop('swap')
        tally.node_stopped('swap', node, node.stop(signal.SIGINT))

        nodes['broken'] = topic_node('/rrel_broken')
        publisher = client.node.create_publisher(
            support.String, '/rrel_broken/robot_description', support.LATCHED)
        publisher.publish(support.String(data=two_link_xml))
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

Generated by test/reliability_support.py (hypothesis, fixed seeds): NaN/inf/huge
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


if __name__ == '__main__':
    main()
