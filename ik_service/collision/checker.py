"""
The collision check of one robot model in one scene, exact on the real geometry.

A `CollisionChecker` reads a `SceneGeometry`, the pinocchio.GeometryModel of the robot's
collision geometry (reduced as its `RobotModel` is) and the scene's obstacles, built once
and shared by every thread with its data (one per padding, under a lock).
`colliding_pairs` is coal's boolean check of every pair on the meshes as loaded (through
their BVH), at a security margin of `padding` [m] (a pair closer than the padding
collides): about 0.1 ms for Panda's 44 pairs and two boxes. Pairs: the
robot's (`RobotGeometry.for_model`), and every obstacle against every robot geometry that
the solved joints can move relative to it (but the obstacle's touch links), and every two
obstacles on bodies that move relative to each other (an object in the hand and a table);
the scene's allowed collisions are never checked. In a scene of 1,000 obstacles (16,083
Panda pairs) a check took 70-100 ms here, under load.
"""

import threading

import coal
from ik_service.collision.scene import BOX, CONE, CYLINDER, MESH, SPHERE
import numpy as np
import pinocchio as pin


def _coal_shape(shape):
    """Return the coal geometry of a scene Shape."""
    if shape.kind == BOX:
        return coal.Box(*shape.dimensions)
    if shape.kind == SPHERE:
        return coal.Sphere(shape.dimensions[0])
    if shape.kind == CYLINDER:
        height, radius = shape.dimensions
        return coal.Cylinder(radius, height)
    if shape.kind == CONE:
        height, radius = shape.dimensions
        return coal.Cone(radius, height)
    if shape.kind == MESH:
        mesh = coal.BVHModelOBBRSS()
        mesh.beginModel(len(shape.triangles), len(shape.vertices))
        mesh.addVertices(np.array(shape.vertices))
        mesh.addTriangles(np.array(shape.triangles))
        mesh.endModel()
        return mesh
    raise ValueError(f'unknown shape kind {shape.kind!r}')


class SceneGeometry:
    """
    The pinocchio.GeometryModel of a `RobotModel`'s geometry and a `Scene`'s obstacles.

    Built once per model and scene (pinocchio's addGeometryObject is quadratic in the
    objects: seconds for 1,000 obstacles) and then only read, so every thread's
    CollisionChecker shares it. Attributes: model, scene, geometry (the GeometryModel with
    its pairs), labels (of each geometry: its link, or "obstacle '<id>'"), pairs (their
    number).
    """

    def __init__(self, model, robot_geometry, scene):
        """Build it from robot_geometry (`RobotGeometry.for_model(model)`, not changed)."""
        self.model, self.scene = model, scene
        pin_model = model.pinocchio_model
        geometry = robot_geometry.copy()
        robot_count = geometry.ngeoms
        labels = [pin_model.frames[g.parentFrame].name for g in geometry.geometryObjects]
        links = np.array(labels, dtype=object)
        joints = [g.parentJoint for g in geometry.geometryObjects]
        shapes = []  # (name, frame id, frame, placement, shape) of every obstacle shape
        for obstacle in scene.obstacles:
            frame_id = pin_model.getFrameId(obstacle.frame, pin.BODY)
            frame = pin_model.frames[frame_id]
            for shape in obstacle.shapes:
                shapes.append((obstacle, frame_id, frame, shape))
        size = robot_count + len(shapes)
        # the pairs as an upper-triangular map, set at once (adding 16,000 pairs one by one
        # searched the list of pairs each time: seconds for 1,000 obstacles)
        active = np.zeros((size, size), dtype=bool)
        for pair in geometry.collisionPairs:
            first, second = sorted((pair.first, pair.second))
            active[first, second] = not scene.allows(labels[first], labels[second])
        joints = np.array(joints + [frame.parentJoint for _, _, frame, _ in shapes], dtype=int)
        names = np.array([o.name for o, _, _, _ in shapes], dtype=object)
        for number, (obstacle, frame_id, frame, shape) in enumerate(shapes):
            index = robot_count + number
            placement = frame.placement * pin.SE3(obstacle.obstacle_in_frame
                                                  @ shape.shape_in_obstacle)
            geometry.addGeometryObject(pin.GeometryObject(
                f'obstacle:{obstacle.name}:{number}', frame.parentJoint, frame_id, placement,
                _coal_shape(shape)))
            labels.append(f"obstacle '{obstacle.name}'")
            robot = joints[:robot_count] != frame.parentJoint
            robot &= np.array([link not in obstacle.touch_links for link in links], dtype=bool)
            # every two obstacles on bodies that move relative to each other
            others = (joints[robot_count:index] != frame.parentJoint) & (names[:number]
                                                                         != obstacle.name)
            if scene.allowed:
                robot &= np.array([not scene.allows(link, obstacle.name) for link in links],
                                  dtype=bool)
                others &= np.array([not scene.allows(name, obstacle.name)
                                    for name in names[:number]], dtype=bool)
            active[:robot_count, index] = robot
            active[robot_count:index, index] = others
        geometry.setCollisionPairs(active, True)
        self.pairs = len(geometry.collisionPairs)
        self.geometry = geometry
        self.labels = tuple(labels)
        self._data = {}  # padding [m] -> (pinocchio Data, GeometryData)
        self.lock = threading.Lock()

    def data(self, padding):
        """
        Return (pinocchio Data, GeometryData) of the checks at `padding` [m]; hold `lock`.

        One pair per padding, made on first use (86 MiB and half a second at 1,000 obstacles
        and 16,083 Panda pairs here: coal keeps a solver's scratch per pair), shared by every
        thread under `lock`: Pinocchio's collision calls hold the GIL, so threads would not
        check in parallel anyway, and a copy per thread multiplied the memory.
        """
        found = self._data.get(padding)
        if found is None:
            found = (self.model.pinocchio_model.createData(), self.geometry.createData())
            if padding:
                for request in found[1].collisionRequests:
                    request.security_margin = padding
            self._data[padding] = found
        return found


class CollisionChecker:
    """
    The geometry collision check of a `RobotModel` in a `Scene`; see the module.

    model: the RobotModel; robot_geometry: its reduced pinocchio.GeometryModel
    (`RobotGeometry.for_model(model)`), not changed; scene: the Scene; padding [m] >= 0:
    the clearance a configuration must keep; built: their SceneGeometry, if already built
    (None: built here). Attributes: model, scene, padding, pairs (the number of pairs
    checked; `describe` names one: its geometries' links, or "obstacle '<id>'").
    """

    def __init__(self, model, robot_geometry, scene, padding, built=None):
        """Take (or build) the scene's geometry model, whose data it checks on."""
        if built is None:
            built = SceneGeometry(model, robot_geometry, scene)
        self.model, self.scene, self.padding = model, scene, float(padding)
        self._pin_model = model.pinocchio_model
        self._built = built
        self._geometry, self._labels, self.pairs = built.geometry, built.labels, built.pairs
        with built.lock:
            built.data(self.padding)

    def describe(self, pair):
        """Return the text of collision pair number `pair`, e.g. "panda_link7 vs obstacle 't'"."""
        pair = self._geometry.collisionPairs[pair]
        return f'{self._labels[pair.first]} vs {self._labels[pair.second]}'

    def colliding_pairs(self, theta, suspects=()):
        """
        Return the numbers of the pairs that collide at theta (m,) (closer than the padding).

        The exact check, at a fresh forward kinematics on this checker's own data. An empty
        tuple: theta is collision-free (every pair was checked). suspects: pair numbers to
        check first (those that collided at earlier answers): if some of them collide, they
        alone are returned, without the whole pass.
        """
        if self.pairs == 0:
            return ()
        q = self.model.to_pinocchio_q(np.asarray(theta, dtype=np.float64))
        geometry = self._geometry
        with self._built.lock:
            data, geometry_data = self._built.data(self.padding)
            if suspects:
                pin.updateGeometryPlacements(self._pin_model, data, geometry, geometry_data, q)
                hits = tuple(pair for pair in suspects
                             if pin.computeCollision(geometry, geometry_data, pair))
                if hits:
                    return hits
            if not pin.computeCollisions(self._pin_model, data, geometry, geometry_data, q,
                                         False):
                return ()
            return tuple(pair for pair, result in enumerate(geometry_data.collisionResults)
                         if result.isCollision())
