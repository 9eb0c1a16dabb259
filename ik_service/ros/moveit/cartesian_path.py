"""
MoveIt's /compute_cartesian_path (GetCartesianPath) onto the pipeline's `path`.

start_state is the start (and the seed of the first point); group_name and link_name choose
the tip (link_name '' = the group's tip) and the joints that move; the tool origin moves on
straight lines through the waypoints (in header.frame_id), cut at max_step (0 takes
path.max_step). MoveIt's relative jump_threshold has no counterpart here and is refused
when set; revolute_jump_threshold (or prismatic_jump_threshold, for a prismatic arm) is
the absolute jump test [rad or m], 0 = path.jump_threshold. avoid_collisions checks the
node's scene; path_constraints' joint constraints bound the joints (others are refused);
the scaling factors time the trajectory (0 = the path.* parameter); a max_cartesian_speed
is refused (the timing limits the joints only). As move_group answers,
a path computed in part is SUCCESS with its fraction, the message saying where it stopped.
"""

from ik_service.pipeline import run
from ik_service.pipeline.errors import Code, RequestError
from ik_service.pipeline.requests import COLLISIONS_AVOID, COLLISIONS_IGNORE, Request
from ik_service.pipeline.requests import StampedPose
from ik_service.ros.conversions import fill_trajectory, pose_values
from ik_service.ros.moveit.common import answer, joint_bounds, set_code, state_of
from moveit_msgs.srv import GetCartesianPath


class CartesianPathService:
    """/compute_cartesian_path on the planner companion, over the host's context."""

    def __init__(self, host, node, qos, group, names):
        """Create it on `node` in callback `group`, queue `qos`; names(name): resolved."""
        self._host = host
        node.create_service(GetCartesianPath, names('compute_cartesian_path'), self._on_call,
                            qos_profile=qos, callback_group=group)

    def _on_call(self, message, response):
        """Serve one call; every failure is a MoveIt error code."""
        context = self._host.call_context()

        def call():
            planned = run.path(context, request_of(message))
            if len(planned.path.theta) > 1:
                self._host.remember((planned.model, planned.path.theta[-1]))
            response.start_state = message.start_state
            return fill(response, planned)

        return answer(self._host.get_logger(), 'compute_cartesian_path',
                      GetCartesianPath.Response, call)


#: The fields the node has no counterpart of, refused when set: {field: what to do instead}.
UNSUPPORTED = {
    'jump_threshold': 'a relative jump test is not supported; give revolute_jump_threshold '
                      '(and prismatic_jump_threshold) in rad (m), or 0 for path.jump_threshold',
    'max_cartesian_speed': 'a Cartesian speed limit is not supported; scale the joints with '
                           'max_velocity_scaling_factor, or give 0',
}


def request_of(message):
    """Return the pipeline's Request of a GetCartesianPath request."""
    for field, instead in UNSUPPORTED.items():
        if getattr(message, field) > 0:
            raise RequestError(Code.INVALID_REQUEST,
                               f'{field} {getattr(message, field):g}: {instead}')
    names, positions, _ = state_of(message.start_state, 'start_state')
    frame = message.header.frame_id
    return Request(
        tips=(message.link_name,),
        targets=tuple(StampedPose(frame, *pose_values(pose), f'waypoints[{i}]')
                      for i, pose in enumerate(message.waypoints)),
        seed_names=names, seed_positions=positions,
        settings={'max_step': message.max_step,
                  'jump_threshold': (message.revolute_jump_threshold
                                     or message.prismatic_jump_threshold),
                  'velocity_scaling': message.max_velocity_scaling_factor,
                  'acceleration_scaling': message.max_acceleration_scaling_factor},
        collisions=COLLISIONS_AVOID if message.avoid_collisions else COLLISIONS_IGNORE,
        group=message.group_name,
        joint_bounds=joint_bounds(message.path_constraints, 'path_constraints'))


def fill(response, planned):
    """Fill a GetCartesianPath response from a Planned: the trajectory and its fraction."""
    model, path = planned
    fill_trajectory(response.solution.joint_trajectory, model, path)
    response.fraction = float(path.fraction)
    set_code(response.error_code, Code.SUCCESS, path.message)
    return response
