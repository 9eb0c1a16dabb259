"""CommandSmoother: a command stream within its limits per second, whatever the target rate."""

from ik_service.following import CommandSmoother, StreamLimits
import numpy as np
import pytest

LIMITS = StreamLimits(velocity=np.array([1.0, 2.0, 0.5]), acceleration=np.array([3.0, 4.0, 2.0]),
                      jerk=np.array([30.0, 40.0, 20.0]), lower=np.full(3, -3.0),
                      upper=np.full(3, 3.0))
PERIOD = 0.01


def run(target_rate, seconds, goal_of, deadman=0.1, stop_at=None):
    """Stream goal_of(t) at target_rate [Hz] for `seconds`, stepping at 1 / PERIOD; commands."""
    smoother = CommandSmoother(LIMITS, PERIOD, deadman)
    smoother.reset(np.zeros(3))
    commands, next_goal = [], 0.0
    for tick in range(1, int(round(seconds / PERIOD)) + 1):
        now = tick * PERIOD
        while next_goal <= now and (stop_at is None or next_goal < stop_at):
            smoother.aim(goal_of(next_goal), next_goal)
            next_goal += 1.0 / target_rate
        commands.append(smoother.step(now))
    return commands


def derivatives(commands):
    """Return the finite-difference velocities and accelerations of the commands' positions."""
    positions = np.array([command.position for command in commands])
    times = np.array([command.time for command in commands])
    velocity = np.diff(positions, axis=0) / np.diff(times)[:, None]
    return velocity, np.diff(velocity, axis=0) / np.diff(times)[1:, None]


@pytest.mark.parametrize('rate', [30.0, 100.0, 1000.0])
def test_every_command_is_within_the_limits_judged_from_the_commands_themselves(rate):
    commands = run(rate, 4.0, lambda t: np.array([2.5 * np.sin(3 * t), -2.0, 1.0]))
    velocity, acceleration = derivatives(commands)
    assert np.all(np.abs(velocity) <= LIMITS.velocity * (1 + 1e-6))
    assert np.all(np.abs(acceleration) <= LIMITS.acceleration * (1 + 1e-3))
    assert np.all(np.abs([c.velocity for c in commands]) <= LIMITS.velocity * (1 + 1e-9))


def test_the_motion_does_not_go_faster_when_the_stream_does():
    """A 1 kHz stream and a 100 Hz stream of the same far goal reach it at the same time."""
    goal = np.array([2.0, -2.0, 1.0])
    slow, fast = (run(rate, 5.0, lambda t: goal) for rate in (100.0, 1000.0))
    arrival = [next(c.time for c in commands if np.allclose(c.position, goal, atol=1e-9))
               for commands in (slow, fast)]
    assert arrival[0] == pytest.approx(arrival[1], abs=PERIOD)
    # joint 2 (0.5 rad/s) needs at least 2 s for 1 rad
    assert arrival[0] >= 1.0 / LIMITS.velocity[2]


def test_after_the_deadman_timeout_it_brakes_within_the_limits_and_holds():
    commands = run(100.0, 3.0, lambda t: np.array([3.0 * t, -3.0 * t, t]), deadman=0.1,
                   stop_at=0.8)
    velocity, acceleration = derivatives(commands)
    assert np.all(np.abs(acceleration) <= LIMITS.acceleration * (1 + 1e-3))
    moving = [c for c in commands if c.time < 0.8]
    assert np.abs(moving[-1].velocity).max() > 0.3 and not moving[-1].holding
    late = [c for c in commands if c.time > 2.0]
    assert all(c.holding for c in late)
    assert np.all(np.array([c.velocity for c in late]) == 0.0)
    np.testing.assert_array_equal(late[0].position, late[-1].position)


def test_a_goal_after_holding_is_reached_exactly_and_then_held():
    smoother = CommandSmoother(LIMITS, PERIOD, 1.5)
    smoother.reset(np.zeros(3))
    assert smoother.step(0.01).holding
    goal = np.array([0.1, -0.2, 0.3])
    smoother.aim(goal, 0.02)
    commands = [smoother.step(tick * PERIOD) for tick in range(3, 300)]
    reached = [c for c in commands if 1.2 < c.time < 1.5]
    assert reached and all(not c.holding and np.array_equal(c.position, goal) for c in reached)
    assert commands[-1].holding and np.array_equal(commands[-1].position, goal)
