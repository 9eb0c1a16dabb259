"""The request pipeline, its error map, option table, robot source and scene store, ROS-free."""

import ast
import math
import pathlib
import subprocess
import sys

from ik_service.collision.scene import Scene
from ik_service.collision.store import SceneStore
from ik_service.core.errors import (
    CollisionUnavailableError,
    InvalidInputError,
    NoClosedFormError,
    NoMovableJointError,
    UnknownFrameError,
    UnknownGroupError,
    UnknownJointError,
    UnknownMethodError,
    UnknownObstacleError,
    URDFError,
)
from ik_service.pipeline import run
from ik_service.pipeline.errors import Code, error_of, RequestError
from ik_service.pipeline.options import FIELDS, ROWS
from ik_service.pipeline.requests import COLLISIONS_AVOID, Context, Request, StampedPose
from ik_service.ros.robot_source import RobotSource
from ik_service.session import RobotSession
from ik_service.solvers import SolverOptions
from ik_testing.robots import three_link_urdf, TWO_LINK_URDF, two_link_xml
import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / 'ik_service'
INTERFACE_MODULES = ('solve_ik', 'solve_path', 'solve_batch', 'solve_all', 'apply_obstacles',
                     'target_pose')
VALUES = {'path.max_step': 0.01, 'path.max_rotation_step': 0.05, 'path.jump_threshold': 0.5,
          'path.velocity_scaling': 1.0, 'path.acceleration_scaling': 1.0,
          'path.max_acceleration': 1.0, 'path.joint_limits_file': '', 'path.max_points': 100000,
          'path.max_waypoints': 10000,
          'batch.max_targets': 10, 'collision.avoid': False, 'collision.padding': 0.0}


def _imports(path):
    """Return the names of the modules a source file imports."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def _loaded_after(statement):
    """Return the modules loaded by a fresh interpreter after `statement`."""
    code = f'import sys; {statement}; print("\\n".join(sys.modules))'
    return subprocess.run([sys.executable, '-c', code], check=True, capture_output=True,
                          text=True).stdout.split()


def test_core_never_imports_reference():
    for path in (PACKAGE / 'core').glob('*.py'):
        assert not [name for name in _imports(path) if name.startswith('ik_service.reference')], \
            path.name
    loaded = _loaded_after('import ik_service.core.model, ik_service.core.urdf, '
                           'ik_service.core.pinocchio_backend, ik_service.core.robots')
    assert 'ik_service.core.urdf' in loaded
    assert not [name for name in loaded if name.startswith('ik_service.reference')]


def test_the_pipeline_imports_no_ros():
    loaded = _loaded_after('import ik_service.pipeline.run, ik_service.pipeline.closed_forms, '
                           'ik_service.pipeline.following, ik_service.collision.store')
    assert 'ik_service.pipeline.run' in loaded
    assert not [name for name in loaded if name.startswith(('rclpy', 'ik_service.ros'))
                or name.endswith('_msgs') or name == 'ik_service_interfaces']


def test_no_interface_module_imports_another():
    for name in INTERFACE_MODULES:
        imported = _imports(PACKAGE / 'ros' / f'{name}.py')
        others = {f'ik_service.ros.{other}' for other in INTERFACE_MODULES if other != name}
        assert not imported & others, name


@pytest.mark.parametrize('exc, code', [
    (UnknownMethodError('simplex', ('newton',)), Code.UNKNOWN_METHOD),
    (NoMovableJointError('no joint'), Code.INVALID_LINK_NAME),
    (UnknownGroupError('legs', ('arm',)), Code.INVALID_GROUP_NAME),
    (UnknownObstacleError('ball', ()), Code.INVALID_OBJECT_NAME),
    (UnknownFrameError('map', ('base',)), Code.FRAME_TRANSFORM_FAILURE),
    (CollisionUnavailableError('no geometry'), Code.COLLISION_CHECKING_UNAVAILABLE),
    (NoClosedFormError('no family'), Code.FAILURE),
    (UnknownJointError('elbow', ('joint1',)), Code.INVALID_REQUEST),
    (InvalidInputError('bad'), Code.INVALID_REQUEST),
    (URDFError('bad'), Code.INVALID_REQUEST),
    (RequestError(Code.INVALID_ROBOT_STATE, 'seed'), Code.INVALID_ROBOT_STATE),
])
def test_every_core_exception_has_one_code_and_keeps_its_message(exc, code):
    assert error_of(exc) == (code, str(exc))


def test_an_unexpected_exception_is_not_mapped():
    assert error_of(ZeroDivisionError('x')) is None


def test_every_code_is_the_interfaces_constant_of_its_name():
    from ik_service_interfaces.action import SolvePath as SolvePathAction
    from ik_service_interfaces.srv import ApplyObstacles, SolveAll, SolveBatch, SolveIK, SolvePath

    for response in (SolveIK.Response, SolvePath.Response, SolvePathAction.Result,
                     SolveBatch.Response, SolveAll.Response, ApplyObstacles.Response):
        names = [name for name in dir(response) if name.isupper()
                 and isinstance(getattr(response, name), int)]
        assert names
        for name in names:
            assert getattr(response, name) == Code[name], (response, name)


@pytest.mark.parametrize('field', sorted(FIELDS))
def test_a_request_field_has_its_parameter_range(field):
    from ik_service.ros.parameters import BY_NAME

    spec = BY_NAME[FIELDS[field].parameter]
    row = ROWS[FIELDS[field].parameter]
    assert spec.option.low == row.low and spec.option.high == row.high
    if row.low is None:
        return
    for value in (row.low, row.high):
        assert FIELDS[field].validate(value) == value and spec.check(value) is None
    for value in (row.low - 1e-3, row.high * 2 + 1, math.nan):
        with pytest.raises(InvalidInputError, match=f'or {FIELDS[field].unset:g} to take'):
            FIELDS[field].validate(value)
        assert spec.check(value) is not None


@pytest.fixture(scope='module')
def session():
    """Return a RobotSession of the bundled two-link arm (no collision geometry)."""
    return RobotSession(two_link_xml())


def _context(session, **values):
    """Return a Context on `session` with the planning values above."""
    return Context(session, {**VALUES, **values}, SolverOptions(orientation_weight=0.0,
                                                                max_restarts=20), None, None)


def _request(**fields):
    """Return a one-target Request at (1.2, 0.5) with `fields`."""
    target = StampedPose(fields.pop('frame', ''), (fields.pop('x', 1.2), 0.5, 0.0),
                         (0.0, 0.0, 0.0, 1.0))
    return Request(targets=(target,), **fields)


def test_a_solve_runs_every_stage_and_returns_the_core_result(session):
    solved = run.solve(_context(session), _request())
    assert solved.result.success and solved.model is session.model


@pytest.mark.parametrize('call, fields, code, words', [
    ('solve', {'tips': ('hand',)}, Code.INVALID_LINK_NAME, "unknown tip frame 'hand'"),
    ('solve', {'frame': 'map'}, Code.FRAME_TRANSFORM_FAILURE, "target: unknown frame_id 'map'"),
    ('solve', {'x': math.nan}, Code.INVALID_REQUEST, 'target: '),
    ('solve', {'seed_names': ('joint1',), 'seed_positions': (0.0,)},
     Code.INVALID_ROBOT_STATE, 'missing joints'),
    ('solve', {'settings': {'method': 'simplex'}}, Code.UNKNOWN_METHOD, 'methods are: '),
    ('solve', {'settings': {'damping': -0.5}}, Code.INVALID_REQUEST,
     'or -1 to take the parameter'),
    ('solve', {'collisions': COLLISIONS_AVOID}, Code.COLLISION_CHECKING_UNAVAILABLE,
     'no <collision> geometry'),
    ('path', {'settings': {'max_step': 20.0}}, Code.INVALID_REQUEST,
     'max_step must be a finite number in [1e-06, 10] [m], got 20.0, or 0 to take'),
    ('path', {'settings': {'velocity_scaling': 1e-4}}, Code.INVALID_REQUEST,
     'velocity_scaling must be a finite number in [0.001, 1]'),
])
def test_a_bad_request_raises_its_code(session, call, fields, code, words):
    with pytest.raises(Exception) as raised:
        getattr(run, call)(_context(session), _request(**fields))
    assert error_of(raised.value)[0] == code
    assert words in str(raised.value)


def test_a_path_takes_the_parameters_where_its_fields_are_unset(session):
    planned = run.path(_context(session, **{'path.max_step': 0.05}),
                       _request(settings={'max_step': 0.0}))
    assert planned.path.reason == 'success'
    single = run.path(_context(session, **{'path.max_step': 5.0}), _request())
    assert len(planned.path.theta) > len(single.path.theta)


def test_no_robot_is_one_answer_everywhere():
    context = Context(None, VALUES, SolverOptions(), None, None)
    for call in (run.solve, run.path, run.batch):
        with pytest.raises(RequestError) as raised:
            call(context, _request())
        assert raised.value.code == Code.NO_ROBOT_MODEL
        assert 'set robot_description or robot_description_file' in str(raised.value)


def _values(**values):
    """Return robot-source parameter values: nothing named, unless given."""
    base = {'robot_description': '', 'robot_description_file': '',
            'robot_description_semantic': '', 'robot_description_semantic_file': '',
            'robot_description_file_max_bytes': 1 << 20, 'base_frame': '', 'tip_frame': '',
            'collision.package_dirs': ''}
    return {**base, **values}


def test_the_robot_source_prefers_the_parameter_then_the_file_then_the_topic():
    source = RobotSource()
    assert source.choose(_values()) is None
    source.topic_urdf, source.topic_srdf = 'topic urdf', 'topic srdf'
    assert source.choose(_values()) == ('topic urdf', 'the robot_description topic',
                                        'topic srdf')
    urdf, where, _ = source.choose(_values(robot_description_file=TWO_LINK_URDF))
    assert where == TWO_LINK_URDF and urdf == two_link_xml()
    assert source.choose(_values(robot_description='xml', robot_description_file=TWO_LINK_URDF,
                                 robot_description_semantic='srdf')) == (
        'xml', 'the robot_description parameter', 'srdf')


def test_a_topic_urdf_is_kept_only_once_it_loads():
    source = RobotSource()
    for text in ('<robot name="broken">', ''):
        with pytest.raises(URDFError):
            source.from_topic(_values(), text)
    assert source.topic_urdf is None
    session = source.from_topic(_values(), three_link_urdf())
    assert session.model.joint_names == ('a', 'b', 'c')
    assert source.load(_values()).model.joint_names == ('a', 'b', 'c')  # the topic's again


def test_a_failed_scene_change_leaves_the_scene_as_it_was():
    published = []
    store = SceneStore(published.append)
    assert store.scene is None and store.ids == []
    assert store.for_robot(('base', 'link1')) == ()
    before = store.scene

    def broken(scene):
        raise InvalidInputError('bad obstacle')

    with pytest.raises(InvalidInputError):
        store.change(broken)
    assert store.scene is before and published == [before]
    assert isinstance(store.change(lambda scene: scene), Scene)


def test_a_new_scene_is_prepared_before_it_is_served():
    store = SceneStore()
    store.for_robot(('base', 'link1'))
    before, seen = store.scene, []

    def prepare(scene):
        seen.append(store.scene)  # while it is prepared, the old scene still serves
        raise InvalidInputError('cannot build')

    with pytest.raises(InvalidInputError):
        store.change(lambda scene: scene.clear(), prepare)
    assert seen == [before] and store.scene is before
    after = store.change(lambda scene: scene.clear(), seen.append)
    assert seen[-1] is after and store.scene is after
