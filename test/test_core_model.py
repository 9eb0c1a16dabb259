"""Tests of RobotModel: frames, chains, locked joints, limits, the theta <-> q mapping, errors."""

import os
import subprocess
import sys

from ik_service.core import (
    InvalidInputError,
    NoMovableJointError,
    RobotModel,
    UnknownFrameError,
    UnknownJointError,
    URDFError,
)
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import example_robot, example_robot_data_dir, load_example_robot
import numpy as np
import pytest

ARM = """<robot name="arm">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="side"/>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="a"/><child link="b"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="j3" type="prismatic"><parent link="b"/><child link="c"/>
    <origin xyz="1 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="side_joint" type="revolute"><parent link="a"/><child link="side"/>
    <axis xyz="0 1 0"/><limit lower="0.2" upper="1" effort="1" velocity="1"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="c"/><child link="tool"/>
    <origin xyz="0.1 0 0"/></joint>
</robot>"""


def test_default_base_and_tip_and_chain_order():
    model = RobotModel.from_urdf_string(ARM)
    assert model.base_frame == 'base'
    assert model.tip_frames == ('tool',)
    assert model.joint_names == ('j1', 'j2', 'j3')
    assert model.joint_types == ('revolute', 'continuous', 'prismatic')
    assert (model.m, model.nq, model.nv) == (3, 4, 3)
    np.testing.assert_array_equal(model.lower, [-1.0, -np.inf, 0.0])
    np.testing.assert_array_equal(model.upper, [2.0, np.inf, 0.5])
    assert set(model.frame_names) == {'base', 'a', 'b', 'c', 'side', 'tool'}


def test_off_chain_joint_is_locked_at_zero_clamped_or_reference():
    assert RobotModel.from_urdf_string(ARM).locked_joints == {'side_joint': 0.2}
    model = RobotModel.from_urdf_string(ARM, locked_values={'side_joint': 0.7})
    assert model.locked_joints == {'side_joint': 0.7}
    with pytest.raises(UnknownJointError, match="unknown joint 'nope'; joints are: j1, j2"):
        RobotModel.from_urdf_string(ARM, locked_values={'nope': 1.0})


def test_continuous_joint_maps_to_cos_sin_and_back():
    model = RobotModel.from_urdf_string(ARM)
    theta = np.array([0.3, 2.5, 0.1])
    q = model.to_pinocchio_q(theta)
    assert q.shape == (4,)
    np.testing.assert_allclose(q, [0.3, np.cos(2.5), np.sin(2.5), 0.1])
    np.testing.assert_allclose(model.from_pinocchio_q(q), theta)
    wrapped = model.from_pinocchio_q(model.to_pinocchio_q(np.array([0.0, 2 * np.pi + 0.5, 0.0])))
    np.testing.assert_allclose(wrapped, [0.0, 0.5, 0.0], atol=1e-12)


def test_limits_helpers():
    model = RobotModel.from_urdf_string(ARM)
    np.testing.assert_allclose(model.mid_configuration(), [0.5, 0.0, 0.25])
    np.testing.assert_allclose(model.clamp(np.array([5.0, 100.0, -1.0])), [2.0, 100.0, 0.0])
    rng = np.random.default_rng(1)
    samples = np.array([model.random_configuration(rng) for _ in range(500)])
    assert np.all(samples >= np.array([-1.0, -np.pi, 0.0]))
    assert np.all(samples <= np.array([2.0, np.pi, 0.5]))
    assert model.within_limits(samples[0])
    assert not model.within_limits([2.1, 0.0, 0.0])


def test_intermediate_tip_and_base():
    model = RobotModel.from_urdf_string(ARM, base_frame='a', tip_frames='c')
    assert model.joint_names == ('j2', 'j3')
    assert model.locked_joints == {'j1': 0.0, 'side_joint': 0.2}
    pose = PinocchioBackend(model).tip_poses([0.0, 0.2])[0]
    np.testing.assert_allclose(pose[:3, 3], [2.2, 0.0, 0.0], atol=1e-15)


def test_several_tips_take_the_union_of_their_chains():
    model = RobotModel.from_urdf_string(ARM, tip_frames=['tool', 'side'])
    assert model.joint_names == ('j1', 'j2', 'j3', 'side_joint')
    np.testing.assert_array_equal(model.tip_supports[0], [True, True, True, False])
    np.testing.assert_array_equal(model.tip_supports[1], [True, False, False, True])


def test_unknown_frames_list_the_valid_ones():
    with pytest.raises(UnknownFrameError, match="unknown frame 'hand'; frames are: .*tool"):
        RobotModel.from_urdf_string(ARM, tip_frames='hand')
    with pytest.raises(UnknownFrameError, match="unknown frame 'world'"):
        RobotModel.from_urdf_string(ARM, base_frame='world')
    backend = PinocchioBackend(RobotModel.from_urdf_string(ARM))
    with pytest.raises(UnknownFrameError, match='frames are: base'):
        backend.frame_pose([0.0, 0.0, 0.0], 'elbow')


def test_no_movable_joint_between_base_and_tip():
    with pytest.raises(NoMovableJointError, match="between base frame 'c' and tip frame 'tool'"):
        RobotModel.from_urdf_string(ARM, base_frame='c', tip_frames='tool')
    with pytest.raises(NoMovableJointError, match="'side' is not below base frame 'b'"):
        RobotModel.from_urdf_string(ARM, base_frame='b', tip_frames='side')
    with pytest.raises(InvalidInputError, match='repeat'):
        RobotModel.from_urdf_string(ARM, tip_frames=['tool', 'tool'])


@pytest.mark.parametrize('text, message', [
    ('', 'empty'),
    ('<robot name="x"><link name="a"></robot>', 'not well-formed'),
    ('<model/>', 'must be <robot>, not <model>'),
    ('<robot name="x"><link name="a"/><link name="b"/></robot>', '2 root links'),
])
def test_malformed_urdf(text, message):
    with pytest.raises(URDFError, match=message):
        RobotModel.from_urdf_string(text)


def test_unreadable_file(tmp_path):
    with pytest.raises(URDFError, match='cannot read URDF file'):
        RobotModel.from_urdf_file(str(tmp_path / 'missing.urdf'))


def test_mimic_joint_on_the_chain_is_rejected_and_off_chain_is_locked():
    mimic = ARM.replace(
        '<axis xyz="1 0 0"/>\n    <limit lower="0" upper="0.5"',
        '<axis xyz="1 0 0"/><mimic joint="j1" multiplier="0.1"/>\n    '
        '<limit lower="0" upper="0.5"')
    assert '<mimic' in mimic
    with pytest.raises(URDFError, match="mimic joint 'j3' .* not supported"):
        RobotModel.from_urdf_string(mimic)
    model = RobotModel.from_urdf_string(mimic, tip_frames='b')
    assert model.joint_names == ('j1', 'j2')
    assert 'j3' in model.locked_joints
    panda = load_example_robot('panda', locked_values={'panda_finger_joint1': 0.03})
    assert panda.locked_joints['panda_finger_joint1'] == 0.03
    assert panda.locked_joints['panda_finger_joint2'] == 0.03, 'the mimic follows its leader'


GRIPPER = """<robot name="gripper_arm">
  <link name="base"/><link name="a"/><link name="hand"/><link name="tcp"/>
  <link name="left_jaw"/><link name="right_jaw"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="hand"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="tcp_joint" type="fixed"><parent link="hand"/><child link="tcp"/>
    <origin xyz="0.1 0 0"/></joint>
  <joint name="jaw_1" type="prismatic"><parent link="hand"/><child link="left_jaw"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="1" velocity="1"/></joint>
  <joint name="jaw_2" type="prismatic"><parent link="hand"/><child link="right_jaw"/>
    <axis xyz="0 -1 0"/><limit lower="0" upper="0.04" effort="1" velocity="1"/>
    <mimic joint="jaw_1"/></joint>
</robot>"""


def test_default_tip_skips_the_chains_of_a_gripper():
    model = RobotModel.from_urdf_string(GRIPPER)
    assert model.tip_frames == ('tcp',)
    assert model.tip_candidates == ('tcp',)
    assert model.joint_names == ('j1', 'j2')


@pytest.mark.parametrize('robot, tip', [('panda', 'panda_hand_tcp'),
                                        ('kinova', 'j2s6s200_end_effector')])
def test_default_tip_of_an_arm_with_fingers_is_not_a_finger(robot, tip):
    path, _, _ = example_robot(robot)
    model = RobotModel.from_urdf_file(path)
    assert model.tip_frames == (tip,)
    assert not any('finger' in name for name in model.joint_names)


def test_two_equal_arms_are_an_ambiguous_default_with_both_candidates():
    model = RobotModel.from_urdf_file(
        os.path.join(example_robot_data_dir(), 'baxter_description/urdf/baxter.urdf'))
    assert set(model.tip_candidates) == {'left_gripper', 'right_gripper'}
    assert model.tip_frames == model.tip_candidates[:1]


def test_a_given_tip_has_no_candidates():
    assert RobotModel.from_urdf_string(GRIPPER, tip_frames=('hand',)).tip_candidates == ()


@pytest.mark.parametrize('theta, message', [
    ([0.0, 0.0], 'has 2 values; the model has 3 joints'),
    ([0.0, np.nan, 0.0], r"not finite at joints \['j2'\]"),
    ([0.0, np.inf, 0.0], 'not finite'),
    (['a', 0.0, 0.0], 'not a sequence of numbers'),
])
def test_bad_joint_vectors(theta, message):
    backend = PinocchioBackend(RobotModel.from_urdf_string(ARM))
    with pytest.raises(InvalidInputError, match=message):
        backend.tip_poses(theta)


def test_joint_index():
    model = RobotModel.from_urdf_string(ARM)
    assert model.joint_index('j3') == 2
    with pytest.raises(UnknownJointError, match='joints are: j1, j2, j3'):
        model.joint_index('elbow')


def test_link_and_fixed_joint_with_the_same_name_load():
    model = load_example_robot('z1')
    assert model.joint_names == tuple(f'joint{i}' for i in range(1, 7))
    assert model.locked_joints == {'jointGripper': 0.0}


def test_core_imports_no_ros():
    code = ('import sys, ik_service.core, ik_service.core.pinocchio_backend, '
            'ik_service.core.pose, ik_service.core.robots, ik_service.session\n'
            'import importlib.util\n'
            'import ik_service.solvers, ik_service.reference.cross_check\n'
            'bad = [m for m in sys.modules if m.startswith("rclpy") or m.endswith("_msgs")'
            ' or "_msgs." in m]\n'
            'assert not bad, bad\n'
            'print("clean")\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == 'clean'


def test_an_unknown_example_robot_names_the_robots():
    from ik_service.core import UnknownRobotError
    from ik_service.core.robots import example_robot

    with pytest.raises(UnknownRobotError, match="unknown robot 'r2d2'; robots are: ur5, panda"):
        example_robot('r2d2')
