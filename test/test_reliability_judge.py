"""
The reliability judge (ik_testing.judge.RobotCheck) is independent of ik_service's reduction.

It evaluates Pinocchio's plain model of the whole URDF with the other joints held, so it
must agree with RobotModel + PinocchioBackend on every frame of robots whose reduction
locks joints (side branches, mimic fingers, a base that is not the root, several tips),
must not call the reduction while judging, and must catch wrong answers.
"""

import os

from geometry_msgs.msg import PoseStamped
from ik_service.core import RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import example_robot, example_robot_data_dir
from ik_service.core.urdf import read_urdf_file
from ik_testing.judge import matrix_quaternion, RobotCheck
from ik_testing.robots import TREE
import numpy as np
import pytest

PR2 = os.path.join(example_robot_data_dir(), 'pr2_description', 'urdf', 'pr2.urdf')


def _robot(name):
    """Return (URDF path, base, tips) of a test robot."""
    if name == 'tree':  # a mimic joint, floating and planar joints locked off the chains
        return TREE, 'base', ('tool', 'finger')
    if name == 'pr2':
        return PR2, 'torso_lift_link', ('r_gripper_tool_frame',)
    if name == 'panda_from_link2':
        path, _, tips = example_robot('panda')
        return path, 'panda_link2', tips
    return example_robot(name)


def _target(pose):
    """Return a PoseStamped in the base frame of a (4, 4) pose."""
    message = PoseStamped()
    p, o = message.pose.position, message.pose.orientation
    p.x, p.y, p.z = (float(v) for v in pose[:3, 3])
    o.x, o.y, o.z, o.w = (float(v) for v in matrix_quaternion(pose[:3, :3]))
    return message


@pytest.mark.parametrize('name', ('tree', 'panda', 'panda_from_link2', 'allegro', 'talos_arms',
                                  'z1', 'pr2'))
def test_the_judge_agrees_with_the_reduced_model_on_every_frame(name):
    path, base, tips = _robot(name)
    xml = path if name == 'tree' else read_urdf_file(path)
    model = RobotModel.from_urdf_string(xml, base, tips)
    backend = PinocchioBackend(model)
    check = RobotCheck(xml, base, tips[0])
    assert check.chain(tips) == model.joint_names
    lower, upper = check.limits(model.joint_names)
    np.testing.assert_array_equal(lower, model.lower)
    np.testing.assert_array_equal(upper, model.upper)
    rng = np.random.default_rng(3)
    for _ in range(3):
        theta = model.random_configuration(rng)
        for frame in model.frame_names:
            np.testing.assert_allclose(check.pose(model.joint_names, theta, frame),
                                       backend.frame_pose(theta, frame), rtol=0, atol=1e-9,
                                       err_msg=frame)


def test_the_judge_catches_wrong_answers_without_calling_the_reduction(monkeypatch):
    path, base, tips = _robot('panda_from_link2')
    model = RobotModel.from_urdf_file(path, base, tips)
    backend = PinocchioBackend(model)
    check = RobotCheck.from_file(path, base, tips[0], orientation_weight=1.0)
    theta = model.random_configuration(np.random.default_rng(4))
    targets = [(tips[0], _target(backend.frame_pose(theta, tips[0])))]
    names = list(model.joint_names)
    turned = backend.frame_pose(theta, tips[0])
    quarter_turn_about_x = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    turned[:3, :3] = turned[:3, :3] @ quarter_turn_about_x

    def reduction_used(*_, **__):
        raise AssertionError('the judge used ik_service to judge')

    for owner, method in ((PinocchioBackend, 'frame_pose'), (PinocchioBackend, 'tip_poses'),
                          (RobotModel, 'to_pinocchio_q'), (RobotModel, 'within_limits'),
                          (RobotModel, '__init__')):
        monkeypatch.setattr(owner, method, reduction_used)
    assert check.reaches(names, theta, targets) == ''
    moved = theta.copy()
    moved[0] += 1e-3
    assert 'misses its target' in check.reaches(names, moved, targets)
    assert 'joint names' in check.reaches(names[::-1], theta[::-1], targets)
    assert 'not 5 finite numbers' in check.reaches(names, theta[:4], targets)
    beyond = theta.copy()
    beyond[1] = model.upper[1] + 1e-6
    assert 'break the limits' in check.reaches(names, beyond, targets)
    assert 'misses its orientation' in check.reaches(names, theta, [(tips[0], _target(turned))])
