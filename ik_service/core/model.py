"""
The robot model: a URDF reduced to the joints that move the chosen tip frames.

A `RobotModel` owns the reduced Pinocchio model and the mapping between the public
joint vector ``theta`` (one value per active joint, as sensor_msgs/JointState has it:
an angle [rad] for revolute and continuous joints, a displacement [m] for prismatic
ones) and Pinocchio's configuration ``q`` (a continuous joint is (cos, sin) there:
nq = 2, nv = 1).

Active joints are the union of the chains from the base frame to every tip frame.
Every other joint (joints above the base, side branches such as Panda's fingers or a
humanoid's other limbs) is locked at a value: 0 clamped to its limits unless
`locked_values` says otherwise. Multi-DOF joints (floating, planar) off the chains are locked
at their neutral placement.

Mimic joints: a mimic joint on a base->tip chain is rejected with a `URDFError`, since the
solver treats every active joint as independent; mimic joints off the chains are locked
at multiplier * leader + offset from their leader's locked value.

The URDF is read and checked once, by the project's one reader (`ik_service.core.urdf`:
one parent per link, one root, no cycle, finite origins, non-zero axes, ordered limits),
before Pinocchio builds it; every failure is a `URDFError`.
"""

import copy
import xml.etree.ElementTree as ElementTree

from ik_service.core.errors import (
    InvalidInputError,
    NoMovableJointError,
    UnknownFrameError,
    UnknownJointError,
    URDFError,
)
from ik_service.core.urdf import MAX_FILE_BYTES, parse_urdf, read_urdf_file
import numpy as np
import pinocchio as pin

_JOINT_TYPES = {
    'JointModelRX': 'revolute',
    'JointModelRY': 'revolute',
    'JointModelRZ': 'revolute',
    'JointModelRevoluteUnaligned': 'revolute',
    'JointModelRUBX': 'continuous',
    'JointModelRUBY': 'continuous',
    'JointModelRUBZ': 'continuous',
    'JointModelRevoluteUnboundedUnaligned': 'continuous',
    'JointModelPX': 'prismatic',
    'JointModelPY': 'prismatic',
    'JointModelPZ': 'prismatic',
    'JointModelPrismaticUnaligned': 'prismatic',
}

# A movable joint whose name holds one of these words belongs to a gripper.
_GRIPPER_WORDS = ('finger', 'gripper')

# A continuous joint's seed farther than this from 0 [rad] is reduced modulo 2 pi: unwrapping
# an answer toward it would cost the precision verification needs (ulp(1e6) ~ 1e-10 rad).
CONTINUOUS_SEED_LIMIT = 1e6


def _for_pinocchio(tree, urdf_xml):
    """
    Return URDF text Pinocchio can reduce: fixed joints named like a link are renamed.

    Pinocchio gives both a frame; a frame name shared by a joint and a link breaks
    buildReducedModel (Unitree's Z1 has one). Fixed joints never reach the joint vector,
    so renaming them changes nothing a caller sees. `tree` is the URDFModel of `urdf_xml`.
    """
    clashes = [joint.name for joint in tree.joints.values()
               if joint.kind == 'fixed' and joint.name in tree.child_joints]
    if not clashes:
        return urdf_xml
    document = copy.deepcopy(tree.document)  # the tree is shared: rename in a copy
    for element in document.findall('joint'):
        if element.get('name') in clashes:
            element.set('name', element.get('name') + '__fixed_joint')
    return ElementTree.tostring(document, encoding='unicode')


def build_full_model(urdf_xml, tree):
    """Return Pinocchio's model of the whole URDF `urdf_xml` (URDFModel `tree`) or URDFError."""
    try:
        return pin.buildModelFromXML(_for_pinocchio(tree, urdf_xml))
    except (RuntimeError, ValueError) as exc:
        raise URDFError(f'Pinocchio cannot build the URDF: {exc}') from None


class RobotModel:
    """A URDF reduced to the active joints between a base frame and one or more tip frames."""

    def __init__(self, urdf_xml, base_frame=None, tip_frames=None, locked_values=None,
                 tree=None, full=None):
        """
        Build the model from URDF text; see `from_urdf_string`.

        tree, full: the URDFModel of `urdf_xml` (`parse_urdf`) and Pinocchio's model of the
            whole URDF (`build_full_model`) if the caller has them already (models of one
            robot for other tips share them, and Pinocchio never changes `full`), else None.
        """
        tree = parse_urdf(urdf_xml) if tree is None else tree
        self.tip_candidates = ()
        root_link = tree.root
        full = build_full_model(urdf_xml, tree) if full is None else full
        mimic = {joint.name: (joint.mimic.joint, joint.mimic.multiplier, joint.mimic.offset)
                 for joint in tree.joints.values() if joint.mimic is not None}
        self.urdf_xml = urdf_xml
        self.urdf_tree = tree
        self.frame_names = tuple(f.name for f in full.frames if f.type == pin.BODY)
        self.base_frame = base_frame or root_link
        base_joint = full.frames[self._body_id(full, self.base_frame)].parentJoint
        if tip_frames is None or len(tip_frames) == 0:
            self.tip_candidates = self._longest_chain_ends(full, base_joint, mimic)
            tip_frames = self.tip_candidates[:1]
        elif isinstance(tip_frames, str):
            tip_frames = (tip_frames,)
        self.tip_frames = tuple(tip_frames)
        if len(set(self.tip_frames)) != len(self.tip_frames):
            raise InvalidInputError(f'tip frames repeat: {list(self.tip_frames)}')

        above_base = set(full.supports[base_joint])
        chains = []
        for tip in self.tip_frames:
            supports = list(full.supports[full.frames[self._body_id(full, tip)].parentJoint])
            if base_joint not in supports:
                raise NoMovableJointError(
                    f"tip frame '{tip}' is not below base frame '{self.base_frame}'")
            chain = [j for j in supports if j not in above_base]
            if not chain:
                raise NoMovableJointError(
                    f"no movable joint between base frame '{self.base_frame}' "
                    f"and tip frame '{tip}'")
            chains.append(chain)
        active = sorted(set().union(*chains))

        types = []
        for j in active:
            name = full.names[j]
            if name in mimic:
                raise URDFError(
                    f"mimic joint '{name}' lies between base frame '{self.base_frame}' and a "
                    'tip frame; mimic joints are not supported on the solved chain '
                    '(choose a tip above it)')
            shortname = full.joints[j].shortname()
            if shortname not in _JOINT_TYPES:
                raise URDFError(
                    f"joint '{name}' ({shortname}) lies on the solved chain; only revolute, "
                    'continuous and prismatic joints are supported there')
            types.append(_JOINT_TYPES[shortname])

        q_locked, self.locked_joints = self._locked_configuration(
            full, set(active), locked_values or {}, mimic)
        locked_ids = [j for j in range(1, full.njoints) if j not in set(active)]
        self.pinocchio_model = pin.buildReducedModel(full, locked_ids, q_locked)
        self._reduction = (full, locked_ids, q_locked)
        self.joint_names = tuple(full.names[j] for j in active)
        self.joint_types = tuple(types)
        self.m = len(active)
        self.nq = self.pinocchio_model.nq
        self.nv = self.pinocchio_model.nv
        self.tip_supports = tuple(
            np.array([j in set(chain) for j in active]) for chain in chains)
        self._index_maps(full, active)

    @classmethod
    def from_urdf_string(cls, urdf_xml, base_frame=None, tip_frames=None, locked_values=None):
        """
        Build a model from URDF XML text (the robot_description case).

        base_frame: a link name; None = the URDF's root link.
        tip_frames: a link name or a sequence of them; None = the link at the end of the
            longest chain below the base (most movable joints, then most links).
        locked_values: {joint name: value} for locked joints [rad] or [m]; others lock at 0
            clamped to their limits.
        """
        return cls(urdf_xml, base_frame, tip_frames, locked_values)

    @classmethod
    def from_urdf_file(cls, path, base_frame=None, tip_frames=None, locked_values=None,
                       max_bytes=MAX_FILE_BYTES):
        """Build a model from a URDF file (see `read_urdf_file`); else as `from_urdf_string`."""
        return cls(read_urdf_file(path, max_bytes), base_frame, tip_frames, locked_values)

    def _body_id(self, full, frame):
        """Return the Pinocchio frame id of link `frame`, or raise UnknownFrameError."""
        if frame not in self.frame_names:
            raise UnknownFrameError(frame, self.frame_names)
        return full.getFrameId(frame, pin.BODY)

    def _longest_chain_ends(self, full, base_joint, mimic):
        """
        Return the candidates for the default tip, best first: the chain ends below the base.

        The best is the link with the most movable joints, then the most links. Gripper
        chains are skipped (unless nothing else is left): those with a mimic joint, the
        leader of one, or a movable joint named like a finger or a gripper, and links
        named like a finger, so Panda's default is panda_hand_tcp, not a finger. The
        others are the deepest link of each other chain with as many movable joints
        (several: the choice is ambiguous). mimic: {mimic joint: (leader, multiplier, offset)}.
        """
        above_base = len(full.supports[base_joint])
        gripper_names = set(mimic) | {leader for leader, _, _ in mimic.values()}
        gripper = {j for j in range(1, full.njoints) if full.names[j] in gripper_names
                   or any(word in full.names[j].lower() for word in _GRIPPER_WORDS)}

        def depth(frame_id):
            count = 0
            while frame_id != 0:
                frame_id = full.frames[frame_id].parentFrame
                count += 1
            return count

        ends = {False: {}, True: {}}  # gripper chain? -> {last joint: (key, link)}
        for frame_id, frame in enumerate(full.frames):
            if frame.type != pin.BODY or base_joint not in full.supports[frame.parentJoint]:
                continue
            chain = list(full.supports[frame.parentJoint])[above_base:]
            if not chain:
                continue
            key = (len(chain), depth(frame_id))
            in_gripper = bool(gripper.intersection(chain)) or 'finger' in frame.name.lower()
            by_joint = ends[in_gripper]
            if frame.parentJoint not in by_joint or key > by_joint[frame.parentJoint][0]:
                by_joint[frame.parentJoint] = (key, frame.name)
        chains = ends[False] or ends[True]
        if not chains:
            raise NoMovableJointError(
                f"no movable joint between base frame '{self.base_frame}' and any link "
                'below it')
        ranked = sorted(chains.values(), key=lambda end: end[0], reverse=True)
        return tuple(link for key, link in ranked if key[0] == ranked[0][0][0])

    @staticmethod
    def _locked_configuration(full, active, locked_values, mimics):
        """
        Return Pinocchio's q for the full model and {locked joint: value}.

        A locked mimic joint takes multiplier * leader + offset from its leader's locked
        (or given) value, unless `locked_values` names it; multi-DOF joints lock at neutral.
        """
        names = list(full.names)
        for name in locked_values:
            if name not in names[1:]:
                raise UnknownJointError(name, names[1:])
        q = pin.neutral(full)
        locked = {}
        followers = [j for j in range(1, full.njoints)
                     if names[j] in mimics and names[j] not in locked_values]
        leaders_first = [j for j in range(1, full.njoints) if j not in followers] + followers
        for j in leaders_first:
            if j in active:
                continue
            joint, name = full.joints[j], names[j]
            kind = _JOINT_TYPES.get(joint.shortname())
            if kind is None:
                locked[name] = 0.0
                continue
            if j in followers:
                leader, multiplier, offset = mimics[name]
                value = (multiplier * float(locked.get(leader, locked_values.get(leader, 0.0)))
                         + offset)
            else:
                value = float(locked_values.get(name, 0.0))
            if not np.isfinite(value):
                raise InvalidInputError(f"locked value of joint '{name}' is not finite")
            if kind == 'continuous':
                q[joint.idx_q:joint.idx_q + 2] = np.cos(value), np.sin(value)
            else:
                value = float(np.clip(value, full.lowerPositionLimit[joint.idx_q],
                                      full.upperPositionLimit[joint.idx_q]))
                q[joint.idx_q] = value
            locked[name] = value
        return q, locked

    def _index_maps(self, full, active):
        """Precompute the index arrays between theta and Pinocchio's q, and the limits."""
        reduced = self.pinocchio_model
        lower, upper = np.empty(self.m), np.empty(self.m)
        scalar_theta, scalar_q, cont_theta, cont_q = [], [], [], []
        for i, name in enumerate(self.joint_names):
            joint = reduced.joints[reduced.getJointId(name)]
            if self.joint_types[i] == 'continuous':
                cont_theta.append(i)
                cont_q.append(joint.idx_q)
                lower[i], upper[i] = -np.inf, np.inf
            else:
                scalar_theta.append(i)
                scalar_q.append(joint.idx_q)
                lower[i] = reduced.lowerPositionLimit[joint.idx_q]
                upper[i] = reduced.upperPositionLimit[joint.idx_q]
        self.lower, self.upper = lower, upper
        self.lower.flags.writeable = False
        self.upper.flags.writeable = False
        self._scalar_theta = np.array(scalar_theta, dtype=int)
        self._scalar_q = np.array(scalar_q, dtype=int)
        self._cont_theta = np.array(cont_theta, dtype=int)
        self._cont_q = np.array(cont_q, dtype=int)
        self._bounded = np.isfinite(lower) & np.isfinite(upper)

    def reduce_geometry(self, geometry_model):
        """
        Return a pinocchio.GeometryModel of the whole URDF, reduced as this model is.

        geometry_model: on Pinocchio's model of the whole URDF; the result's geometries
        hang on the joints of `pinocchio_model` (locked joints at their locked values),
        its collision pairs those of geometry_model.
        """
        full, locked_ids, q_locked = self._reduction
        _, (reduced,) = pin.buildReducedModel(full, [geometry_model], locked_ids, q_locked)
        return reduced

    def bounded(self, lower, upper):
        """
        Return a copy of this model whose limits are lower and upper (m,) [rad | m].

        The kinematics are this model's (shared); the caller narrows the limits within this
        model's (a joint held at a value has lower = upper). InvalidInputError if a bound
        is not finite where the limit is, or lower > upper.
        """
        lower = np.array(lower, dtype=np.float64).reshape(self.m)
        upper = np.array(upper, dtype=np.float64).reshape(self.m)
        if np.isnan(lower).any() or np.isnan(upper).any() or np.any(lower > upper):
            raise InvalidInputError('joint bounds must be numbers with lower <= upper')
        model = copy.copy(self)
        model.lower, model.upper = lower, upper
        model.lower.flags.writeable = model.upper.flags.writeable = False
        model._bounded = np.isfinite(lower) & np.isfinite(upper)
        return model

    def check_joint_vector(self, theta):
        """Return theta as a fresh (m,) float64 array; raise InvalidInputError if malformed."""
        try:
            array = np.array(theta, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidInputError('the joint vector is not a sequence of numbers') from None
        if array.shape != (self.m,):
            raise InvalidInputError(
                f'the joint vector has {array.size} values; the model has {self.m} joints: '
                f'{list(self.joint_names)}')
        if not np.all(np.isfinite(array)):
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(array))]
            raise InvalidInputError(f'the joint vector is not finite at joints {bad}')
        return array

    def to_pinocchio_q(self, theta):
        """Map theta (m,) [rad | m] to Pinocchio's q (nq,); theta is not validated here."""
        q = np.empty(self.nq)
        q[self._scalar_q] = theta[self._scalar_theta]
        angles = theta[self._cont_theta]
        q[self._cont_q] = np.cos(angles)
        q[self._cont_q + 1] = np.sin(angles)
        return q

    def from_pinocchio_q(self, q):
        """Map Pinocchio's q (nq,) to theta (m,); continuous angles in (-pi, pi]."""
        q = np.asarray(q, dtype=np.float64)
        theta = np.empty(self.m)
        theta[self._scalar_theta] = q[self._scalar_q]
        theta[self._cont_theta] = np.arctan2(q[self._cont_q + 1], q[self._cont_q])
        return theta

    def reduce_turns(self, theta):
        """
        Return theta (m,) with far continuous joints reduced modulo 2 pi into [-pi, pi].

        Only continuous joints beyond +-CONTINUOUS_SEED_LIMIT [rad] change: a seed of 1e12 rad
        would otherwise pull the answer's unwrapping so far that its FK loses precision, while
        a multi-turn seed of a few turns keeps its turns. theta is not validated here.
        """
        if self._cont_theta.size == 0:
            return theta
        angles = theta[self._cont_theta]
        far = np.abs(angles) > CONTINUOUS_SEED_LIMIT
        if not far.any():
            return theta
        theta = np.array(theta, dtype=np.float64)
        theta[self._cont_theta[far]] = np.remainder(angles[far] + np.pi, 2 * np.pi) - np.pi
        return theta

    def mid_configuration(self):
        """Return the midpoint of the limits (m,); 0 for unbounded joints."""
        mid = np.zeros(self.m)
        mid[self._bounded] = 0.5 * (self.lower[self._bounded] + self.upper[self._bounded])
        return mid

    def random_configuration(self, rng):
        """
        Return a configuration (m,) uniform within the limits; unbounded joints in [-pi, pi].

        rng: a numpy.random.Generator.
        """
        low = np.where(self._bounded, self.lower, -np.pi)
        high = np.where(self._bounded, self.upper, np.pi)
        return rng.uniform(low, high)

    def clamp(self, theta):
        """Return theta (m,) clipped to the limits; unbounded joints are left as they are."""
        return np.clip(theta, self.lower, self.upper)

    def within_limits(self, theta, tolerance=0.0):
        """Return whether every joint of theta (m,) is within its limits (+- tolerance)."""
        theta = np.asarray(theta)
        return bool(np.all(theta >= self.lower - tolerance)
                    and np.all(theta <= self.upper + tolerance))

    def joint_index(self, name):
        """Return the position of joint `name` in theta, or raise UnknownJointError."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise UnknownJointError(name, self.joint_names) from None
