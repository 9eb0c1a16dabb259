"""
MoveIt's /compute_ik (GetPositionIK) and /compute_fk (GetPositionFK) onto the pipeline.

/compute_ik: group_name resolves through the SRDF (its tip is the tip of an ik_link_name
left ''; its joints move, the solved joints outside it keep their robot_state values);
robot_state is the seed; ik_link_name with pose_stamped, or ik_link_names with
pose_stamped_vector (several tips); avoid_collisions checks the node's scene; a timeout of
0 takes solver.timeout; constraints' joint_constraints bound the joints. The answer is
verified (FK) like every solve; any failed search is NO_IK_SOLUTION, as move_group answers,
the message saying why. The solution's joint_state covers the whole robot.
/compute_fk: the poses of fk_link_names at robot_state, in header.frame_id.
"""

from geometry_msgs.msg import PoseStamped
from ik_service.pipeline import forward, run
from ik_service.pipeline.errors import Code, RequestError
from ik_service.pipeline.requests import COLLISIONS_AVOID, COLLISIONS_IGNORE, Request
from ik_service.ros.conversions import matrix_to_pose, stamped_pose
from ik_service.ros.moveit.common import answer, joint_bounds, seconds, set_code, state_of
from moveit_msgs.msg import MoveItErrorCodes
from moveit_msgs.srv import GetPositionFK, GetPositionIK


class KinematicsServices:
    """/compute_ik and /compute_fk on a node of its own thread, over the host's context."""

    def __init__(self, host, node, qos, names):
        """Create both on `node` (the solver companion), queue `qos`; names(name): resolved."""
        self._host = host
        node.create_service(GetPositionIK, names('compute_ik'), self._on_ik, qos_profile=qos)
        node.create_service(GetPositionFK, names('compute_fk'), self._on_fk, qos_profile=qos)

    def _on_ik(self, message, response):
        """Serve one /compute_ik call; every failure is a MoveIt error code."""
        context = self._host.call_context()

        def call():
            request, given = ik_request_of(message.ik_request)
            solved = run.solve(context, request)
            if solved.result.success:
                self._host.remember((solved.model, solved.result.theta))
            return fill_ik(response, context.session, solved, given)

        return answer(self._host.get_logger(), 'compute_ik', GetPositionIK.Response, call)

    def _on_fk(self, message, response):
        """Serve one /compute_fk call; every failure is a MoveIt error code."""
        context = self._host.call_context()

        def call():
            names, positions, _ = state_of(message.robot_state, 'robot_state')
            request = Request(frame=message.header.frame_id, seed_names=names,
                              seed_positions=positions)
            links = list(message.fk_link_names)
            poses = forward.link_poses(context, request, links)
            frame = message.header.frame_id or context.session.base_frame
            for pose in poses:
                stamped = PoseStamped(pose=matrix_to_pose(pose))
                stamped.header.frame_id, stamped.header.stamp = frame, message.header.stamp
                response.pose_stamped.append(stamped)
            response.fk_link_names = links
            set_code(response.error_code, Code.SUCCESS,
                     f'{len(links)} links placed in {frame}')
            return response

        return answer(self._host.get_logger(), 'compute_fk', GetPositionFK.Response, call)


def ik_request_of(ik):
    """
    Return (the pipeline's Request, the robot_state's {joint: value}) of a PositionIKRequest.

    RequestError INVALID_LINK_NAME when ik_link_names and pose_stamped_vector do not pair
    up; joint_bounds' refusals for constraints the node does not take.
    """
    if ik.pose_stamped_vector:
        links = list(ik.ik_link_names) or ['']
        if len(links) != len(ik.pose_stamped_vector):
            raise RequestError(Code.INVALID_LINK_NAME,
                               f'{len(ik.ik_link_names)} ik_link_names for '
                               f'{len(ik.pose_stamped_vector)} poses of pose_stamped_vector: '
                               'they pair one to one')
        targets = tuple(stamped_pose(pose, f'pose_stamped_vector[{i}]')
                        for i, pose in enumerate(ik.pose_stamped_vector))
    else:
        links = [ik.ik_link_name]
        targets = (stamped_pose(ik.pose_stamped, 'pose_stamped'),)
    names, positions, given = state_of(ik.robot_state, 'robot_state')
    timeout = seconds(ik.timeout)
    request = Request(
        tips=tuple(links), targets=targets, seed_names=names, seed_positions=positions,
        settings={'timeout': timeout if timeout > 0 else -1.0},
        collisions=COLLISIONS_AVOID if ik.avoid_collisions else COLLISIONS_IGNORE,
        group=ik.group_name, joint_bounds=joint_bounds(ik.constraints, 'constraints'))
    return request, given


def fill_ik(response, session, solved, given):
    """Fill a GetPositionIK response from a Solved: the whole robot's state, or why not."""
    result = solved.result
    if not result.success:
        detail = f' ({result.detail})' if result.detail else ''
        set_code(response.error_code, MoveItErrorCodes.NO_IK_SOLUTION,
                 f'no verified solution: {result.reason}{detail}')
        return response
    names, positions = forward.whole_state(session, solved.model, result.theta, given)
    state = response.solution.joint_state
    state.name, state.position = names, positions
    state.header.frame_id = session.base_frame
    set_code(response.error_code, Code.SUCCESS,
             f'solved by {result.method} in {result.iterations} iterations, verified by FK')
    return response
