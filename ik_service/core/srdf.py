"""
The SRDF's planning groups and named states, resolved on the URDF tree: `parse_srdf`.

A group (MoveIt's JointModelGroup) is the union of its chains (every movable joint from
base_link down to tip_link), joints, links (each link's parent joint) and subgroups; its
joints are kept in the URDF's document order, movable ones only (revolute, continuous,
prismatic). Its base is its chain's base_link, else the parent link of its first joint;
its tip is its chain's tip_link, else the parent_link of an end_effector that names the
group (as group or parent_group), else the child link of its last joint. A group_state is
a named set of joint values of one group. An entry that names what the URDF lacks is left
out and said in `Semantics.problems`, so one bad group never stops a robot from loading.
"""

import typing
import xml.etree.ElementTree as ET

from ik_service.core.errors import (
    IKError,
    SemanticDescriptionError,
    UnknownGroupError,
    UnknownNameError,
)

MOVABLE = ('revolute', 'continuous', 'prismatic')


class Group(typing.NamedTuple):
    """A planning group: name, joints (movable, document order), base and tip links."""

    name: str
    joints: tuple
    base: str
    tip: str


class GroupState(typing.NamedTuple):
    """A named state of a group: name, group, values {joint: [rad | m]}."""

    name: str
    group: str
    values: dict


class Semantics(typing.NamedTuple):
    """
    The SRDF's groups {name: Group}, group_states {(group, name): GroupState}, problems.

    problems: texts of the entries left out (an unknown joint, link or group, a cycle).
    """

    groups: dict
    states: dict
    problems: tuple

    def group(self, name):
        """Return the Group `name`; UnknownGroupError lists the groups."""
        try:
            return self.groups[name]
        except KeyError:
            raise UnknownGroupError(name, sorted(self.groups)) from None

    def state(self, group, name):
        """Return the GroupState `name` of `group`; UnknownNameError lists that group's."""
        try:
            return self.states[(group, name)]
        except KeyError:
            raise UnknownNameError(name, sorted(n for g, n in self.states if g == group),
                                   kind=f"state of group '{group}'") from None


def _chain_joints(tree, base, tip):
    """Return the joints of the URDF chain from link base down to link tip."""
    return [joint.name for joint in tree.chain(tip, base)]


def _members(tree, element, elements, resolving, problems):
    """Return (joint names, chain (base, tip) or None) of group `element`, subgroups included."""
    name = element.get('name')
    joints, chain = [], None
    for child in element:
        if child.tag == 'chain':
            base, tip = child.get('base_link'), child.get('tip_link')
            try:
                joints += _chain_joints(tree, base, tip)
                chain = chain or (base, tip)
            except IKError as exc:  # an unknown link or a broken chain: said, left out
                problems.append(f"group '{name}': chain {base} -> {tip}: {exc}")
        elif child.tag == 'joint':
            if child.get('name') in tree.joints:
                joints.append(child.get('name'))
            else:
                problems.append(f"group '{name}': unknown joint '{child.get('name')}'")
        elif child.tag == 'link':
            link = child.get('name')
            if link not in tree.parent_joint and link not in tree.links:
                problems.append(f"group '{name}': unknown link '{link}'")
            elif link in tree.parent_joint:
                joints.append(tree.parent_joint[link].name)
        elif child.tag == 'group':
            sub = child.get('name')
            if sub in resolving:
                problems.append(f"group '{name}': subgroup '{sub}' contains itself")
            elif sub not in elements:
                problems.append(f"group '{name}': unknown subgroup '{sub}'")
            else:
                more, sub_chain = _members(tree, elements[sub], elements, resolving | {sub},
                                           problems)
                joints += more
                chain = chain or sub_chain
    return joints, chain


def parse_srdf(text, tree):
    """
    Return the `Semantics` of an SRDF document `text` on the URDF tree (URDFModel).

    Raises SemanticDescriptionError if the text is not an SRDF robot document.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise SemanticDescriptionError(f'the SRDF is not XML: {exc}') from None
    if root.tag != 'robot':
        raise SemanticDescriptionError(f"the SRDF's root element is <{root.tag}>, not <robot>")
    elements = {e.get('name'): e for e in root.findall('group') if e.get('name')}
    order = {name: i for i, name in enumerate(tree.joints)}
    problems, groups = [], {}
    for name, element in elements.items():
        names, chain = _members(tree, element, elements, {name}, problems)
        joints = tuple(sorted({j for j in names if tree.joints[j].kind in MOVABLE},
                              key=order.__getitem__))
        if not joints:
            problems.append(f"group '{name}' has no movable joint: left out")
            continue
        base = chain[0] if chain else tree.joints[joints[0]].parent
        tip = chain[1] if chain else None
        groups[name] = (joints, base, tip)
    tips = {}
    for effector in root.findall('end_effector'):
        for key in ('parent_group', 'group'):
            if effector.get(key) in groups and effector.get('parent_link') in tree.parent_joint:
                tips.setdefault(effector.get(key), effector.get('parent_link'))
    resolved = {name: Group(name, joints, base,
                            tip or tips.get(name) or tree.joints[joints[-1]].child)
                for name, (joints, base, tip) in groups.items()}
    states = {}
    for element in root.findall('group_state'):
        name, group = element.get('name'), element.get('group')
        if group not in resolved:
            problems.append(f"group_state '{name}': unknown group '{group}'")
            continue
        values = {}
        for joint in element.findall('joint'):
            if joint.get('name') not in tree.joints:
                problems.append(f"group_state '{name}': unknown joint '{joint.get('name')}'")
                continue
            try:
                values[joint.get('name')] = float(joint.get('value', '').split()[0])
            except (IndexError, ValueError):
                problems.append(f"group_state '{name}': joint '{joint.get('name')}' has no "
                                'number value')
        states[(group, name)] = GroupState(name, group, values)
    return Semantics(resolved, states, tuple(problems))
