"""Closed-form IK on real arms: every solution, checked by Pinocchio's FK and against EAIK."""

import itertools
import math

from ik_service.analytic import Branch, closed_form_for, NoClosedFormError
from ik_service.analytic.chain import Chain
from ik_service.core import InvalidInputError, RobotModel, UnknownJointError
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import pose_error
from ik_service.core.robots import load_example_robot
import numpy as np
import pytest

POSES = 1000
FK_TOLERANCE = 1e-10
SAME = 1e-9


def wrapped(theta):
    """Return angles (n,) wrapped into (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(theta), 2 * np.pi)


def fk_error(backend, theta, target):
    """Return the larger of the position [m] and rotation [rad] errors of theta's FK."""
    error = pose_error(backend.tip_poses(theta)[0], target)
    return max(np.linalg.norm(error[:3]), np.linalg.norm(error[3:]))


class Sample:
    """POSES random configurations of one arm, their FK targets and closed-form solutions."""

    def __init__(self, name, poses=POSES, locked=None, seed=15):
        """Draw the configurations (locked joints at their value) and solve every target."""
        self.model = load_example_robot(name)
        self.backend = PinocchioBackend(self.model)
        self.ik = closed_form_for(self.model, locked)
        rng = np.random.default_rng(seed)
        self.thetas, self.targets, self.solutions = [], [], []
        for _ in range(poses):
            theta = self.model.random_configuration(rng)
            for joint, value in (locked or {}).items():
                theta[self.model.joint_index(joint)] = value
            target = self.backend.tip_poses(theta)[0]
            self.thetas.append(theta)
            self.targets.append(target)
            self.solutions.append(self.ik.solve_all(target, limits=False))


@pytest.fixture(scope='module', params=['ur5', 'ur10', 'z1'])
def sample(request):
    """Return the 1,000-pose sample of one three-parallel arm."""
    return Sample(request.param)


@pytest.fixture(scope='module')
def ur5():
    """Return the closed form of UR5 and its backend."""
    model = load_example_robot('ur5')
    return closed_form_for(model), PinocchioBackend(model)


def test_three_parallel_arms_are_classified(sample):
    assert sample.ik.family == 'three_parallel'


def test_the_original_configuration_is_among_the_solutions(sample):
    for theta, solutions in zip(sample.thetas, sample.solutions):
        gaps = [np.abs(wrapped(s.theta - theta)).max() for s in solutions]
        assert min(gaps) < SAME


def test_the_closest_solution_to_the_original_is_the_original(sample):
    for theta, target in zip(sample.thetas, sample.targets):
        solution = sample.ik.closest(target, theta)
        assert np.abs(solution.theta - theta).max() < SAME


def test_every_solution_reaches_the_target(sample):
    for target, solutions in zip(sample.targets, sample.solutions):
        for solution in solutions:
            assert np.all(np.isfinite(solution.theta))
            assert fk_error(sample.backend, solution.theta, target) < FK_TOLERANCE
            assert solution.position_error < FK_TOLERANCE
            assert solution.orientation_error < FK_TOLERANCE


def test_the_solutions_are_those_of_eaik(sample):
    assert_the_solutions_are_those_of_eaik(sample)


def assert_the_solutions_are_those_of_eaik(sample):
    """Assert that EAIK, on the same joint axes and offsets, finds the same solutions."""
    hp_robot = pytest.importorskip(
        'eaik.IK_HP', reason='EAIK (test-only comparison, requirements.txt) is not '
        'installed').HPRobot
    chain = Chain.of_model(sample.model, sample.backend)
    offsets = np.vstack([chain.points[0], np.diff(chain.points, axis=0),
                         chain.home[:3, 3] - chain.points[-1]])
    eaik = hp_robot(chain.axes, offsets)
    for target, solutions in zip(sample.targets, sample.solutions):
        eaik_target = target.copy()
        eaik_target[:3, :3] = target[:3, :3] @ chain.home[:3, :3].T  # EAIK's tool: R = I at 0
        answer = eaik.IK(eaik_target)
        exact = [q for q, approximate in zip(answer.Q, answer.is_LS) if not approximate]
        assert len(exact) == len(solutions)
        for q in exact:
            assert min(np.abs(wrapped(s.theta - q)).max() for s in solutions) < 1e-8


def test_a_generic_pose_has_eight_distinct_branches(ur5):
    ik, backend = ur5
    target = backend.tip_poses(np.array([0.3, -1.1, 1.4, -0.6, 1.1, 0.4]))[0]
    solutions = ik.solve_all(target, limits=False)
    assert len(solutions) == 8
    assert {s.branch for s in solutions} == {Branch(*signs)
                                             for signs in itertools.product((1, -1), repeat=3)}
    assert str(solutions[0].branch) == 'shoulder+ elbow+ wrist+'
    assert not any(s.singular for s in solutions)


def test_every_in_limit_equivalent_angle_is_enumerated(ur5):
    ik, backend = ur5
    model = ik.model
    rng = np.random.default_rng(3)
    for _ in range(20):
        theta = model.random_configuration(rng)
        target = backend.tip_poses(theta)[0]
        expected = 0
        for branch in ik.solve_all(target, limits=False):
            per_joint = [sum(model.lower[i] <= angle + 2 * np.pi * k <= model.upper[i]
                             for k in range(-3, 4)) for i, angle in enumerate(branch.theta)]
            expected += math.prod(per_joint)
        solutions = ik.solve_all(target)
        assert len(solutions) == expected
        assert len({tuple(np.round(s.theta, 9)) for s in solutions}) == expected
        assert all(model.within_limits(s.theta) for s in solutions)
        assert min(np.abs(s.theta - theta).max() for s in solutions) < SAME


def test_solutions_sort_by_distance_to_the_seed(ur5):
    ik, backend = ur5
    target = backend.tip_poses(np.array([0.3, -1.1, 1.4, -0.6, 1.1, 0.4]))[0]
    seed = np.array([2.0, -2.0, -1.0, 1.0, -1.0, 3.0])
    solutions = ik.solve_all(target, seed=seed)
    distances = [np.linalg.norm(s.theta - seed) for s in solutions]
    assert distances == sorted(distances)
    closest = ik.closest(target, seed)
    assert np.allclose(closest.theta, solutions[0].theta, atol=1e-12)


def test_out_of_limit_solutions_are_dropped_on_z1():
    model = load_example_robot('z1')
    ik, backend = closed_form_for(model), PinocchioBackend(model)
    rng = np.random.default_rng(5)
    dropped = 0
    for _ in range(50):
        target = backend.tip_poses(model.random_configuration(rng))[0]
        in_limits = ik.solve_all(target)
        assert all(model.within_limits(s.theta) for s in in_limits)
        dropped += len(ik.solve_all(target, limits=False)) > len(in_limits)
    assert dropped > 0


def test_a_wrist_aligned_pose_gives_a_finite_verified_set(ur5):
    ik, backend = ur5
    theta = np.array([0.3, -1.0, 1.2, 0.4, 0.0, 0.5])   # wrist_2 = 0: axes 4 and 6 parallel
    target = backend.tip_poses(theta)[0]
    solutions = ik.solve_all(target, seed=theta)
    assert 0 < len(solutions) < 1000
    assert any(s.singular for s in solutions)
    for solution in solutions:
        assert np.all(np.isfinite(solution.theta))
        assert fk_error(backend, solution.theta, target) < FK_TOLERANCE
    closest = ik.closest(target, theta)
    assert fk_error(backend, closest.theta, target) < FK_TOLERANCE
    assert np.linalg.norm(closest.theta - theta) < 1e-6


def test_a_stretched_arm_gives_a_finite_verified_set(ur5):
    ik, backend = ur5
    theta = np.array([0.3, -1.0, 0.0, 0.4, 0.9, 0.5])   # elbow = 0: the arm stretched out
    target = backend.tip_poses(theta)[0]
    solutions = ik.solve_all(target, limits=False)
    assert 0 < len(solutions) <= 8
    assert any(s.branch.elbow == 0 for s in solutions)
    for solution in solutions:
        assert np.all(np.isfinite(solution.theta))
        assert fk_error(backend, solution.theta, target) < FK_TOLERANCE
    assert min(np.abs(wrapped(s.theta - theta)).max() for s in solutions) < 1e-6


def test_an_unreachable_pose_has_no_solution(ur5):
    ik, _ = ur5
    target = np.eye(4)
    target[:3, 3] = (5.0, 0.0, 0.0)
    assert len(ik.solve_all(target)) == 0
    assert ik.closest(target, np.zeros(6)) is None


def test_absurd_targets_have_no_solution(ur5):
    ik, _ = ur5
    huge = np.eye(4)
    huge[:3, 3] = 1e300
    assert len(ik.solve_all(huge)) == 0 and ik.closest(huge, np.zeros(6)) is None
    skewed = np.eye(4)
    skewed[0, 1] = 0.5    # not a rotation: no FK reaches it
    assert len(ik.solve_all(skewed, limits=False)) == 0


def test_a_malformed_target_or_seed_is_rejected(ur5):
    ik, _ = ur5
    with pytest.raises(InvalidInputError):
        ik.solve_all(np.full((4, 4), np.nan))
    with pytest.raises(InvalidInputError):
        ik.solve_all(np.eye(3))
    with pytest.raises(InvalidInputError):
        ik.closest(np.eye(4), np.zeros(5))
    with pytest.raises(InvalidInputError):
        ik.closest(np.eye(4), np.full(6, np.inf))


def test_kinova_jaco2_spherical_is_a_spherical_wrist_with_continuous_joints():
    # j2s6s200, the spherical-wrist Jaco2 of example-robot-data (EAIK classifies it so too)
    sample = Sample('kinova', poses=100)
    assert sample.ik.family == 'spherical_wrist'
    assert_the_solutions_are_those_of_eaik(sample)
    model = sample.model
    for theta, target, solutions in zip(sample.thetas, sample.targets, sample.solutions):
        assert min(np.abs(wrapped(s.theta - theta)).max() for s in solutions) < SAME
        seed = theta + 2 * np.pi * np.array([1, 0, 0, -1, 0, 2])   # continuous joints 1, 4, 6
        for solution in sample.ik.solve_all(target, seed=seed):
            assert model.within_limits(solution.theta)
            assert np.all(np.abs(solution.theta - seed)[[0, 3, 5]] <= np.pi + 1e-12)
            assert fk_error(sample.backend, solution.theta, target) < FK_TOLERANCE


def test_panda_with_joint_7_locked_is_a_spherical_shoulder():
    sample = Sample('panda', poses=100, locked={'panda_joint7': 0.3})
    assert sample.ik.family == 'spherical_shoulder'
    seven = sample.model.joint_index('panda_joint7')
    for theta, target, solutions in zip(sample.thetas, sample.targets, sample.solutions):
        assert min(np.abs(wrapped(s.theta - theta)).max() for s in solutions) < SAME
        for solution in solutions:
            assert solution.theta[seven] == 0.3
            assert fk_error(sample.backend, solution.theta, target) < FK_TOLERANCE


def test_panda_without_a_locked_joint_is_refused():
    with pytest.raises(NoClosedFormError, match='lock 1 with locked'):
        closed_form_for(load_example_robot('panda'))


def test_panda_with_joint_1_locked_has_no_closed_form():
    with pytest.raises(NoClosedFormError, match='no closed form for the chain'):
        closed_form_for(load_example_robot('panda'), locked={'panda_joint1': 0.0})


def test_a_curved_wrist_arm_is_refused():
    # A Jaco2 j2n6s-like arm: wrist axes tilted 60 degrees with offsets, so that neither
    # three axes meet nor three are parallel.
    joints = [((0, 0, 0.15), (0, 0, 0), (0, 0, 1)),
              ((0, 0, 0.12), (1.5708, 0, 0), (0, 0, 1)),
              ((0.41, 0, 0), (3.1416, 0, 0), (0, 0, 1)),
              ((0.2, 0, -0.01), (1.5708, 0, 0), (0, 0, 1)),
              ((0, -0.1, -0.08), (1.0472, 0, 0), (0, 0, 1)),
              ((0, -0.1, -0.08), (1.0472, 0, 0), (0, 0, 1))]
    links = ''.join(f'<link name="l{i}"/>' for i in range(7))
    body = ''.join(
        f'<joint name="j{i + 1}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/>'
        f'<axis xyz="{" ".join(map(str, axis))}"/>'
        '<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
        for i, (xyz, rpy, axis) in enumerate(joints))
    model = RobotModel.from_urdf_string(f'<robot name="curved">{links}{body}</robot>',
                                        'l0', 'l6')
    with pytest.raises(NoClosedFormError, match='spherical_wrist'):
        closed_form_for(model)


def test_several_tips_are_refused():
    with pytest.raises(NoClosedFormError, match='one tip frame'):
        closed_form_for(load_example_robot('allegro'))


def test_a_locked_joint_must_exist_and_be_within_its_limits():
    model = load_example_robot('panda')
    with pytest.raises(UnknownJointError):
        closed_form_for(model, locked={'elbow': 0.0})
    with pytest.raises(InvalidInputError, match='within its limits'):
        closed_form_for(model, locked={'panda_joint7': 4.0})


@pytest.mark.parametrize('name', ['ur5', 'z1', 'kinova'])
def test_the_chain_read_from_the_model_has_the_model_fk(name):
    model = load_example_robot(name)
    backend = PinocchioBackend(model)
    chain = Chain.of_model(model, backend)
    rng = np.random.default_rng(7)
    for _ in range(20):
        theta = model.random_configuration(rng)
        assert np.abs(chain.tip_pose(theta) - backend.tip_poses(theta)[0]).max() < 1e-12
        inverted = chain.inverted()
        assert np.abs(inverted.tip_pose(theta[::-1])
                      - np.linalg.inv(backend.tip_poses(theta)[0])).max() < 1e-12
