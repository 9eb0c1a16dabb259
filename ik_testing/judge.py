"""
The independent judge of the node's answers: FK of returned joints, limits, joint names.

`RobotCheck` computes kinematics with Pinocchio's plain model of the whole URDF
(`pin.buildModelFromXML`), not with ik_service's `RobotModel` reduction: the joints an
answer names take its values, every other joint is held at the value the node locks it at
(README: 0 clamped to its limits, a mimic joint at multiplier * leader + offset, a
multi-DOF joint at its neutral placement), and a frame's pose in the base frame is
inv(base_in_world) @ frame_in_world. A bug in the reduction (a joint locked at the wrong
value, a wrong index map, a wrong base transform) then shows as a judged false success.

`RobotCheck.model` (a RobotModel) serves only to make cases: the node's default tip, which
tips make a chain the node accepts, random configurations within the limits.
"""

import math
import threading
import xml.etree.ElementTree as ElementTree

from ik_service.core import RobotModel
from ik_service.core.pose import pose_error
from ik_service_interfaces.srv import SolveIK
import numpy as np
import pinocchio as pin

Response = SolveIK.Response
CODE_NAMES = ('SUCCESS', 'FAILURE', 'TIMED_OUT', 'GOAL_IN_COLLISION', 'INVALID_ROBOT_STATE',
              'INVALID_LINK_NAME', 'FRAME_TRANSFORM_FAILURE', 'COLLISION_CHECKING_UNAVAILABLE',
              'NO_IK_SOLUTION', 'INVALID_REQUEST', 'UNKNOWN_METHOD', 'NO_ROBOT_MODEL')
ERROR_CODES = {getattr(Response, name): name for name in CODE_NAMES}
# Outcomes of a request without any invalid field.
VALID_OUTCOMES = (Response.SUCCESS, Response.NO_IK_SOLUTION, Response.TIMED_OUT)
POSITION_TOLERANCE = 1e-5     # [m] the judge's bound (the node's default is 1e-6)
ORIENTATION_TOLERANCE = 1e-5  # [rad]
LIMIT_TOLERANCE = 1e-9        # [rad] or [m]


def quaternion_matrix(x, y, z, w):
    """
    Return the (3, 3) rotation of a quaternion, scaled first so no square overflows.

    None for a non-finite or zero quaternion (it has no rotation).
    """
    quaternion = np.array([x, y, z, w], dtype=np.float64)
    if not np.all(np.isfinite(quaternion)):
        return None
    scale = np.max(np.abs(quaternion))
    if scale == 0.0:
        return None
    quaternion = quaternion / scale
    x, y, z, w = quaternion / np.sqrt(quaternion @ quaternion)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def pose_matrix_of(pose):
    """Return the (4, 4) matrix of a geometry_msgs/Pose, or None if it has none."""
    o = pose.orientation
    rotation = quaternion_matrix(o.x, o.y, o.z, o.w)
    position = np.array([pose.position.x, pose.position.y, pose.position.z])
    if rotation is None or not np.all(np.isfinite(position)):
        return None
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = rotation, position
    return matrix


def matrix_quaternion(rotation):
    """Return (x, y, z, w) of a (3, 3) rotation (Shepperd's method)."""
    trace = np.trace(rotation)
    index = int(np.argmax([rotation[0, 0], rotation[1, 1], rotation[2, 2], trace]))
    if index == 3:
        s = 2.0 * math.sqrt(1.0 + trace)
        return ((rotation[2, 1] - rotation[1, 2]) / s, (rotation[0, 2] - rotation[2, 0]) / s,
                (rotation[1, 0] - rotation[0, 1]) / s, s / 4.0)
    i, j, k = index, (index + 1) % 3, (index + 2) % 3
    s = 2.0 * math.sqrt(1.0 + rotation[i, i] - rotation[j, j] - rotation[k, k])
    q = [0.0, 0.0, 0.0]
    q[i] = s / 4.0
    q[j] = (rotation[j, i] + rotation[i, j]) / s
    q[k] = (rotation[k, i] + rotation[i, k]) / s
    return q[0], q[1], q[2], (rotation[k, j] - rotation[j, k]) / s


def _place(q, joint, value):
    """Write one joint's value [rad | m] into Pinocchio's q: a scalar, or (cos, sin)."""
    if joint.nq == 1:
        q[joint.idx_q] = value
    else:  # a continuous joint: nq 2, nv 1
        q[joint.idx_q:joint.idx_q + 2] = math.cos(value), math.sin(value)


def _is_scalar(joint):
    """Return whether a Pinocchio joint has one value [rad | m] (nv 1, nq 1 or 2)."""
    return joint.nv == 1 and joint.nq in (1, 2)


def held_configuration(full, urdf_xml):
    """
    Return q (nq,) of the whole model `full` with every joint at the node's locked value.

    0 clamped to the joint's limits; a mimic joint (URDF <mimic>) at multiplier * leader
    + offset of its leader's held value, clamped; multi-DOF joints at their neutral.
    """
    mimics = {}
    for element in ElementTree.fromstring(urdf_xml).iter('joint'):
        mimic = element.find('mimic')
        if mimic is not None:
            mimics[element.get('name')] = (mimic.get('joint'),
                                           float(mimic.get('multiplier', 1.0)),
                                           float(mimic.get('offset', 0.0)))
    q = pin.neutral(full)
    held = {}

    def value_of(name):
        if name in held:
            return held[name]
        joint = full.joints[full.getJointId(name)]
        if name in mimics:
            leader, multiplier, offset = mimics[name]
            value = multiplier * value_of(leader) + offset
        else:
            value = 0.0
        if joint.nq == 1:
            value = min(max(value, full.lowerPositionLimit[joint.idx_q]),
                        full.upperPositionLimit[joint.idx_q])
        held[name] = value
        return value

    for j in range(1, full.njoints):
        if _is_scalar(full.joints[j]):
            _place(q, full.joints[j], value_of(full.names[j]))
    return q


class RobotCheck:
    """Judge answers for one robot: FK of the returned joints vs the target, limits, names."""

    def __init__(self, urdf_xml, base_frame=None, tip_frame=None, orientation_weight=0.0):
        """
        Build the judge of a URDF; base_frame, tip_frame: None for the node's defaults.

        orientation_weight is the node's parameter value.
        """
        self.urdf_xml = urdf_xml
        self.model = RobotModel.from_urdf_string(urdf_xml, base_frame, tip_frame and
                                                 (tip_frame,))
        self.base_frame = self.model.base_frame
        self.tip_frame = self.model.tip_frames[0]
        self.orientation_weight = orientation_weight
        self.full = pin.buildModelFromXML(urdf_xml)
        self.frame_names = tuple(f.name for f in self.full.frames if f.type == pin.BODY)
        self._held = held_configuration(self.full, urdf_xml)
        self._joints = {self.full.names[j]: self.full.joints[j]
                        for j in range(1, self.full.njoints)}
        self.joint_names = self.chain((self.tip_frame,))
        self._models = {self.model.tip_frames: self.model}
        self._datas = {}
        self._lock = threading.Lock()

    @classmethod
    def from_file(cls, path, base_frame=None, tip_frame=None, orientation_weight=0.0):
        """Build from a URDF file."""
        with open(path, encoding='utf-8') as stream:
            return cls(stream.read(), base_frame, tip_frame, orientation_weight)

    def _frame_id(self, frame):
        """Return Pinocchio's id of link `frame` in the whole model."""
        return self.full.getFrameId(frame, pin.BODY)

    def chain(self, tips):
        """
        Return the names of the joints between the base and the links `tips`, tree order.

        The joints that support a tip and not the base, for all tips together (the joint
        vector of a request with those tips); None if a tip is unknown or not below the base.
        """
        base_joint = self.full.frames[self._frame_id(self.base_frame)].parentJoint
        above_base = set(self.full.supports[base_joint])
        ids = set()
        for tip in tips:
            if tip not in self.frame_names:
                return None
            supports = list(self.full.supports[self.full.frames[self._frame_id(tip)].parentJoint])
            if base_joint not in supports:
                return None
            ids.update(j for j in supports if j not in above_base)
        return tuple(self.full.names[j] for j in sorted(ids))

    def limits(self, names):
        """Return (lower, upper) (m,) of joints `names` [rad | m]; +-inf for continuous ones."""
        lower, upper = np.full(len(names), -np.inf), np.full(len(names), np.inf)
        for i, name in enumerate(names):
            joint = self._joints[name]
            if joint.nq == 1:
                lower[i] = self.full.lowerPositionLimit[joint.idx_q]
                upper[i] = self.full.upperPositionLimit[joint.idx_q]
        return lower, upper

    def within_limits(self, names, theta):
        """Return whether theta (m,) of joints `names` is within their limits (+- 1e-9)."""
        lower, upper = self.limits(names)
        return bool(np.all(theta >= lower - LIMIT_TOLERANCE)
                    and np.all(theta <= upper + LIMIT_TOLERANCE))

    def pose(self, names, theta, frame):
        """
        Return frame_in_base (4, 4) with joints `names` at theta (m,), the others held.

        Pinocchio's whole model of the URDF, one Data per thread.
        """
        q = self._held.copy()
        for name, value in zip(names, theta):
            _place(q, self._joints[name], float(value))
        key = threading.get_ident()
        with self._lock:
            if key not in self._datas:
                self._datas[key] = self.full.createData()
            data = self._datas[key]
        pin.forwardKinematics(self.full, data, q)
        base_in_world = pin.updateFramePlacement(self.full, data,
                                                 self._frame_id(self.base_frame)).copy()
        frame_in_world = pin.updateFramePlacement(self.full, data, self._frame_id(frame))
        return (base_in_world.actInv(frame_in_world)).homogeneous

    def fk(self, theta, frame):
        """Return frame_in_base (4, 4) at theta (m,) of the default tip's joints."""
        return self.pose(self.joint_names, np.asarray(theta, dtype=float), frame)

    def model_for(self, tips):
        """Return the node's RobotModel of a tuple of tip frames (built once; for making cases)."""
        with self._lock:
            if tips not in self._models:
                self._models[tips] = RobotModel.from_urdf_string(self.urdf_xml,
                                                                 self.base_frame, tips)
            return self._models[tips]

    def random_theta(self, rng):
        """Return a random configuration (m,) of the default tip's joints, within the limits."""
        return self.model.random_configuration(rng)

    def reaches(self, names, positions, targets, seed=None, weight=None):
        """
        Return '' if joints (names, positions) put every tip on its target, else why not.

        targets: [(tip, PoseStamped)]; seed: {joint: position} at which a target given
        in a moving link's frame is read (the node's semantics, on the tips' chain), or None;
        weight: the effective orientation weight (None = the node's parameter).
        """
        tips = tuple(tip for tip, _ in targets)
        chain = self.chain(tips)
        if chain is None:
            return f'success claimed for tips {list(tips)}, which make no chain from ' \
                f'{self.base_frame}'
        if tuple(names) != chain:
            return f'joint names {list(names)} are not {list(chain)}'
        theta = np.array(positions, dtype=float)
        if theta.shape != (len(chain),) or not np.all(np.isfinite(theta)):
            return f'joint positions {list(positions)} are not {len(chain)} finite numbers'
        if not self.within_limits(chain, theta):
            return f'joint positions {theta.tolist()} break the limits'
        weight = self.orientation_weight if weight is None else weight
        for tip, pose_stamped in targets:
            target = pose_matrix_of(pose_stamped.pose)
            if target is None:
                return f'success claimed for a target without a pose: {pose_stamped.pose}'
            frame = pose_stamped.header.frame_id
            if frame not in ('', self.base_frame):
                if seed is None:
                    return f"success for a target in '{frame}' without a known seed"
                if frame not in self.frame_names:
                    return f"success for a target in unknown frame '{frame}'"
                at_seed = [seed[n] for n in chain]
                target = self.pose(chain, at_seed, frame) @ target
            error = pose_error(self.pose(chain, theta, tip), target)
            if not np.linalg.norm(error[:3]) <= POSITION_TOLERANCE:
                return f'{tip} misses its target by {np.linalg.norm(error[:3]):.3g} m'
            if weight > 0 and not np.linalg.norm(error[3:]) <= ORIENTATION_TOLERANCE:
                return f'{tip} misses its orientation by {np.linalg.norm(error[3:]):.3g} rad'
        return ''


def judge(check, case, response):
    """
    Return the list of problems with `response` to `case` (empty when it is right).

    Every answer has a known code and a message; success agrees with its code; a request
    with invalid fields never succeeds, and with a single invalid field gets that field's
    code; a valid request gets success or a no-solution code; a success is checked by FK.
    """
    problems = []
    if response.error_code not in ERROR_CODES:
        problems.append(f'unknown error code {response.error_code}')
    if not response.message:
        problems.append('empty message')
    if response.success != (response.error_code == Response.SUCCESS):
        problems.append(f'success={response.success} with code {response.error_code}')
    codes = set(case.invalid.values())
    if case.invalid and response.success:
        problems.append(f'success for an invalid request ({sorted(case.invalid)})')
    if len(case.invalid) == 1 and not case.ambiguous and response.error_code not in codes:
        problems.append(f'code {ERROR_CODES.get(response.error_code)} for invalid '
                        f'{sorted(case.invalid)}; expected {ERROR_CODES[codes.pop()]}: '
                        f'{response.message}')
    if not case.invalid and not case.ambiguous and response.error_code not in VALID_OUTCOMES:
        problems.append(f'code {ERROR_CODES.get(response.error_code)} for a valid request: '
                        f'{response.message}')
    if response.success:
        why = check.reaches(response.joint_names, response.positions,
                            case.targets(check), case.seed, case.weight)
        if why:
            problems.append(f'false success: {why}')
    return problems


def match_joint_states(checks, sent, received, window=5.0):
    """
    Match every received joint state to a sent target its FK reaches (position).

    checks: RobotCheck of every robot the node may be serving, told apart by joint names.
    Returns (latencies [s] in arrival order, unmatched count, robots seen {name: count},
    problems): a joint state that matches no target sent before it within `window` [s], or
    breaks its robot's limits, is unmatched and a false success.
    """
    by_joints = {tuple(check.joint_names): check for check in checks}
    times = np.array([t for t, _ in sent])
    targets = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                        for _, m in sent]) if sent else np.zeros((0, 3))
    latencies, unmatched, seen, problems = [], 0, {}, []
    for arrival, names, joints in received:
        check = by_joints.get(tuple(names))
        if check is None:
            unmatched += 1
            problems.append(f'joint state for unknown joints {names}')
            continue
        seen[names[0]] = seen.get(names[0], 0) + 1
        theta = np.array(joints)
        if not check.within_limits(check.joint_names, theta):
            unmatched += 1
            problems.append(f'joint state {joints} breaks the limits')
            continue
        reached = check.fk(theta, check.tip_frame)[:3, 3]
        low, high = np.searchsorted(times, [arrival - window, arrival])
        distance = np.linalg.norm(targets[low:high] - reached, axis=1)
        hits = np.flatnonzero(distance <= POSITION_TOLERANCE)
        if hits.size:
            latencies.append(arrival - times[low + hits[-1]])
        else:
            unmatched += 1
            problems.append(f'joint state {names}={joints} reaches {reached.tolist()}, '
                            'no target sent')
    return np.array(latencies), unmatched, seen, problems
