"""
The stages of the request pipeline, in the order `ik_service.pipeline.run` calls them.

1. `robot`: the session, or the one NO_ROBOT_MODEL answer;
2. `model_for_tips`: the tip frames, checked here and nowhere else in the node, and the
   model of the chain to them;
3. `seed`, `batch_seeds`: the seed by joint name (locked joints keep the model's values);
   `place`: each target pose in the base frame (its frame checked here);
4. `solver_options`, `path_steps`: the request's overrides by the one rule of
   `ik_service.pipeline.options`; `path_limits`: the joint limits a path is timed with;
5. `checker`: the collision checker the request asks for, or None.

Every stage raises RequestError (a code and the reason) or the core's own exceptions, which
`ik_service.pipeline.errors.error_of` maps; none imports ROS.
"""

import functools
import os

from ik_service.core.errors import InvalidInputError
from ik_service.core.pose import pose_matrices, pose_matrix
from ik_service.pipeline.errors import Code, RequestError
from ik_service.pipeline.options import overrides, PATH_FIELDS, SOLVER_FIELDS, with_parameters
from ik_service.pipeline.requests import (
    COLLISIONS_AVOID,
    COLLISIONS_IGNORE,
    COLLISIONS_PARAMETER,
)
from ik_service.solvers import IKTarget
from ik_service.solvers.timing import joint_limits, read_joint_limits
import numpy as np

#: The one answer of every interface while no robot is loaded.
NO_ROBOT_MODEL = ('no robot model is loaded yet: set robot_description or '
                  'robot_description_file, or publish on the robot_description topic')


def robot(context):
    """Return the context's RobotSession; RequestError NO_ROBOT_MODEL if none is loaded."""
    if context.session is None:
        raise RequestError(Code.NO_ROBOT_MODEL, NO_ROBOT_MODEL)
    return context.session


def model_for_tips(session, tips):
    """
    Return the session's RobotModel of the tip frames `tips` ('' first = the node's tip).

    RequestError INVALID_LINK_NAME for a frame the robot does not have (naming its frames),
    INVALID_REQUEST for a repeated one; the core's NoMovableJointError for a tip with no
    joint above it.
    """
    tips = (tips[0] or session.tip_frame,) + tuple(tips[1:])
    frames = session.model.frame_names
    for tip in tips:
        if tip not in frames:
            raise RequestError(Code.INVALID_LINK_NAME,
                               f"unknown tip frame '{tip}'; frames are: {', '.join(frames)}")
    if len(set(tips)) != len(tips):
        raise RequestError(Code.INVALID_REQUEST, f'tip frames repeat: {list(tips)}')
    return session.model_for(tips)


def seed_from_names(names, positions, model, all_joint_names):
    """
    Return theta (m,) from joint names and their positions (two sequences) [rad | m].

    Every active joint of `model` must be named once. Joints of the URDF that are not
    active (locked, such as grippers) are accepted and ignored; any other name is an error.
    Raises RequestError INVALID_ROBOT_STATE otherwise.
    """
    code = Code.INVALID_ROBOT_STATE
    names, positions = list(names), list(positions)
    if len(names) != len(positions):
        raise RequestError(code, f'seed: {len(names)} names but {len(positions)} positions')
    if len(set(names)) != len(names):
        repeated = sorted({n for n in names if names.count(n) > 1})
        raise RequestError(code, f'seed: joints named more than once: {repeated}')
    unknown = [n for n in names if n not in all_joint_names]
    if unknown:
        raise RequestError(code, f'seed: unknown joints {unknown}; joints are: '
                           f'{", ".join(model.joint_names)}')
    by_name = dict(zip(names, positions))
    missing = [n for n in model.joint_names if n not in by_name]
    if missing:
        raise RequestError(code, f'seed: missing joints {missing}')
    theta = np.array([by_name[n] for n in model.joint_names], dtype=np.float64)
    if not np.all(np.isfinite(theta)):
        bad = [n for n, value in zip(model.joint_names, theta) if not np.isfinite(value)]
        raise RequestError(code, f'seed: joint positions must be finite, not at {bad}')
    return theta


def measured(model, robot_joints):
    """
    Return the robot's measured joints (m,) of model, or None (none, not all, not finite).

    A continuous joint beyond +-1e6 rad is reduced modulo 2 pi; the solvers clamp a seed.
    """
    if not robot_joints:
        return None
    try:
        theta = np.array([robot_joints[name] for name in model.joint_names], dtype=float)
    except KeyError:  # a joint state that does not cover the model's joints
        return None
    return model.reduce_turns(theta) if np.all(np.isfinite(theta)) else None


def seed(session, model, request, last_solution=None, robot_joints=None):
    """
    Return the seed theta (m,): the request's, else the robot's, last solution or mid-range.

    The robot's measured joints come before the last solution, mid-range last.

    last_solution: (model, theta) of the previous success, used only for the same model;
    robot_joints: {name: value} of the real robot (see `measured`), or None. A continuous
    joint's seed beyond +-1e6 rad is reduced modulo 2 pi (RobotModel.reduce_turns).
    """
    if request.seed_names or request.seed_positions:
        return model.reduce_turns(seed_from_names(request.seed_names, request.seed_positions,
                                                  model, session.all_joint_names))
    robot_theta = measured(model, robot_joints)
    if robot_theta is not None:
        return robot_theta
    if last_solution is not None and last_solution[0] is model:
        return last_solution[1]
    return model.mid_configuration()


def batch_seeds(session, model, request, count):
    """Return None, one seed (m,) or (count, m) seeds of a batch; RequestError if unfit."""
    names = list(request.seed_names)
    positions = np.asarray(request.seed_positions, dtype=float).reshape(-1)
    if not names and not len(positions):
        return None
    if not names or len(positions) not in (len(names), count * len(names)):
        raise RequestError(Code.INVALID_ROBOT_STATE,
                           f'{len(positions)} seed_positions for {len(names)} seed_names and '
                           f'{count} targets: give one seed ({len(names)} values) or one per '
                           f'target ({count * len(names)} values)')
    rows = positions.reshape(-1, len(names))
    first = seed_from_names(names, rows[0], model, session.all_joint_names)
    order = [names.index(joint) for joint in model.joint_names]  # checked by seed_from_names
    seeds = rows[:, order]
    if not np.all(np.isfinite(seeds)):
        raise RequestError(Code.INVALID_ROBOT_STATE, 'seed_positions must be finite')
    seeds[0] = first
    return seeds[0] if len(seeds) == 1 else seeds


def _matrix(position, quaternion, field):
    """Return the (4, 4) pose of a position and quaternion; RequestError naming `field`."""
    try:
        return pose_matrix(position, quaternion)
    except InvalidInputError as exc:
        raise RequestError(Code.INVALID_REQUEST, f'{field}: {exc}') from None


def frame_in_base(session, model, theta, frame, field):
    """
    Return the (4, 4) pose of link `frame` in the base frame at theta (m,), None for the base.

    '' is the base frame. RequestError FRAME_TRANSFORM_FAILURE for a frame the robot does
    not have, naming the request `field` and the frames.
    """
    if frame in ('', session.base_frame):
        return None
    if frame not in model.frame_names:
        raise RequestError(Code.FRAME_TRANSFORM_FAILURE,
                           f"{field}: unknown frame_id '{frame}'; frames are: "
                           f"{', '.join(model.frame_names)}")
    return session.solver_for(model).backend.frame_pose(theta, frame)


def place(session, model, theta, tip, stamped):
    """
    Return the IKTarget of `tip` at a StampedPose, in the base frame.

    A frame other than the base is placed by the FK of theta (m,). RequestError for a
    pose that is not finite or has a zero quaternion, or an unknown frame.
    """
    target_in_frame = _matrix(stamped.position, stamped.quaternion, stamped.field)
    placed = frame_in_base(session, model, theta, stamped.frame, stamped.field)
    if placed is None:
        return IKTarget.of_rigid(tip, target_in_frame)
    return IKTarget(tip, placed @ target_in_frame)


def batch_poses(request):
    """
    Return (poses (N, 4, 4) of a batch request in its own frame, {index: why} of bad ones).

    A target that is not finite or has a zero quaternion is bad: its row is the identity
    (never solved) and its reason names it, so one bad target never refuses the others.
    """
    poses, bad = pose_matrices(request.poses)
    return poses, {i: f'{request.poses_field}[{i}]: {why}' for i, why in bad.items()}


def solver_options(context, request):
    """Return the context's SolverOptions with the request's overrides (the one rule)."""
    changed = overrides(SOLVER_FIELDS, request.settings)
    return context.options.replace(**changed) if changed else context.options


def path_steps(context, request):
    """Return {max_step, max_rotation_step, jump_threshold, *_scaling} of a path."""
    return with_parameters(PATH_FIELDS, request.settings, context.values)


@functools.lru_cache(maxsize=8)
def _limits_file(path, modified):
    """Return read_joint_limits of the file at path (cached while `modified` holds)."""
    with open(path, encoding='utf-8') as stream:
        return read_joint_limits(stream.read())


def path_limits(context, model):
    """
    Return the JointLimits a path is timed with.

    The URDF's velocities and path.max_acceleration, and path.joint_limits_file's entries
    over both (read again when the file changes).
    """
    name = context.values['path.joint_limits_file']
    entries = None
    if name:
        try:
            entries = _limits_file(name, os.stat(name).st_mtime_ns)
        except OSError as exc:
            raise RequestError(Code.INVALID_REQUEST, f"path.joint_limits_file '{name}' cannot "
                               f'be read: {exc.strerror}') from None
        except InvalidInputError as exc:
            raise RequestError(Code.INVALID_REQUEST,
                               f"path.joint_limits_file '{name}': {exc}") from None
    return joint_limits(model, context.values['path.max_acceleration'], entries)


def checker(session, model, context, collisions):
    """
    Return the CollisionChecker a request asks for (avoidance on), or None (off).

    collisions: the request's COLLISIONS_PARAMETER (collision.avoid decides),
    COLLISIONS_AVOID or COLLISIONS_IGNORE. The core's CollisionUnavailableError if the robot
    has no collision geometry.
    """
    if collisions == COLLISIONS_PARAMETER:
        avoid = context.values['collision.avoid']
    elif collisions in (COLLISIONS_AVOID, COLLISIONS_IGNORE):
        avoid = collisions == COLLISIONS_AVOID
    else:
        raise RequestError(Code.INVALID_REQUEST,
                           f'collisions is {collisions}; it must be 0 (the collision.avoid '
                           'parameter), 1 (avoid) or 2 (ignore)')
    if not avoid:
        return None
    return session.checker_for(model, context.scene, context.values['collision.padding'])
