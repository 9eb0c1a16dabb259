"""The exception hierarchy of the core: every error names what was wrong and the valid choices."""


def _choices(valid, limit=40):
    """Format a list of valid names for a message, cut after `limit` entries."""
    valid = list(valid)
    shown = ', '.join(valid[:limit])
    if len(valid) > limit:
        shown += f', ... ({len(valid) - limit} more)'
    return shown


class IKError(Exception):
    """Base class of every error raised by ik_service."""


class URDFError(IKError):
    """The URDF is malformed, or uses a feature the solver does not support on the solved chain."""


class KinematicsMismatchError(URDFError):
    """Pinocchio and the reference kinematics disagree on a loaded robot: it is refused."""

    def __init__(self, message, joint, fk_error, jacobian_error):
        """Keep the message, the worst `joint` and the largest FK and Jacobian differences."""
        super().__init__(message)
        self.joint = joint
        self.fk_error = fk_error
        self.jacobian_error = jacobian_error


class InvalidInputError(IKError, ValueError):
    """An argument has the wrong shape, is not finite, or is out of its valid range."""


class UnknownNameError(IKError):
    """A name (of a frame, joint, method, robot...) that is not one of the valid names."""

    kind = 'name'

    def __init__(self, name, valid, kind=None):
        """Build the message from the unknown `name` and the `valid` names of that kind."""
        kind = kind or self.kind
        super().__init__(f"unknown {kind} '{name}'; {kind}s are: {_choices(valid)}")
        self.name = name
        self.valid = tuple(valid)


class UnknownFrameError(UnknownNameError):
    """A frame (link) name is not in the robot model."""

    kind = 'frame'


class UnknownJointError(UnknownNameError):
    """A joint name is not one of the model's active joints."""

    kind = 'joint'


class NoMovableJointError(IKError):
    """No movable joint lies between the base frame and a tip frame."""


class UnknownMethodError(UnknownNameError):
    """The requested solver method does not exist."""

    kind = 'method'


class UnknownRobotError(UnknownNameError):
    """A named example robot does not exist."""

    kind = 'robot'


class NoClosedFormError(IKError):
    """The chain has no closed-form IK among the analytic families; the message says why."""


class CollisionGeometryError(URDFError):
    """A link's collision geometry cannot be loaded (a mesh not found or not readable)."""


class SemanticDescriptionError(IKError):
    """The SRDF (robot_description_semantic) cannot be read or names no link of the robot."""


class CollisionUnavailableError(IKError):
    """Collision avoidance was requested, but the robot has no collision geometry."""


class UnknownObstacleError(UnknownNameError):
    """An obstacle id is not in the scene (on remove or move)."""

    kind = 'obstacle'


class UnknownGroupError(UnknownNameError):
    """A planning group name is not one of the SRDF's groups."""

    kind = 'group'
