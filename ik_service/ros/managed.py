"""
The managed (lifecycle) variant of the node: `ManagedIKServiceNode`, run by `main`.

The plain node's building blocks (`ik_service.ros.node.IKServiceNode`) behind rclpy's
lifecycle state machine, so `ros2 lifecycle set /ik_service configure` (the standard
lifecycle_msgs services ~/change_state, ~/get_state, ...) drives it:
- configure: takes the parameters' settings and loads the robot they name (a robot that
  cannot be loaded, or a following set-up that cannot start, fails the transition with its
  reason in the log); with no robot named, it comes from robot_description_topic once
  active;
- activate: creates the interfaces, their companion nodes and threads: the services and
  the action answer, following follows;
- deactivate: stops and destroys them again (the obstacle scene goes with them);
- cleanup: releases the robot, and the URDF and SRDF taken from the topics;
- shutdown (from any state): deactivates.
Parameters are declared from the start and can be set in every state; while unconfigured a
robot change is checked (a bad one is refused with its reason) but not kept: configure
loads the robot. `ik_lifecycle_node` and the launch argument `managed:=true` start it;
`ik_node` (the plain node, configured and active from the start) stays the default.
"""

import sys

from ik_service.ros import node as plain
from ik_service.ros.boundary import StartupError
from ik_service.ros.robot_source import RobotSource
from ik_service.ros.target_pose import check_following
from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn
from rclpy.node import Node

__all__ = ['ManagedIKServiceNode', 'main']


class ManagedIKServiceNode(LifecycleNodeMixin, plain.IKServiceNode):
    """The ik_service node as a lifecycle node: configure, activate, deactivate, cleanup."""

    def __init__(self, **kwargs):
        """Declare the parameters and the lifecycle services; load nothing yet (unconfigured)."""
        Node.__init__(self, 'ik_service', **kwargs)
        self._configured = False
        self._declare()
        LifecycleNodeMixin.__init__(self)

    def on_configure(self, state):
        """Load the robot the parameters name; FAILURE (logged) if it cannot be loaded."""
        values = self._settings.values
        try:
            check_following(self, values)
            self._load(values)
        except StartupError as exc:
            self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self._configured = True
        session = self._session
        self.get_logger().info(
            f'configured: robot from {session.source}' if session is not None else
            'configured without a robot: it comes from '
            f"'{values[plain.URDF + '_topic']}' once active")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        """Create the interfaces and start their threads: serving and following."""
        self._wire(self._settings.values)
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state):
        """Stop serving and following: the interfaces and their threads are destroyed."""
        self._unwire()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state):
        """Release the robot (and the URDF and SRDF taken from the topics)."""
        self._release()
        self.get_logger().info('cleaned up: the robot is released')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        """Stop serving and release the robot, from any state."""
        self._unwire()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state):
        """Stop serving and release the robot after a failed transition; back to unconfigured."""
        return self.on_shutdown(state)

    def _release(self):
        """Drop the robot session, the robot source (its topic URDF) and the last solution."""
        self._configured = False
        self._session = None
        self._source = RobotSource()
        self.remember(None)

    def _model_loaded(self, verb):
        """Take a robot a parameter change loaded: kept once configured, warmed once active."""
        if not self._configured:  # checked by the change, loaded by configure
            self._session = None
        elif self._wired is None:
            session = self._session
            self.get_logger().info(f'{verb} robot from {session.source} (inactive)')
        else:
            super()._model_loaded(verb)


def main(args=None):
    """Run the managed node until SIGINT or SIGTERM (it starts unconfigured)."""
    return plain.main(args, ManagedIKServiceNode)


if __name__ == '__main__':
    sys.exit(main())
