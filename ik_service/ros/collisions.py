"""
Collision avoidance, ROS side: obstacle messages into the scene, and the checker of a request.

`apply_obstacles` turns ik_service_interfaces/Obstacle operations into a new core `Scene`
(all or nothing); `checker_of` reads a request's `collisions` override against the
collision.* parameters and returns the core's `CollisionChecker`, or None. Both raise
`RequestError` with MoveIt's codes: INVALID_OBJECT_NAME (-19) for an unknown id,
FRAME_TRANSFORM_FAILURE (-21) for an unknown frame, COLLISION_CHECKING_UNAVAILABLE (-22)
when avoidance is asked of a robot without collision geometry, INVALID_REQUEST otherwise.
"""

import collections

from ik_service.collision.scene import BOX, CYLINDER, Obstacle, Shape, SPHERE
from ik_service.core.errors import (
    CollisionUnavailableError,
    InvalidInputError,
    UnknownFrameError,
    UnknownObstacleError,
)
from ik_service.ros.conversions import pose_to_matrix, RequestError
from ik_service_interfaces.msg import Obstacle as ObstacleMessage
from ik_service_interfaces.srv import ApplyObstacles, SolveIK
from shape_msgs.msg import SolidPrimitive

Codes = ApplyObstacles.Response
Request = SolveIK.Request
#: shape_msgs/SolidPrimitive types the scene takes, by their core kind.
SHAPE_KINDS = {SolidPrimitive.BOX: BOX, SolidPrimitive.SPHERE: SPHERE,
               SolidPrimitive.CYLINDER: CYLINDER}
OPERATIONS = {ObstacleMessage.ADD: 'ADD', ObstacleMessage.REMOVE: 'REMOVE',
              ObstacleMessage.MOVE: 'MOVE'}

#: The most operations one message or call may carry.
MAX_OPERATIONS = 10000
#: What a request's checker depends on: collision.avoid, collision.padding [m], the Scene.
CollisionSettings = collections.namedtuple('CollisionSettings', 'avoid padding scene')


def _shapes(message, what):
    """Return the Shapes of an ADD message; InvalidInputError if they are malformed."""
    if len(message.primitive_poses) != len(message.primitives):
        raise InvalidInputError(f'{what}: {len(message.primitives)} primitives but '
                                f'{len(message.primitive_poses)} primitive_poses')
    shapes = []
    for j, (primitive, pose) in enumerate(zip(message.primitives, message.primitive_poses)):
        kind = SHAPE_KINDS.get(primitive.type)
        if kind is None:
            raise InvalidInputError(
                f'{what}: primitive {j} has type {primitive.type}; the types are BOX (1), '
                'SPHERE (2) and CYLINDER (3)')
        shapes.append(Shape.of(kind, primitive.dimensions,
                               pose_to_matrix(pose, f'{what} primitive {j}'),
                               f'{what} primitive {j}'))
    return shapes


def apply_obstacles(scene, messages, base_frame):
    """
    Return the Scene after the operations of `messages` (Obstacle messages), in order.

    An empty header.frame_id is `base_frame`. Raises RequestError (the ApplyObstacles code
    and what was wrong, naming the entry); the scene given is never changed.
    """
    if len(messages) > MAX_OPERATIONS:
        raise RequestError(Codes.INVALID_REQUEST, f'{len(messages)} obstacle operations in one '
                           f'call; at most {MAX_OPERATIONS}')
    for i, message in enumerate(messages):
        what = f"obstacles[{i}] '{message.id}'"
        frame = message.header.frame_id or base_frame
        try:
            if message.operation == ObstacleMessage.REMOVE:
                scene = scene.remove(message.id) if message.id else scene.clear()
            elif message.operation == ObstacleMessage.MOVE:
                scene = scene.move(message.id, frame, pose_to_matrix(message.pose, what))
            elif message.operation == ObstacleMessage.ADD:
                scene = scene.add(Obstacle.of(message.id, frame,
                                              pose_to_matrix(message.pose, what),
                                              _shapes(message, what)))
            else:
                raise InvalidInputError(
                    f'{what}: unknown operation {message.operation}; operations are: '
                    + ', '.join(f'{name} ({value})' for value, name in OPERATIONS.items()))
        except RequestError as exc:
            raise RequestError(Codes.INVALID_REQUEST, str(exc)) from None
        except UnknownObstacleError as exc:
            raise RequestError(Codes.INVALID_OBJECT_NAME, f'{what}: {exc}') from None
        except UnknownFrameError as exc:
            raise RequestError(Codes.FRAME_TRANSFORM_FAILURE, f'{what}: {exc}') from None
        except InvalidInputError as exc:
            raise RequestError(Codes.INVALID_REQUEST, str(exc)) from None
    return scene


def checker_of(session, model, settings, override):
    """
    Return the CollisionChecker a request asks for (avoidance on), or None (off).

    override: the request's `collisions` (COLLISIONS_PARAMETER: collision.avoid decides,
    COLLISIONS_AVOID, COLLISIONS_IGNORE); settings: the node's CollisionSettings.
    """
    if override == Request.COLLISIONS_PARAMETER:
        avoid = settings.avoid
    elif override in (Request.COLLISIONS_AVOID, Request.COLLISIONS_IGNORE):
        avoid = override == Request.COLLISIONS_AVOID
    else:
        raise RequestError(Codes.INVALID_REQUEST,
                           f'collisions is {override}; it must be 0 (the collision.avoid '
                           'parameter), 1 (avoid) or 2 (ignore)')
    if not avoid:
        return None
    try:
        return session.checker_for(model, settings.scene, settings.padding)
    except CollisionUnavailableError as exc:
        raise RequestError(SolveIK.Response.COLLISION_CHECKING_UNAVAILABLE, str(exc)) from None
