"""
Conversions between ROS messages and the core's numpy types.

Every function raises a `RequestError` carrying the SolveIK error code that the failure
maps to, so the service can answer with it.
"""

from array import array

from geometry_msgs.msg import Pose
from ik_service.core import InvalidInputError
from ik_service.core.pose import matrix_to_quaternion, pose_matrix
from ik_service_interfaces.srv import SolveIK
import numpy as np
from sensor_msgs.msg import JointState

# The name of every SolveIK error code, {value: name}.
CODE_NAMES = {getattr(SolveIK.Response, name): name for name in dir(SolveIK.Response)
              if name.isupper() and isinstance(getattr(SolveIK.Response, name), int)}


class RequestError(Exception):
    """A request the node cannot serve: `code` is a SolveIK.Response error code."""

    def __init__(self, code, message):
        """Keep the error `code` and the human-readable `message`."""
        super().__init__(message)
        self.code = code


def pose_values(pose):
    """Return (position (x, y, z) [m], quaternion (x, y, z, w)) of a geometry_msgs/Pose."""
    position, orientation = pose.position, pose.orientation
    return ((position.x, position.y, position.z),
            (orientation.x, orientation.y, orientation.z, orientation.w))


def pose_to_matrix(pose, what='target'):
    """Return the (4, 4) matrix of a geometry_msgs/Pose; RequestError if not finite or zero."""
    try:
        return pose_matrix(*pose_values(pose))
    except InvalidInputError as exc:
        raise RequestError(SolveIK.Response.INVALID_REQUEST, f'{what}: {exc}') from None


def matrix_to_pose(matrix):
    """Return a geometry_msgs/Pose of a (4, 4) homogeneous matrix."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in matrix[:3, 3])
    x, y, z, w = matrix_to_quaternion(matrix[:3, :3])
    pose.orientation.x, pose.orientation.y = float(x), float(y)
    pose.orientation.z, pose.orientation.w = float(z), float(w)
    return pose


def seed_from_names(names, positions, model, all_joint_names):
    """
    Return theta (m,) from joint names and their positions (two sequences) [rad | m].

    Every active joint of `model` must be named once. Joints of the URDF that are not
    active (locked, such as grippers) are accepted and ignored; any other name is an error.
    Raises RequestError(INVALID_ROBOT_STATE) otherwise.
    """
    code = SolveIK.Response.INVALID_ROBOT_STATE
    names, positions = list(names), list(positions)
    if len(names) != len(positions):
        raise RequestError(code, f'seed: {len(names)} names but {len(positions)} positions')
    if len(set(names)) != len(names):
        repeated = sorted({n for n in names if names.count(n) > 1})
        raise RequestError(code, f'seed: joints named more than once: {repeated}')
    unknown = [n for n in names if n not in all_joint_names]
    if unknown:
        raise RequestError(code, f'seed: unknown joints {unknown}; joints are: '
                           f'{", ".join(model.joint_names)}')
    by_name = dict(zip(names, positions))
    missing = [n for n in model.joint_names if n not in by_name]
    if missing:
        raise RequestError(code, f'seed: missing joints {missing}')
    theta = np.array([by_name[n] for n in model.joint_names], dtype=np.float64)
    if not np.all(np.isfinite(theta)):
        bad = [n for n, value in zip(model.joint_names, theta) if not np.isfinite(value)]
        raise RequestError(code, f'seed: joint positions must be finite, not at {bad}')
    return theta


def message_to_dict(message):
    """Return a ROS message as plain Python data (dicts, lists, numbers, strings) for JSON."""
    if hasattr(message, 'get_fields_and_field_types'):
        return {name: message_to_dict(getattr(message, name))
                for name in message.get_fields_and_field_types()}
    if isinstance(message, (list, tuple, array, np.ndarray)):
        return [message_to_dict(item) for item in message]
    return message


def joint_state_message(model, theta, stamp):
    """Return a sensor_msgs/JointState of theta (m,) with the model's joint names."""
    message = JointState()
    message.header.stamp = stamp
    message.name = list(model.joint_names)
    message.position = theta.tolist()
    return message
