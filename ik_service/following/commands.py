"""
A follower's smoothed command stream, per robot: `CommandStream`.

The follower aims the stream at each published answer (`aim`), and a timer steps it every
control period (`step`): one `CommandSmoother` per robot session, rebuilt when the robot is
swapped, its limits (`stream_limits`) and deadman timeout changed in place when the
parameters change, so the motion goes on from the command's state. A new robot's stream
starts at rest where the robot is measured to be, else at its first answer.
"""

import collections

from ik_service.following.smoother import CommandSmoother, StreamLimits
import numpy as np

#: One step of the stream: the RobotModel commanded and its `Command`.
Step = collections.namedtuple('Step', 'model command')


def stream_limits(joint_limits, velocity_scaling, acceleration_scaling, jerk, model):
    """
    Return the `StreamLimits` of a model's joints.

    joint_limits: the robot's `JointLimits` (velocity and acceleration per joint, the ones a
    path is timed with); velocity_scaling, acceleration_scaling: in (0, 1]; jerk: [rad/s^3
    | m/s^3] of every joint; model: the RobotModel (its position limits).
    """
    scaled = joint_limits.scaled(velocity_scaling, acceleration_scaling)
    return StreamLimits(scaled.velocity, scaled.acceleration, np.full(model.m, float(jerk)),
                        np.asarray(model.lower, dtype=float),
                        np.asarray(model.upper, dtype=float))


def _same(a, b):
    """Return whether two StreamLimits hold the same values."""
    return all(np.array_equal(x, y) for x, y in zip(a, b))


class CommandStream:
    """
    Smoothed commands every `period` [s] toward a follower's latest answer.

    Not thread-safe: the follower's thread calls `aim` and `step`.
    """

    def __init__(self, period):
        """period: [s] of the control steps, > 0."""
        self.period = float(period)
        self._session = None
        self._smoother = None

    def aim(self, session, theta, limits, deadman, now, measured=None):
        """
        Make theta (m,) of session's model, answered at now [s], where the stream goes.

        limits: `StreamLimits` of the model; deadman: [s] without a goal after which the
        command brakes and holds; measured: None or the robot's joints (m,), where a new
        robot's stream starts (else at theta).
        """
        if self._session is not session:
            self._session = session
            self._smoother = CommandSmoother(limits, self.period, deadman)
            self._smoother.reset(theta if measured is None else measured)
        else:
            if not _same(self._smoother.limits, limits):
                self._smoother.limits = limits
            self._smoother.deadman = float(deadman)
        self._smoother.aim(theta, now)

    def step(self, now):
        """Return the `Step` one period on at now [s], or None before the first aim."""
        if self._smoother is None:
            return None
        return Step(self._session.model, self._smoother.step(now))
