"""
Conversions between ROS messages and the core's and the pipeline's types.

They are shared by the interface modules, which map messages and nothing else.
"""

from array import array
import collections.abc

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
from std_msgs.msg import Header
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


def pose_row(pose):
    """Return (x, y, z [m], qx, qy, qz, qw) of a geometry_msgs/Pose, one row of a batch."""
    position, orientation = pose.position, pose.orientation
    return (position.x, position.y, position.z,
            orientation.x, orientation.y, orientation.z, orientation.w)


class Converted(collections.abc.Sequence):
    """
    A message's sequence field read item by item through convert(index, item), when read.

    len() converts nothing, so a request's size is checked before any item is converted;
    numpy reads it as an array of the converted items (np.asarray).
    """

    def __init__(self, items, convert):
        """Keep the items (a message's sequence) and convert(index, item)."""
        self._items, self._convert = items, convert

    def __len__(self):
        """Return the number of items."""
        return len(self._items)

    def __getitem__(self, index):
        """Return item `index` converted (IndexError past the end)."""
        index = range(len(self._items))[index]
        if isinstance(index, range):
            return [self._convert(i, self._items[i]) for i in index]
        return self._convert(index, self._items[index])

    def __array__(self, dtype=None, copy=None):
        """Return the converted items as a new array."""
        return np.array(self[:], dtype=dtype)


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


#: The numpy type of each array.array type code a message's number sequence takes.
_TYPECODES = {'d': np.float64, 'i': np.int32}


def sequence(values, typecode):
    """
    Return a numpy array's values, flat, as an array.array of `typecode` ('d' or 'i').

    A float64[] or int32[] field takes an array.array of its type as it is, where a list is
    checked element by element (for 1e5 targets, tens of milliseconds).
    """
    flat = array(typecode)
    flat.frombytes(np.ascontiguousarray(values, dtype=_TYPECODES[typecode]).tobytes())
    return flat


def message_to_dict(message):
    """Return a ROS message as plain Python data (dicts, lists, numbers, strings) for JSON."""
    if hasattr(message, 'get_fields_and_field_types'):
        return {name: message_to_dict(getattr(message, name))
                for name in message.get_fields_and_field_types()}
    if isinstance(message, (list, tuple, array, np.ndarray)):
        return [message_to_dict(item) for item in message]
    return message


#: The slots of a generated sensor_msgs/JointState (rosidl_generator_py), which
#: `joint_state_messages` fills.
JOINT_STATE_SLOTS = ('_header', '_name', '_position', '_velocity', '_effort', '_check_fields')


def joint_state_messages(names, thetas):
    """
    Return one sensor_msgs/JointState per row of thetas (k, m) [rad | m] (k >= 0), named `names`.

    Built without the generated constructor, which imports, builds a Header and three
    arrays for every message (11 ms for 229 UR5 solutions here, against 0.15 ms): the
    slots are filled directly, every message sharing one zero Header and one name list
    (messages are only read once built); the field checks are off, rclpy's default.
    """
    header, names, empty = Header(), list(names), array('d')
    thetas = np.atleast_2d(np.ascontiguousarray(thetas, dtype=np.float64))
    flat, m = sequence(thetas, 'd'), max(thetas.shape[1], 1)
    messages = []
    for start in range(0, len(flat), m):
        message = JointState.__new__(JointState)
        message._header, message._name, message._check_fields = header, names, False
        message._position, message._velocity, message._effort = (
            flat[start:start + m], empty, empty)
        messages.append(message)
    return messages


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
