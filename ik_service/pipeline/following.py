"""
Target following's state: the warm start of the next target, and what to publish.

The pipeline (`ik_service.pipeline.run.follow`) solves each target from `Follower`'s warm
start; the follower then says what to publish: the solution moved by at most
following.max_joint_step from the last one published, or nothing for an unreachable target
unless following.publish_best_effort.
"""

import numpy as np


def limit_step(previous, theta, max_step):
    """Return theta moved from `previous` by at most `max_step` per joint (0 = no limit)."""
    if previous is None or max_step <= 0:
        return theta
    return previous + np.clip(theta - previous, -max_step, max_step)


class Follower:
    """The state of target following: the last published joints, per robot session."""

    def __init__(self):
        """Start with nothing published."""
        self._session = None
        self._last = None

    def start_configuration(self, session, robot_theta):
        """Return the warm start: the robot's joints, else the last solution, else mid-range."""
        if robot_theta is not None:  # `stages.measured`: its turns reduced already
            return robot_theta
        if self._session is session and self._last is not None:
            return self._last
        return session.model.mid_configuration()

    def publishable(self, session, result, values):
        """
        Return the joints (m,) to publish for a solve's IKResult, or None; remember them.

        values: the node's parameter values (following.publish_best_effort,
        following.max_joint_step).
        """
        if not result.success and not values['following.publish_best_effort']:
            return None
        previous = self._last if self._session is session else None
        theta = limit_step(previous, result.theta, values['following.max_joint_step'])
        self._session, self._last = session, theta
        return theta
