"""The ROS-free core: robot model, kinematics backends, pose errors (numpy and Pinocchio)."""

from ik_service.core.errors import (
    IKError,
    InvalidInputError,
    KinematicsMismatchError,
    NoClosedFormError,
    NoMovableJointError,
    UnknownFrameError,
    UnknownJointError,
    UnknownMethodError,
    UnknownRobotError,
    URDFError,
)
from ik_service.core.model import RobotModel

__all__ = [
    'IKError',
    'InvalidInputError',
    'KinematicsMismatchError',
    'NoClosedFormError',
    'NoMovableJointError',
    'RobotModel',
    'UnknownFrameError',
    'UnknownJointError',
    'UnknownMethodError',
    'UnknownRobotError',
    'URDFError',
]
