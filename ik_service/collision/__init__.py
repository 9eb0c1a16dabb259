"""
Collision geometry, obstacles and collision checks: the ROS-free core of collision avoidance.

- `geometry`: `RobotGeometry`, a URDF's `<collision>` geometry (meshes resolved by
  package://, the ament index and the URDF's folders) with the pairs to check (SRDF, or
  every pair but adjacent links);
- `scene`: `Obstacle`, `Shape` and the immutable `Scene` of the world's obstacles;
- `checker`: `CollisionChecker`, the exact check (real meshes, at a padding);
- `store`: `SceneStore`, the node's one current scene, replaced as a whole under a lock.
The search that uses them is `ik_service.solvers.avoiding.AvoidingSearch`; a
`RobotSession` builds the geometry once per robot and a checker per thread
(`RobotSession.checker_for`).
"""

from ik_service.collision.checker import CollisionChecker
from ik_service.collision.geometry import RobotGeometry
from ik_service.collision.scene import Obstacle, Scene, Shape

__all__ = ['CollisionChecker', 'Obstacle', 'RobotGeometry', 'Scene', 'Shape']
