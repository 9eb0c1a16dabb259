"""
The robots of the tests and benchmarks: bundled and generated URDFs, cached backends.

Paths are absolute, from the repository root (REPOSITORY).
"""

import os

REPOSITORY = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPOSITORY, 'config', 'ik_service.yaml')
TWO_LINK_URDF = os.path.join(REPOSITORY, 'config', 'two_link.urdf')

# A tree with every joint type: base -> a -> b -> tool on one branch, a -> finger on a second,
# base -> flyer -> plane on a third; a non-unit axis, rpy origins and a mimic joint.
TREE = """<?xml version="1.0" encoding="utf-8"?>
<robot name="tree">
  <link name="base"/><link name="a"/><link name="b"/><link name="tool"/>
  <link name="finger"/><link name="finger2"/><link name="flyer"/><link name="plane"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="a"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.4 -0.5 0.6"/>
    <axis xyz="0 0 2"/>
    <limit lower="-1.5" upper="2.5" effort="10" velocity="3"/>
  </joint>
  <joint name="j2" type="continuous">
    <parent link="a"/><child link="b"/>
    <origin xyz="1 0 0"/>
    <axis xyz="1 1 0"/>
  </joint>
  <joint name="j3" type="prismatic">
    <parent link="b"/><child link="tool"/>
    <origin rpy="0 0 1.5707963267948966"/>
    <limit lower="0" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="finger_joint" type="revolute">
    <parent link="a"/><child link="finger"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="finger2_joint" type="revolute">
    <parent link="finger"/><child link="finger2"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2" effort="1" velocity="1"/>
    <mimic joint="finger_joint" multiplier="2" offset="0.1"/>
  </joint>
  <joint name="free" type="floating">
    <parent link="base"/><child link="flyer"/>
    <origin xyz="0 0 1"/>
  </joint>
  <joint name="slide" type="planar">
    <parent link="flyer"/><child link="plane"/>
    <axis xyz="0 0 1"/>
  </joint>
  <transmission name="t1">
    <joint name="j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
  </transmission>
</robot>
"""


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
