"""SRDF groups and group states, resolved on the URDF tree (MoveIt's meaning)."""

import os

from ik_service.core.errors import SemanticDescriptionError, UnknownGroupError, UnknownNameError
from ik_service.core.robots import example_robot_data_dir
from ik_service.core.srdf import parse_srdf
from ik_service.core.urdf import parse_urdf
import pytest

ROBOTS = example_robot_data_dir()
PANDA = os.path.join(ROBOTS, 'panda_description')
ARM = tuple(f'panda_joint{i}' for i in range(1, 8))


@pytest.fixture(scope='module')
def panda_tree():
    with open(os.path.join(PANDA, 'urdf', 'panda.urdf')) as urdf:
        return parse_urdf(urdf.read())


def test_panda_s_own_srdf_gives_its_arm_hand_and_both(panda_tree):
    with open(os.path.join(PANDA, 'srdf', 'panda.srdf')) as srdf:
        semantics = parse_srdf(srdf.read(), panda_tree)
    assert semantics.problems == ()
    arm = semantics.group('arm')
    assert arm.joints == ARM and arm.base == 'panda_link0' and arm.tip == 'panda_hand_tcp'
    assert semantics.group('hand').joints == ('panda_finger_joint1',)
    assert semantics.group('arm_and_hand').joints == ARM + ('panda_finger_joint1',)
    default = semantics.state('arm_and_hand', 'default')
    assert default.values['panda_joint4'] == pytest.approx(-2.35619)
    with pytest.raises(UnknownGroupError, match="unknown group 'manipulator'; groups are: arm"):
        semantics.group('manipulator')
    with pytest.raises(UnknownNameError, match="state of group 'arm_and_hand's are: default"):
        semantics.state('arm_and_hand', 'ready')


def test_chains_links_and_subgroups_resolve_and_bad_entries_are_said(panda_tree):
    srdf = """<robot name="p">
      <group name="chain"><chain base_link="panda_link0" tip_link="panda_link8"/></group>
      <group name="wrist"><link name="panda_link6"/><link name="panda_link7"/></group>
      <group name="both"><group name="wrist"/><joint name="panda_joint1"/></group>
      <group name="broken"><chain base_link="panda_link5" tip_link="panda_link2"/></group>
      <group name="ghost"><joint name="nope"/><group name="ghost"/></group>
      <group_state name="up" group="chain"><joint name="panda_joint2" value="0.5"/>
        <joint name="missing" value="1"/></group_state>
    </robot>"""
    semantics = parse_srdf(srdf, panda_tree)
    chain = semantics.group('chain')
    assert chain.joints == ARM and chain.tip == 'panda_link8' and chain.base == 'panda_link0'
    wrist = semantics.group('wrist')
    assert wrist.joints == ('panda_joint6', 'panda_joint7') and wrist.base == 'panda_link5'
    assert wrist.tip == 'panda_link7'
    assert semantics.group('both').joints == ('panda_joint1', 'panda_joint6', 'panda_joint7')
    assert set(semantics.groups) == {'chain', 'wrist', 'both'}
    problems = ' | '.join(semantics.problems)
    for words in ("group 'broken': chain panda_link5 -> panda_link2",
                  "group 'ghost': unknown joint 'nope'", "subgroup 'ghost' contains itself",
                  "group 'ghost' has no movable joint", "unknown joint 'missing'"):
        assert words in problems
    assert semantics.state('chain', 'up').values == {'panda_joint2': 0.5}


@pytest.mark.parametrize('text, words', [('<robot', 'not XML'), ('<srdf/>', 'not <robot>')])
def test_a_document_that_is_no_srdf_is_refused(panda_tree, text, words):
    with pytest.raises(SemanticDescriptionError, match=words):
        parse_srdf(text, panda_tree)
