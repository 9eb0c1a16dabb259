"""
The world's obstacles: boxes, spheres, cylinders, cones and meshes with an id and a pose.

An `Obstacle` is one or more `Shape`s, each placed in the obstacle (shape_in_obstacle),
the obstacle placed in a frame of the robot (obstacle_in_frame: the base frame or any link
of the URDF; an obstacle on a link moves with it, like an object held in the hand). An
obstacle attached to a link (`Scene.attach`) may touch its `touch_links` (the link itself
among them), and collides with the rest of the robot and with the world's obstacles. A
`Scene` also holds allowed collisions (`Scene.allow`): pairs of names (links or obstacle
ids) never checked, and names allowed to touch anything. A `Scene` is immutable: `add`,
`move`, `attach`, `detach`, `allow`, `remove` and `clear` return a new one, so a scene
change applies as a whole (a batch of changes that fails anywhere changes nothing) and a
solve running on the old scene finishes on it. MoveIt's planning scene is the model
(CollisionObject: id, primitives, meshes and their poses, ADD / REMOVE / APPEND / MOVE;
AttachedCollisionObject: link_name and touch_links; the allowed collision matrix), in this
project's own types.
"""

import dataclasses
import math

from ik_service.core.errors import InvalidInputError, UnknownFrameError, UnknownObstacleError
import numpy as np

BOX = 'box'
SPHERE = 'sphere'
CYLINDER = 'cylinder'
CONE = 'cone'
MESH = 'mesh'
#: The dimensions of each primitive kind [m], in shape_msgs/SolidPrimitive's order.
DIMENSIONS = {BOX: ('x', 'y', 'z'), SPHERE: ('radius',), CYLINDER: ('height', 'radius'),
              CONE: ('height', 'radius')}
#: The kinds of shape: the primitives, and triangle meshes (`Shape.mesh`).
KINDS = tuple(DIMENSIONS) + (MESH,)
#: Bounds that keep a scene finite: obstacles in a scene, shapes in an obstacle, a size [m],
#: the length of an id (and the shapes of a whole scene).
MAX_OBSTACLES = 1000
MAX_SHAPES = 100
#: The most shapes of all obstacles together: each is checked against every robot geometry.
MAX_SCENE_SHAPES = 1000
MAX_SIZE = 1000.0
MAX_ID_LENGTH = 256
#: Bounds of meshes: vertices and triangles of one mesh, triangles of a whole scene (each
#: triangle costs coal's bounding-volume tree about 0.2 kB).
MAX_MESH_VERTICES = 100000
MAX_MESH_TRIANGLES = 100000
MAX_SCENE_TRIANGLES = 200000


def _placement(pose, what):
    """Return pose as a (4, 4) float64 rigid transform; InvalidInputError if it is not one."""
    try:
        pose = np.array(pose, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{what}: the pose is not a 4x4 matrix of numbers') from None
    if pose.shape != (4, 4):
        raise InvalidInputError(f'{what}: the pose has shape {pose.shape}, not (4, 4)')
    if not np.all(np.isfinite(pose)):
        raise InvalidInputError(f'{what}: the pose is not finite')
    rotation = pose[:3, :3]
    if (not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6)
            or np.linalg.det(rotation) < 0 or not np.array_equal(pose[3], [0, 0, 0, 1])):
        raise InvalidInputError(f'{what}: the pose is not a rigid transform')
    pose.flags.writeable = False
    return pose


@dataclasses.dataclass(frozen=True, eq=False)
class Shape:
    """
    A primitive or a mesh, placed at shape_in_obstacle (4, 4).

    kind: one of KINDS; dimensions: a primitive's [m] (DIMENSIONS), () for a mesh;
    vertices (V, 3) [m] and triangles (T, 3) (vertex indices): a mesh's, else None.
    """

    kind: str
    dimensions: tuple
    shape_in_obstacle: np.ndarray
    vertices: np.ndarray = None
    triangles: np.ndarray = None

    @property
    def triangle_count(self):
        """Return the number of triangles (0 for a primitive)."""
        return 0 if self.triangles is None else len(self.triangles)

    @classmethod
    def mesh(cls, vertices, triangles, shape_in_obstacle=None, what='mesh'):
        """Return a checked mesh Shape; InvalidInputError names what is wrong and the bounds."""
        try:
            vertices = np.array(vertices, dtype=np.float64)
            triangles = np.array(triangles, dtype=np.int64)
        except (TypeError, ValueError, OverflowError):
            raise InvalidInputError(f'{what}: the vertices and triangles are not numbers') \
                from None
        if vertices.ndim != 2 or vertices.shape[1:] != (3,) or not len(vertices):
            raise InvalidInputError(f'{what}: vertices must be (V, 3) with V >= 1, got shape '
                                    f'{vertices.shape}')
        if triangles.ndim != 2 or triangles.shape[1:] != (3,) or not len(triangles):
            raise InvalidInputError(f'{what}: triangles must be (T, 3) with T >= 1, got shape '
                                    f'{triangles.shape}')
        if len(vertices) > MAX_MESH_VERTICES or len(triangles) > MAX_MESH_TRIANGLES:
            raise InvalidInputError(f'{what} has {len(vertices)} vertices and '
                                    f'{len(triangles)} triangles; at most '
                                    f'{MAX_MESH_VERTICES} and {MAX_MESH_TRIANGLES}')
        if not np.all(np.isfinite(vertices)) or np.abs(vertices).max() > MAX_SIZE:
            raise InvalidInputError(f'{what}: every vertex must be finite and within '
                                    f'{MAX_SIZE:g} m of the mesh origin')
        if triangles.min() < 0 or triangles.max() >= len(vertices):
            raise InvalidInputError(f'{what}: a triangle names vertex {int(triangles.max())}'
                                    f' or {int(triangles.min())}; vertices are 0 to '
                                    f'{len(vertices) - 1}')
        vertices.flags.writeable = triangles.flags.writeable = False
        pose = np.eye(4) if shape_in_obstacle is None else shape_in_obstacle
        return cls(MESH, (), _placement(pose, what), vertices, triangles)

    @classmethod
    def of(cls, kind, dimensions, shape_in_obstacle=None, what='shape'):
        """Return a checked primitive; InvalidInputError names what is wrong and what is valid."""
        if kind not in DIMENSIONS:
            raise InvalidInputError(f"{what}: unknown kind '{kind}'; kinds are: "
                                    f"{', '.join(DIMENSIONS)}")
        names = DIMENSIONS[kind]
        try:
            values = tuple(float(v) for v in dimensions)
        except (TypeError, ValueError):
            raise InvalidInputError(f'{what}: the dimensions are not numbers') from None
        if len(values) != len(names):
            raise InvalidInputError(f'{what}: a {kind} has {len(names)} dimensions '
                                    f"({', '.join(names)}), not {len(values)}")
        for name, value in zip(names, values):
            if not (math.isfinite(value) and 0.0 < value <= MAX_SIZE):
                raise InvalidInputError(f'{what}: {kind} {name} is {value}; it must be a '
                                        f'finite size in (0, {MAX_SIZE:g}] m')
        pose = np.eye(4) if shape_in_obstacle is None else shape_in_obstacle
        return cls(kind, values, _placement(pose, what))


@dataclasses.dataclass(frozen=True, eq=False)
class Obstacle:
    """
    An obstacle: name (its id), frame (a robot link), obstacle_in_frame (4, 4), shapes.

    touch_links: the robot links it may touch (an attached object's; empty in the world).
    """

    name: str
    frame: str
    obstacle_in_frame: np.ndarray
    shapes: tuple
    touch_links: frozenset = frozenset()

    @classmethod
    def of(cls, obstacle_id, frame, obstacle_in_frame, shapes):
        """Return a checked Obstacle (shapes: a sequence of Shape); InvalidInputError if not."""
        if not isinstance(obstacle_id, str) or not obstacle_id:
            raise InvalidInputError('an obstacle needs a non-empty id')
        if len(obstacle_id) > MAX_ID_LENGTH:
            raise InvalidInputError(f'obstacle id is {len(obstacle_id)} characters long; '
                                    f'at most {MAX_ID_LENGTH}')
        what = f"obstacle '{obstacle_id}'"
        shapes = tuple(shapes)
        if not 1 <= len(shapes) <= MAX_SHAPES:
            raise InvalidInputError(f'{what} has {len(shapes)} shapes; it needs 1 to '
                                    f'{MAX_SHAPES}')
        return cls(obstacle_id, frame, _placement(obstacle_in_frame, what), shapes)

    def moved(self, frame, obstacle_in_frame, touch_links=None):
        """
        Return this obstacle placed at obstacle_in_frame (4, 4) in `frame`, shapes kept.

        touch_links: None keeps them, else the new set.
        """
        return Obstacle(self.name, frame,
                        _placement(obstacle_in_frame, f"obstacle '{self.name}'"), self.shapes,
                        self.touch_links if touch_links is None else frozenset(touch_links))

    def with_shapes(self, shapes):
        """Return this obstacle with `shapes` added to its own (MoveIt's APPEND)."""
        combined = self.shapes + tuple(shapes)
        if len(combined) > MAX_SHAPES:
            raise InvalidInputError(f"obstacle '{self.name}' would have {len(combined)} "
                                    f'shapes; it can have 1 to {MAX_SHAPES}')
        return Obstacle(self.name, self.frame, self.obstacle_in_frame, combined,
                        self.touch_links)


class Scene:
    """
    An immutable set of obstacles by id, for a robot whose links are `frames`.

    frames: the link names obstacles may be placed in (the URDF's links); obstacles: a
    tuple of Obstacle, in the order they were added; allowed: frozenset of the allowed
    collisions, each a frozenset of two names (a pair never checked) or of one (a name
    allowed to touch anything), names being links or obstacle ids.
    """

    def __init__(self, frames, obstacles=(), allowed=frozenset()):
        """Keep the frames, obstacles and allowed collisions as given (the operations check)."""
        self.frames = frozenset(frames)
        self.obstacles = tuple(obstacles)
        self.allowed = frozenset(allowed)

    @property
    def ids(self):
        """Return the ids of the obstacles, in the order they were added."""
        return tuple(o.name for o in self.obstacles)

    def __len__(self):
        """Return the number of obstacles."""
        return len(self.obstacles)

    def obstacle(self, obstacle_id):
        """Return the Obstacle `obstacle_id` (UnknownObstacleError if absent)."""
        return self.obstacles[self._index(obstacle_id)]

    def allows(self, first, second):
        """Whether a collision between names first and second (links or ids) is allowed."""
        return (frozenset((first, second)) in self.allowed or frozenset((first,)) in self.allowed
                or frozenset((second,)) in self.allowed)

    def _with(self, obstacles, allowed=None):
        """Return a scene of the same frames with these obstacles (and allowed collisions)."""
        return Scene(self.frames, obstacles, self.allowed if allowed is None else allowed)

    def _check_frame(self, frame):
        """Raise UnknownFrameError unless `frame` is a link of the robot."""
        if frame not in self.frames:
            raise UnknownFrameError(frame, sorted(self.frames))

    def _index(self, obstacle_id):
        """Return the position of `obstacle_id`, or raise UnknownObstacleError."""
        for i, obstacle in enumerate(self.obstacles):
            if obstacle.name == obstacle_id:
                return i
        raise UnknownObstacleError(obstacle_id, self.ids)

    def _replaced(self, index, obstacle):
        """Return the scene with obstacle number `index` replaced by `obstacle`."""
        obstacles = list(self.obstacles)
        obstacles[index] = obstacle
        return self._with(obstacles)

    def add(self, obstacle):
        """Return the scene with `obstacle` added (replacing one of the same id)."""
        self._check_frame(obstacle.frame)
        for link in obstacle.touch_links:
            self._check_frame(link)
        kept = [o for o in self.obstacles if o.name != obstacle.name]
        if len(kept) >= MAX_OBSTACLES:
            raise InvalidInputError(f'the scene holds {MAX_OBSTACLES} obstacles, the most '
                                    'it can: remove some first')
        shapes = sum(len(o.shapes) for o in kept) + len(obstacle.shapes)
        if shapes > MAX_SCENE_SHAPES:
            raise InvalidInputError(f"obstacle '{obstacle.name}' would make {shapes} shapes "
                                    f'in the scene; it holds at most {MAX_SCENE_SHAPES}')
        triangles = sum(shape.triangle_count for o in kept + [obstacle] for shape in o.shapes)
        if triangles > MAX_SCENE_TRIANGLES:
            raise InvalidInputError(f"obstacle '{obstacle.name}' would make {triangles} mesh "
                                    f'triangles in the scene; it holds at most '
                                    f'{MAX_SCENE_TRIANGLES}')
        return self._with(kept + [obstacle])

    def append(self, obstacle_id, shapes):
        """Return the scene with shapes added to obstacle `obstacle_id` (MoveIt's APPEND)."""
        obstacle = self.obstacle(obstacle_id).with_shapes(shapes)
        return self.add(obstacle)

    def move(self, obstacle_id, frame, obstacle_in_frame):
        """Return the scene with obstacle `obstacle_id` at obstacle_in_frame (4, 4) in `frame`."""
        index = self._index(obstacle_id)
        self._check_frame(frame)
        return self._replaced(index, self.obstacles[index].moved(frame, obstacle_in_frame))

    def attach(self, obstacle_id, link, obstacle_in_link, touch_links=()):
        """
        Return the scene with obstacle `obstacle_id` attached to `link` at obstacle_in_link.

        It moves with the link and may touch the link and touch_links (robot links).
        """
        index = self._index(obstacle_id)
        touching = frozenset(touch_links) | {link}
        for name in touching:
            self._check_frame(name)
        return self._replaced(index, self.obstacles[index].moved(link, obstacle_in_link,
                                                                 touching))

    def detach(self, obstacle_id, frame, obstacle_in_frame):
        """Return the scene with obstacle `obstacle_id` back in the world, at obstacle_in_frame."""
        index = self._index(obstacle_id)
        self._check_frame(frame)
        return self._replaced(index, self.obstacles[index].moved(frame, obstacle_in_frame, ()))

    def allow(self, first, second=None, allowed=True):
        """
        Return the scene with the collision of first and second allowed (or not).

        first, second: a link or an obstacle id each; second None: first with anything.
        Raises InvalidInputError for a name that is neither.
        """
        names = (first,) if second is None else (first, second)
        for name in names:
            if name not in self.frames and name not in self.ids:
                raise InvalidInputError(f"allowed collision: '{name}' is neither a link nor an "
                                        f"obstacle; obstacles are: {', '.join(self.ids)}")
        entry = frozenset(names)
        return self._with(self.obstacles,
                          self.allowed | {entry} if allowed else self.allowed - {entry})

    def remove(self, obstacle_id):
        """Return the scene without obstacle `obstacle_id` (UnknownObstacleError if absent)."""
        index = self._index(obstacle_id)
        return self._with(self.obstacles[:index] + self.obstacles[index + 1:])

    def clear(self):
        """Return the scene without any obstacle (the allowed collisions of links kept)."""
        return self._with((), frozenset(e for e in self.allowed if e <= self.frames))

    def for_frames(self, frames):
        """
        Return (the scene for a robot whose links are `frames`, ids of obstacles dropped).

        For a robot swap: obstacles on links the new robot has are carried over (touch links
        it lacks forgotten), the others dropped (the caller says which); so are the allowed
        collisions.
        """
        frames = frozenset(frames)
        kept = tuple(o.moved(o.frame, o.obstacle_in_frame, o.touch_links & frames)
                     for o in self.obstacles if o.frame in frames)
        dropped = tuple(o.name for o in self.obstacles if o.frame not in frames)
        names = frames | {o.name for o in kept}
        return Scene(frames, kept, frozenset(e for e in self.allowed if e <= names)), dropped
