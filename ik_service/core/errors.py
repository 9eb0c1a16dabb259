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


class UnknownFrameError(IKError):
    """A frame (link) name is not in the robot model."""

    def __init__(self, frame, valid, what='frame'):
        """Build the message from the unknown `frame` and the `valid` frame names."""
        super().__init__(f"unknown {what} '{frame}'; {what}s are: {_choices(valid)}")
        self.frame = frame
        self.valid = tuple(valid)


class UnknownJointError(IKError):
    """A joint name is not one of the model's active joints."""

    def __init__(self, joint, valid):
        """Build the message from the unknown `joint` and the `valid` joint names."""
        super().__init__(f"unknown joint '{joint}'; joints are: {_choices(valid)}")
        self.joint = joint
        self.valid = tuple(valid)


class NoMovableJointError(IKError):
    """No movable joint lies between the base frame and a tip frame."""


class UnknownMethodError(IKError):
    """The requested solver method does not exist."""

    def __init__(self, method, valid):
        """Build the message from the unknown `method` and the `valid` method names."""
        super().__init__(f"unknown method '{method}'; methods are: {_choices(valid)}")
        self.method = method
        self.valid = tuple(valid)
