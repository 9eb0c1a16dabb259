"""Loading a robot session: the cross-check against the reference, bounded caches, seeds."""

import itertools
import os

from ik_service.core import KinematicsMismatchError, RobotModel, URDFError
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import example_robot, example_robot_data_dir, EXAMPLE_ROBOTS
from ik_service.core.urdf import parse_urdf, read_urdf_file
from ik_service.reference.cross_check import cross_check, TOLERANCE
from ik_service.session import RobotSession
from ik_service.solvers import IKTarget
import numpy as np
import pytest

ARM = ('<robot name="arm"><link name="base"/><link name="a"/><link name="b"/>'
       '<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>'
       '<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
       '<joint name="j2" type="revolute"><parent link="a"/><child link="b"/>'
       '<origin xyz="1 0 0"/><axis xyz="AXIS"/>'
       '<limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>')


@pytest.mark.parametrize('name', sorted(EXAMPLE_ROBOTS))
def test_every_example_robot_loads_with_pinocchio_and_the_reference_in_agreement(name):
    path, base, tips = example_robot(name)
    session = RobotSession(read_urdf_file(path), base, tips[0], path)
    agreement = session.agreement
    assert agreement.fk_error <= TOLERANCE and agreement.jacobian_error <= TOLERANCE
    assert agreement.links == len(session.urdf_tree.links) and agreement.samples >= 1


def test_a_robot_the_two_readers_take_differently_is_refused_naming_the_joint():
    model = RobotModel(ARM.replace('AXIS', '0 0 1'))
    read_otherwise = parse_urdf(ARM.replace('AXIS', '0 1 0'))
    with pytest.raises(KinematicsMismatchError, match="worst at joint 'j2'") as raised:
        cross_check(model, PinocchioBackend(model), read_otherwise)
    assert raised.value.joint == 'j2' and raised.value.fk_error > 0.1
    assert isinstance(raised.value, URDFError), 'a refusal like any other bad URDF'


def test_model_and_solver_caches_stay_bounded_and_keep_the_default():
    path = os.path.join(example_robot_data_dir(), 'pr2_description/urdf/pr2.urdf')
    session = RobotSession(read_urdf_file(path), 'base_link', 'r_wrist_roll_link',
                           cache_size=3)
    tips = ('l_wrist_roll_link', 'r_elbow_flex_link', 'l_elbow_flex_link', 'head_tilt_link',
            'torso_lift_link', 'r_shoulder_lift_link')
    kept = []
    for combination in itertools.permutations(tips, 2):
        model = session.model_for(combination)
        solver = session.solver_for(model)
        kept.append((combination, model))
        result = solver.solve([IKTarget(tip, pose) for tip, pose in
                               zip(combination, PinocchioBackend(model).tip_poses(
                                   model.mid_configuration()))],
                              seed=model.mid_configuration())
        assert result.success, result.reason
    assert len(session._models) == 3
    assert len(session._local.solvers) <= 4
    assert session.model_for(session.model.tip_frames) is session.model
    recent, oldest = kept[-1], kept[0]
    assert session.model_for(recent[0]) is recent[1], 'the most recent is kept'
    assert session.model_for(oldest[0]) is not oldest[1], 'the oldest was forgotten'


def test_far_continuous_seeds_are_reduced_and_near_ones_kept():
    path, base, tips = example_robot('kinova')
    model = RobotModel(read_urdf_file(path), base, tips)
    continuous = [i for i, kind in enumerate(model.joint_types) if kind == 'continuous']
    assert len(continuous) == 3
    theta = model.mid_configuration()
    theta[continuous[0]] = 1e300
    theta[continuous[-1]] = 4 * np.pi + 0.25  # two turns: kept, the answer unwraps to it
    reduced = model.reduce_turns(theta)
    assert -np.pi <= reduced[continuous[0]] < np.pi
    assert reduced[continuous[-1]] == theta[continuous[-1]]
    untouched = model.mid_configuration()
    assert model.reduce_turns(untouched) is untouched
