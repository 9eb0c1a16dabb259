"""
The ROS-free part of following a stream of targets: `CommandSmoother`.

A follower hands each solved target to a CommandSmoother, which turns the answers into
commands a controller accepts: one every control period, within velocity, acceleration and
jerk limits per second (however fast the targets arrive), braking to a stop and holding
when the targets stop. The node's following (`ik_service.ros.target_pose`) publishes
JointState answers and does not use it yet.
"""

from ik_service.following.smoother import Command, CommandSmoother, StreamLimits

__all__ = ['Command', 'CommandSmoother', 'StreamLimits']
