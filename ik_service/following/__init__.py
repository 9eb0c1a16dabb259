"""
The ROS-free part of following a stream of targets: `CommandSmoother`.

The node's follower (`ik_service.ros.follower`) solves each target and hands the answer
to a CommandSmoother, which turns the answers into commands a controller accepts: one
every control period, within velocity, acceleration and jerk limits per second (however
fast the targets arrive), braking to a stop and holding when the targets stop.
"""

from ik_service.following.smoother import Command, CommandSmoother, StreamLimits

__all__ = ['Command', 'CommandSmoother', 'StreamLimits']
