"""
The reliability drills of the tests and of benchmark/reliability.py (one code, two profiles).

- `solve_cases` / `target_messages`: hypothesis strategies of SolveIK requests and target
  poses, malformed and valid mixed, each case knowing which of its fields are invalid;
  `long_profile` runs them from a fixed seed for the benchmark, `publish_targets` sends
  the target poses.
- Fault drills (`concurrent_calls`, `stream_during_swaps`, `broken_urdfs_keep_serving`,
  `kill_and_restart`): each returns counts; the tests assert on them, the benchmark reports.
  Every answer is judged by `ik_testing.judge`.
- `BAD_PARAMETERS` (each must be rejected with a reason and change nothing) and
  `reference_request` (the same request gives the same answer).

Every loop here is bounded in count and in time.
"""

import math
import os
import signal
import threading
import time

from geometry_msgs.msg import PoseStamped
from hypothesis import given, HealthCheck, Phase, seed, settings
from hypothesis import strategies as st
from ik_service.core import IKError, NoMovableJointError, UnknownFrameError
from ik_service.solvers.registry import STEP_METHODS
from ik_service_interfaces.srv import SolveIK
from ik_testing.clients import CallingClient, value_of
from ik_testing.judge import judge, match_joint_states, matrix_quaternion, Response
import numpy as np
from rcl_interfaces.msg import ParameterType, ParameterValue
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


# ---------------------------------------------------------------- request cases

NAN, INF = math.nan, math.inf
BAD_NUMBERS = (NAN, INF, -INF)
UNKNOWN_NAMES = ('map', 'world', 'hand', 'Tool0', ' tool0', 'tool0 ', 'élan', 'a' * 300)


class Case:
    """One generated request and what it should get: the codes its invalid fields map to."""

    def __init__(self, request, invalid=(), ambiguous=False, seed=None, weight=None,
                 label=''):
        """invalid: {category: code}; ambiguous: some field may be valid or not."""
        self.request = request
        self.invalid = dict(invalid)
        self.ambiguous = ambiguous
        self.seed = seed
        self.weight = weight
        self.label = label

    def targets(self, check):
        """Return [(tip, PoseStamped)] of the request, default tip filled in."""
        request = self.request
        return ([(request.tip_frame or check.tip_frame, request.target)]
                + list(zip(request.extra_tip_frames, request.extra_targets)))

    def __repr__(self):
        """Show the request's fields and what is invalid (hypothesis prints it)."""
        r = self.request
        p, o = r.target.pose.position, r.target.pose.orientation
        return (f'Case({self.label} position=({p.x!r}, {p.y!r}, {p.z!r}) quaternion=('
                f'{o.x!r}, {o.y!r}, {o.z!r}, {o.w!r}) frame_id={r.target.header.frame_id!r} '
                f'tip={r.tip_frame!r} extra_tips={list(r.extra_tip_frames)} '
                f'extra_targets={len(r.extra_targets)} seed={list(r.seed_names)}='
                f'{list(r.seed_positions)} method={r.method!r} damping={r.damping!r} '
                f'timeout={r.timeout!r} orientation_weight={r.orientation_weight!r} '
                f'invalid={self.invalid} ambiguous={self.ambiguous})')


def _pose_stamped(position, quaternion, frame_id=''):
    """Return a PoseStamped of position (3,) and quaternion (x, y, z, w)."""
    message = PoseStamped()
    message.header.frame_id = frame_id
    p, o = message.pose.position, message.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    return message


def _finite(low, high):
    """Return a strategy of finite floats in [low, high]."""
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


def positions(reachable):
    """Return a strategy of (position (3,), invalid?, huge?) around a reachable point."""
    special = st.sampled_from(BAD_NUMBERS + (1e308, -1e300, 1e30, 0.0, -0.0, 5e-324))
    return st.one_of(
        st.just((tuple(reachable), False)),
        st.just((tuple(reachable), False)),
        st.tuples(_finite(-3, 3), _finite(-3, 3), _finite(-1, 1)).map(lambda p: (p, False)),
        st.tuples(st.sampled_from((0, 1, 2)), special).map(
            lambda s: (tuple(s[1] if i == s[0] else v for i, v in enumerate(reachable)),
                       not math.isfinite(s[1]))),
    )


def quaternions(reachable):
    """Return a strategy of (quaternion, status), status 'valid', 'invalid' or 'ambiguous'."""
    return st.one_of(
        st.just((tuple(reachable), 'valid')),
        st.just(((0.0, 0.0, 0.0, 1.0), 'valid')),
        st.just(((0.0, 0.0, 0.0, 0.0), 'invalid')),
        st.tuples(*[_finite(-10, 10)] * 4).filter(
            lambda q: math.sqrt(sum(v * v for v in q)) > 1e-3).map(lambda q: (q, 'valid')),
        _finite(1e-3, 1e3).map(lambda s: (tuple(s * v for v in reachable), 'valid')),
        _finite(0.0, 1e-11).map(lambda s: ((s, -s, s, s), 'invalid')),
        st.tuples(st.sampled_from((0, 1, 2, 3)), st.sampled_from(BAD_NUMBERS)).map(
            lambda s: (tuple(s[1] if i == s[0] else v for i, v in enumerate(reachable)),
                       'invalid')),
        # finite but huge: either the right rotation or INVALID_REQUEST is acceptable
        _finite(1e154, 1e308).map(lambda s: (tuple(s * v for v in reachable), 'ambiguous')),
    )


def _seed_names(names, theta):
    """Return a strategy of seeds (names, positions): valid, missing, repeated, unknown..."""
    n = len(names)
    valid = st.permutations(range(n)).map(
        lambda order: ([names[i] for i in order], [float(theta[i]) for i in order]))
    return st.one_of(
        st.just(([], [])),
        valid,
        valid,
        st.integers(0, n - 1).map(lambda k: (names[:k] + names[k + 1:],
                                             [float(v) for i, v in enumerate(theta)
                                              if i != k])),
        st.integers(0, n - 1).map(lambda k: (names + [names[k]],
                                             [float(v) for v in theta] + [0.0])),
        st.sampled_from(UNKNOWN_NAMES[:4]).map(lambda u: (names + [u],
                                                          [float(v) for v in theta] + [0.0])),
        st.just((names, [float(v) for v in theta[:-1]])),
        st.tuples(st.integers(0, n - 1), st.sampled_from(BAD_NUMBERS + (10.0, -10.0, 1e6))).map(
            lambda s: (names, [s[1] if i == s[0] else float(v) for i, v in enumerate(theta)])),
    )


def _override(valid, invalid):
    """Return a strategy of (value, invalid?) for damping, timeout or orientation_weight."""
    return st.one_of(st.just((-1.0, False)), st.just((-1.0, False)),
                     valid.map(lambda v: (v, False)),
                     st.sampled_from(invalid).map(lambda v: (v, True)))


def _theta(draw, model):
    """Draw a configuration (m,) within the limits ([-pi, pi] for continuous joints)."""
    return np.array([draw(_finite(lo if math.isfinite(lo) else -math.pi,
                                  hi if math.isfinite(hi) else math.pi))
                     for lo, hi in zip(model.lower, model.upper)])


@st.composite
def solve_cases(draw, check):
    """
    Draw one `Case` for the robot of `check`: malformed and valid fields mixed.

    Reachable targets are FK of a random configuration drawn within the limits.
    """
    theta = _theta(draw, check.model)
    links = [f for f in check.frame_names if f != check.base_frame]
    tip = draw(st.one_of(st.just(''), st.just(''), st.just(''), st.sampled_from(links),
                         st.sampled_from((check.base_frame,) + UNKNOWN_NAMES)))
    invalid = {}
    if tip and tip not in check.frame_names:
        invalid['tips'] = Response.INVALID_LINK_NAME
    elif tip == check.base_frame:
        invalid['tips'] = Response.INVALID_LINK_NAME
    reach_tip = tip if not invalid and tip else check.tip_frame
    reached = check.fk(theta, reach_tip)
    position, position_bad = draw(positions(reached[:3, 3]))
    quaternion, status = draw(quaternions(matrix_quaternion(reached[:3, :3])))
    if position_bad or status == 'invalid':
        invalid['pose'] = Response.INVALID_REQUEST
    ambiguous = status == 'ambiguous'

    request = SolveIK.Request()
    request.tip_frame = tip
    extras = draw(st.sampled_from(('none', 'none', 'none', 'valid', 'mismatch', 'repeat')))
    if extras != 'none' and not invalid.get('tips'):
        first = reach_tip
        other = draw(st.sampled_from([f for f in links if f != first] or [first]))
        extra_pose = check.fk(theta, other)
        request.extra_targets = [_pose_stamped(extra_pose[:3, 3],
                                               matrix_quaternion(extra_pose[:3, :3]))]
        request.extra_tip_frames = {'valid': [other], 'mismatch': [],
                                    'repeat': [first]}[extras]
        if extras != 'valid' or other == first:
            invalid['tips'] = Response.INVALID_REQUEST

    names, seed_positions = draw(_seed_names(list(check.joint_names),
                                             check.model.clamp(theta + 0.3)))
    frame = draw(st.one_of(st.just(''), st.just(''), st.just(check.base_frame),
                           st.sampled_from(links), st.sampled_from(UNKNOWN_NAMES)))
    if frame not in ('', check.base_frame) and not names:
        names = list(check.joint_names)
        seed_positions = [float(v) for v in check.model.clamp(theta + 0.3)]
    chain = ()
    if 'tips' not in invalid:
        try:
            chain = check.model_for((reach_tip,) + tuple(request.extra_tip_frames)).joint_names
        except (NoMovableJointError, UnknownFrameError):
            invalid['tips'] = Response.INVALID_LINK_NAME
        except IKError:  # e.g. a mimic joint on the chain
            invalid['tips'] = Response.INVALID_REQUEST
    seed_bad = ('tips' not in invalid and bool(names or seed_positions)
                and not seed_is_valid(check, chain, names, seed_positions))
    if seed_bad:
        invalid['seed'] = Response.INVALID_ROBOT_STATE
    if frame and frame not in check.frame_names:
        invalid['frame'] = Response.FRAME_TRANSFORM_FAILURE
    request.target = _pose_stamped(position, quaternion, frame)
    request.seed_names, request.seed_positions = names, seed_positions
    method = draw(st.one_of(st.just(''), st.just(''), st.sampled_from(STEP_METHODS),
                            st.sampled_from(('simplex', 'NEWTON', ' newton', 'lm', 'newton\t',
                                             'é' * 3))))
    if method and method not in STEP_METHODS:
        invalid['method'] = Response.UNKNOWN_METHOD
    request.method = method
    for field, valid, bad in (
            ('damping', _finite(0.0, 10.0), (-0.5, -1e-300, -2.0, NAN, INF, -INF, 1e13)),
            ('timeout', _finite(1e-4, 0.1), (0.0, -0.0, -3.0, -1e-9, NAN, INF, -INF, 1e7)),
            ('orientation_weight', _finite(0.0, 10.0), (-2.0, -1e-300, NAN, INF, 1e13))):
        value, bad_value = draw(_override(valid, bad))
        setattr(request, field, value)
        if bad_value:
            invalid[field] = Response.INVALID_REQUEST
    weight = None if request.orientation_weight == -1.0 else request.orientation_weight
    seed = dict(zip(names, seed_positions)) if names and not seed_bad else None
    return Case(request, invalid, ambiguous, seed, weight)


def seed_is_valid(check, chain, names, positions):
    """
    Return whether a seed is valid for the joints `chain` of the request's tips (README).

    Every joint of the chain named once with a finite position; other joints of the URDF
    (locked off the chain) are accepted and ignored; unknown names are invalid.
    """
    known = set(check.joint_names) | set(check.model.locked_joints)
    if not chain or len(names) != len(positions) or len(set(names)) != len(names):
        return False
    by_name = dict(zip(names, positions))
    return (all(n in known for n in names) and all(n in by_name for n in chain)
            and all(math.isfinite(by_name[n]) for n in chain))


def empty_case():
    """Return the empty request: every field at its default."""
    return Case(SolveIK.Request(), label='empty')


def target_messages(check):
    """
    Return a strategy of (PoseStamped, usable?) for the target topic.

    usable: finite position, a quaternion that is not zero nor non-finite, a known frame;
    the node may publish joint states for it (reachable or not, it says by publishing).
    """
    @st.composite
    def draw_message(draw):
        theta = _theta(draw, check.model)
        reached = check.fk(theta, check.tip_frame)
        position, position_bad = draw(positions(reached[:3, 3]))
        quaternion, status = draw(quaternions(matrix_quaternion(reached[:3, :3])))
        frame = draw(st.one_of(st.just(''), st.just(check.base_frame),
                               st.sampled_from(UNKNOWN_NAMES)))
        good = (not position_bad and status != 'invalid' and frame in ('', check.base_frame))
        return _pose_stamped(position, quaternion, frame), good
    return st.one_of(draw_message(), st.just((PoseStamped(), True)))


# ---------------------------------------------------------------- clients


def long_profile(examples, random_seed):
    """
    Return hypothesis' decorator of the benchmark's runs: `examples` draws from a fixed seed.

    Generation only (no shrinking), no database, no deadline, no health check: every draw is
    a measured case. Apply it to a function already wrapped by `given`.
    """
    def decorate(test):
        return seed(random_seed)(settings(
            max_examples=examples, deadline=None, database=None, phases=[Phase.generate],
            suppress_health_check=list(HealthCheck))(test))
    return decorate


def publish_targets(recorder, check, profile, pause, stop=lambda: False):
    """
    Publish generated target poses (`target_messages(check)`) through a StreamRecorder.

    profile: hypothesis settings (a decorator) of the run; pause [s] after each message;
    stop: a callable, true when the remaining draws are to be skipped. Returns the usable
    messages [(time sent [s], PoseStamped)]: those the node may answer.
    """
    usable = []

    @profile
    @given(item=target_messages(check))
    def storm(item):
        if stop():
            return
        message, good = item
        sent_at = recorder.publish(message)
        if good:
            usable.append((sent_at, message))
        time.sleep(pause)

    storm()
    return usable


def reachable_request(check, rng, seeded=True):
    """Return (request, Case) for the FK pose of a random configuration."""
    theta = check.random_theta(rng)
    tip = check.fk(theta, check.tip_frame)
    request = SolveIK.Request()
    request.target = _pose_stamped(tip[:3, 3], matrix_quaternion(tip[:3, :3]))
    if seeded:
        seed = check.model.clamp(theta + rng.uniform(-0.5, 0.5, theta.shape))
        request.seed_names = list(check.joint_names)
        request.seed_positions = [float(v) for v in seed]
    return request, Case(request)


def concurrent_calls(check, service, clients, calls_per_client, rng_seed=0, timeout=30.0,
                     time_limit=600.0):
    """
    Several clients, each its own node and thread, call `service` at once.

    Returns {'calls', 'replies', 'lost', 'successes', 'false_successes', 'problems'}:
    a reply is any response; lost = calls without one within `timeout`.
    """
    counts = {'calls': 0, 'replies': 0, 'lost': 0, 'successes': 0, 'false_successes': 0}
    problems = []
    lock = threading.Lock()
    deadline = time.monotonic() + time_limit
    nodes = [CallingClient(f'reliability_client_{os.getpid()}_{k}') for k in range(clients)]

    def work(index):
        rng = np.random.default_rng(rng_seed + index)
        for _ in range(calls_per_client):
            if time.monotonic() > deadline:
                return
            request, case = reachable_request(check, rng, seeded=bool(index % 2))
            response = nodes[index].call(SolveIK, service, request, timeout=timeout)
            with lock:
                counts['calls'] += 1
                if response is None:
                    counts['lost'] += 1
                    continue
                counts['replies'] += 1
                counts['successes'] += bool(response.success)
                found = judge(check, case, response)
                if found:
                    counts['false_successes'] += any('false success' in p for p in found)
                    problems.append(found)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(clients)]
    try:
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=time_limit + 2 * timeout)
    finally:
        for node in nodes:
            node.close()
    return dict(counts, problems=problems)


# ---------------------------------------------------------------- following


class StreamRecorder:
    """
    Publishes unique targets on a node's target topic and records its joint states.

    Times are the system clock [s] (time.time(), the clock of ROS stamps on this machine).
    A joint state is timed when DDS received it (the message info's received_timestamp),
    not when this process's executor got round to it: the recorder keeps every joint state
    (depth 1000), and its executor, sharing the GIL with the publishing loop, falls behind
    under load, which once made the node's latency look as if it grew (issue 11, item 7).
    `timings` keeps, per joint state, (received, the node's header stamp, callback time).
    """

    def __init__(self, client_node, namespace):
        """Create the target publisher and the joint-state subscription."""
        self.node = client_node
        self.sent = []       # (time [s], PoseStamped)
        self.received = []   # (time received [s], names, positions)
        self.timings = []    # (time received, node's stamp, callback time) [s]
        self._lock = threading.Lock()
        self.publisher = client_node.create_publisher(
            PoseStamped, f'{namespace}/ik_service/target_pose', 10)
        self.subscription = client_node.create_subscription(
            JointState, f'{namespace}/joint_states', self._on_joint_state, 1000)

    def _on_joint_state(self, message, info):
        """Record a joint state with the time DDS received it."""
        called = time.time()
        received = info['received_timestamp'] * 1e-9
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        with self._lock:
            self.received.append((received, tuple(message.name), tuple(message.position)))
            self.timings.append((received, stamp, called))

    def connected(self):
        """Return whether the node subscribes to targets and publishes joint states."""
        return (self.publisher.get_subscription_count() > 0
                and self.subscription.get_publisher_count() > 0)

    def publish(self, message):
        """Publish one target, keep it with its send time and return that time [s]."""
        sent_at = time.time()
        with self._lock:
            self.sent.append((sent_at, message))
        self.publisher.publish(message)
        return sent_at

    def snapshot(self):
        """Return copies of (sent, received)."""
        with self._lock:
            return list(self.sent), list(self.received)

    def timings_snapshot(self):
        """Return a copy of the timings (received, node's stamp, callback time) [s]."""
        with self._lock:
            return list(self.timings)

    def close(self):
        """Destroy the publisher and the subscription."""
        self.node.destroy_publisher(self.publisher)
        self.node.destroy_subscription(self.subscription)


def planar_target(rng, low=0.4, high=1.4):
    """Return a PoseStamped at a random point of the xy annulus [low, high] m."""
    radius, angle = rng.uniform(low, high), rng.uniform(-math.pi, math.pi)
    return _pose_stamped((radius * math.cos(angle), radius * math.sin(angle), 0.0),
                         (0.0, 0.0, 0.0, 1.0))


def stream_during_swaps(client_node, namespace, checks, urdfs, rate_hz, seconds,
                        swap_period, rng_seed=0, broken=()):
    """
    Stream targets while the robot_description topic cycles through `urdfs` (and `broken`).

    Every target is reachable by every robot (planar, radius 0.4-1.4 m). Returns
    {'published', 'answered', 'unmatched', 'seen', 'swaps', 'problems'}.
    """
    rng = np.random.default_rng(rng_seed)
    recorder = StreamRecorder(client_node, namespace)
    description = client_node.create_publisher(String, f'{namespace}/robot_description',
                                               LATCHED)
    swaps = 0
    try:
        deadline = time.monotonic() + 30.0
        while not recorder.connected() and time.monotonic() < deadline:
            time.sleep(0.05)
        description.publish(String(data=urdfs[0]))
        schedule = list(urdfs[1:]) + [urdfs[0]]
        for text in broken:
            schedule.insert(len(schedule) // 2, text)
        count = int(rate_hz * seconds)
        start = time.perf_counter()
        next_swap = start + swap_period
        for index in range(count):
            delay = start + index / rate_hz - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            recorder.publish(planar_target(rng))
            if time.perf_counter() >= next_swap:
                description.publish(String(data=schedule[swaps % len(schedule)]))
                swaps += 1
                next_swap += swap_period
        time.sleep(1.0)
        sent, received = recorder.snapshot()
    finally:
        recorder.close()
        client_node.destroy_publisher(description)
    _, unmatched, seen, problems = match_joint_states(checks, sent, received)
    return {'published': len(sent), 'answered': len(received), 'unmatched': unmatched,
            'seen': seen, 'swaps': swaps, 'problems': problems}


BROKEN_URDFS = (
    '<robot name="broken">',
    '',
    'not xml at all',
    '<robot name="empty"></robot>',
    '<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="spinning">'
    '<parent link="a"/><child link="b"/></joint></robot>',
    '<robot name="x"><link name="a"/><joint name="j" type="revolute"><parent link="a"/>'
    '<child link="missing"/><axis xyz="0 0 1"/></joint></robot>',
    '<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="revolute">'
    '<parent link="a"/><child link="b"/><axis xyz="0 0 nan"/>'
    '<limit lower="1" upper="-1" effort="1" velocity="1"/></joint></robot>',
    '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">]><robot name="&a;"/>',
)


def broken_urdfs_keep_serving(client, namespace, check, node_output, texts=BROKEN_URDFS,
                              timeout=20.0):
    """
    Publish each broken URDF on the node's robot_description topic; after each, solve.

    node_output: a callable returning the node's output so far (its 'rejected' lines are
    counted). Returns {'published', 'rejections_logged', 'served_after', 'problems'}.
    """
    publisher = client.node.create_publisher(String, f'{namespace}/robot_description',
                                             LATCHED)
    service = f'{namespace}/ik_service/solve'
    rng = np.random.default_rng(7)
    served, problems = 0, []
    before = node_output().count('robot_description from the topic rejected')
    try:
        for index, text in enumerate(texts):
            publisher.publish(String(data=text))
            deadline = time.monotonic() + timeout
            while (node_output().count('robot_description from the topic rejected')
                   < before + index + 1 and time.monotonic() < deadline):
                time.sleep(0.02)
            request, case = reachable_request(check, rng)
            response = client.call(SolveIK, service, request, timeout=timeout)
            if response is None:
                problems.append(f'no answer after broken URDF {text[:40]!r}')
                continue
            found = judge(check, case, response)
            if found or not response.success:
                problems.append(f'after {text[:40]!r}: {found or response.message}')
            else:
                served += 1
    finally:
        client.node.destroy_publisher(publisher)
    logged = node_output().count('robot_description from the topic rejected') - before
    return {'published': len(texts), 'rejections_logged': logged, 'served_after': served,
            'problems': problems}


def kill_and_restart(start_node, check, service, clients, seconds_before, seconds_down,
                     seconds_after, rng_seed=0, call_timeout=2.0):
    """
    Clients keep calling while the node is SIGKILLed and started again.

    start_node: a callable returning a started NodeProcess-like object (.process, .stop()).
    Returns {'calls', 'successes_before', 'successes_after', 'failures', 'no_reply',
    'false_successes', 'problems', 'kill_code'}.
    """
    counts = {'calls': 0, 'successes_before': 0, 'successes_after': 0, 'failures': 0,
              'no_reply': 0, 'false_successes': 0}
    problems = []
    lock = threading.Lock()
    phase = {'restarted': False, 'stop': False}
    nodes = [CallingClient(f'reliability_killer_{os.getpid()}_{k}') for k in range(clients)]
    total = seconds_before + seconds_down + seconds_after
    deadline = time.monotonic() + total + 60.0

    def work(index):
        rng = np.random.default_rng(rng_seed + index)
        while not phase['stop'] and time.monotonic() < deadline:
            request, case = reachable_request(check, rng)
            response = nodes[index].call(SolveIK, service, request, timeout=call_timeout)
            with lock:
                counts['calls'] += 1
                if response is None:
                    counts['no_reply'] += 1
                    time.sleep(0.05)
                    continue
                found = judge(check, case, response)
                if found:
                    problems.append(found)
                    counts['false_successes'] += any('false success' in p for p in found)
                if response.success:
                    counts['successes_after' if phase['restarted']
                           else 'successes_before'] += 1
                else:
                    counts['failures'] += 1

    def wait_for_successes(key, seconds):
        limit = time.monotonic() + seconds
        while time.monotonic() < limit:
            with lock:
                if counts[key] >= clients * 5:
                    return
            time.sleep(0.1)

    node = start_node()
    threads = [threading.Thread(target=work, args=(k,)) for k in range(clients)]
    kill_code = None
    try:
        for thread in threads:
            thread.start()
        wait_for_successes('successes_before', seconds_before + 30.0)
        time.sleep(seconds_before)
        node.process.send_signal(signal.SIGKILL)
        kill_code = node.stop()
        time.sleep(seconds_down)
        node = start_node()
        phase['restarted'] = True
        wait_for_successes('successes_after', seconds_after + 30.0)
        time.sleep(seconds_after)
    finally:
        phase['stop'] = True
        for thread in threads:
            thread.join(timeout=call_timeout * 3 + 10.0)
        for client in nodes:
            client.close()
        node.stop()
    return dict(counts, problems=problems, kill_code=kill_code, output=node.output)


# ---------------------------------------------------------------- parameters


def reference_request():
    """Return a 2-link request with an explicit seed: the same request gives the same answer."""
    request = SolveIK.Request()
    request.target.pose.position.x, request.target.pose.position.y = 0.7, -1.1
    request.seed_names, request.seed_positions = ['joint1', 'joint2'], [0.3, 0.4]
    return request


def _raw_value(kind, **field):
    """Return a ParameterValue of an explicit type (for the wrong-type cases)."""
    return ParameterValue(type=kind, **field)


# (name, value) pairs the node must reject, each with a reason, changing nothing.
BAD_PARAMETERS = [
    ('solver.damping', value_of(math.nan)),
    ('solver.damping', value_of(math.inf)),
    ('solver.damping', value_of(-math.inf)),
    ('solver.damping', value_of(1e300)),
    ('solver.timeout', value_of(math.nan)),
    ('solver.timeout', value_of(-0.001)),
    ('solver.timeout', value_of(math.inf)),
    ('solver.orientation_weight', value_of(math.nan)),
    ('solver.orientation_tolerance', value_of(4.0)),
    ('solver.position_tolerance', value_of(0.0)),
    ('following.max_joint_step', value_of(math.inf)),
    ('following.max_joint_step', value_of(-1.0)),
    ('solver.max_iterations', value_of(2 ** 62)),
    ('solver.max_iterations', value_of(-(2 ** 63))),
    ('solver.max_restarts', value_of(-1)),
    ('solver.random_seed', value_of(2 ** 40)),
    ('solver.random_seed', value_of(-5)),
    ('solver.damping', value_of('0.1')),
    ('solver.damping', value_of(True)),
    ('solver.max_iterations', value_of(1.5)),
    ('solver.max_iterations', value_of('100')),
    ('solver.solution_choice', value_of('nearest')),
    ('solver.solution_choice', value_of(1)),
    ('solver.method', value_of('')),
    ('solver.method', _raw_value(ParameterType.PARAMETER_STRING_ARRAY,
                                 string_array_value=['newton'])),
    ('following.publish_best_effort', value_of(1)),
    ('following.publish_best_effort', value_of('true')),
    ('base_frame', value_of(2.0)),
    ('tip_frame', _raw_value(ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0])),
    ('robot_description', value_of('<robot name="empty"></robot>')),
    ('following.joint_states_output_topic', value_of('/elsewhere')),
    ('no.such.parameter', value_of(1.0)),
]
