"""
The stages of a request's SRDF group and joint bounds: which tip, which joints move.

A request may name a planning group of the robot's SRDF (`Request.group`, MoveIt's
group_name). `group_tips` gives a tip left '' the group's tip; `held` holds every solved
joint outside the group at its seed value and narrows the limits by the request's
joint_bounds (MoveIt's joint constraints), by a model whose limits are those bounds
(`RobotSession.model_for`), so that the solver searches within them and the verification
checks them. Like the other stages, these raise RequestError or the core's exceptions and
never import ROS.
"""

from ik_service.pipeline.errors import Code, RequestError
import numpy as np


def group_of(session, name):
    """
    Return the SRDF Group `name` of the session's robot.

    UnknownGroupError (INVALID_GROUP_NAME, listing the groups) for a group the SRDF does
    not have; RequestError INVALID_GROUP_NAME if the robot was loaded without an SRDF.
    """
    if session.semantics is None:
        raise RequestError(Code.INVALID_GROUP_NAME,
                           f"unknown group '{name}': the robot has no SRDF, so no groups "
                           '(set robot_description_semantic or robot_description_semantic_file, '
                           'or publish it on robot_description_semantic)')
    return session.semantics.group(name)


def group_tips(session, request):
    """Return the request's tips, the first the group's tip if it is '' and a group is named."""
    if not request.group:
        return request.tips
    group = group_of(session, request.group)
    return (request.tips[0] or group.tip,) + tuple(request.tips[1:])


def held(session, model, request, theta):
    """
    Return the model a request solves on: `model`, or one with the limits it narrows.

    theta (m,): the request's seed; a joint of `model` outside the request's group is held
    at its seed value (clamped to its limits); each (joint, lower, upper) of joint_bounds
    narrows that joint's limits. RequestError INVALID_LINK_NAME if the group moves none of
    the model's joints, INVALID_REQUEST for a bound on a joint the solve does not move or
    one that is not a number, NO_IK_SOLUTION for bounds that leave a joint no value.
    """
    if not request.group and not request.joint_bounds:
        return model
    lower, upper = np.array(model.lower), np.array(model.upper)
    if request.group:
        group = group_of(session, request.group)
        moved = [name in group.joints for name in model.joint_names]
        if not any(moved):
            raise RequestError(Code.INVALID_LINK_NAME,
                               f"group '{group.name}' moves none of the joints between "
                               f"{model.base_frame} and {', '.join(model.tip_frames)}: its "
                               f"joints are {', '.join(group.joints)}")
        fixed = ~np.array(moved)
        lower[fixed] = upper[fixed] = model.clamp(theta)[fixed]
    for name, low, high in request.joint_bounds:
        if name not in model.joint_names:
            raise RequestError(Code.INVALID_REQUEST,
                               f"joint constraint on '{name}', a joint this solve does not "
                               f"move; it moves {', '.join(model.joint_names)}")
        if np.isnan(low) or np.isnan(high):
            raise RequestError(Code.INVALID_REQUEST,
                               f"joint constraint on '{name}': its bounds must be numbers")
        i = model.joint_index(name)
        lower[i], upper[i] = max(lower[i], low), min(upper[i], high)
        if lower[i] > upper[i]:
            raise RequestError(Code.NO_IK_SOLUTION,
                               f"joint constraint on '{name}' leaves it no value within its "
                               f'limits [{model.lower[i]:g}, {model.upper[i]:g}] (and the '
                               "group's held joints)")
    if np.array_equal(lower, model.lower) and np.array_equal(upper, model.upper):
        return model
    return session.model_for(model.tip_frames, (tuple(lower.tolist()), tuple(upper.tolist())))
