"""
The world's obstacles: boxes, spheres and cylinders with an id and a pose, in a `Scene`.

An `Obstacle` is one or more `Shape`s, each placed in the obstacle (shape_in_obstacle),
the obstacle placed in a frame of the robot (obstacle_in_frame: the base frame or any link
of the URDF; an obstacle on a link moves with it, like an object held in the hand). A
`Scene` is immutable: `add`, `move`, `remove` and `clear` return a new one, so a scene
change applies as a whole (a batch of changes that fails anywhere changes nothing) and a
solve running on the old scene finishes on it. MoveIt's CollisionObject is the model
(id, primitives and their poses, ADD / REMOVE / MOVE), in this project's own types.
"""

import dataclasses
import math

from ik_service.core.errors import InvalidInputError, UnknownFrameError, UnknownObstacleError
import numpy as np

BOX = 'box'
SPHERE = 'sphere'
CYLINDER = 'cylinder'
#: The dimensions of each shape kind [m], in shape_msgs/SolidPrimitive's order.
DIMENSIONS = {BOX: ('x', 'y', 'z'), SPHERE: ('radius',), CYLINDER: ('height', 'radius')}
#: Bounds that keep a scene finite: obstacles in a scene, shapes in an obstacle, a size [m],
#: the length of an id (and the shapes of a whole scene).
MAX_OBSTACLES = 1000
MAX_SHAPES = 100
#: The most shapes of all obstacles together: each is checked against every robot geometry.
MAX_SCENE_SHAPES = 1000
MAX_SIZE = 1000.0
MAX_ID_LENGTH = 256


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
    """A box, sphere or cylinder: kind, dimensions [m] (DIMENSIONS), shape_in_obstacle (4, 4)."""

    kind: str
    dimensions: tuple
    shape_in_obstacle: np.ndarray

    @classmethod
    def of(cls, kind, dimensions, shape_in_obstacle=None, what='shape'):
        """Return a checked Shape; InvalidInputError names what is wrong and what is valid."""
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
    """An obstacle: name (its id), frame (a robot link), obstacle_in_frame (4, 4), shapes."""

    name: str
    frame: str
    obstacle_in_frame: np.ndarray
    shapes: tuple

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

    def moved(self, frame, obstacle_in_frame):
        """Return this obstacle placed at obstacle_in_frame (4, 4) in `frame`, shapes kept."""
        return Obstacle(self.name, frame,
                        _placement(obstacle_in_frame, f"obstacle '{self.name}'"), self.shapes)


class Scene:
    """
    An immutable set of obstacles by id, for a robot whose links are `frames`.

    frames: the link names obstacles may be placed in (the URDF's links); obstacles: a
    tuple of Obstacle, in the order they were added.
    """

    def __init__(self, frames, obstacles=()):
        """Keep the frames and the obstacles as given (they are checked by the operations)."""
        self.frames = frozenset(frames)
        self.obstacles = tuple(obstacles)

    @property
    def ids(self):
        """Return the ids of the obstacles, in the order they were added."""
        return tuple(o.name for o in self.obstacles)

    def __len__(self):
        """Return the number of obstacles."""
        return len(self.obstacles)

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

    def add(self, obstacle):
        """Return the scene with `obstacle` added (replacing one of the same id)."""
        self._check_frame(obstacle.frame)
        kept = [o for o in self.obstacles if o.name != obstacle.name]
        if len(kept) >= MAX_OBSTACLES:
            raise InvalidInputError(f'the scene holds {MAX_OBSTACLES} obstacles, the most '
                                    'it can: remove some first')
        shapes = sum(len(o.shapes) for o in kept) + len(obstacle.shapes)
        if shapes > MAX_SCENE_SHAPES:
            raise InvalidInputError(f"obstacle '{obstacle.name}' would make {shapes} shapes "
                                    f'in the scene; it holds at most {MAX_SCENE_SHAPES}')
        return Scene(self.frames, kept + [obstacle])

    def move(self, obstacle_id, frame, obstacle_in_frame):
        """Return the scene with obstacle `obstacle_id` at obstacle_in_frame (4, 4) in `frame`."""
        index = self._index(obstacle_id)
        self._check_frame(frame)
        obstacles = list(self.obstacles)
        obstacles[index] = obstacles[index].moved(frame, obstacle_in_frame)
        return Scene(self.frames, obstacles)

    def remove(self, obstacle_id):
        """Return the scene without obstacle `obstacle_id` (UnknownObstacleError if absent)."""
        index = self._index(obstacle_id)
        return Scene(self.frames, self.obstacles[:index] + self.obstacles[index + 1:])

    def clear(self):
        """Return the scene without any obstacle."""
        return Scene(self.frames)

    def for_frames(self, frames):
        """
        Return (the scene for a robot whose links are `frames`, ids of obstacles dropped).

        For a robot swap: obstacles on links the new robot has are carried over, the others
        dropped (the caller says which).
        """
        frames = frozenset(frames)
        kept = tuple(o for o in self.obstacles if o.frame in frames)
        dropped = tuple(o.name for o in self.obstacles if o.frame not in frames)
        return Scene(frames, kept), dropped
