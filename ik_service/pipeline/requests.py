"""
What the pipeline takes: a request independent of any interface, and the node's state.

An interface module fills a `Request` from its message (field for field, no checks) and
hands it with the `Context` of the call to the pipeline (`ik_service.pipeline.run`).
"""

import collections
import dataclasses

#: The node's state for one call, taken once at its start: the RobotSession (or None), the
#: parameter values {name: value}, their SolverOptions, the obstacle Scene (or None), the
#: last solution (model, theta (m,)) or None, and the real robot's measured joints
#: {name: [rad | m]} (following.joint_states_input_topic) or None.
Context = collections.namedtuple('Context',
                                 'session values options scene last_solution robot_joints',
                                 defaults=(None,))

#: A request's `collisions`: take collision.avoid, avoid, or ignore (the messages' values).
COLLISIONS_PARAMETER, COLLISIONS_AVOID, COLLISIONS_IGNORE = 0, 1, 2


@dataclasses.dataclass(frozen=True)
class StampedPose:
    """
    A pose of a tip in a frame, as a request gives it.

    frame: a link of the robot, '' = the base frame; position (x, y, z) [m]; quaternion
    (x, y, z, w) in `frame`; field: the request field it came from, for messages
    (e.g. 'target', 'waypoints[3]').
    """

    frame: str
    position: tuple
    quaternion: tuple
    field: str = 'target'


@dataclasses.dataclass(frozen=True)
class Request:
    """
    One request of any interface, before any check.

    tips: the tip frames ('' = the node's tip_frame), one per target; targets: StampedPoses
    (SolveIK: one per tip; a path: its waypoints, of tips[0]); poses: a batch's targets,
    rows (N, 7) of x y z [m] qx qy qz qw in `frame` ('' = the base), named `poses_field`
    in the messages (row i is `poses_field`[i]); seed_names and
    seed_positions: the seed by joint name (empty: none given; a batch may give one seed
    per target, target by target); settings: the request fields of
    `ik_service.pipeline.options.FIELDS` it carries {field: value}; collisions: one of the
    COLLISIONS_* values; locked_joints: joints held at their seed value (closed forms);
    group: an SRDF planning group ('' = none): its tip is the tip of a tip left '', and
    the solved joints outside it are held at their seed values (`ik_service.pipeline.groups`);
    joint_bounds: (joint, lower, upper) triples [rad | m] narrowing the joints' limits.
    """

    tips: tuple = ('',)
    targets: tuple = ()
    poses: tuple = ()
    poses_field: str = 'targets'
    frame: str = ''
    seed_names: tuple = ()
    seed_positions: tuple = ()
    settings: dict = dataclasses.field(default_factory=dict)
    collisions: int = COLLISIONS_PARAMETER
    locked_joints: tuple = ()
    group: str = ''
    joint_bounds: tuple = ()
