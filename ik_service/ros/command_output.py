"""
What following publishes, by following.output: `CommandOutput`.

- joint_state: sensor_msgs/JointState on following.joint_states_output_topic, stamped
  with the time of the command (positions; velocities too when smoothed);
- joint_trajectory: trajectory_msgs/JointTrajectory on following.joint_trajectory_topic,
  one point one control period ahead, its header stamp zero ("start now"), as MoveIt Servo
  feeds a joint_trajectory_controller. The point has positions only: a controller with its
  default allow_nonzero_velocity_at_trajectory_end false refuses a trajectory whose last
  point moves; with following.trajectory_rates, velocities and accelerations too;
- float64_multi_array: std_msgs/Float64MultiArray of positions on following.commands_topic,
  for a forward_position_controller.

Every message lists the joints in following.command_joints' order (the robot's chain order
when empty).
"""

import re

from builtin_interfaces.msg import Duration
from ik_service.core.errors import InvalidInputError
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

#: following.output: (message type, the parameter naming its topic).
OUTPUTS = {
    'joint_state': (JointState, 'following.joint_states_output_topic'),
    'joint_trajectory': (JointTrajectory, 'following.joint_trajectory_topic'),
    'float64_multi_array': (Float64MultiArray, 'following.commands_topic'),
}


def joint_names(text):
    """Return the joint names of following.command_joints (commas or spaces between)."""
    return tuple(name for name in re.split(r'[,\s]+', text) if name)


def command_order(model, names):
    """
    Return the indices (n,) into the model's joints of the command joints `names`.

    names: () = every joint of the model, in its order. Raises InvalidInputError for a
    joint the model does not have, or one named twice.
    """
    if not names:
        return np.arange(model.m)
    unknown = [name for name in names if name not in model.joint_names]
    if unknown or len(set(names)) != len(names):
        raise InvalidInputError(
            f'following.command_joints {list(names)} must name each of its joints once, '
            f"among the robot's joints: {', '.join(model.joint_names)}")
    return np.array([model.joint_index(name) for name in names])


class CommandOutput:
    """The publisher of following.output, on a node, in the command joints' order."""

    def __init__(self, node, topic, values):
        """
        Create the publisher on `node` (the follower companion).

        topic: the resolved name of the output's topic; values: the parameter values
        (following.output, following.command_joints, following.command_rate).
        """
        self.kind = values['following.output']
        message_type, _ = OUTPUTS[self.kind]
        self._names = joint_names(values['following.command_joints'])
        rate = values['following.command_rate']
        self._ahead = Duration(nanosec=int(round(1e9 / rate))) if rate > 0 else Duration()
        self._rates = values['following.trajectory_rates']
        self._order = (None, None)
        self._publisher = node.create_publisher(message_type, topic, 10)

    def check(self, model):
        """Return the command joints' indices (n,) into model's joints; InvalidInputError."""
        if self._order[0] is not model:
            self._order = (model, command_order(model, self._names))
        return self._order[1]

    def publish(self, model, stamp, position, velocity=None, acceleration=None):
        """
        Publish one command of model's joints: position (m,), velocity and acceleration (m,).

        stamp: builtin_interfaces/Time of the command (JointState's header); velocity and
        acceleration: None when the command is an unsmoothed solution.
        """
        order = self.check(model)
        names = [model.joint_names[i] for i in order]
        positions = np.asarray(position, dtype=float)[order].tolist()
        if self.kind == 'float64_multi_array':
            message = Float64MultiArray(data=positions)
        elif self.kind == 'joint_trajectory':
            point = JointTrajectoryPoint(positions=positions, time_from_start=self._ahead)
            if self._rates:
                point.velocities = np.asarray(velocity)[order].tolist()
                point.accelerations = np.asarray(acceleration)[order].tolist()
            message = JointTrajectory(joint_names=names, points=[point])
        else:
            message = JointState(name=names, position=positions)
            message.header.stamp = stamp
            if velocity is not None:
                message.velocity = np.asarray(velocity)[order].tolist()
        self._publisher.publish(message)
