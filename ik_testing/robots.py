"""
The robots of the tests and benchmarks: bundled and generated URDFs, cached backends.

Paths are absolute, from the repository root (REPOSITORY).
"""

import os

REPOSITORY = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPOSITORY, 'config', 'ik_service.yaml')
TWO_LINK_URDF = os.path.join(REPOSITORY, 'config', 'two_link.urdf')

# A tree with every joint type (ik_testing/tree.urdf): base -> a -> b -> tool on one branch,
# a -> finger on a second, base -> flyer -> plane on a third; a non-unit axis, rpy origins
# and a mimic joint.
TREE_URDF = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'tree.urdf')
with open(TREE_URDF, encoding='utf-8') as _stream:
    TREE = _stream.read()


def two_link_xml():
    """Return the text of the bundled 2-link planar arm (config/two_link.urdf)."""
    with open(TWO_LINK_URDF, encoding='utf-8') as stream:
        return stream.read()


def three_link_urdf():
    """Return a 3-link planar arm (joints a, b, c; 0.5 m links) with other joint names."""
    joints = []
    for index, (name, parent, child) in enumerate((('a', 'base', 'l1'), ('b', 'l1', 'l2'),
                                                   ('c', 'l2', 'l3'))):
        offset = 0.0 if index == 0 else 0.5
        joints.append(
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{offset} 0 0"/><axis xyz="0 0 1"/>'
            '<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>')
    return ('<robot name="three"><link name="base"/><link name="l1"/><link name="l2"/>'
            '<link name="l3"/><link name="tip"/>' + ''.join(joints)
            + '<joint name="tip_joint" type="fixed"><parent link="l3"/><child link="tip"/>'
            '<origin xyz="0.5 0 0"/></joint></robot>')


_BACKENDS = {}


def backend_of(robot):
    """
    Return a PinocchioBackend of a robot, cached for the process (callers do not write to it).

    robot: a name of `ik_service.core.robots.EXAMPLE_ROBOTS` (its standard base and tips),
    'two_link' (the bundled arm, tip tool0), or 'panda_from_link2' (Panda with base
    panda_link2, a base that is not the root: a base transform).
    """
    if robot not in _BACKENDS:
        from ik_service.core.model import RobotModel
        from ik_service.core.pinocchio_backend import PinocchioBackend
        from ik_service.core.robots import example_robot, load_example_robot

        if robot == 'two_link':
            model = RobotModel.from_urdf_file(TWO_LINK_URDF, 'base_link', 'tool0')
        elif robot == 'panda_from_link2':
            path, _, tips = example_robot('panda')
            model = RobotModel.from_urdf_file(path, 'panda_link2', tips)
        else:
            model = load_example_robot(robot)
        _BACKENDS[robot] = PinocchioBackend(model)
    return _BACKENDS[robot]
