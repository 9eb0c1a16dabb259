"""
The obstacle interfaces: ~/apply_obstacles (a service) and ~/obstacles (a topic).

Both change the node's one scene (`ik_service.collision.store.SceneStore`).

`scene_after` turns ik_service_interfaces/Obstacle operations into a new core `Scene`, all
or nothing; a failure is the error map's code (`ik_service.pipeline.errors.error_of`):
INVALID_OBJECT_NAME for an unknown id, FRAME_TRANSFORM_FAILURE for an unknown frame,
INVALID_REQUEST for anything else malformed; NO_ROBOT_MODEL before the first robot.
"""

from ik_service.collision.scene import Obstacle
from ik_service.core.errors import IKError, InvalidInputError
from ik_service.pipeline.errors import Code, error_of, RequestError
from ik_service.pipeline.stages import robot
from ik_service.ros.boundary import guard, serve
from ik_service.ros.conversions import MAX_OPERATIONS, pose_to_matrix, primitive_shapes
from ik_service_interfaces.msg import Obstacle as ObstacleMessage
from ik_service_interfaces.msg import Obstacles
from ik_service_interfaces.srv import ApplyObstacles
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

OPERATIONS = {ObstacleMessage.ADD: 'ADD', ObstacleMessage.REMOVE: 'REMOVE',
              ObstacleMessage.MOVE: 'MOVE'}

#: Obstacles: every operation, in order, kept for a late node (a publisher's history).
OBSTACLES_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ObstacleInterfaces:
    """~/apply_obstacles and ~/obstacles of a host IKServiceNode, onto its SceneStore."""

    def __init__(self, host, store, group):
        """Create the service and the subscription on `host` in callback `group`."""
        self._host, self._store = host, store
        host.create_service(ApplyObstacles, host.resolve_service_name('~/apply_obstacles'),
                            self._on_call, callback_group=group)
        host.create_subscription(Obstacles, host.resolve_topic_name('~/obstacles'),
                                 self._on_message, OBSTACLES_QOS, callback_group=group)

    def _apply(self, messages):
        """
        Apply Obstacle operations to the scene as a whole; return (its new Scene, seconds).

        The robot's collision geometry in the new scene is built before the scene is served
        (seconds: that build's time), so no solve's timeout pays for it.
        """
        context = self._host.call_context()
        session, padding = robot(context), context.values['collision.padding']
        built = []
        scene = self._store.change(
            lambda scene: scene_after(scene, messages, session.base_frame),
            lambda scene: built.append(session.prepare_scene(scene, padding)))
        return scene, built[0]

    def _on_call(self, request, response):
        """Serve ~/apply_obstacles; every failure is an error code, the scene unchanged."""
        def call():
            scene, seconds = self._apply(request.obstacles)
            response.ids = list(scene.ids)
            response.success, response.error_code = True, int(Code.SUCCESS)
            response.message = (f'{len(response.ids)} obstacles; collision geometry built '
                                f'in {seconds:.3g} s')
            return response

        def refused(answer):
            answer.ids = self._store.ids

        return serve(self._host.get_logger(), 'apply_obstacles', ApplyObstacles.Response,
                     call, refused)

    def _on_message(self, message):
        """Apply the obstacles of the topic; a bad message is logged and changes nothing."""
        logger = self._host.get_logger()
        guard(logger, 'obstacles', lambda: self._apply(message.obstacles),
              lambda code, text: logger.error(f'obstacles from the topic rejected: {text}'))


def scene_after(scene, messages, base_frame):
    """
    Return the Scene after the operations of `messages` (Obstacle messages), in order.

    An empty header.frame_id is `base_frame`. Raises RequestError (the error map's code and
    what was wrong, naming the entry); the scene given is never changed.
    """
    if len(messages) > MAX_OPERATIONS:
        raise RequestError(Code.INVALID_REQUEST, f'{len(messages)} obstacle operations in one '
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
                                              primitive_shapes(message, what)))
            else:
                raise InvalidInputError(
                    f'{what}: unknown operation {message.operation}; operations are: '
                    + ', '.join(f'{name} ({value})' for value, name in OPERATIONS.items()))
        except IKError as exc:
            code, text = error_of(exc)
            text = text if text.startswith(what) else f'{what}: {text}'
            raise RequestError(code, text) from None
    return scene
