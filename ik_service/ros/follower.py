"""
Target following: solve the newest target pose, warm-started, and say what to publish.

The node subscribes with depth 1 on a thread of its own, so a stream faster than the
solver drops old targets instead of queueing them: the newest target is always the one
solved, and the service never waits on the stream.
"""

from ik_service.ros.collisions import checker_of
from ik_service.ros.service import target_of
from ik_service_interfaces.srv import SolveIK
import numpy as np

COLLISIONS_PARAMETER = SolveIK.Request.COLLISIONS_PARAMETER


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
        if robot_theta is not None:
            return session.model.reduce_turns(robot_theta)
        if self._session is session and self._last is not None:
            return self._last
        return session.model.mid_configuration()

    def update(self, session, options, values, pose_stamped, robot_theta=None,
               collisions=None):
        """
        Solve one target; return (theta to publish or None, result).

        options: SolverOptions; values: the node's parameter values (following.*);
        robot_theta: the real robot's joints (m,) in model order, or None; collisions: the
        node's CollisionSettings (collision.avoid decides), or None to ignore collisions.
        Raises RequestError for a target the node cannot use (bad frame, NaN, avoidance
        without collision geometry).
        """
        model = session.model
        start = self.start_configuration(session, robot_theta)
        target = target_of(session, model, start, session.tip_frame, pose_stamped,
                           'target_pose')
        checker = (None if collisions is None else
                   checker_of(session, model, collisions, COLLISIONS_PARAMETER))
        result = session.solver_for(model).solve(target, seed=start, options=options,
                                                 collisions=checker)
        if not result.success and not values['following.publish_best_effort']:
            return None, result
        previous = self._last if self._session is session else None
        theta = limit_step(previous, result.theta, values['following.max_joint_step'])
        self._session, self._last = session, theta
        return theta, result
