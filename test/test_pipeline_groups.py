"""SRDF groups, joint bounds and forward kinematics in the pipeline, ROS-free, on Panda."""

import os

from ik_service.core.errors import InvalidInputError, UnknownGroupError
from ik_service.core.robots import example_robot_data_dir
from ik_service.pipeline import forward, run
from ik_service.pipeline.errors import Code, RequestError
from ik_service.pipeline.requests import Context, Request, StampedPose
from ik_service.session import RobotSession
from ik_service.solvers import SolverOptions
from ik_testing.judge import matrix_quaternion
import numpy as np
import pytest

PANDA = os.path.join(example_robot_data_dir(), 'panda_description')
URDF = os.path.join(PANDA, 'urdf', 'panda.urdf')
ARM = tuple(f'panda_joint{i}' for i in range(1, 8))
# Panda's SRDF groups and a group of the first six joints only (joint 7 held)
SRDF = ('<robot name="panda"><group name="arm">' + ''.join(
    f'<joint name="{name}"/>' for name in ARM) + '</group><group name="six">' + ''.join(
    f'<joint name="{name}"/>' for name in ARM[:6]) + '</group>'
    '<group name="hand"><joint name="panda_finger_joint1"/></group>'
    '<end_effector name="ee" parent_link="panda_hand_tcp" group="arm"/></robot>')
VALUES = {'path.max_step': 0.01, 'path.max_rotation_step': 0.05, 'path.jump_threshold': 0.5,
          'path.velocity_scaling': 1.0, 'path.acceleration_scaling': 1.0,
          'path.max_acceleration': 1.0, 'path.joint_limits_file': '', 'path.max_points': 100000,
          'batch.max_targets': 10, 'collision.avoid': False, 'collision.padding': 0.0}
OPTIONS = SolverOptions(orientation_weight=1.0, timeout=2.0, max_restarts=100000)


@pytest.fixture(scope='module')
def session():
    """Return a Panda session with the SRDF above, tip panda_link8 (not the group's)."""
    with open(URDF, encoding='utf-8') as stream:
        return RobotSession(stream.read(), 'panda_link0', 'panda_link8', srdf_xml=SRDF)


def _context(session):
    return Context(session, VALUES, OPTIONS, None, None)


def _target(session, theta, tip='panda_hand_tcp'):
    model = session.model_for((tip,))
    pose = session.solver_for(model).backend.frame_pose(np.asarray(theta), tip)
    return StampedPose('', tuple(pose[:3, 3]), tuple(matrix_quaternion(pose[:3, :3])))


def _seeded(theta, **fields):
    return dict(seed_names=ARM, seed_positions=tuple(theta), **fields)


def test_a_group_gives_its_tip_to_a_tip_left_empty(session):
    theta = session.model.mid_configuration() + 0.2
    solved = run.solve(_context(session), Request(
        targets=(_target(session, theta),), group='arm',
        **_seeded(session.model.mid_configuration())))
    assert solved.result.success, solved.result.message
    assert solved.model.tip_frames == ('panda_hand_tcp',)


def test_joints_outside_the_group_are_held_at_their_seed_values(session):
    goal = session.model.mid_configuration() + 0.15
    seed = session.model.mid_configuration()
    seed[6] = goal[6]  # reachable with joint 7 held there
    solved = run.solve(_context(session), Request(
        tips=('panda_hand_tcp',), targets=(_target(session, goal),), group='six',
        **_seeded(seed)))
    assert solved.result.success, solved.result.message
    assert solved.result.theta[6] == seed[6]
    assert solved.model.lower[6] == solved.model.upper[6] == seed[6]
    seed[6] = goal[6] + 1.0  # held elsewhere: the tip cannot get there
    held = run.solve(_context(session), Request(
        tips=('panda_hand_tcp',), targets=(_target(session, goal),), group='six',
        **_seeded(seed)))
    assert held.result.theta[6] == seed[6]


def test_joint_bounds_narrow_the_limits_and_the_answer_keeps_them(session):
    goal = session.model.mid_configuration() + 0.1
    bounds = (('panda_joint1', goal[0] - 0.05, goal[0] + 0.05),)
    solved = run.solve(_context(session), Request(
        targets=(_target(session, goal),), joint_bounds=bounds,
        **_seeded(session.model.mid_configuration() - 0.3)))
    assert solved.result.success, solved.result.message
    assert goal[0] - 0.05 <= solved.result.theta[0] <= goal[0] + 0.05
    again = run.solve(_context(session), Request(
        targets=(_target(session, goal),), joint_bounds=bounds,
        **_seeded(session.model.mid_configuration())))
    assert again.model is solved.model  # the same bounds reuse one model (and its solver)


@pytest.mark.parametrize('fields, code, words', [
    ({'group': 'legs'}, Code.INVALID_GROUP_NAME, 'groups are: arm, hand, six'),
    ({'group': 'hand'}, Code.INVALID_LINK_NAME, "group 'hand' moves none of the joints"),
    ({'joint_bounds': (('panda_finger_joint1', 0.0, 0.01),)}, Code.INVALID_REQUEST,
     'a joint this solve does not move'),
    ({'joint_bounds': (('panda_joint4', 0.5, 0.6),)}, Code.NO_IK_SOLUTION,
     'leaves it no value'),
])
def test_a_bad_group_or_bound_is_refused_with_its_code(session, fields, code, words):
    from ik_service.pipeline.errors import error_of

    request = Request(tips=('panda_hand_tcp',),
                      targets=(_target(session, session.model.mid_configuration()),),
                      **_seeded(session.model.mid_configuration()), **fields)
    with pytest.raises((RequestError, UnknownGroupError)) as caught:
        run.solve(_context(session), request)
    assert error_of(caught.value)[0] == code
    assert words in str(caught.value)


def test_a_robot_without_an_srdf_has_no_groups():
    with open(URDF, encoding='utf-8') as stream:
        bare = RobotSession(stream.read(), 'panda_link0', 'panda_link8')
    with pytest.raises(RequestError) as caught:
        run.solve(_context(bare), Request(targets=(_target(bare, bare.model.mid_configuration()),),
                                          group='arm'))
    assert caught.value.code == Code.INVALID_GROUP_NAME and 'no SRDF' in str(caught.value)


def test_bounds_must_be_ordered(session):
    with pytest.raises(InvalidInputError):
        session.model.bounded(session.model.upper, session.model.lower)


def test_link_poses_are_the_chains_fk_in_any_frame(session):
    theta = session.model.mid_configuration() + 0.3
    request = Request(**_seeded(theta), frame='panda_link3')
    tcp, link3 = forward.link_poses(_context(session), request, ['panda_hand_tcp',
                                                                 'panda_link3'])
    backend = session.solver_for(session.model_for(('panda_hand_tcp',))).backend
    expected = np.linalg.inv(backend.frame_pose(theta, 'panda_link3')) @ backend.frame_pose(
        theta, 'panda_hand_tcp')
    np.testing.assert_allclose(tcp, expected, atol=1e-12)
    np.testing.assert_allclose(link3, np.eye(4), atol=1e-12)
    with pytest.raises(RequestError) as caught:
        forward.link_poses(_context(session), request, ['nowhere'])
    assert caught.value.code == Code.INVALID_LINK_NAME


def test_the_whole_state_covers_every_movable_joint(session):
    model = session.model
    names, positions = forward.whole_state(session, model, model.mid_configuration(),
                                           {'panda_finger_joint1': 0.02, 'unknown': 1.0})
    assert names == list(ARM) + ['panda_finger_joint1', 'panda_finger_joint2']
    assert positions[:7] == model.mid_configuration().tolist() and positions[7] == 0.02
