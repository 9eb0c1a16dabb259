"""Following into each output: a smoothed command stream within its limits, over real ROS."""

import math
import signal
import threading
import time

from geometry_msgs.msg import PoseStamped
from ik_testing.clients import wait_for
from ik_testing.controllers import refusals
from ik_testing.processes import NodeProcess
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

RATE = 100.0  # [Hz] following.command_rate
PERIOD = 1.0 / RATE
VELOCITY = 1.0  # [rad/s] the URDF's 2 rad/s times following.velocity_scaling 0.5
ACCELERATION = 3.0  # [rad/s^2] path.max_acceleration, following.acceleration_scaling 1
DEADMAN = 0.3  # [s]
EMPTY = "''"  # an empty string parameter on the command line
# case: (following.output, message type, topic in the namespace, the command joints' order,
# following.trajectory_rates)
CASES = {
    'joint_state': ('joint_state', JointState, 'ik_joint_command', '', False),
    'joint_trajectory': ('joint_trajectory', JointTrajectory,
                         'joint_trajectory_controller/joint_trajectory', '', False),
    'joint_trajectory_rates': ('joint_trajectory', JointTrajectory,
                               'joint_trajectory_controller/joint_trajectory', '', True),
    'float64_multi_array': ('float64_multi_array', Float64MultiArray,
                            'forward_position_controller/commands', 'joint2, joint1', False),
}


def two_link_reach(theta):
    """Return the tip position (x, y) of the 2-link arm at theta (joint1, joint2)."""
    t1, t2 = theta
    return math.cos(t1) + math.cos(t1 + t2), math.sin(t1) + math.sin(t1 + t2)


class Commands:
    """The commands received on an output: receive time, positions and velocities (joint1, 2)."""

    def __init__(self, output):
        """Start empty for `output` (a following.output)."""
        self.output = output
        self.lock = threading.Lock()
        self.times, self.positions, self.velocities, self.messages = [], [], [], []

    def take(self, message):
        """Record one message (a subscription callback)."""
        if self.output == 'float64_multi_array':
            position, velocity = list(reversed(message.data)), None  # joint2, joint1
        elif self.output == 'joint_trajectory':
            assert list(message.joint_names) == ['joint1', 'joint2']
            point, = message.points
            position, velocity = point.positions, point.velocities or None
        else:
            assert list(message.name) == ['joint1', 'joint2']
            position, velocity = message.position, message.velocity
        with self.lock:
            self.times.append(time.monotonic())
            self.positions.append(list(position))
            self.velocities.append(None if velocity is None else list(velocity))
            self.messages.append(message)

    def since(self, start):
        """Return (positions (n, 2), velocities (n, 2) or None, messages) from index start."""
        with self.lock:
            positions = np.array(self.positions[start:])
            velocities = self.velocities[start:]
            messages = self.messages[start:]
        return positions, None if velocities[0] is None else np.array(velocities), messages


def assert_within_limits(positions, velocities):
    """Check the commands' steps one period apart, and their own velocities, against the limits."""
    velocity = np.diff(positions, axis=0) / PERIOD
    acceleration = np.diff(velocity, axis=0) / PERIOD
    assert np.abs(velocity).max() <= VELOCITY * (1 + 1e-6), np.abs(velocity).max()
    assert np.abs(acceleration).max() <= ACCELERATION * (1 + 1e-3), np.abs(acceleration).max()
    if velocities is not None:
        assert np.abs(velocities).max() <= VELOCITY * (1 + 1e-9)


@pytest.fixture(params=list(CASES))
def streaming(request, ros_client):
    """Yield (Commands, target publisher, rates) of a node following into a CASES output."""
    output, message_type, topic, joints, rates = CASES[request.param]
    namespace = f'/stream_{request.param}'
    process = NodeProcess(['-r', f'__ns:={namespace}',
                           '-p', f'following.output:={output}',
                           '-p', f'following.trajectory_rates:={str(rates).lower()}',
                           '-p', f'following.command_rate:={RATE}',
                           '-p', 'following.joint_states_output_topic:=ik_joint_command',
                           '-p', f'following.joint_trajectory_topic:={topic}',
                           '-p', f'following.commands_topic:={topic}',
                           '-p', f'following.command_joints:={joints or EMPTY}',
                           '-p', 'following.velocity_scaling:=0.5',
                           '-p', f'path.max_acceleration:={ACCELERATION}',
                           '-p', 'following.max_jerk:=60.0',
                           '-p', f'following.deadman_timeout:={DEADMAN}'])
    commands = Commands(output)
    subscription = ros_client.node.create_subscription(
        message_type, f'{namespace}/{topic}', commands.take, 100)
    publisher = ros_client.node.create_publisher(PoseStamped,
                                                 f'{namespace}/ik_service/target_pose', 1)
    try:
        assert wait_for(lambda: publisher.get_subscription_count() > 0
                        and subscription.get_publisher_count() > 0), process.output
        yield commands, publisher, rates
    finally:
        ros_client.node.destroy_subscription(subscription)
        ros_client.node.destroy_publisher(publisher)
        process.assert_stops_cleanly(signal.SIGINT)


def target(x, y):
    """Return a PoseStamped of the position (x, y)."""
    message = PoseStamped()
    message.pose.position.x, message.pose.position.y = x, y
    return message


def stream(publisher, position_of, seconds, rate):
    """Publish position_of(t) at `rate` [Hz] for `seconds`."""
    start = time.monotonic()
    while (now := time.monotonic() - start) < seconds:
        publisher.publish(target(*position_of(now)))
        time.sleep(1.0 / rate)


def test_every_output_streams_within_the_limits_converges_and_holds(streaming):
    commands, publisher, rates = streaming
    # a first target: the stream starts at rest at its solution
    assert wait_for(lambda: (publisher.publish(target(1.5, 0.0)), commands.times)[1],
                    timeout=10.0, interval=0.05)
    start = len(commands.times)
    # a fast stream of targets sweeping the arm, at 500 Hz: the commands keep the limits
    stream(publisher, lambda t: (1.5 * math.cos(2.0 * t), 1.5 * math.sin(2.0 * t)), 1.5,
           500.0)
    # then one target, repeated, until the commands reach its solution
    final = (0.4, 1.5)

    def reached():
        publisher.publish(target(*final))
        with commands.lock:
            return math.dist(two_link_reach(commands.positions[-1]), final) < 1e-5
    assert wait_for(reached, timeout=15.0, interval=0.02), commands.positions[-1]
    # a far target, given briefly: after the deadman timeout the stream brakes and holds
    stream(publisher, lambda t: (-1.9, -0.2), 0.1, 100.0)
    time.sleep(DEADMAN + 2.0)
    held = len(commands.times)
    time.sleep(0.5)
    positions, velocities, messages = commands.since(start)
    assert_within_limits(positions, velocities)
    tail, tail_velocities, _ = commands.since(held)
    assert len(tail) >= 0.5 * RATE * 0.5, 'the stream goes on while holding'
    assert np.all(tail == tail[0]), 'the command holds after the deadman timeout'
    assert math.dist(two_link_reach(tail[0]), (-1.9, -0.2)) > 0.05, 'it stopped short'
    if tail_velocities is not None:
        assert np.all(tail_velocities == 0.0)
    moved = np.abs(np.diff(positions, axis=0)).max(axis=1) > 0
    assert moved.sum() > 1.5 * RATE, 'the limits were met by a stream that moved'
    if commands.output == 'joint_state':
        stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                           for m in messages])
        assert np.all(np.diff(stamps) > 0)
        assert np.median(np.diff(stamps)) == pytest.approx(PERIOD, rel=0.5)
    if commands.output == 'joint_trajectory':
        joints = ['joint1', 'joint2']
        for message in messages:
            # what joint_trajectory_controller checks; with rates, a moving point needs
            # allow_nonzero_velocity_at_trajectory_end
            assert refusals(message, joints,
                            allow_nonzero_velocity_at_trajectory_end=rates) == []
            point, = message.points
            assert (message.header.stamp.sec, message.header.stamp.nanosec) == (0, 0)
            assert point.time_from_start.sec == 0
            assert point.time_from_start.nanosec == int(1e9 * PERIOD)
            assert len(point.velocities) == len(point.accelerations) == (2 if rates else 0)
            if rates:
                assert np.abs(point.accelerations).max() <= ACCELERATION * (1 + 1e-9)
        refused = [m for m in messages if refusals(m, joints)]
        assert bool(refused) == rates, 'the default controller refuses moving rates only'
        if rates:
            assert 'the last point moves' in refusals(refused[0], joints)[0]


def test_a_1khz_stream_moves_no_faster_than_a_100hz_one(ros_client):
    """The same far move, targets at 1 kHz or at 100 Hz: the commands take as many periods."""
    periods = []
    process = NodeProcess(['-r', '__ns:=/pace', '-p', f'following.command_rate:={RATE}',
                           '-p', 'following.velocity_scaling:=0.5',
                           '-p', f'following.deadman_timeout:={DEADMAN}'])
    commands = Commands('joint_state')
    subscription = ros_client.node.create_subscription(JointState, '/pace/joint_states',
                                                       commands.take, 100)
    publisher = ros_client.node.create_publisher(PoseStamped, '/pace/ik_service/target_pose', 1)
    try:
        assert wait_for(lambda: publisher.get_subscription_count() > 0
                        and subscription.get_publisher_count() > 0), process.output
        assert wait_for(lambda: (publisher.publish(target(1.9, 0.0)), commands.times)[1],
                        timeout=10.0, interval=0.05)
        for rate, goal in ((1000.0, (0.0, 1.9)), (100.0, (1.9, 0.0))):
            start = len(commands.times)

            def arrived(goal=goal):
                with commands.lock:
                    return (len(commands.times) > start
                            and math.dist(two_link_reach(commands.positions[-1]), goal) < 1e-5)
            deadline = time.monotonic() + 15.0
            while not arrived() and time.monotonic() < deadline:
                stream(publisher, lambda t, goal=goal: goal, 0.05, rate)
            assert arrived()
            positions, _, _ = commands.since(start)
            moving = np.flatnonzero(np.abs(np.diff(positions, axis=0)).max(axis=1) > 0)
            periods.append(moving[-1] - moving[0] + 1)
    finally:
        ros_client.node.destroy_subscription(subscription)
        ros_client.node.destroy_publisher(publisher)
        process.assert_stops_cleanly(signal.SIGINT)
    # joint1 turns pi/2 at 1 rad/s either way: at least 1.57 s of commands, the same count
    assert min(periods) >= 1.5 * RATE
    assert abs(periods[0] - periods[1]) <= 2, periods


@pytest.mark.parametrize('arguments, reason', [
    (['following.output:=joint_trajectory'], 'set following.command_rate'),
    (['following.output:=twist', 'following.command_rate:=100.0'],
     'one of: joint_state, joint_trajectory, float64_multi_array'),
    (['following.command_rate:=-5.0'], 'following.command_rate'),
])
def test_a_following_set_up_that_cannot_start_is_refused_with_the_reason(arguments, reason):
    process = NodeProcess(['-r', '__ns:=/unsmoothed']
                          + [word for argument in arguments for word in ('-p', argument)])
    assert wait_for(lambda: process.process.poll() is not None, timeout=20.0)
    assert process.stop() == 1
    assert reason in process.output and 'cannot start' in process.output
