"""
Jerk-limited joint commands toward the latest answer of a target stream: `CommandSmoother`.

Each control step (`step`, every `period` seconds) moves the command along a trajectory
that ruckig (the online trajectory generator MoveIt Servo smooths with) plans from the
command's current position, velocity and acceleration to the latest goal at rest, within
the limits (`StreamLimits`, per second) and the joints' position limits. A new goal
(`aim`) only changes where the next steps go, so the speed of the motion never depends on
the rate of the stream. When no goal has arrived for `deadman` seconds the command brakes
to rest within the same limits and holds there until the next goal.
"""

import typing

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig


class StreamLimits(typing.NamedTuple):
    """
    The limits of a command stream, per joint (m,), each finite and > 0.

    velocity [rad/s | m/s], acceleration [rad/s^2 | m/s^2], jerk [rad/s^3 | m/s^3];
    lower, upper: (m,) the joints' position limits [rad | m] (inf: none).
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class Command(typing.NamedTuple):
    """
    One command: position, velocity, acceleration (m,) each, at `time` [s] of the clock.

    holding: no goal arrived within the deadman timeout (braking, or at rest).
    """

    time: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    holding: bool


class CommandSmoother:
    """
    Commands every `period` [s] toward the latest goal, within `StreamLimits`.

    Not thread-safe: one owner calls `reset`, `aim` and `step` (the follower's thread).
    `limits` and `deadman` [s] may be changed between steps: the motion goes on from the
    command's current state.
    """

    def __init__(self, limits, period, deadman):
        """limits: StreamLimits; period: [s] of the control steps, > 0; deadman: [s], > 0."""
        self._period = float(period)
        self.deadman = float(deadman)
        m = len(limits.velocity)
        self._ruckig = Ruckig(m, self._period)
        self._input = InputParameter(m)
        self._output = OutputParameter(m)
        self.limits = limits
        self._goal_time = None
        self._holding = True

    @property
    def limits(self):
        """Return the `StreamLimits` the next steps keep."""
        return self._limits

    @limits.setter
    def limits(self, limits):
        """Keep `limits` from the next step on, from the command's current state."""
        self._limits = limits
        self._input.max_velocity = np.asarray(limits.velocity, dtype=float).tolist()
        self._input.max_acceleration = np.asarray(limits.acceleration, dtype=float).tolist()
        self._input.max_jerk = np.asarray(limits.jerk, dtype=float).tolist()
        finite = np.isfinite(limits.lower) & np.isfinite(limits.upper)
        if finite.all():
            self._input.min_position = np.asarray(limits.lower, dtype=float).tolist()
            self._input.max_position = np.asarray(limits.upper, dtype=float).tolist()

    @property
    def period(self):
        """[s] the control period."""
        return self._period

    def reset(self, position):
        """Start (again) at rest at position (m,) [rad | m], holding it until a goal comes."""
        self._input.current_position = np.asarray(position, dtype=float).tolist()
        self._rest()
        self._goal_time = None
        self._holding = True

    def _rest(self):
        """Stand still exactly at the current position: zero rates, the position its goal."""
        zeros = [0.0] * len(self._input.current_position)
        self._input.current_velocity = zeros
        self._input.current_acceleration = zeros
        self._input.target_position = list(self._input.current_position)
        self._input.target_velocity = zeros
        self._input.target_acceleration = zeros
        self._input.control_interface = ControlInterface.Position

    def aim(self, goal, now):
        """Make goal (m,) [rad | m], arrived at now [s], where the next steps go (at rest)."""
        self._input.control_interface = ControlInterface.Position
        self._input.target_position = np.asarray(goal, dtype=float).tolist()
        self._input.target_velocity = [0.0] * len(goal)
        self._goal_time = float(now)
        self._holding = False

    def step(self, now):
        """
        Return the `Command` one period on from the last one, at now [s].

        Past the deadman timeout since the last goal, the step brakes toward rest (velocity
        control to zero) and then holds the position reached.
        """
        if not self._holding and (self._goal_time is None
                                  or now - self._goal_time > self.deadman):
            self._holding = True
            self._input.control_interface = ControlInterface.Velocity
            zeros = [0.0] * len(self._input.current_position)
            self._input.target_velocity = zeros
            self._input.target_acceleration = zeros
        result = self._ruckig.update(self._input, self._output)
        if result not in (Result.Working, Result.Finished):
            raise RuntimeError(f'ruckig could not plan the next command: {result}')
        self._output.pass_to_input(self._input)
        if result == Result.Finished:  # at the goal, or braked: stand exactly there
            if not self._holding:
                self._input.current_position = list(self._input.target_position)
            self._rest()
        return Command(float(now), np.array(self._input.current_position),
                       np.array(self._input.current_velocity),
                       np.array(self._input.current_acceleration), self._holding)
