"""
Forward kinematics through the pipeline: the poses of links at a joint state, in a frame.

`link_poses` is MoveIt's GetPositionFK without ROS: each link (and the frame of the answer)
is placed by the model of the chain from the base to it (`RobotSession.model_for`), at the
request's joint state (its seed, by joint name: `ik_service.pipeline.stages.seed`), so
the same frames, joint names and codes hold as for a solve. `whole_state` is the joint
state of the whole robot that a solve's answer extends to.
"""

from ik_service.core.errors import NoMovableJointError
from ik_service.core.srdf import MOVABLE
from ik_service.pipeline.errors import Code, RequestError
from ik_service.pipeline.stages import model_for_tips, robot, seed
import numpy as np


def _in_base(session, context, request, link, field):
    """Return the (4, 4) pose of `link` in the base frame at the request's joint state."""
    if link == session.base_frame:
        return np.eye(4)
    try:
        model = model_for_tips(session, (link,))
    except NoMovableJointError:  # fixed to the base, or above it: the default model has it
        model = session.model
    except RequestError as exc:
        raise RequestError(exc.code, f'{field}: {exc}') from None
    theta = seed(session, model, request, context.last_solution, context.robot_joints)
    return session.solver_for(model).backend.frame_pose(theta, link)


def link_poses(context, request, links):
    """
    Return the (4, 4) poses of `links` in the request's frame ('' = the base frame).

    request: a Request whose seed is the joint state (none: the robot's measured joints,
    else the last solution, else mid-range, as a solve's seed); links: link names. RequestError
    INVALID_LINK_NAME for an unknown link, FRAME_TRANSFORM_FAILURE for an unknown frame,
    INVALID_ROBOT_STATE for a joint state that does not fit.
    """
    session = robot(context)
    if not links:
        raise RequestError(Code.INVALID_LINK_NAME, 'fk_link_names is empty: name the links '
                           f"to place; links are: {', '.join(session.model.frame_names)}")
    frame = request.frame or session.base_frame
    if frame not in session.model.frame_names:
        raise RequestError(Code.FRAME_TRANSFORM_FAILURE,
                           f"header.frame_id: unknown frame '{frame}'; frames are: "
                           f"{', '.join(session.model.frame_names)}")
    frame_in_base = _in_base(session, context, request, frame, 'header.frame_id')
    base_in_frame = np.linalg.inv(frame_in_base)
    return [base_in_frame @ _in_base(session, context, request, link, f'fk_link_names[{i}]')
            for i, link in enumerate(links)]


def whole_state(session, model, theta, given):
    """
    Return (names, positions) of every movable joint of the robot, in the URDF's order.

    The model's joints take theta (m,); any other joint its value in `given` ({name:
    value}, the request's state), else the value the model locks it at.
    """
    values = dict(model.locked_joints)
    values.update((name, value) for name, value in given.items() if name in values)
    values.update(zip(model.joint_names, theta.tolist()))
    names = [name for name, joint in session.urdf_tree.joints.items()
             if joint.kind in MOVABLE and name in values]
    return names, [float(values[name]) for name in names]
