"""
Tests of the kinematics backends: closed form, NumpyBackend vs Pinocchio, finite differences.

Every test that can runs on both backends: `NumpyBackend` (in-repo, its own URDF reader) and
`PinocchioBackend`. Tolerances are absolute.
"""

import ast
import functools
import math
from pathlib import Path
from types import SimpleNamespace

from ik_service.core import InvalidInputError, RobotModel, UnknownFrameError
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import load_example_robot
from ik_service.core.urdf import parse_urdf
from ik_service.reference.numpy_backend import NumpyBackend
from ik_testing.numeric import central_difference
from ik_testing.robots import TREE
import numpy as np
import pytest


REPO_ROOT = Path(__file__).resolve().parents[1]
TWO_LINK_URDF = REPO_ROOT / 'config' / 'two_link.urdf'
BACKENDS = (NumpyBackend, PinocchioBackend)
ARMS = ('ur5', 'panda', 'xarm7', 'kinova', 'z1')
TREES = ('allegro', 'talos_arms')
# TREE with base 'a' (not the root): j1 above the base and finger_joint locked at references.
TREE_CASES = {
    'tree_two_tips': ('base', ('tool', 'finger'), None),
    'tree_inner_base': ('a', ('tool',), {'j1': 0.4, 'finger_joint': 0.3}),
}
ROBOTS = ARMS + TREES + tuple(TREE_CASES)


@functools.lru_cache(maxsize=None)
def _model(name):
    """Return the RobotModel of an example robot, the 2-link arm or a TREE case (cached)."""
    if name == 'two_link':
        return RobotModel.from_urdf_file(str(TWO_LINK_URDF))
    if name in TREE_CASES:
        return RobotModel.from_urdf_string(TREE, *TREE_CASES[name])
    return load_example_robot(name)


def _log3(rotation):
    """Return the rotation vector (3,) [rad] of `rotation` (3, 3), accurate at small angles."""
    vee = 0.5 * np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                          rotation[1, 0] - rotation[0, 1]])
    sine = np.linalg.norm(vee)
    cosine = 0.5 * (np.trace(rotation) - 1.0)
    if sine == 0.0:
        return np.zeros(3)
    return math.atan2(sine, cosine) / sine * vee


def _fk_differences(backend, theta, h):
    """Return (k, 6, m) central differences of the tip poses: [dp; log3(R+ R-^T)] / 2h."""
    m = theta.shape[0]
    result = np.empty((len(backend.model.tip_frames), 6, m))
    for i in range(m):
        step = np.zeros(m)
        step[i] = h
        plus, minus = backend.tip_poses(theta + step), backend.tip_poses(theta - step)
        for t in range(plus.shape[0]):
            result[t, :3, i] = (plus[t, :3, 3] - minus[t, :3, 3]) / (2 * h)
            result[t, 3:, i] = _log3(plus[t, :3, :3] @ minus[t, :3, :3].T) / (2 * h)
    return result


@pytest.mark.parametrize('backend_class', BACKENDS)
def test_two_link_arm_matches_the_closed_form(backend_class):
    model = _model('two_link')
    assert (model.base_frame, model.tip_frames, model.m) == ('base_link', ('tool0',), 2)
    backend = backend_class(model)
    rng = np.random.default_rng(20)
    for _ in range(100):
        t1, t2 = theta = model.random_configuration(rng)
        c1, s1 = math.cos(t1), math.sin(t1)
        c12, s12 = math.cos(t1 + t2), math.sin(t1 + t2)
        pose = backend.tip_poses(theta)[0]
        np.testing.assert_allclose(pose[:3, 3], [c1 + c12, s1 + s12, 0.0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(pose[:3, :3], [[c12, -s12, 0], [s12, c12, 0], [0, 0, 1]],
                                   rtol=0, atol=1e-12)
        jacobian = backend.tip_jacobians(theta)[0]
        np.testing.assert_allclose(jacobian[:2], [[-s1 - s12, -s12], [c1 + c12, c12]],
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(jacobian[2:], [[0, 0], [0, 0], [0, 0], [1, 1]],
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize('name', ROBOTS)
def test_numpy_backend_matches_pinocchio_to_1e_12(name):
    model = _model(name)
    ours, reference = NumpyBackend(model), PinocchioBackend(model)
    rng = np.random.default_rng(3)
    worst_pose = worst_jacobian = 0.0
    for _ in range(200):
        theta = model.random_configuration(rng)
        poses, jacobians = ours.tip_kinematics(theta)
        expected_poses, expected_jacobians = reference.tip_kinematics(theta)
        np.testing.assert_array_equal(ours.tip_poses(theta), poses)
        np.testing.assert_array_equal(ours.tip_jacobians(theta), jacobians)
        worst_pose = max(worst_pose, np.abs(poses - expected_poses).max())
        worst_jacobian = max(worst_jacobian, np.abs(jacobians - expected_jacobians).max())
    assert poses.shape == (len(model.tip_frames), 4, 4)
    assert jacobians.shape == (len(model.tip_frames), 6, model.m)
    assert worst_pose <= 1e-12
    assert worst_jacobian <= 1e-12


@pytest.mark.parametrize('name', ROBOTS)
def test_frame_pose_of_every_link_matches_pinocchio(name):
    model = _model(name)
    ours, reference = NumpyBackend(model), PinocchioBackend(model)
    rng = np.random.default_rng(4)
    for _ in range(3):
        theta = model.random_configuration(rng)
        for frame in model.frame_names:
            np.testing.assert_allclose(ours.frame_pose(theta, frame),
                                       reference.frame_pose(theta, frame), rtol=0, atol=1e-12)
    tips = ours.tip_poses(theta)
    for t, tip in enumerate(model.tip_frames):
        np.testing.assert_array_equal(ours.frame_pose(theta, tip), tips[t])


# What a derivative is checked against: (the backend's own, its central differences,
# the seed and the number of random configurations).
DERIVATIVES = {
    'jacobian_vs_fk': (lambda backend, theta: backend.tip_jacobians(theta),
                       lambda backend, theta: _fk_differences(backend, theta, 1e-6), 5, 5),
    'second_order_vs_jacobian': (
        lambda backend, theta: backend.tip_jacobian_derivatives(theta),
        lambda backend, theta: central_difference(backend.tip_jacobians, theta, 1e-5), 6, 3),
}


@pytest.mark.parametrize('derivative, name', [
    *[('jacobian_vs_fk', name)
      for name in ('two_link', 'panda', 'kinova', 'allegro', 'tree_two_tips')],
    *[('second_order_vs_jacobian', name)
      for name in ('panda', 'kinova', 'allegro', 'tree_two_tips')]])
@pytest.mark.parametrize('backend_class', BACKENDS)
def test_derivatives_match_central_differences(backend_class, derivative, name):
    """The Jacobians (k, 6, m) and their derivatives (k, 6, m, m), against differences."""
    analytic, differences, seed, draws = DERIVATIVES[derivative]
    model = _model(name)
    backend = backend_class(model)
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        theta = model.random_configuration(rng)
        expected, computed = differences(backend, theta), analytic(backend, theta)
        assert computed.shape == expected.shape == (len(model.tip_frames), 6) + (
            model.m,) * (expected.ndim - 2)
        np.testing.assert_allclose(expected, computed, rtol=0, atol=1e-8)


def _slope(steps, errors):
    """Return the slope of log(error) against log(h), least squares."""
    return np.polyfit(np.log(steps), np.log(errors), 1)[0]


@pytest.mark.parametrize('name', ('two_link', 'panda'))
@pytest.mark.parametrize('backend_class', BACKENDS)
def test_central_difference_error_falls_like_h_squared(backend_class, name):
    model = _model(name)
    backend = backend_class(model)
    theta = model.random_configuration(np.random.default_rng(7))
    jacobian = backend.tip_jacobians(theta)
    derivatives = backend.tip_jacobian_derivatives(theta)
    steps = np.geomspace(1e-1, 1e-4, 7)
    position_errors, rotation_errors, second_order_errors = [], [], []
    for h in steps:
        differences = _fk_differences(backend, theta, h)
        position_errors.append(np.abs(differences[:, :3] - jacobian[:, :3]).max())
        rotation_errors.append(np.abs(differences[:, 3:] - jacobian[:, 3:]).max())
        second_order_errors.append(
            np.abs(central_difference(backend.tip_jacobians, theta, h) - derivatives).max())
    assert 1.8 < _slope(steps, position_errors) < 2.2
    assert 1.8 < _slope(steps, second_order_errors) < 2.2
    # Moving one joint by +-h turns every frame beyond it by exp(+-h [w]): the quotient
    # R+ R-^T is exactly exp(2h [w]), so the rotation part has no truncation error at all.
    assert max(rotation_errors) < 1e-11


def _upstream_columns(model, tip):
    """Return (m,) booleans from the URDF alone: does joint j lie between base and `tip`."""
    chain = {joint.name for joint in parse_urdf(model.urdf_xml).chain(tip, model.base_frame)}
    return np.array([name in chain for name in model.joint_names])


@pytest.mark.parametrize('name', TREES + ('tree_two_tips',))
@pytest.mark.parametrize('backend_class', BACKENDS)
def test_tree_jacobian_is_exactly_zero_off_each_tips_chain(backend_class, name):
    model = _model(name)
    assert len(model.tip_frames) > 1
    upstream = [_upstream_columns(model, tip) for tip in model.tip_frames]
    for t, mask in enumerate(upstream):
        np.testing.assert_array_equal(mask, model.tip_supports[t])
        assert mask.any() and not mask.all()
    backend = backend_class(model)
    rng = np.random.default_rng(8)
    for _ in range(20):
        theta = model.random_configuration(rng)
        jacobians = backend.tip_jacobians(theta)
        derivatives = backend.tip_jacobian_derivatives(theta)
        for t, mask in enumerate(upstream):
            assert np.all(jacobians[t][:, ~mask] == 0.0)
            assert np.all(np.linalg.norm(jacobians[t][:, mask], axis=0) > 0.0)
            assert np.all(derivatives[t][:, ~mask, :] == 0.0)
            assert np.all(derivatives[t][:, :, ~mask] == 0.0)


@pytest.fixture
def panda_numpy():
    """Return a NumpyBackend on the Panda."""
    return NumpyBackend(_model('panda'))


@pytest.mark.parametrize('theta', [np.zeros(6), np.zeros(8), 0.0, [], np.zeros((2, 7))],
                         ids=['short', 'long', 'scalar', 'empty', 'too-many'])
@pytest.mark.parametrize('call', ['tip_poses', 'tip_jacobians', 'tip_kinematics', 'frame_pose'])
def test_wrong_length_theta_is_rejected(panda_numpy, call, theta):
    arguments = (theta, 'panda_link3') if call == 'frame_pose' else (theta,)
    with pytest.raises(InvalidInputError, match='the model has 7 joints: .*panda_joint1'):
        getattr(panda_numpy, call)(*arguments)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('call', ['tip_poses', 'tip_jacobians', 'tip_kinematics', 'frame_pose'])
def test_non_finite_theta_is_rejected(panda_numpy, call, bad):
    theta = np.zeros(7)
    theta[2] = bad
    arguments = (theta, 'panda_link3') if call == 'frame_pose' else (theta,)
    with pytest.raises(InvalidInputError, match=r"not finite at joints \['panda_joint3'\]"):
        getattr(panda_numpy, call)(*arguments)


def test_non_numeric_theta_is_rejected(panda_numpy):
    with pytest.raises(InvalidInputError, match='not a sequence of numbers'):
        panda_numpy.tip_poses(['a'] * 7)


def test_unknown_frame_lists_the_valid_frames(panda_numpy):
    with pytest.raises(UnknownFrameError) as error:
        panda_numpy.frame_pose(np.zeros(7), 'panda_link99')
    message = str(error.value)
    assert message.startswith("unknown frame 'panda_link99'; frames are: ")
    for frame in ('panda_link0', 'panda_link7', 'panda_hand_tcp', 'panda_leftfinger'):
        assert frame in message


def test_unknown_base_or_tip_in_the_model_is_rejected():
    model = _model('panda')
    for field in ('base_frame', 'tip_frames'):
        broken = SimpleNamespace(**{name: getattr(model, name) for name in _USED_FIELDS})
        setattr(broken, field, 'nope' if field == 'base_frame' else ('nope',))
        with pytest.raises(UnknownFrameError, match="unknown frame 'nope'; frames are: panda"):
            NumpyBackend(broken)


def test_bad_input_leaves_the_backend_working(panda_numpy):
    theta = _model('panda').random_configuration(np.random.default_rng(9))
    expected = panda_numpy.tip_kinematics(theta)
    for bad in (np.full(7, math.nan), np.zeros(3)):
        with pytest.raises(InvalidInputError):
            panda_numpy.tip_kinematics(bad)
    for before, after in zip(expected, panda_numpy.tip_kinematics(theta)):
        np.testing.assert_array_equal(before, after)


def test_results_are_not_overwritten_by_later_calls(panda_numpy):
    rng = np.random.default_rng(10)
    first, second = (_model('panda').random_configuration(rng) for _ in range(2))
    poses, jacobians = panda_numpy.tip_kinematics(first)
    frame = panda_numpy.frame_pose(first, 'panda_link4')
    saved = poses.copy(), jacobians.copy(), frame.copy()
    panda_numpy.tip_kinematics(second)
    panda_numpy.frame_pose(second, 'panda_link4')
    for kept, copy in zip((poses, jacobians, frame), saved):
        np.testing.assert_array_equal(kept, copy)


# What NumpyBackend may read from a RobotModel.
_USED_FIELDS = ('urdf_xml', 'joint_names', 'locked_joints', 'base_frame', 'tip_frames',
                'check_joint_vector')


@pytest.mark.parametrize('name', ('kinova', 'tree_inner_base'))
def test_numpy_backend_needs_only_the_choice_of_joints_from_the_model(name):
    model = _model(name)
    bare = SimpleNamespace(**{field: getattr(model, field) for field in _USED_FIELDS})
    ours, full = NumpyBackend(bare), NumpyBackend(model)
    theta = model.random_configuration(np.random.default_rng(11))
    for got, expected in zip(ours.tip_kinematics(theta), full.tip_kinematics(theta)):
        np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize('module', ('reference/numpy_backend.py', 'core/urdf.py',
                                    'reference/cross_check.py'))
def test_the_reference_never_imports_pinocchio(module):
    source = (REPO_ROOT / 'ik_service' / module).read_text(encoding='utf-8')
    imported = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            imported.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module)
    assert imported <= {'dataclasses', 'math', 'os', 'stat', 'time', 'typing',
                        'xml.etree.ElementTree', 'numpy', 'ik_service.core.backend',
                        'ik_service.core.errors', 'ik_service.reference.numpy_backend',
                        'ik_service.core.urdf'}
    assert not any('pinocchio' in name for name in imported)
