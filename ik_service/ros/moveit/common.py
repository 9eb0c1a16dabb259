"""
What MoveIt's interfaces share: the error code, the callback boundary, states, constraints.

MoveIt answers with a MoveItErrorCodes (val, message, source) inside its responses, not the
node's flat success/error_code/message, so `answer` is the node's `serve` filling that
message instead: the same error map (`ik_service.pipeline.errors.error_of`). Our codes
that MoveIt lacks (INVALID_REQUEST, UNKNOWN_METHOD, NO_ROBOT_MODEL) become its FAILURE,
the message naming ours.
"""

from ik_service.pipeline.errors import Code, RequestError
from ik_service.ros.boundary import serve
from moveit_msgs.msg import MoveItErrorCodes

#: The error codes' source, as move_group names its capabilities.
SOURCE = 'ik_service'
#: MoveIt's error code values.
MOVEIT_CODES = frozenset(value for name, value in vars(MoveItErrorCodes).items()
                         if name.isupper() and isinstance(value, int))


def set_code(error_code, code, message):
    """Fill a MoveItErrorCodes with `code` (ours or MoveIt's value) and `message`."""
    value = int(code)
    if value not in MOVEIT_CODES:
        message = f'{Code(value).name}: {message}'
        value = MoveItErrorCodes.FAILURE
    error_code.val, error_code.message, error_code.source = value, message, SOURCE


def _failed(response, code, message, started):
    """Fill a MoveIt response's error_code as a failure; return the response."""
    set_code(response.error_code, code, message)
    return response


def answer(logger, what, response_type, call):
    """
    Return call() (a response), or a fresh `response_type` whose error_code says why not.

    The node's boundary (`ik_service.ros.boundary.serve`) with MoveIt's error code: what is
    the interface, for the log line of an unexpected error (answered as FAILURE).
    """
    return serve(logger, what, response_type, call, failed=_failed)


def state_of(robot_state, field):
    """
    Return (names, positions, {name: position}) of a moveit_msgs/RobotState's joint_state.

    RequestError INVALID_ROBOT_STATE if its names and positions do not pair up (an empty
    joint_state is no state: the pipeline takes its default seed).
    """
    joints = robot_state.joint_state
    names, positions = tuple(joints.name), tuple(float(v) for v in joints.position)
    if len(names) != len(positions):
        raise RequestError(Code.INVALID_ROBOT_STATE,
                           f'{field}.joint_state: {len(names)} names but {len(positions)} '
                           'positions')
    return names, positions, dict(zip(names, positions))


def joint_bounds(constraints, field):
    """
    Return the (joint, lower, upper) bounds of a moveit_msgs/Constraints' joint constraints.

    position - tolerance_below to position + tolerance_above [rad | m]. Position,
    orientation and visibility constraints are refused (INVALID_GOAL_CONSTRAINTS), never
    ignored: the node solves joint bounds only.
    """
    for kind in ('position_constraints', 'orientation_constraints', 'visibility_constraints'):
        if getattr(constraints, kind):
            raise RequestError(MoveItErrorCodes.INVALID_GOAL_CONSTRAINTS,
                               f'{field}.{kind}: not supported by ik_service, which takes '
                               'joint_constraints only (give the pose as the target instead)')
    bounds = []
    for i, joint in enumerate(constraints.joint_constraints):
        if joint.tolerance_above < 0 or joint.tolerance_below < 0:
            raise RequestError(MoveItErrorCodes.INVALID_GOAL_CONSTRAINTS,
                               f'{field}.joint_constraints[{i}] ({joint.joint_name}): the '
                               'tolerances must be >= 0')
        bounds.append((joint.joint_name, joint.position - joint.tolerance_below,
                       joint.position + joint.tolerance_above))
    return tuple(bounds)


def seconds(duration):
    """Return the seconds of a builtin_interfaces/Duration (nanoseconds kept)."""
    return duration.sec + duration.nanosec * 1e-9
