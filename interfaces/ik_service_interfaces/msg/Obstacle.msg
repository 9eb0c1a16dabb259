# One obstacle of the world, or an operation on one (MoveIt's CollisionObject idea, in
# ik_service's own type). An obstacle is one or more primitives placed in `pose`, which is
# placed in header.frame_id: "" = the base frame, or any link of the URDF (the obstacle then
# moves with that link, like an object held in the hand).
uint8 ADD=0     # add `id` (replacing an obstacle of the same id)
uint8 REMOVE=1  # remove `id`; an empty id removes every obstacle
uint8 MOVE=3    # place `id` at `pose` in header.frame_id (its primitives keep their poses in it)

std_msgs/Header header
string id
uint8 operation
geometry_msgs/Pose pose                   # the obstacle in header.frame_id
shape_msgs/SolidPrimitive[] primitives    # BOX, SPHERE, CYLINDER or CONE, sizes in [m] (ADD)
geometry_msgs/Pose[] primitive_poses      # one per primitive, in the obstacle's frame (ADD)
