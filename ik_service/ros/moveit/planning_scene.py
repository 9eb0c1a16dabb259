"""
MoveIt's planning scene, on the node's one obstacle scene (the SceneStore of ~/apply_obstacles).

- /collision_object (moveit_msgs/CollisionObject): ADD (replacing an object of the same id),
  REMOVE (an empty id: every world object), APPEND (an unknown id: ADD) and MOVE; primitives
  (box, sphere, cylinder, cone) and shape_msgs meshes, each at its pose in the object (one
  without a pose at the object's origin, as MoveIt takes it), the object at `pose` in
  header.frame_id ('' = the base frame).
- /attached_collision_object: object.operation ADD attaches an object to link_name with its
  touch_links (the object's shapes if it has any, else the world object of that id, kept
  where it is); REMOVE detaches it (an empty id: all, of link_name if one is named) back
  into the world where it is.
- /apply_planning_scene: a PlanningScene's world objects, attached objects and allowed
  collisions (entry_names and entry_values as pairs, default_entry_* as "with anything"),
  applied as one change; is_diff false replaces the scene.
- /get_planning_scene: the scene's objects (world and attached) and allowed collisions.

Where an object is and where it goes when attached or detached needs the robot's
configuration: the robot's measured joints, else the last solution, else mid-range (MoveIt
takes its current state). Every change goes through the store, so the obstacle markers
and every solve see it; a bad message is logged (a topic) or answered false (a service)
and changes nothing.
"""

import collections

from geometry_msgs.msg import Point, Pose, Quaternion
from ik_service.collision.scene import MESH, Obstacle, Scene, Shape
from ik_service.core.errors import IKError, InvalidInputError
from ik_service.pipeline import forward
from ik_service.pipeline.errors import Code, error_of, RequestError
from ik_service.pipeline.requests import Request
from ik_service.pipeline.stages import robot
from ik_service.ros.boundary import guard
from ik_service.ros.conversions import (
    matrix_to_pose,
    MAX_OPERATIONS,
    pose_to_matrix,
    primitive_shapes,
    SHAPE_KINDS,
)
from moveit_msgs.msg import (
    AllowedCollisionEntry,
    AttachedCollisionObject,
    CollisionObject,
    PlanningScene,
)
from moveit_msgs.srv import ApplyPlanningScene, GetPlanningScene
import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from shape_msgs.msg import Mesh, MeshTriangle, SolidPrimitive

#: move_group's subscriptions: reliable, a deep queue (a scene is often sent as a burst).
SCENE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
PRIMITIVE_TYPES = {kind: value for value, kind in SHAPE_KINDS.items()}
#: An object's primitives and their poses, as `primitive_shapes` takes them.
_Primitives = collections.namedtuple('_Primitives', 'primitives primitive_poses')
OPERATIONS = {CollisionObject.ADD: 'ADD', CollisionObject.REMOVE: 'REMOVE',
              CollisionObject.APPEND: 'APPEND', CollisionObject.MOVE: 'MOVE'}


class PlanningSceneInterfaces:
    """The planning scene's topics and services on a host IKServiceNode, onto its store."""

    def __init__(self, host, store, group, names):
        """Create them on `host` in callback `group`; names(name, topic): resolved names."""
        self._host, self._store = host, store
        host.create_subscription(CollisionObject, names('collision_object', True), self._on_object,
                                 SCENE_QOS, callback_group=group)
        host.create_subscription(AttachedCollisionObject, names('attached_collision_object', True),
                                 self._on_attached, SCENE_QOS, callback_group=group)
        host.create_service(ApplyPlanningScene, names('apply_planning_scene'), self._on_apply,
                            callback_group=group)
        host.create_service(GetPlanningScene, names('get_planning_scene'), self._on_get,
                            callback_group=group)

    def _change(self, world=(), attached=(), matrix=None, replace=False):
        """Apply world and attached object messages and an ACM to the scene, as one change."""
        context = self._host.call_context()
        session = robot(context)
        if len(world) + len(attached) > MAX_OPERATIONS:
            raise RequestError(Code.INVALID_REQUEST,
                               f'{len(world) + len(attached)} object operations in one call; '
                               f'at most {MAX_OPERATIONS}')
        placing = _Placing(context, session)

        def change(scene):
            if replace:
                scene = Scene(scene.frames)
            for i, message in enumerate(world):
                scene = _checked(f"world.collision_objects[{i}] '{message.id}'",
                                 lambda what: world_change(scene, message, placing, what))
            for i, message in enumerate(attached):
                scene = _checked(f"attached_collision_objects[{i}] '{message.object.id}'",
                                 lambda what: attached_change(scene, message, placing, what))
            if matrix is not None:
                scene = _checked('allowed_collision_matrix',
                                 lambda what: allowed_change(scene, matrix, what))
            return scene

        padding = context.values['collision.padding']
        # the collision geometry is built before the scene is served (no solve waits on it)
        return self._store.change(change, lambda scene: session.prepare_scene(scene, padding))

    def _topic(self, what, call):
        """Run a topic's change; a refused one is logged and changes nothing."""
        logger = self._host.get_logger()
        guard(logger, what, call,
              lambda code, text: logger.error(f'{what} from the topic rejected: {text}'))

    def _on_object(self, message):
        """Apply one /collision_object message."""
        self._topic('collision_object', lambda: self._change(world=[message]))

    def _on_attached(self, message):
        """Apply one /attached_collision_object message."""
        self._topic('attached_collision_object', lambda: self._change(attached=[message]))

    def _on_apply(self, request, response):
        """Serve /apply_planning_scene: the whole diff, or nothing and success false."""
        scene = request.scene
        matrix = scene.allowed_collision_matrix
        has_matrix = bool(matrix.entry_names or matrix.default_entry_names)

        def call():
            self._change(world=list(scene.world.collision_objects),
                         attached=list(scene.robot_state.attached_collision_objects),
                         matrix=matrix if has_matrix else None, replace=not scene.is_diff)
            response.success = True

        logger = self._host.get_logger()
        guard(logger, 'apply_planning_scene', call,
              lambda code, text: logger.error(f'apply_planning_scene refused: {text}'))
        return response

    def _on_get(self, request, response):
        """Serve /get_planning_scene: the scene's objects and allowed collisions."""
        def call():
            session = robot(self._host.call_context())
            response.scene = scene_message(self._store.scene, session)

        guard(self._host.get_logger(), 'get_planning_scene', call, lambda code, text: None)
        return response


def _checked(what, change):
    """Return change(what); a failure is raised as a RequestError whose text names `what`."""
    try:
        return change(what)
    except (IKError, RequestError) as exc:
        code, text = error_of(exc)
        raise RequestError(code, text if text.startswith(what) else f'{what}: {text}') \
            from None


class _Placing:
    """Link poses in the base frame at the robot's configuration now (see the module)."""

    def __init__(self, context, session):
        """Place on `session` with the call's `context`."""
        self._context, self._session, self._poses = context, session, {}

    @property
    def base(self):
        """Return the base frame."""
        return self._session.base_frame

    def link(self, name):
        """Return the (4, 4) pose of link `name` in the base frame (FRAME_TRANSFORM_FAILURE)."""
        if name not in self._poses:
            if name not in self._session.model.frame_names:
                raise RequestError(Code.FRAME_TRANSFORM_FAILURE,
                                   f"unknown frame '{name}'; frames are: "
                                   f"{', '.join(self._session.model.frame_names)}")
            self._poses[name] = forward.link_poses(self._context, Request(), [name])[0]
        return self._poses[name]

    def in_base(self, obstacle):
        """Return the (4, 4) pose of an Obstacle in the base frame."""
        return self.link(obstacle.frame) @ obstacle.obstacle_in_frame


def _poses(shapes, poses, kind, what):
    """
    Return the poses of `shapes`: `poses`, an identity for each shape without one.

    As MoveIt takes them (pymoveit2 sends none): InvalidInputError for more poses than shapes.
    """
    if len(poses) > len(shapes):
        raise InvalidInputError(f'{what}: {len(shapes)} {kind} but {len(poses)} {kind[:-1]}'
                                '_poses')
    return list(poses) + [Pose(orientation=Quaternion(w=1.0))] * (len(shapes) - len(poses))


def _shapes(message, what):
    """Return the Shapes of a CollisionObject (primitives, then meshes); planes are refused."""
    if message.planes:
        raise InvalidInputError(f'{what}: planes are not supported; use a thin box')
    primitives = _Primitives(message.primitives, _poses(message.primitives,
                                                        message.primitive_poses,
                                                        'primitives', what))
    mesh_poses = _poses(message.meshes, message.mesh_poses, 'meshes', what)
    return primitive_shapes(primitives, what) + [
        Shape.mesh([(p.x, p.y, p.z) for p in mesh.vertices],
                   [tuple(t.vertex_indices) for t in mesh.triangles],
                   pose_to_matrix(pose, f'{what} mesh {j}'), f'{what} mesh {j}')
        for j, (mesh, pose) in enumerate(zip(message.meshes, mesh_poses))]


def world_change(scene, message, placing, what):
    """Return the Scene after one world CollisionObject message."""
    frame = message.header.frame_id or placing.base
    operation = message.operation
    if operation == CollisionObject.REMOVE:
        if message.id:
            return scene.remove(message.id)
        for obstacle in scene.obstacles:
            if not obstacle.touch_links:  # a world object, not an attached one
                scene = scene.remove(obstacle.name)
        return scene
    if operation == CollisionObject.MOVE:
        return scene.move(message.id, frame, pose_to_matrix(message.pose, what))
    if operation == CollisionObject.APPEND and message.id in scene.ids:
        existing = scene.obstacle(message.id)
        message_in_obstacle = (np.linalg.inv(placing.in_base(existing)) @ placing.link(frame)
                               @ pose_to_matrix(message.pose, what))
        shapes = [Shape(s.kind, s.dimensions, message_in_obstacle @ s.shape_in_obstacle,
                        s.vertices, s.triangles) for s in _shapes(message, what)]
        return scene.append(message.id, shapes)
    if operation in (CollisionObject.ADD, CollisionObject.APPEND):
        return scene.add(Obstacle.of(message.id, frame, pose_to_matrix(message.pose, what),
                                     _shapes(message, what)))
    raise InvalidInputError(f'{what}: unknown operation {operation}; operations are: '
                            + ', '.join(f'{n} ({v})' for v, n in OPERATIONS.items()))


def attached_change(scene, message, placing, what):
    """Return the Scene after one AttachedCollisionObject message."""
    body, link = message.object, message.link_name
    if body.operation == CollisionObject.REMOVE:
        chosen = [o for o in scene.obstacles if o.touch_links
                  and (o.name == body.id if body.id else not link or o.frame == link)]
        if body.id and not chosen:
            raise InvalidInputError(f"no attached object '{body.id}'; attached are: "
                                    + ', '.join(o.name for o in scene.obstacles
                                                if o.touch_links))
        for obstacle in chosen:
            scene = scene.detach(obstacle.name, placing.base, placing.in_base(obstacle))
        return scene
    if body.operation != CollisionObject.ADD:
        raise InvalidInputError(f'{what}: object.operation {body.operation}: an attached '
                                'object takes ADD (attach) or REMOVE (detach)')
    if not link:
        raise InvalidInputError(f'{what}: link_name is empty: name the link to attach to')
    if body.primitives or body.meshes:
        scene = world_change(scene, CollisionObject(
            header=body.header, pose=body.pose, id=body.id, primitives=body.primitives,
            primitive_poses=body.primitive_poses, meshes=body.meshes,
            mesh_poses=body.mesh_poses, operation=CollisionObject.ADD), placing, what)
        if not body.header.frame_id:
            scene = scene.move(body.id, link, pose_to_matrix(body.pose, what))
    obstacle = scene.obstacle(body.id)
    obstacle_in_link = np.linalg.inv(placing.link(link)) @ placing.in_base(obstacle)
    return scene.attach(body.id, link, obstacle_in_link, tuple(message.touch_links))


def allowed_change(scene, matrix, what):
    """Return the Scene with an AllowedCollisionMatrix's entries set (a diff)."""
    names = list(matrix.entry_names)
    if len(matrix.entry_values) != len(names):
        raise InvalidInputError(f'{what}: {len(names)} entry_names but '
                                f'{len(matrix.entry_values)} entry_values')
    for i, first in enumerate(names):
        row = list(matrix.entry_values[i].enabled)
        if len(row) != len(names):
            raise InvalidInputError(f"{what}: entry_values[{i}] ('{first}') has {len(row)} "
                                    f'values for {len(names)} entry_names')
        for j in range(i + 1, len(names)):
            scene = scene.allow(first, names[j], bool(row[j]))
    if len(matrix.default_entry_values) != len(matrix.default_entry_names):
        raise InvalidInputError(f'{what}: {len(matrix.default_entry_names)} '
                                f'default_entry_names but {len(matrix.default_entry_values)} '
                                'default_entry_values')
    for name, allowed in zip(matrix.default_entry_names, matrix.default_entry_values):
        scene = scene.allow(name, None, bool(allowed))
    return scene


def _object_message(obstacle):
    """Return the CollisionObject (ADD) of an Obstacle, in its own frame."""
    message = CollisionObject(id=obstacle.name, operation=CollisionObject.ADD,
                              pose=matrix_to_pose(obstacle.obstacle_in_frame))
    message.header.frame_id = obstacle.frame
    for shape in obstacle.shapes:
        pose = matrix_to_pose(shape.shape_in_obstacle)
        if shape.kind == MESH:
            message.meshes.append(Mesh(
                triangles=[MeshTriangle(vertex_indices=[int(i) for i in t])
                           for t in shape.triangles],
                vertices=[_point(v) for v in shape.vertices]))
            message.mesh_poses.append(pose)
        else:
            message.primitives.append(SolidPrimitive(type=PRIMITIVE_TYPES[shape.kind],
                                                     dimensions=list(shape.dimensions)))
            message.primitive_poses.append(pose)
    return message


def _point(vertex):
    """Return the geometry_msgs/Point of a vertex (3,) [m]."""
    return Point(x=float(vertex[0]), y=float(vertex[1]), z=float(vertex[2]))


def scene_message(scene, session):
    """Return the moveit_msgs/PlanningScene of a Scene: objects and allowed collisions."""
    message = PlanningScene(name='ik_service', robot_model_name=session.urdf_tree.name,
                            is_diff=False)
    message.robot_state.is_diff = False
    for obstacle in scene.obstacles:
        if obstacle.touch_links:
            message.robot_state.attached_collision_objects.append(AttachedCollisionObject(
                link_name=obstacle.frame, object=_object_message(obstacle),
                touch_links=sorted(obstacle.touch_links - {obstacle.frame})))
        else:
            message.world.collision_objects.append(_object_message(obstacle))
    pairs = [tuple(sorted(e)) for e in scene.allowed if len(e) == 2]
    names = sorted({name for pair in pairs for name in pair})
    matrix = message.allowed_collision_matrix
    matrix.entry_names = names
    matrix.entry_values = [AllowedCollisionEntry(
        enabled=[frozenset((a, b)) in scene.allowed for b in names]) for a in names]
    singles = sorted(next(iter(e)) for e in scene.allowed if len(e) == 1)
    matrix.default_entry_names, matrix.default_entry_values = singles, [True] * len(singles)
    return message
