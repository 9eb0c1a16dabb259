"""
The independent judge of "collision-free": Panda by Pinocchio and coal, apart from ik_service.

`independent_collision` builds Pinocchio's model of the whole URDF (no reduction), its own
GeometryModel from the URDF and the SRDF, hangs the obstacles on the world and asks coal:
nothing of ik_service.collision is used.
"""

import os

from ik_service.core.robots import example_robot_data_dir
import pinocchio as pin

ROBOTS = example_robot_data_dir()
PANDA_URDF = os.path.join(ROBOTS, 'panda_description', 'urdf', 'panda.urdf')
PANDA_SRDF = os.path.join(ROBOTS, 'panda_description', 'srdf', 'panda.srdf')
SHARE = os.path.dirname(os.path.dirname(ROBOTS))  # holds example-robot-data/


def independent_collision(model, theta, obstacles, padding=0.0):
    """
    Return whether Panda collides at theta (m,) by a check built apart from ik_service.

    model: any object with the `joint_names` of theta; obstacles: [(name, (4, 4)
    obstacle_in_base, coal shape)] on the world (panda_link0 is the URDF's root, at the
    world's origin). Other joints (the fingers) at 0.
    """
    import coal

    full = pin.buildModelFromUrdf(PANDA_URDF)
    geometry = pin.buildGeomFromUrdf(full, PANDA_URDF, pin.COLLISION, package_dirs=[SHARE])
    geometry.addAllCollisionPairs()
    pin.removeCollisionPairs(full, geometry, PANDA_SRDF)
    robot = geometry.ngeoms
    for name, pose, shape in obstacles:
        index = geometry.addGeometryObject(pin.GeometryObject(name, 0, 0, pin.SE3(pose), shape))
        for r in range(robot):
            geometry.addCollisionPair(pin.CollisionPair(r, index))
    q = pin.neutral(full)
    for name, value in zip(model.joint_names, theta):
        q[full.joints[full.getJointId(name)].idx_q] = value
    data, geometry_data = full.createData(), geometry.createData()
    for request in geometry_data.collisionRequests:
        request.security_margin = padding
    assert isinstance(obstacles, list) and all(isinstance(o[2], coal.ShapeBase)
                                               for o in obstacles)
    return pin.computeCollisions(full, data, geometry, geometry_data, q, False)
