"""
The collision check of one robot model in one scene: exact on the real geometry, and cheap.

A `CollisionChecker` holds two pinocchio.GeometryModel of the same objects (the robot's
collision geometry, reduced as its `RobotModel` is, and the scene's obstacles), each with a
Pinocchio Data and a GeometryData of its own:
- the exact one (meshes as loaded, through coal's BVH) decides: `colliding_pairs` is a
  boolean check of every pair at a security margin of `padding` [m] (a pair closer than
  the padding collides), about 0.1 ms for Panda's 44 pairs;
- the cheap one replaces every mesh by its convex hull (coal's mesh-mesh distance costs
  milliseconds, a hull-hull one microseconds) and gives `clearances`: the signed distance of
  the pairs that come near and its gradient with respect to theta, which steers a solve
  away from a collision. A hull holds its mesh, so a hull distance never exceeds the mesh's.
Pairs: the robot's pairs (`RobotGeometry.for_model`), and every obstacle against every
robot geometry that the solved joints can move relative to it. One checker per thread,
like the backend.
"""

import coal
from ik_service.collision.scene import BOX, CYLINDER, SPHERE
import numpy as np
import pinocchio as pin

_LOCAL_WORLD_ALIGNED = pin.LOCAL_WORLD_ALIGNED


def _coal_shape(shape):
    """Return the coal geometry of a scene Shape."""
    if shape.kind == BOX:
        return coal.Box(*shape.dimensions)
    if shape.kind == SPHERE:
        return coal.Sphere(shape.dimensions[0])
    if shape.kind == CYLINDER:
        height, radius = shape.dimensions
        return coal.Cylinder(radius, height)
    raise ValueError(f'unknown shape kind {shape.kind!r}')


def _convex_hulls(geometry_model):
    """Return a copy of geometry_model whose meshes are their convex hulls (pairs kept)."""
    hulls = geometry_model.copy()
    for geometry in hulls.geometryObjects:
        shape = geometry.geometry
        if isinstance(shape, coal.BVHModelBase):
            if shape.convex is None:
                shape.buildConvexHull(True, 'Qt')
            geometry.geometry = shape.convex
    return hulls


class CollisionChecker:
    """
    Exact collision checks and hull clearances of a `RobotModel` in a `Scene`; see the module.

    model: the RobotModel; robot_geometry: its reduced pinocchio.GeometryModel
    (`RobotGeometry.for_model(model)`), not changed; scene: the Scene; padding [m] >= 0:
    the clearance a configuration must keep. Attributes: model, scene, padding, labels
    (per geometry: its link's name, or "obstacle '<id>'"), pairs (the number checked).
    """

    def __init__(self, model, robot_geometry, scene, padding):
        """Build both geometry models with the scene's obstacles, and their data."""
        self.model, self.scene, self.padding = model, scene, float(padding)
        pin_model = model.pinocchio_model
        self._pin_model = pin_model
        exact = robot_geometry.copy()
        robot_count = exact.ngeoms
        labels = [pin_model.frames[g.parentFrame].name for g in exact.geometryObjects]
        for obstacle in scene.obstacles:
            frame_id = pin_model.getFrameId(obstacle.frame, pin.BODY)
            frame = pin_model.frames[frame_id]
            for s, shape in enumerate(obstacle.shapes):
                placement = frame.placement * pin.SE3(
                    obstacle.obstacle_in_frame @ shape.shape_in_obstacle)
                index = exact.addGeometryObject(pin.GeometryObject(
                    f'obstacle:{obstacle.name}:{s}', frame.parentJoint, frame_id, placement,
                    _coal_shape(shape)))
                labels.append(f"obstacle '{obstacle.name}'")
                for r in range(robot_count):
                    if exact.geometryObjects[r].parentJoint != frame.parentJoint:
                        exact.addCollisionPair(pin.CollisionPair(r, index))
        self.labels = tuple(labels)
        self.pairs = len(exact.collisionPairs)
        self._exact = exact
        self._exact_data = pin_model.createData()
        self._exact_geometry_data = exact.createData()
        for request in self._exact_geometry_data.collisionRequests:
            request.security_margin = self.padding
        self._hulls = _convex_hulls(exact)
        self._hull_data = pin_model.createData()
        self._hull_geometry_data = self._hulls.createData()
        # per joint of the reduced model: which theta columns move a point fixed to it
        self._carried = [np.zeros(model.m, dtype=bool) for _ in range(pin_model.njoints)]
        for joint in range(1, pin_model.njoints):
            for carrier in pin_model.supports[joint]:
                if carrier > 0:
                    self._carried[joint][pin_model.joints[carrier].idx_v] = True
        objects = exact.geometryObjects
        self._pair_joints = [(objects[p.first].parentJoint, objects[p.second].parentJoint)
                             for p in exact.collisionPairs]
        self._pair_labels = [(labels[p.first], labels[p.second]) for p in exact.collisionPairs]

    def describe(self, pair):
        """Return the text of collision pair number `pair`, e.g. "panda_link7 vs obstacle 't'"."""
        first, second = self._pair_labels[pair]
        return f'{first} vs {second}'

    def colliding_pairs(self, theta):
        """
        Return the numbers of the pairs that collide at theta (m,) (closer than the padding).

        The exact check: every pair on the real geometry, at a fresh forward kinematics on
        this checker's own data. An empty tuple: theta is collision-free.
        """
        if self.pairs == 0:
            return ()
        q = self.model.to_pinocchio_q(np.asarray(theta, dtype=np.float64))
        geometry_data = self._exact_geometry_data
        if not pin.computeCollisions(self._pin_model, self._exact_data, self._exact,
                                     geometry_data, q, False):
            return ()
        return tuple(pair for pair, result in enumerate(geometry_data.collisionResults)
                     if result.isCollision())

    def first_collision(self, theta):
        """Return the text of a pair colliding at theta (m,) (`colliding_pairs`), or None."""
        pairs = self.colliding_pairs(theta)
        return self.describe(pairs[0]) if pairs else None

    def clearances(self, theta, within, pairs=None):
        """
        Return (distance (p,) [m], gradient (p, m) [m per joint unit], pair (p,)) of near pairs.

        On the convex hulls at theta (m,): the pairs whose signed distance (negative:
        penetration) is below `within` [m], with the gradient of that distance with respect
        to theta (the witness points moved by the joints, along the normal between them),
        and each pair's number (for `describe`). pairs: the pair numbers to look at (a
        sequence), or None for every pair (slower: a whole distance pass).
        """
        m = self.model.m
        pin_model, data, geometry_data = self._pin_model, self._hull_data, self._hull_geometry_data
        q = self.model.to_pinocchio_q(np.asarray(theta, dtype=np.float64))
        if pairs is None:
            if self.pairs == 0:
                return np.zeros(0), np.zeros((0, m)), np.zeros(0, dtype=int)
            pin.computeDistances(pin_model, data, self._hulls, geometry_data, q)
            results = geometry_data.distanceResults  # a copy of the vector: take it once
            near = [(i, result) for i, result in enumerate(results)
                    if result.min_distance < within]
        else:
            pin.updateGeometryPlacements(pin_model, data, self._hulls, geometry_data, q)
            near = []
            for i in pairs:
                result = pin.computeDistance(self._hulls, geometry_data, int(i))
                if result.min_distance < within:
                    near.append((i, result))
        if not near:
            return np.zeros(0), np.zeros((0, m)), np.zeros(0, dtype=int)
        spatial = pin.computeJointJacobians(pin_model, data, q).reshape(6, -1)
        distances = np.empty(len(near))
        gradients = np.empty((len(near), m))
        for row, (i, result) in enumerate(near):
            first, second = self._pair_joints[i]
            normal = np.asarray(result.normal)
            distances[row] = result.min_distance
            gradients[row] = normal @ (
                self._point_jacobian(spatial, second, np.asarray(result.getNearestPoint2()))
                - self._point_jacobian(spatial, first, np.asarray(result.getNearestPoint1())))
        return distances, gradients, np.array([i for i, _ in near])

    def _point_jacobian(self, spatial, joint, point):
        """Return the (3, m) linear Jacobian of a world point fixed to `joint`, world axes."""
        x, y, z = point.tolist()
        wx, wy, wz = spatial[3], spatial[4], spatial[5]
        # v + w x point: the velocity of the point from the spatial (world-origin) Jacobian,
        # on the columns of the joints that carry it
        linear = spatial[:3] + np.array((wy * z - wz * y, wz * x - wx * z, wx * y - wy * x))
        linear[:, ~self._carried[joint]] = 0.0
        return linear
