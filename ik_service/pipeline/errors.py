"""
The error codes of every interface, and the one map from an exception to a code.

The codes are MoveIt's (moveit_msgs/MoveItErrorCodes) where MoveIt has one, and ours below
-200; every service and action of the node declares the ones it can answer with the same
values. `error_of` is the only place an exception becomes a code: the same exception gives
the same code and message on every interface; `code_of_reason` is the only place a
failed result's reason does.
"""

import enum

from ik_service.core.errors import (
    CollisionUnavailableError,
    IKError,
    NoClosedFormError,
    NoMovableJointError,
    UnknownFrameError,
    UnknownGroupError,
    UnknownMethodError,
    UnknownObstacleError,
)
from ik_service.solvers.path import CANCELED, JUMP, SUCCESS
from ik_service.solvers.result import IN_COLLISION, INVALID_INPUT, TIMED_OUT, UNREACHABLE


#: An interface's error code (the messages' constants of the same name), MoveIt's values.
Code = enum.IntEnum('Code', [
    ('SUCCESS', 1), ('FAILURE', 99999), ('TIMED_OUT', -6), ('PREEMPTED', -7),
    ('GOAL_IN_COLLISION', -12), ('INVALID_GROUP_NAME', -15), ('INVALID_ROBOT_STATE', -17),
    ('INVALID_LINK_NAME', -18), ('INVALID_OBJECT_NAME', -19), ('FRAME_TRANSFORM_FAILURE', -21),
    ('COLLISION_CHECKING_UNAVAILABLE', -22), ('NO_IK_SOLUTION', -31),
    ('INVALID_REQUEST', -200), ('UNKNOWN_METHOD', -201), ('NO_ROBOT_MODEL', -202),
], module=__name__)


class RequestError(Exception):
    """A request the node cannot serve: `code` (a Code) and the reason (the message)."""

    def __init__(self, code, message):
        """Keep the error `code` and the human-readable `message`."""
        super().__init__(message)
        self.code = code


# The code of each core exception, most specific first; any other IKError is INVALID_REQUEST.
_CODES = (
    (UnknownMethodError, Code.UNKNOWN_METHOD),
    (UnknownGroupError, Code.INVALID_GROUP_NAME),
    (NoMovableJointError, Code.INVALID_LINK_NAME),
    (UnknownObstacleError, Code.INVALID_OBJECT_NAME),
    (UnknownFrameError, Code.FRAME_TRANSFORM_FAILURE),
    (CollisionUnavailableError, Code.COLLISION_CHECKING_UNAVAILABLE),
    (NoClosedFormError, Code.FAILURE),
    (IKError, Code.INVALID_REQUEST),
)


def error_of(exc):
    """
    Return (Code, message) of an exception a request raised, or None if it is unexpected.

    A RequestError carries its code; a core exception (IKError) maps by its type; anything
    else is a defect, for the callback boundary to log and answer as FAILURE.
    """
    if isinstance(exc, RequestError):
        return exc.code, str(exc)
    for kind, code in _CODES:
        if isinstance(exc, kind):
            return code, str(exc)
    return None


# The code of a result's reason (an IKResult's, a batch target's or a PathResult's).
_REASON_CODES = {
    SUCCESS: Code.SUCCESS,
    CANCELED: Code.PREEMPTED,
    JUMP: Code.NO_IK_SOLUTION,
    TIMED_OUT: Code.TIMED_OUT,
    UNREACHABLE: Code.NO_IK_SOLUTION,
    INVALID_INPUT: Code.INVALID_REQUEST,
    IN_COLLISION: Code.GOAL_IN_COLLISION,
}


def code_of_reason(reason):
    """
    Return the Code of a failed result's `reason` (see ik_service.solvers.result and .path).

    Any other reason is NO_IK_SOLUTION: a loop that thinks it converged but fails the
    independent check found no solution.
    """
    return _REASON_CODES.get(reason, Code.NO_IK_SOLUTION)
