"""Tests of the in-repo URDF reader: the kinematic tree it builds and every error it raises."""

import math

from ik_service.core.errors import (
    InvalidInputError,
    UnknownFrameError,
    UnknownJointError,
    URDFError,
)
from ik_service.core.robots import example_robot, EXAMPLE_ROBOTS, load_example_robot
from ik_service.core.urdf import (
    axis_angle_to_matrix,
    parse_urdf,
    parse_urdf_file,
    rpy_to_matrix,
)
from ik_testing.robots import TREE
import numpy as np
import pytest


def _rotation_x(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rotation_y(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rotation_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_links_joints_root_and_maps():
    tree = parse_urdf(TREE)
    assert tree.name == 'tree'
    assert tree.links == ('base', 'a', 'b', 'tool', 'finger', 'finger2', 'flyer', 'plane')
    assert list(tree.joints) == ['j1', 'j2', 'j3', 'finger_joint', 'finger2_joint', 'free',
                                 'slide']
    assert tree.root == 'base'
    assert tree.parent_joint['b'].name == 'j2'
    assert 'base' not in tree.parent_joint
    assert [j.name for j in tree.child_joints['a']] == ['j2', 'finger_joint']
    assert tree.child_joints['tool'] == ()
    assert tree.parent_link('tool') == 'b'
    assert tree.parent_link('base') is None
    assert tree.leaves() == ('tool', 'finger2', 'plane')
    assert {j.name: j.kind for j in tree.joints.values()} == {
        'j1': 'revolute', 'j2': 'continuous', 'j3': 'prismatic', 'finger_joint': 'revolute',
        'finger2_joint': 'revolute', 'free': 'floating', 'slide': 'planar'}


def test_joint_fields_defaults_and_normalised_axes():
    tree = parse_urdf(TREE)
    j1, j2, j3 = tree.joint('j1'), tree.joint('j2'), tree.joint('j3')
    assert (j1.parent, j1.child) == ('base', 'a')
    np.testing.assert_array_equal(j1.origin_xyz, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(j1.origin_rpy, [0.4, -0.5, 0.6])
    np.testing.assert_array_equal(j1.axis, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(j2.axis, [math.sqrt(0.5), math.sqrt(0.5), 0.0], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(j3.axis, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(j3.origin_xyz, [0.0, 0.0, 0.0])
    assert (j1.limits.lower, j1.limits.upper, j1.limits.effort, j1.limits.velocity) == (
        -1.5, 2.5, 10.0, 3.0)
    assert j2.limits is None
    assert j1.mimic is None
    mimic = tree.joint('finger2_joint').mimic
    assert (mimic.joint, mimic.multiplier, mimic.offset) == ('finger_joint', 2.0, 0.1)


def test_rpy_is_fixed_axis_roll_pitch_yaw():
    roll, pitch, yaw = 0.4, -0.5, 0.6
    expected = _rotation_z(yaw) @ _rotation_y(pitch) @ _rotation_x(roll)
    np.testing.assert_allclose(rpy_to_matrix([roll, pitch, yaw]), expected, rtol=0, atol=1e-15)
    origin = parse_urdf(TREE).joint('j1').origin
    np.testing.assert_allclose(origin[:3, :3], expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(origin[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(origin[3], [0, 0, 0, 1])


def test_joint_motion_rotates_about_and_slides_along_the_axis():
    tree = parse_urdf(TREE)
    np.testing.assert_allclose(tree.joint('j1').motion(0.7)[:3, :3], _rotation_z(0.7),
                               rtol=0, atol=1e-15)
    axis = tree.joint('j2').axis
    rotation = tree.joint('j2').motion(1.1)[:3, :3]
    np.testing.assert_allclose(rotation @ axis, axis, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), rtol=0, atol=1e-15)
    assert math.isclose(np.trace(rotation), 1 + 2 * math.cos(1.1), abs_tol=1e-15)
    np.testing.assert_allclose(axis_angle_to_matrix([1.0, 0, 0], 0.3), _rotation_x(0.3),
                               rtol=0, atol=1e-15)
    slide = tree.joint('j3').motion(0.25)
    np.testing.assert_array_equal(slide[:3, 3], [0.25, 0.0, 0.0])
    np.testing.assert_array_equal(slide[:3, :3], np.eye(3))
    np.testing.assert_array_equal(tree.joint('free').motion(0.3), np.eye(4))


def test_chain_from_ancestor_to_link():
    tree = parse_urdf(TREE)
    assert [j.name for j in tree.chain('tool')] == ['j1', 'j2', 'j3']
    assert [j.name for j in tree.chain('tool', 'a')] == ['j2', 'j3']
    assert [j.name for j in tree.chain('finger2', 'base')] == ['j1', 'finger_joint',
                                                               'finger2_joint']
    assert tree.chain('b', 'b') == ()
    assert tree.ancestors('tool') == ('b', 'a', 'base')
    assert tree.is_ancestor('a', 'finger2') and not tree.is_ancestor('b', 'finger2')
    with pytest.raises(InvalidInputError, match="'finger' is not an ancestor of link 'tool'"):
        tree.chain('tool', 'finger')
    with pytest.raises(UnknownFrameError, match="unknown frame 'nope'; frames are: base, a, b"):
        tree.chain('nope')
    with pytest.raises(UnknownJointError, match="unknown joint 'nope'; joints are: j1, j2"):
        tree.joint('nope')


def test_bytes_and_file_input(tmp_path):
    assert parse_urdf(TREE.encode('utf-8')).root == 'base'
    path = tmp_path / 'tree.urdf'
    path.write_text(TREE, encoding='utf-8')
    assert parse_urdf_file(str(path)).links == parse_urdf(TREE).links
    with pytest.raises(URDFError, match="cannot read URDF file '.*missing.urdf'"):
        parse_urdf_file(str(tmp_path / 'missing.urdf'))


@pytest.mark.parametrize('name', sorted(EXAMPLE_ROBOTS))
def test_example_robots_parse_to_the_links_pinocchio_sees(name):
    path, _, _ = example_robot(name)
    tree = parse_urdf_file(path)
    model = load_example_robot(name)
    assert set(tree.links) == set(model.frame_names)
    for joint_name in model.joint_names:
        assert tree.joint(joint_name).kind in ('revolute', 'continuous', 'prismatic')


def _robot(body):
    """Wrap URDF elements in a robot element."""
    return f'<robot name="bad">{body}</robot>'


LINKS = '<link name="base"/><link name="a"/>'


def _joint(attributes='name="j" type="revolute"', parent='base', child='a',
           inner='<limit effort="1" velocity="1"/>'):
    """Return one joint element, with the parts the tests vary."""
    return (f'<joint {attributes}><parent link="{parent}"/><child link="{child}"/>'
            f'{inner}</joint>')


BAD_URDFS = {
    'empty': ('', 'the URDF is empty'),
    'unclosed': ('<robot name="x"><link name="a"></robot>', 'not well-formed XML: mismatched tag'),
    'not xml': ('hello', 'not well-formed XML: syntax error'),
    'wrong root': ('<sdf><link name="a"/></sdf>', 'root element must be <robot>, not <sdf>'),
    'no links': (_robot(''), 'URDF has no <link> element'),
    'link without name': (_robot('<link/>'), "link has no 'name' attribute"),
    'duplicate link': (_robot('<link name="a"/><link name="a"/>'), "duplicate link name 'a'"),
    'joint without name': (_robot(LINKS + _joint('type="fixed"')),
                           "joint has no 'name' attribute"),
    'joint without type': (_robot(LINKS + _joint('name="j"')),
                           "joint 'j' has no 'type' attribute"),
    'unknown type': (_robot(LINKS + _joint('name="j" type="ball"')),
                     "joint 'j' has unknown type 'ball'; types are: revolute, continuous, "
                     'prismatic, fixed, floating, planar'),
    'no parent element': (_robot(LINKS + '<joint name="j" type="fixed"><child link="a"/></joint>'),
                          "joint 'j' has no <parent> element"),
    'child without link': (_robot(LINKS + '<joint name="j" type="fixed"><parent link="base"/>'
                                  '<child/></joint>'),
                           "joint 'j' <child> has no 'link' attribute"),
    'unknown parent': (_robot(LINKS + _joint(parent='nope')),
                       "joint 'j' names unknown parent link 'nope'"),
    'unknown child': (_robot(LINKS + _joint(child='nope')),
                      "joint 'j' names unknown child link 'nope'"),
    'duplicate joint': (_robot(LINKS + '<link name="b"/>' + _joint()
                               + _joint(parent='a', child='b')),
                        "duplicate joint name 'j'"),
    'xyz of two numbers': (_robot(LINKS + _joint(inner='<origin xyz="1 2"/><limit effort="1" '
                                                       'velocity="1"/>')),
                           "joint 'j' <origin> attribute 'xyz' is not 3 numbers: '1 2'"),
    'rpy not numbers': (_robot(LINKS + _joint(inner='<origin rpy="a b c"/><limit effort="1" '
                                                    'velocity="1"/>')),
                        "joint 'j' <origin> attribute 'rpy' is not 3 numbers"),
    'nan xyz': (_robot(LINKS + _joint(inner='<origin xyz="0 nan 0"/><limit effort="1" '
                                            'velocity="1"/>')),
                "joint 'j' <origin> attribute 'xyz' is not finite"),
    'zero axis': (_robot(LINKS + _joint(inner='<axis xyz="0 0 0"/><limit effort="1" '
                                              'velocity="1"/>')),
                  "joint 'j' of type 'revolute' has a zero <axis>"),
    'revolute without limit': (_robot(LINKS + _joint(inner='')),
                               "joint 'j' of type 'revolute' has no <limit> element"),
    'limit without effort': (_robot(LINKS + _joint(inner='<limit velocity="1"/>')),
                             "joint 'j' <limit> has no 'effort' attribute"),
    'limit not a number': (_robot(LINKS + _joint(inner='<limit lower="x" effort="1" '
                                                       'velocity="1"/>')),
                           "joint 'j' <limit> attribute 'lower' is not a number: 'x'"),
    'lower above upper': (_robot(LINKS + _joint(inner='<limit lower="1" upper="-1" effort="1" '
                                                      'velocity="1"/>')),
                          "joint 'j' <limit> has lower 1.0 > upper -1.0"),
    'mimic of unknown joint': (_robot(LINKS + _joint(inner='<limit effort="1" velocity="1"/>'
                                                           '<mimic joint="k"/>')),
                               "joint 'j' mimics unknown joint 'k'"),
    'mimic without joint': (_robot(LINKS + _joint(inner='<limit effort="1" velocity="1"/>'
                                                        '<mimic/>')),
                            "joint 'j' <mimic> has no 'joint' attribute"),
    'mimic of itself': (_robot(LINKS + _joint(inner='<limit effort="1" velocity="1"/>'
                                                    '<mimic joint="j"/>')),
                        "joint 'j' mimics itself"),
    'self loop': (_robot(LINKS + _joint(child='base')),
                  "joint 'j' has link 'base' as both parent and child"),
    'two parents': (_robot(LINKS + '<link name="b"/>' + _joint(parent='base', child='a')
                           + _joint('name="k" type="fixed"', parent='b', child='a')),
                    "link 'a' has two parent joints: 'j' and 'k'"),
    'several roots': (_robot(LINKS + '<link name="c"/>'),
                      'URDF has 3 root links .*: base, a, c; a URDF tree has exactly one'),
    'cycle without root': (_robot(LINKS + _joint(parent='base', child='a')
                                  + _joint('name="k" type="fixed"', parent='a', child='base')),
                           'URDF has no root link: every link has a parent'),
    'cycle beside the root': (_robot(LINKS + '<link name="b"/>'
                                     + _joint('name="j" type="fixed"', parent='a', child='b')
                                     + _joint('name="k" type="fixed"', parent='b', child='a')),
                              'URDF joints form a cycle through links: a, b'),
}


@pytest.mark.parametrize('case', sorted(BAD_URDFS))
def test_bad_urdf_raises_urdf_error_with_a_clear_message(case):
    urdf_xml, message = BAD_URDFS[case]
    with pytest.raises(URDFError, match=message):
        parse_urdf(urdf_xml)


def test_non_text_input_is_a_urdf_error():
    with pytest.raises(URDFError, match='the URDF must be str or bytes, not NoneType'):
        parse_urdf(None)


def test_fixed_joint_may_have_a_zero_axis():
    tree = parse_urdf(_robot(LINKS + _joint('name="j" type="fixed"', inner='<axis xyz="0 0 0"/>')))
    np.testing.assert_array_equal(tree.joint('j').motion(0.0), np.eye(4))
