"""
Conversions between ROS messages and the core's and the pipeline's types.

They are shared by the interface modules, which map messages and nothing else.
"""

from array import array

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Pose
from ik_service.collision.scene import BOX, CONE, CYLINDER, Shape, SPHERE
from ik_service.core import InvalidInputError
from ik_service.core.pose import matrix_to_quaternion, pose_matrix
from ik_service.pipeline.errors import Code, RequestError
from ik_service.pipeline.requests import StampedPose
import numpy as np
from sensor_msgs.msg import JointState
from shape_msgs.msg import SolidPrimitive
from trajectory_msgs.msg import JointTrajectoryPoint

# The name of every error code of the interfaces, {value: name}.
CODE_NAMES = {int(code): code.name for code in Code}
#: shape_msgs/SolidPrimitive types the scene takes, by their core kind.
SHAPE_KINDS = {SolidPrimitive.BOX: BOX, SolidPrimitive.SPHERE: SPHERE,
               SolidPrimitive.CYLINDER: CYLINDER, SolidPrimitive.CONE: CONE}
#: The most obstacle operations one message or call may carry (every scene interface).
MAX_OPERATIONS = 10000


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
        raise RequestError(Code.INVALID_REQUEST, f'{what}: {exc}') from None


def stamped_pose(pose_stamped, field):
    """Return the pipeline's StampedPose of a geometry_msgs/PoseStamped from `field`."""
    return StampedPose(pose_stamped.header.frame_id, *pose_values(pose_stamped.pose), field)


def matrix_to_pose(matrix):
    """Return a geometry_msgs/Pose of a (4, 4) homogeneous matrix."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in matrix[:3, 3])
    x, y, z, w = matrix_to_quaternion(matrix[:3, :3])
    pose.orientation.x, pose.orientation.y = float(x), float(y)
    pose.orientation.z, pose.orientation.w = float(z), float(w)
    return pose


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


def duration(seconds):
    """Return the builtin_interfaces/Duration of a time [s] >= 0 (nanosec < 1e9)."""
    whole, nanoseconds = divmod(int(round(seconds * 1e9)), 1_000_000_000)
    return Duration(sec=whole, nanosec=nanoseconds)


def fill_trajectory(trajectory, model, path):
    """Fill a trajectory_msgs/JointTrajectory with a PathResult's timed points of `model`."""
    trajectory.joint_names = list(model.joint_names)
    trajectory.points = [
        JointTrajectoryPoint(positions=theta.tolist(), velocities=velocity.tolist(),
                             accelerations=acceleration.tolist(),
                             time_from_start=duration(seconds))
        for theta, velocity, acceleration, seconds
        in zip(path.theta, path.velocities, path.accelerations, path.times)]


def primitive_shapes(message, what):
    """
    Return the Shapes of a message's primitives and primitive_poses; InvalidInputError if bad.

    message: an ADD ik_service_interfaces/Obstacle or a moveit_msgs/CollisionObject (both
    have the two fields); what: the entry, for the messages.
    """
    if len(message.primitive_poses) != len(message.primitives):
        raise InvalidInputError(f'{what}: {len(message.primitives)} primitives but '
                                f'{len(message.primitive_poses)} primitive_poses')
    shapes = []
    for j, (primitive, pose) in enumerate(zip(message.primitives, message.primitive_poses)):
        kind = SHAPE_KINDS.get(primitive.type)
        if kind is None:
            raise InvalidInputError(
                f'{what}: primitive {j} has type {primitive.type}; the types are BOX (1), '
                'SPHERE (2), CYLINDER (3) and CONE (4)')
        shapes.append(Shape.of(kind, primitive.dimensions,
                               pose_to_matrix(pose, f'{what} primitive {j}'),
                               f'{what} primitive {j}'))
    return shapes
