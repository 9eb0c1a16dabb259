"""
The ROS-free part of following a stream of targets: `CommandSmoother`, `CommandStream`.

A follower hands each solved target to a CommandStream, whose CommandSmoother turns the
answers into commands a controller accepts: one every control period, within velocity,
acceleration and jerk limits per second (however fast the targets arrive), braking to a
stop and holding when the targets stop. The node's following (`ik_service.ros.target_pose`)
steps it on a timer when following.command_rate is set.
"""

from ik_service.following.commands import CommandStream, Step, stream_limits
from ik_service.following.smoother import Command, CommandSmoother, StreamLimits

__all__ = ['Command', 'CommandSmoother', 'CommandStream', 'Step', 'StreamLimits',
           'stream_limits']
