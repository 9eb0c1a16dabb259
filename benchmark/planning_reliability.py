"""
The attacks of issue 24 on the planning interfaces, repeated over real ROS on Panda.

Each attack runs once against a Panda node (6-D, solver.timeout 0.05 s) and records what
the issue measured: a 3e8- and a 3e6-point path (the time to the refusal, the node's RSS
before and after); two long path goals (the cancel's answer time, a 1-target batch and a
1-point path meanwhile); a storm of 50 goals each canceled when accepted (answered goals,
statuses and result codes); a 1e6-target batch (refused: time, RSS) and a 1e5 flat batch
(time); 36 good and 4 bad targets (per-target codes); 1,000 obstacles (the build's time,
the first avoiding SolveIK's solve_time); robot swaps by the topic against concurrent
solver.damping sets (on a node reading the topic); SIGINT during a big batch and two long
goals (the time to exit).

Usage: .venv/bin/python benchmark/planning_reliability.py [--swaps 150]
Writes benchmark/results/reliability_planning.md and reliability_planning.json.
"""

import argparse
import json
import os
import signal
import sys
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)  # the support package ik_testing

from geometry_msgs.msg import Pose, PoseStamped  # noqa: E402, I100 - the repository is on the path
from ik_service.core.pinocchio_backend import PinocchioBackend  # noqa: E402
from ik_service.core.pose import matrix_to_quaternion  # noqa: E402
from ik_service.core.robots import load_example_robot  # noqa: E402
from ik_service.ros.conversions import matrix_to_pose  # noqa: E402
from ik_service_interfaces.action import SolvePath as SolvePathAction  # noqa: E402
from ik_service_interfaces.msg import Obstacle  # noqa: E402
from ik_service_interfaces.srv import ApplyObstacles, SolveBatch, SolveIK, SolvePath  # noqa: E402
from ik_testing.clients import CallingClient, value_of  # noqa: E402
from ik_testing.judge import RobotCheck  # noqa: E402
from ik_testing.processes import example_node, topic_node  # noqa: E402
from ik_testing.reliability import LATCHED, reachable_request  # noqa: E402
from ik_testing.robots import three_link_urdf, two_link_xml  # noqa: E402
import numpy as np  # noqa: E402
from rcl_interfaces.msg import Parameter  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
import rclpy  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from shape_msgs.msg import SolidPrimitive  # noqa: E402
from shared import private_ros_domain  # noqa: E402
from std_msgs.msg import String  # noqa: E402

RESULTS = os.path.join(REPO, 'benchmark', 'results')
START = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785]
NAMESPACE = '/plan_attacks'
NODE = f'{NAMESPACE}/ik_service'


def rss_mib(process):
    """Return the RSS of a node process [MiB]."""
    with open(f'/proc/{process.process.pid}/status', encoding='ascii') as stream:
        fields = dict(line.split(':', 1) for line in stream)
    return int(fields['VmRSS'].split()[0]) / 1024


def timed(function):
    """Return (function(), seconds)."""
    start = time.monotonic()
    value = function()
    return value, time.monotonic() - start


def wait(future, timeout=120.0):
    """Wait for an rclpy future from this thread; return its result or None."""
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    return future.result() if done.wait(timeout) else None


def line_goal(kind, backend, offset, max_step):
    """Return a SolvePath request or goal of a straight line from START by offset (3,)."""
    end = backend.tip_poses(np.array(START))[0]
    end[:3, 3] += offset
    goal = kind(seed_names=[f'panda_joint{i}' for i in range(1, 8)], seed_positions=START,
                max_step=max_step)
    goal.waypoints = [PoseStamped(pose=matrix_to_pose(end))]
    return goal


def path_sizes(client, process, backend):
    """Refusals of 3e8- and 3e6-point paths: time and RSS."""
    rows = {}
    for points, step in (('3e8', 1e-9), ('3e6', 1e-7)):
        before = rss_mib(process)
        request = line_goal(SolvePath.Request, backend, (0.0, 0.3, 0.0), step)
        answer, seconds = timed(lambda: client.call(
            SolvePath, f'{NODE}/solve_path', request, timeout=120.0))
        rows[points] = {'seconds': seconds, 'code': answer.error_code,
                        'message': answer.message[:160], 'rss_before_mib': before,
                        'rss_after_mib': rss_mib(process)}
    return rows


def cancels(client, process, backend):
    """Two long goals: cancel answer times; a 1-target batch and a 1-point path meanwhile."""
    actions = ActionClient(client.node, SolvePathAction, f'{NODE}/solve_path')
    actions.wait_for_server(timeout_sec=30.0)
    handles = []
    for side in (1, -1):
        goal = line_goal(SolvePathAction.Goal, backend, (0.0, 0.25 * side, 0.0), 3e-6)
        handles.append(wait(actions.send_goal_async(goal)))
    time.sleep(1.0)
    # the small calls from a client of their own: the goals' feedback floods this one's
    # executor, and its replies would wait behind the feedback in the client
    caller = CallingClient('planning_attacks_small')
    small = SolveBatch.Request(target_values=[0.4, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0],
                               timeout=0.05)
    one = line_goal(SolvePath.Request, backend, (0.0, 0.01, 0.0), 0.01)
    for service, kind in ((f'{NODE}/solve_batch', SolveBatch), (f'{NODE}/solve_path', SolvePath)):
        caller.client(kind, service).wait_for_service(timeout_sec=30.0)
    answers, batch_seconds = timed(lambda: caller.call(SolveBatch, f'{NODE}/solve_batch',
                                                       small))
    answered, path_seconds = timed(lambda: caller.call(SolvePath, f'{NODE}/solve_path', one))
    caller.close()
    cancel_seconds, endings = [], []
    for handle in handles:
        _, seconds = timed(lambda: wait(handle.cancel_goal_async()))
        cancel_seconds.append(seconds)
        result = wait(handle.get_result_async())
        endings.append((result.status, result.result.error_code))
    actions.destroy()
    return {'cancel_seconds': cancel_seconds, 'batch_1_seconds': batch_seconds,
            'path_1_seconds': path_seconds, 'endings': endings,
            'small_answered': [answers is not None, answered is not None]}


def storm(client, backend, goals=50):
    """Goals sent at once, each canceled when accepted: answered, statuses, result codes."""
    actions = ActionClient(client.node, SolvePathAction, f'{NODE}/solve_path')
    actions.wait_for_server(timeout_sec=30.0)
    goal = line_goal(SolvePathAction.Goal, backend, (0.0, 0.2, 0.0), 1e-4)
    sent = [actions.send_goal_async(goal) for _ in range(goals)]
    handles = [wait(future, 60.0) for future in sent]
    answered = [handle for handle in handles if handle is not None]
    for handle in answered:
        if handle.accepted:
            handle.cancel_goal_async()
    results = [wait(handle.get_result_async(), 120.0) for handle in answered if handle.accepted]
    actions.destroy()
    return {'sent': goals, 'answered': len(answered),
            'accepted': sum(handle.accepted for handle in answered),
            'statuses': sorted({r.status for r in results if r is not None}),
            'codes': sorted({r.result.error_code for r in results if r is not None}),
            'results': sum(r is not None for r in results)}


def batches(client, process, model, backend):
    """Send a 1e6-target flat batch (refused), a 1e5 flat one, 36 good and 4 bad targets."""
    rng = np.random.default_rng(1)
    rows = np.empty((1000, 7))
    for row in rows:
        pose = backend.tip_poses(model.random_configuration(rng))[0]
        row[:3], row[3:] = pose[:3, 3], matrix_to_quaternion(pose[:3, :3])
    figures = {}
    for count in (1000000, 100000):
        values = np.tile(rows, (count // 1000, 1)).reshape(-1).tolist()
        request = SolveBatch.Request(target_values=values, timeout=0.005)
        before = rss_mib(process)
        answer, seconds = timed(lambda: client.call(SolveBatch, f'{NODE}/solve_batch',
                                                    request, timeout=600.0))
        figures[count] = {'seconds': seconds, 'code': answer.error_code,
                          'message': answer.message[:160], 'rss_before_mib': before,
                          'rss_after_mib': rss_mib(process)}
    bad = rows[:40].copy()
    bad[3, 0], bad[17, 3:], bad[25, 2], bad[39, 6] = np.nan, 0.0, np.inf, np.nan
    answer = client.call(SolveBatch, f'{NODE}/solve_batch', SolveBatch.Request(
        target_values=bad.reshape(-1).tolist(), timeout=0.05), timeout=60.0)
    figures['bad'] = {'code': answer.error_code, 'solved': sum(answer.solved),
                      'bad_codes': [answer.error_codes[i] for i in (3, 17, 25, 39)],
                      'message': answer.message[:200]}
    return figures


def scene(client, model, backend):
    """1,000 obstacles: the build's time, then avoiding SolveIK calls' solve_time."""
    wall = []
    for i in range(1000):
        message = Obstacle(id=f'box{i}', operation=Obstacle.ADD)
        message.pose.position.x = -2.0
        message.pose.position.y = -1.0 + 0.05 * (i % 40)
        message.pose.position.z = 0.05 * (i // 40)
        message.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[0.02] * 3)]
        message.primitive_poses = [Pose()]
        wall.append(message)
    clear = ApplyObstacles.Request(obstacles=[Obstacle(operation=Obstacle.REMOVE)])
    client.call(ApplyObstacles, f'{NODE}/apply_obstacles', clear)
    answer, seconds = timed(lambda: client.call(
        ApplyObstacles, f'{NODE}/apply_obstacles', ApplyObstacles.Request(obstacles=wall),
        timeout=300.0))
    rng = np.random.default_rng(2)
    solve_times = []
    for _ in range(10):
        request = SolveIK.Request(collisions=SolveIK.Request.COLLISIONS_AVOID)
        request.target.pose = matrix_to_pose(
            backend.tip_poses(model.random_configuration(rng))[0])
        request.seed_names, request.seed_positions = list(model.joint_names), START
        solve_times.append(client.call(SolveIK, f'{NODE}/solve', request,
                                       timeout=60.0).solve_time)
    client.call(ApplyObstacles, f'{NODE}/apply_obstacles', clear, timeout=120.0)
    return {'call_seconds': seconds, 'message': answer.message, 'solve_times': solve_times}


def swaps(client, count):
    """Swap robots by the topic against a damping storm: served, never undone."""
    namespace = '/plan_attack_swaps'
    process = topic_node(namespace)
    urdfs = (two_link_xml(), three_link_urdf())
    checks = tuple(RobotCheck(urdf) for urdf in urdfs)
    publisher = client.node.create_publisher(String, f'{namespace}/robot_description', LATCHED)
    stop, sets = threading.Event(), []

    def damping_storm():
        setter = CallingClient('attack_damping')
        index = 0
        while not stop.is_set():
            request = SetParameters.Request(parameters=[Parameter(
                name='solver.damping', value=value_of(0.01 + 0.001 * (index % 10)))])
            sets.append(setter.call(SetParameters, f'{namespace}/ik_service/set_parameters',
                                    request) is not None)
            index += 1
        setter.close()

    rng = np.random.default_rng(3)
    served, undone, missing = 0, 0, 0
    thread = threading.Thread(target=damping_storm)
    try:
        publisher.publish(String(data=urdfs[0]))
        deadline = time.monotonic() + 30.0
        while 'loaded robot' not in process.output and time.monotonic() < deadline:
            time.sleep(0.05)
        thread.start()
        for swap in range(1, count + 1):
            check = checks[swap % 2]
            publisher.publish(String(data=urdfs[swap % 2]))
            deadline = time.monotonic() + 3.0
            while (process.output.count('swapped to robot') < swap
                   and time.monotonic() < deadline):
                time.sleep(0.005)
            results = []
            for _ in range(2):
                request, _ = reachable_request(check, rng)
                answer = client.call(SolveIK, f'{namespace}/ik_service/solve', request)
                results.append(answer is not None and tuple(answer.joint_names)
                               == tuple(check.joint_names))
                time.sleep(0.05)
            served += results[0]
            undone += results[0] and not results[1]
            missing += not results[0]
    finally:
        stop.set()
        if thread.is_alive():
            thread.join(timeout=30.0)
        client.node.destroy_publisher(publisher)
        process.stop(signal.SIGINT)
    return {'swaps': count, 'served': served, 'undone': undone, 'not_served_in_3s': missing,
            'damping_sets': len(sets), 'sets_answered': sum(sets),
            'swap_lines': process.output.count('swapped to robot')}


def shutdown(client, model, backend):
    """SIGINT during a 1e5-target batch and two long path goals: seconds to exit, code."""
    namespace = '/plan_attack_stop'
    process = example_node('panda', namespace, ['-p', 'solver.timeout:=0.05'])
    actions = ActionClient(client.node, SolvePathAction, f'{namespace}/ik_service/solve_path')
    actions.wait_for_server(timeout_sec=30.0)
    values = np.tile([5.4, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0], 100000).tolist()
    batch = client.client(SolveBatch, f'{namespace}/ik_service/solve_batch')
    batch.wait_for_service(timeout_sec=30.0)
    batch.call_async(SolveBatch.Request(target_values=values, timeout=0.005))
    for side in (1, -1):
        actions.send_goal_async(line_goal(SolvePathAction.Goal, backend,
                                          (0.0, 0.25 * side, 0.0), 3e-6))
    time.sleep(3.0)
    start = time.monotonic()
    process.process.send_signal(signal.SIGINT)
    code = process.process.wait(timeout=60.0)
    seconds = time.monotonic() - start
    process.stop()
    actions.destroy()
    return {'seconds': seconds, 'code': code, 'traceback': 'Traceback' in process.output}


def report(results):
    """Return the markdown of the results."""
    sizes, cancel, burst = results['path_sizes'], results['cancels'], results['storm']
    batch, built, swap = results['batches'], results['scene'], results['swaps']
    stop = results['shutdown']
    lines = ['# The attacks of issue 24, repeated', '',
             f"Date: {results['date']}. {os.cpu_count()} cores, shared (load average "
             f"{results['load']:.2f} at the start). A Panda node (6-D, solver.timeout 0.05 s); "
             'command: `.venv/bin/python benchmark/planning_reliability.py`.', '',
             '| attack | before (the issue) | now |', '|---|---|---|']
    for points, was in (('3e8', 'no answer in 30 s, RSS 152 MB -> 2.1-3.2 GB'),
                        ('3e6', 'refused after 9-17 s, 746 MB held after')):
        row = sizes[points]
        lines.append(f"| a {points}-point path | {was} | refused in {row['seconds']:.3f} s "
                     f"(code {row['code']}), RSS {row['rss_before_mib']:.0f} -> "
                     f"{row['rss_after_mib']:.0f} MiB |")
    lines.append('| cancel with two long goals running | 27-37 s | '
                 + ', '.join(f'{s * 1e3:.0f} ms' for s in cancel['cancel_seconds'])
                 + f" (endings: status, code {cancel['endings']}) |")
    lines.append(f'| 1-target batch / 1-point path meanwhile | 27 s each | '
                 f"{cancel['batch_1_seconds'] * 1e3:.0f} ms / "
                 f"{cancel['path_1_seconds'] * 1e3:.0f} ms |")
    lines.append(f"| storm of {burst['sent']} goals, each canceled | 11-12 answered, 10 of 11 "
                 f"results SUCCESS | {burst['answered']} answered, {burst['accepted']} accepted, "
                 f"{burst['results']} results, statuses {burst['statuses']}, codes "
                 f"{burst['codes']} |")
    for count, was in ((1000000, 'refused after 31-41 s, RSS 229 -> 718 MB'),
                       (100000, '7.4 s (Pose[])')):
        row = batch[count]
        lines.append(f"| a {count:,}-target batch (flat) | {was} | {row['seconds']:.2f} s, "
                     f"code {row['code']}, RSS {row['rss_before_mib']:.0f} -> "
                     f"{row['rss_after_mib']:.0f} MiB: {row['message'][:70]} |")
    lines.append(f'| 36 good and 4 bad targets | one INVALID_REQUEST | code '
                 f"{batch['bad']['code']}, {batch['bad']['solved']} solved, bad targets' codes "
                 f"{batch['bad']['bad_codes']} |")
    lines.append(f'| first SolveIK after 1,000 obstacles (timeout 0.05 s) | 3.13 s | '
                 f"solve_time {built['solve_times'][0]:.3f} s, the next nine at most "
                 f"{max(built['solve_times'][1:]):.3f} s; the scene's call "
                 f"{built['call_seconds']:.1f} s ({built['message']}) |")
    lines.append(f"| {swap['swaps']} topic swaps against {swap['damping_sets']} damping sets | "
                 f"1 of 2 runs: a robot never served in 3 s or undone | {swap['served']} "
                 f"served, {swap['undone']} undone, {swap['not_served_in_3s']} not served in "
                 f"3 s; {swap['swap_lines']} swaps logged |")
    lines.append(f'| SIGINT during a 1e5 batch and two long goals | not stopped in 5 s | exit '
                 f"{stop['code']} after {stop['seconds']:.2f} s, traceback: {stop['traceback']} |")
    return '\n'.join(lines) + '\n'


def main():
    """Run every attack once, print and write the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--swaps', type=int, default=150)
    parser.add_argument('--only', choices=('cancels',),
                        help='run one attack and print its figures, writing nothing')
    arguments = parser.parse_args()
    private_ros_domain()
    model = load_example_robot('panda')
    backend = PinocchioBackend(model)
    results = {'date': time.strftime('%Y-%m-%dT%H:%M:%S'), 'load': os.getloadavg()[0]}
    rclpy.init()
    client = CallingClient('planning_attacks')
    process = example_node('panda', NAMESPACE, ['-p', 'solver.timeout:=0.05'])
    try:
        ready = client.client(SolveIK, f'{NODE}/solve')
        ready.wait_for_service(timeout_sec=60.0)
        if arguments.only == 'cancels':
            print(cancels(client, process, backend))
            return
        results['path_sizes'] = path_sizes(client, process, backend)
        results['cancels'] = cancels(client, process, backend)
        results['storm'] = storm(client, backend)
        results['batches'] = batches(client, process, model, backend)
        results['scene'] = scene(client, model, backend)
    finally:
        process.stop(signal.SIGINT)
        if arguments.only:
            client.close()
            rclpy.try_shutdown()
    try:
        results['swaps'] = swaps(client, arguments.swaps)
        results['shutdown'] = shutdown(client, model, backend)
    finally:
        client.close()
        rclpy.try_shutdown()
    text = report(results)
    print(text)
    with open(os.path.join(RESULTS, 'reliability_planning.md'), 'w', encoding='utf-8') as out:
        out.write(text)
    with open(os.path.join(RESULTS, 'reliability_planning.json'), 'w', encoding='utf-8') as out:
        json.dump(results, out, indent=1, default=str)


if __name__ == '__main__':
    main()
