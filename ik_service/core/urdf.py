"""
The URDF reader: every URDF the project loads is read and checked here, and only here.

`read_urdf_file` reads a file (regular files only, size-limited, UTF-8, never blocking on a
FIFO or a device); `parse_urdf` reads the text on the standard library's XML. It keeps what
forward kinematics needs (links, joints with their type, parent and child, origin, axis, limits
and mimic) and checks the tree before Pinocchio sees it: one parent per link, one root, no
cycle, every joint naming known links, finite origins, unit-normalisable axes, ordered limits.
Everything else of the URDF (inertia, geometry, transmissions, gazebo tags) is ignored. Every
failure is a `URDFError` whose message says what is wrong and where.

Conventions, as the URDF specification states them:

* a joint's origin is the pose of the joint frame (and of its child link at zero motion) in the
  parent link frame: translation ``xyz`` [m], then rotation ``rpy`` [rad], fixed-axis
  roll-pitch-yaw, ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``;
* the axis is given in the joint frame; it defaults to ``1 0 0`` and is normalised here;
* a revolute or continuous joint rotates the child about the axis by ``theta`` [rad], a prismatic
  joint translates it along the axis by ``theta`` [m].
"""

from dataclasses import dataclass, field
import math
import os
import stat
import xml.etree.ElementTree as ET

from ik_service.core.errors import (
    InvalidInputError,
    UnknownFrameError,
    UnknownJointError,
    URDFError,
)
import numpy as np

#: Every joint type of the URDF specification.
JOINT_TYPES = ('revolute', 'continuous', 'prismatic', 'fixed', 'floating', 'planar')
#: The joint types moved by one scalar coordinate.
SCALAR_JOINT_TYPES = ('revolute', 'continuous', 'prismatic')
#: The joint types whose ``axis`` element means something.
_AXIS_JOINT_TYPES = ('revolute', 'continuous', 'prismatic', 'planar')
#: The joint types that must carry a ``limit`` element.
_LIMITED_JOINT_TYPES = ('revolute', 'prismatic')
#: The default size limit of a URDF file [bytes]: far above any real URDF (PR2's is 0.4 MiB).
MAX_FILE_BYTES = 8 * 1024 * 1024


@dataclass(frozen=True)
class JointLimits:
    """
    The ``limit`` element of a joint.

    ``lower`` and ``upper`` are positions ([rad] for revolute, [m] for prismatic joints),
    ``effort`` [N m or N] and ``velocity`` [rad/s or m/s] are the actuator's bounds.
    """

    lower: float
    upper: float
    effort: float
    velocity: float


@dataclass(frozen=True)
class Mimic:
    """The ``mimic`` element: ``position = multiplier * position(joint) + offset``."""

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, eq=False)
class Joint:
    """
    One URDF joint.

    ``origin_xyz`` (3,) [m] and ``origin_rpy`` (3,) [rad] place the joint frame in the parent
    link frame; ``axis`` (3,) is a unit vector in the joint frame; ``limits`` is None when the
    URDF gives none (allowed for continuous, fixed, floating and planar joints).
    """

    name: str
    kind: str
    parent: str
    child: str
    origin_xyz: np.ndarray
    origin_rpy: np.ndarray
    axis: np.ndarray
    limits: 'JointLimits | None' = None
    mimic: 'Mimic | None' = None

    @property
    def origin(self):
        """Return the (4, 4) homogeneous pose of the joint frame in the parent link frame."""
        return transform(rpy_to_matrix(self.origin_rpy), self.origin_xyz)

    def motion(self, value):
        """
        Return the (4, 4) motion of the child frame for a joint position `value`.

        `value` is [rad] for revolute and continuous joints, [m] for prismatic ones; fixed,
        floating and planar joints return the identity (their neutral configuration).
        """
        if self.kind in ('revolute', 'continuous'):
            return transform(axis_angle_to_matrix(self.axis, value), np.zeros(3))
        if self.kind == 'prismatic':
            return transform(np.eye(3), self.axis * value)
        return np.eye(4)


@dataclass(frozen=True, eq=False)
class URDFModel:
    """
    The kinematic tree of a URDF.

    ``links`` and ``joints`` keep the document order; ``parent_joint`` maps a link to the joint
    whose child it is (the root has none); ``child_joints`` maps a link to the joints whose parent
    it is, in document order. ``document`` is the parsed ``robot`` element, for a caller that
    must hand the XML on (RobotModel renames clashing names for Pinocchio with it).
    """

    name: str
    links: tuple
    joints: dict
    root: str
    parent_joint: dict
    child_joints: dict
    document: ET.Element = field(default=None, repr=False)

    def joint(self, name):
        """Return the joint called `name`; raise UnknownFrameError listing the joints if none."""
        try:
            return self.joints[name]
        except KeyError:
            raise UnknownJointError(name, self.joints) from None

    def check_link(self, link):
        """Return `link` if it is a link of the tree, else raise UnknownFrameError listing them."""
        if link not in self.child_joints:
            raise UnknownFrameError(link, self.links)
        return link

    def parent_link(self, link):
        """Return the parent link of `link`, or None for the root."""
        joint = self.parent_joint.get(self.check_link(link))
        return None if joint is None else joint.parent

    def ancestors(self, link):
        """Return the links above `link`, nearest first, ending with the root (excludes `link`)."""
        result = []
        parent = self.parent_link(link)
        while parent is not None:
            result.append(parent)
            parent = self.parent_link(parent)
        return tuple(result)

    def is_ancestor(self, ancestor, link):
        """Return True if `ancestor` is `link` itself or lies on the path from the root to it."""
        self.check_link(ancestor)
        return ancestor == link or ancestor in self.ancestors(link)

    def chain(self, link, ancestor=None):
        """
        Return the joints from `ancestor` (default: the root) down to `link`, top-down.

        The result is empty when `link` is `ancestor`. Raise UnknownFrameError for an unknown
        link and InvalidInputError when `ancestor` is not above `link`.
        """
        ancestor = self.root if ancestor is None else self.check_link(ancestor)
        joints = []
        current = self.check_link(link)
        while current != ancestor:
            joint = self.parent_joint.get(current)
            if joint is None:
                raise InvalidInputError(
                    f"link '{ancestor}' is not an ancestor of link '{link}'; its ancestors are: "
                    + ', '.join((link,) + self.ancestors(link)))
            joints.append(joint)
            current = joint.parent
        return tuple(reversed(joints))

    def leaves(self):
        """Return the links without child joints, in document order."""
        return tuple(link for link in self.links if not self.child_joints[link])


def rpy_to_matrix(rpy):
    """
    Return the (3, 3) rotation of fixed-axis roll-pitch-yaw `rpy` (3,) [rad].

    ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``, the URDF convention.
    """
    roll, pitch, yaw = (float(angle) for angle in rpy)
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def axis_angle_to_matrix(axis, angle):
    """Return the (3, 3) rotation by `angle` [rad] about the unit `axis` (3,), by Rodrigues."""
    axis = np.asarray(axis, dtype=float)
    cos, sin = math.cos(angle), math.sin(angle)
    skew = np.array([
        [0.0, -axis[2], axis[1]],
        [axis[2], 0.0, -axis[0]],
        [-axis[1], axis[0], 0.0],
    ])
    return cos * np.eye(3) + sin * skew + (1.0 - cos) * np.outer(axis, axis)


def transform(rotation, translation):
    """Return the (4, 4) homogeneous transform of `rotation` (3, 3) and `translation` (3,) [m]."""
    result = np.eye(4)
    result[:3, :3] = rotation
    result[:3, 3] = translation
    return result


def read_urdf_file(path, max_bytes=MAX_FILE_BYTES):
    """
    Return the text of the URDF file at `path`; raise URDFError if it cannot be used.

    Only a regular file of at most `max_bytes` bytes, UTF-8 encoded, is read. The file is
    opened non-blocking and checked on its descriptor, so a FIFO or a device (``/dev/zero``)
    is refused at once instead of blocking the caller or growing it without bound.
    """
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    except (OSError, ValueError, TypeError) as error:
        reason = getattr(error, 'strerror', None) or str(error)
        raise URDFError(f"cannot read URDF file '{path}': {reason}") from None
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode):
            raise URDFError(f"cannot read URDF file '{path}': not a regular file "
                            f'({_file_kind(status.st_mode)})')
        if status.st_size > max_bytes:
            raise URDFError(f"cannot read URDF file '{path}': {status.st_size} bytes, more "
                            f'than the limit of {max_bytes}')
        with os.fdopen(descriptor, 'rb', closefd=False) as stream:
            data = stream.read(max_bytes + 1)
    except OSError as error:
        raise URDFError(f"cannot read URDF file '{path}': {error.strerror}") from None
    finally:
        os.close(descriptor)
    if len(data) > max_bytes:
        raise URDFError(f"cannot read URDF file '{path}': more than the limit of "
                        f'{max_bytes} bytes')
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as error:
        raise URDFError(f"cannot read URDF file '{path}': not UTF-8 text (byte "
                        f'0x{data[error.start]:02x} at offset {error.start}); save it as '
                        'UTF-8') from None


def _file_kind(mode):
    """Return a word for the file type of `mode` (a FIFO, a device, a directory...)."""
    for test, word in ((stat.S_ISFIFO, 'a FIFO'), (stat.S_ISCHR, 'a character device'),
                       (stat.S_ISBLK, 'a block device'), (stat.S_ISDIR, 'a directory'),
                       (stat.S_ISSOCK, 'a socket')):
        if test(mode):
            return word
    return 'not a plain file'


def parse_urdf_file(path, max_bytes=MAX_FILE_BYTES):
    """Read the URDF file at `path` (see `read_urdf_file`) and return its URDFModel."""
    return parse_urdf(read_urdf_file(path, max_bytes))


def parse_urdf(urdf_xml):
    """
    Parse the URDF XML text `urdf_xml` (str or bytes) and return its URDFModel.

    Raise URDFError on empty text, malformed XML, a root element other than ``robot``, missing
    or invalid attributes, duplicate names, a joint naming an unknown link, a link with two
    parents, a cycle, or a tree with no root or several roots.
    """
    if not isinstance(urdf_xml, (str, bytes)):
        raise URDFError(f'the URDF must be str or bytes, not {type(urdf_xml).__name__}')
    if not urdf_xml.strip():
        raise URDFError('the URDF is empty')
    try:
        robot = ET.fromstring(urdf_xml)
    except ET.ParseError as error:
        raise URDFError(f'the URDF is not well-formed XML: {error}') from None
    except ValueError as error:
        raise URDFError(f'the URDF cannot be read as XML: {error}') from None
    if robot.tag != 'robot':
        raise URDFError(f"the URDF's root element must be <robot>, not <{robot.tag}>")
    links = _parse_links(robot)
    joints = {}
    for element in robot.findall('joint'):
        joint = _parse_joint(element, links)
        if joint.name in joints:
            raise URDFError(f"duplicate joint name '{joint.name}'")
        joints[joint.name] = joint
    _check_mimics(joints)
    parent_joint = {}
    child_joints = {link: [] for link in links}
    for joint in joints.values():
        if joint.child in parent_joint:
            raise URDFError(
                f"link '{joint.child}' has two parent joints: "
                f"'{parent_joint[joint.child].name}' and '{joint.name}'")
        parent_joint[joint.child] = joint
        child_joints[joint.parent].append(joint)
    root = _find_root(links, parent_joint, child_joints)
    return URDFModel(
        name=robot.get('name', ''),
        links=links,
        joints=joints,
        root=root,
        parent_joint=parent_joint,
        child_joints={link: tuple(children) for link, children in child_joints.items()},
        document=robot,
    )


def _parse_links(robot):
    """Return the link names of the ``robot`` element, in document order, checked unique."""
    links = []
    seen = set()
    for element in robot.findall('link'):
        name = _required(element, 'name', 'link')
        if name in seen:
            raise URDFError(f"duplicate link name '{name}'")
        seen.add(name)
        links.append(name)
    if not links:
        raise URDFError('URDF has no <link> element')
    return tuple(links)


def _parse_joint(element, links):
    """Return the Joint of a ``joint`` element, checking its links against `links`."""
    name = _required(element, 'name', 'joint')
    what = f"joint '{name}'"
    joint_type = _required(element, 'type', what)
    if joint_type not in JOINT_TYPES:
        raise URDFError(
            f"{what} has unknown type '{joint_type}'; types are: {', '.join(JOINT_TYPES)}")
    parent = _link_reference(element, 'parent', what, links)
    child = _link_reference(element, 'child', what, links)
    if parent == child:
        raise URDFError(f"{what} has link '{parent}' as both parent and child (a cycle)")
    origin = element.find('origin')
    xyz = _vector(origin, 'xyz', f'{what} <origin>', (0.0, 0.0, 0.0))
    rpy = _vector(origin, 'rpy', f'{what} <origin>', (0.0, 0.0, 0.0))
    axis = _vector(element.find('axis'), 'xyz', f'{what} <axis>', (1.0, 0.0, 0.0))
    norm = float(np.linalg.norm(axis))
    if norm > 0.0:
        axis = axis / norm
    elif joint_type in _AXIS_JOINT_TYPES:
        raise URDFError(f"{what} of type '{joint_type}' has a zero <axis>")
    else:
        axis = np.array([1.0, 0.0, 0.0])
    return Joint(
        name=name,
        kind=joint_type,
        parent=parent,
        child=child,
        origin_xyz=xyz,
        origin_rpy=rpy,
        axis=axis,
        limits=_parse_limits(element.find('limit'), joint_type, what),
        mimic=_parse_mimic(element.find('mimic'), what),
    )


def _parse_limits(element, joint_type, what):
    """Return the JointLimits of a ``limit`` element (None if absent and not required)."""
    if element is None:
        if joint_type in _LIMITED_JOINT_TYPES:
            raise URDFError(f"{what} of type '{joint_type}' has no <limit> element")
        return None
    where = f'{what} <limit>'
    limits = JointLimits(
        lower=_number(element, 'lower', where, 0.0),
        upper=_number(element, 'upper', where, 0.0),
        effort=_number(element, 'effort', where),
        velocity=_number(element, 'velocity', where),
    )
    if joint_type in _LIMITED_JOINT_TYPES and limits.lower > limits.upper:
        raise URDFError(f'{where} has lower {limits.lower} > upper {limits.upper}')
    return limits


def _parse_mimic(element, what):
    """Return the Mimic of a ``mimic`` element, or None if absent."""
    if element is None:
        return None
    where = f'{what} <mimic>'
    return Mimic(
        joint=_required(element, 'joint', where),
        multiplier=_number(element, 'multiplier', where, 1.0),
        offset=_number(element, 'offset', where, 0.0),
    )


def _check_mimics(joints):
    """Check that every mimic names another, existing joint."""
    for joint in joints.values():
        if joint.mimic is None:
            continue
        if joint.mimic.joint == joint.name:
            raise URDFError(f"joint '{joint.name}' mimics itself")
        if joint.mimic.joint not in joints:
            raise URDFError(
                f"joint '{joint.name}' mimics unknown joint '{joint.mimic.joint}'")


def _find_root(links, parent_joint, child_joints):
    """Return the single root link; raise URDFError for no root, several roots or a cycle."""
    roots = [link for link in links if link not in parent_joint]
    if not roots:
        raise URDFError('URDF has no root link: every link has a parent (a cycle)')
    if len(roots) > 1:
        raise URDFError(
            f'URDF has {len(roots)} root links (links without a parent joint): '
            f"{', '.join(roots)}; a URDF tree has exactly one")
    reached = set()
    stack = [roots[0]]
    while stack:
        link = stack.pop()
        reached.add(link)
        stack.extend(joint.child for joint in child_joints[link])
    unreached = [link for link in links if link not in reached]
    if unreached:
        raise URDFError(
            f"URDF joints form a cycle through links: {', '.join(unreached)}")
    return roots[0]


def _required(element, attribute, what):
    """Return the attribute `attribute` of `element`; raise URDFError naming `what` if absent."""
    value = element.get(attribute)
    if value is None or not value.strip():
        raise URDFError(f"{what} has no '{attribute}' attribute")
    return value


def _link_reference(element, tag, what, links):
    """Return the link named by the ``<tag link="...">`` child of a joint, checked in `links`."""
    child = element.find(tag)
    if child is None:
        raise URDFError(f'{what} has no <{tag}> element')
    link = _required(child, 'link', f'{what} <{tag}>')
    if link not in links:
        raise URDFError(f"{what} names unknown {tag} link '{link}'")
    return link


def _number(element, attribute, where, default=None):
    """
    Return the finite float attribute `attribute` of `element`, or `default` if absent.

    A missing attribute without a default, text that is not a number, or a non-finite value
    raises URDFError naming `where`.
    """
    text = element.get(attribute)
    if text is None:
        if default is None:
            raise URDFError(f"{where} has no '{attribute}' attribute")
        return default
    try:
        value = float(text)
    except ValueError:
        raise URDFError(f"{where} attribute '{attribute}' is not a number: '{text}'") from None
    if not math.isfinite(value):
        raise URDFError(f"{where} attribute '{attribute}' is not finite: '{text}'")
    return value


def _vector(element, attribute, where, default):
    """Return the 3-vector attribute `attribute` of `element` (None element: `default`), (3,)."""
    text = None if element is None else element.get(attribute)
    if text is None:
        return np.array(default, dtype=float)
    parts = text.split()
    try:
        values = [float(part) for part in parts]
    except ValueError:
        raise URDFError(f"{where} attribute '{attribute}' is not 3 numbers: '{text}'") from None
    if len(values) != 3:
        raise URDFError(f"{where} attribute '{attribute}' is not 3 numbers: '{text}'")
    if not all(math.isfinite(value) for value in values):
        raise URDFError(f"{where} attribute '{attribute}' is not finite: '{text}'")
    return np.array(values)
