"""
The collision check of one robot model in one scene, exact on the real geometry.

A `CollisionChecker` holds a pinocchio.GeometryModel of the robot's collision geometry
(reduced as its `RobotModel` is) and the scene's obstacles, with a Pinocchio Data and a
GeometryData of its own. `colliding_pairs` is coal's boolean check of every pair on the
meshes as loaded (through their BVH), at a security margin of `padding` [m] (a pair closer
than the padding collides): about 0.1 ms for Panda's 44 pairs and two boxes. Pairs: the
robot's (`RobotGeometry.for_model`), and every obstacle against every robot geometry that
the solved joints can move relative to it (but the obstacle's touch links), and every two
obstacles on bodies that move relative to each other (an object in the hand and a table);
the scene's allowed collisions are never checked. One checker per thread, like the backend.
"""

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


class CollisionChecker:
    """
    The geometry collision check of a `RobotModel` in a `Scene`; see the module.

    model: the RobotModel; robot_geometry: its reduced pinocchio.GeometryModel
    (`RobotGeometry.for_model(model)`), not changed; scene: the Scene; padding [m] >= 0:
    the clearance a configuration must keep. Attributes: model, scene, padding, pairs (the
    number of pairs checked; `describe` names one: its geometries' links, or
    "obstacle '<id>'").
    """

    def __init__(self, model, robot_geometry, scene, padding):
        """Build the geometry model with the scene's obstacles, and its data."""
        self.model, self.scene, self.padding = model, scene, float(padding)
        pin_model = model.pinocchio_model
        self._pin_model = pin_model
        geometry = robot_geometry.copy()
        robot_count = geometry.ngeoms
        links = [pin_model.frames[g.parentFrame].name for g in geometry.geometryObjects]
        if scene.allowed:
            for pair in list(geometry.collisionPairs):
                if scene.allows(links[pair.first], links[pair.second]):
                    geometry.removeCollisionPair(pair)
        labels = list(links)
        placed = []  # (obstacle, geometry index, its joint) of the obstacles' shapes so far
        for obstacle in scene.obstacles:
            frame_id = pin_model.getFrameId(obstacle.frame, pin.BODY)
            frame = pin_model.frames[frame_id]
            for s, shape in enumerate(obstacle.shapes):
                placement = frame.placement * pin.SE3(
                    obstacle.obstacle_in_frame @ shape.shape_in_obstacle)
                index = geometry.addGeometryObject(pin.GeometryObject(
                    f'obstacle:{obstacle.name}:{s}', frame.parentJoint, frame_id, placement,
                    _coal_shape(shape)))
                labels.append(f"obstacle '{obstacle.name}'")
                for r in range(robot_count):
                    if (geometry.geometryObjects[r].parentJoint != frame.parentJoint
                            and links[r] not in obstacle.touch_links
                            and not scene.allows(links[r], obstacle.name)):
                        geometry.addCollisionPair(pin.CollisionPair(r, index))
                for other, other_index, joint in placed:
                    if (joint != frame.parentJoint and other.name != obstacle.name
                            and not scene.allows(other.name, obstacle.name)):
                        geometry.addCollisionPair(pin.CollisionPair(other_index, index))
                placed.append((obstacle, index, frame.parentJoint))
        self.pairs = len(geometry.collisionPairs)
        self._geometry = geometry
        self._data = pin_model.createData()
        self._geometry_data = geometry.createData()
        for request in self._geometry_data.collisionRequests:
            request.security_margin = self.padding
        self._pair_labels = [(labels[p.first], labels[p.second]) for p in geometry.collisionPairs]

    def describe(self, pair):
        """Return the text of collision pair number `pair`, e.g. "panda_link7 vs obstacle 't'"."""
        first, second = self._pair_labels[pair]
        return f'{first} vs {second}'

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
        geometry, geometry_data = self._geometry, self._geometry_data
        if suspects:
            pin.updateGeometryPlacements(self._pin_model, self._data, geometry, geometry_data,
                                         q)
            hits = tuple(pair for pair in suspects
                         if pin.computeCollision(geometry, geometry_data, pair))
            if hits:
                return hits
        if not pin.computeCollisions(self._pin_model, self._data, geometry, geometry_data, q,
                                     False):
            return ()
        return tuple(pair for pair, result in enumerate(geometry_data.collisionResults)
                     if result.isCollision())
