"""
Collision-aware IK without ROS: real Panda meshes and SRDF, real scenes, independent checks.

The judge of every "collision-free" is `independent_collision` (ik_testing.collision_judge):
Pinocchio's model of the whole URDF (no reduction), its own GeometryModel from the URDF and
the SRDF, obstacles hung on the world, and coal's check: nothing of ik_service.collision
is used there.
"""

import os

from ik_service.collision import CollisionChecker, Obstacle, RobotGeometry, Scene, Shape
from ik_service.collision.scene import MAX_MESH_TRIANGLES, MAX_MESH_VERTICES, MAX_SCENE_TRIANGLES
from ik_service.core.errors import (
    CollisionGeometryError,
    InvalidInputError,
    UnknownFrameError,
    UnknownObstacleError,
)
from ik_service.core.model import build_full_model, RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import example_robot_data_dir
from ik_service.core.urdf import parse_urdf
from ik_service.solvers import IKTarget, Solver, SolverOptions
from ik_service.solvers.result import IN_COLLISION
from ik_testing.collision_judge import independent_collision, PANDA_SRDF, PANDA_URDF, SHARE
import numpy as np
import pinocchio as pin
import pytest

ROBOTS = example_robot_data_dir()
OPTIONS = SolverOptions(orientation_weight=1.0, timeout=0.5, max_restarts=100000)


def _translation(x, y, z):
    pose = np.eye(4)
    pose[:3, 3] = (x, y, z)
    return pose


def _read(path, xml=None):
    """Return (URDFModel, Pinocchio's whole-URDF model) of a URDF file (or of its text)."""
    xml = open(path).read() if xml is None else xml
    tree = parse_urdf(xml)
    return tree, build_full_model(xml, tree)


@pytest.fixture(scope='module')
def panda_geometry():
    """Return (model, RobotGeometry with the SRDF, backend) of Panda."""
    tree, full = _read(PANDA_URDF)
    geometry = RobotGeometry(tree, full, PANDA_URDF, (), open(PANDA_SRDF).read())
    model = RobotModel(open(PANDA_URDF).read(), tree=tree, full=full)
    return model, geometry, PinocchioBackend(model)


def test_panda_with_its_srdf_is_free_at_its_mid_configuration(panda_geometry):
    model, geometry, _ = panda_geometry
    assert geometry.pair_rule == 'srdf' and geometry.has_geometry
    checker = CollisionChecker(model, geometry.for_model(model), Scene(model.frame_names), 0.0)
    assert checker.pairs == 44
    assert checker.colliding_pairs(model.mid_configuration()) == ()
    assert not independent_collision(model, model.mid_configuration(), [])


def test_a_folded_panda_collides_with_itself_and_the_pair_is_named(panda_geometry):
    model, geometry, _ = panda_geometry
    checker = CollisionChecker(model, geometry.for_model(model), Scene(model.frame_names), 0.0)
    rng = np.random.default_rng(0)
    colliding = next(theta for theta in (model.random_configuration(rng) for _ in range(500))
                     if independent_collision(model, theta, []))
    pairs = checker.colliding_pairs(colliding)
    assert pairs
    pair = checker.describe(pairs[0])
    assert ' vs ' in pair
    assert all(side in model.frame_names for side in pair.split(' vs '))


def test_without_an_srdf_only_adjacent_links_are_left_out(panda_geometry):
    model, with_srdf, _ = panda_geometry
    tree, full = _read(PANDA_URDF)
    geometry = RobotGeometry(tree, full, PANDA_URDF)
    assert geometry.pair_rule == 'adjacent' and 'no SRDF' in geometry.summary
    objects = geometry.geometry_model.geometryObjects
    for pair in geometry.geometry_model.collisionPairs:
        a, b = objects[pair.first].parentJoint, objects[pair.second].parentJoint
        assert a != b and full.parents[a] != b and full.parents[b] != a
    assert len(geometry.geometry_model.collisionPairs) > len(
        with_srdf.geometry_model.collisionPairs)


def test_a_missing_mesh_is_an_error_naming_the_link_and_the_path(tmp_path):
    xml = open(PANDA_URDF).read().replace('meshes/collision/link4.stl', 'meshes/nowhere.stl')
    path = tmp_path / 'panda.urdf'
    path.write_text(xml)
    with pytest.raises(CollisionGeometryError) as error:
        RobotGeometry(*_read(path, xml), str(path), package_dirs=[SHARE])
    assert "link 'panda_link4'" in str(error.value)
    assert 'meshes/nowhere.stl' in str(error.value)


def test_suspect_pairs_are_checked_first_and_a_free_answer_gets_every_pair(panda_geometry):
    model, geometry, _ = panda_geometry
    scene = Scene(model.frame_names).add(Obstacle.of(
        'box', 'panda_link0', _translation(0.45, 0.0, 0.35),
        [Shape.of('box', (0.15, 0.15, 0.15))]))
    checker = CollisionChecker(model, geometry.for_model(model), scene, 0.0)
    rng = np.random.default_rng(2)
    seen = {'subset': 0, 'free': 0}
    for _ in range(300):
        theta = model.random_configuration(rng)
        pairs = checker.colliding_pairs(theta)
        everything = tuple(range(checker.pairs))
        if pairs:
            assert checker.colliding_pairs(theta, pairs[:1]) == pairs[:1]
            others = tuple(p for p in everything if p not in pairs)
            assert checker.colliding_pairs(theta, others[:3]) == pairs  # no suspect hit
            seen['subset'] += 1
        else:
            assert checker.colliding_pairs(theta, everything[:5]) == ()
            seen['free'] += 1
    assert seen['subset'] >= 5 and seen['free'] >= 5


def test_bad_obstacles_are_refused_with_the_reason(panda_geometry):
    model = panda_geometry[0]
    scene = Scene(model.frame_names)
    box = [Shape.of('box', (0.1, 0.1, 0.1))]
    nan_pose = _translation(np.nan, 0, 0)
    with pytest.raises(InvalidInputError, match='not finite'):
        Obstacle.of('a', 'panda_link0', nan_pose, box)
    for size in (0.0, -0.1, np.inf):
        with pytest.raises(InvalidInputError, match='must be a finite size'):
            Shape.of('box', (0.1, size, 0.1))
    with pytest.raises(InvalidInputError, match='a sphere has 1 dimensions'):
        Shape.of('sphere', (0.1, 0.1))
    with pytest.raises(InvalidInputError, match="unknown kind 'pyramid'"):
        Shape.of('pyramid', (0.1,))
    with pytest.raises(UnknownFrameError, match="unknown frame 'table_link'"):
        scene.add(Obstacle.of('a', 'table_link', np.eye(4), box))
    scene = scene.add(Obstacle.of('a', 'panda_link0', np.eye(4), box))
    with pytest.raises(UnknownObstacleError, match="unknown obstacle 'b'; obstacles are: a"):
        scene.remove('b')
    with pytest.raises(UnknownObstacleError):
        scene.move('b', 'panda_link0', np.eye(4))
    assert scene.ids == ('a',) and scene.remove('a').ids == () and scene.clear().ids == ()


def _scene_and_judge(model):
    """Return (Scene, the independent judge's obstacle list) of a table and a box."""
    import coal

    # the table top 25 mm under the base: more than the padding tested, as every pair the
    # joints cannot move (link0 on the table) is left out of the checks
    table_pose, box_pose = _translation(0.0, 0.0, -0.05), _translation(0.45, 0.0, 0.35)
    scene = Scene(model.frame_names).add(Obstacle.of(
        'table', 'panda_link0', table_pose, [Shape.of('box', (2.0, 2.0, 0.05))])).add(
        Obstacle.of('box', 'panda_link0', box_pose, [Shape.of('box', (0.15, 0.15, 0.15))]))
    judge = [('table', table_pose, coal.Box(2.0, 2.0, 0.05)),
             ('box', box_pose, coal.Box(0.15, 0.15, 0.15))]
    return scene, judge


def test_every_avoiding_success_in_a_fuzz_is_collision_free(table_and_box):
    model, backend, solver, judge, checker = table_and_box
    rng = np.random.default_rng(11)
    successes = plain_colliding = changed = 0
    for _ in range(120):
        theta = model.random_configuration(rng)
        target = backend.tip_poses(theta)[0]
        seed = model.random_configuration(rng)
        plain = solver.solve(target, seed, OPTIONS)
        avoiding = solver.solve(target, seed, OPTIONS, collisions=checker)
        colliding = plain.success and independent_collision(model, plain.theta, judge)
        plain_colliding += colliding
        if avoiding.success:
            successes += 1
            assert not independent_collision(model, avoiding.theta, judge), avoiding.message
            assert avoiding.position_error <= OPTIONS.position_tolerance
            assert 'collision-free' in avoiding.note
            changed += colliding
        else:
            assert avoiding.reason == IN_COLLISION or not plain.success, avoiding.message
    assert plain_colliding >= 5  # the scene matters: plain answers do collide
    assert changed >= 1 and successes >= 90


def test_a_pose_only_colliding_configurations_reach_is_refused_naming_the_pair(panda_geometry):
    model, geometry, backend = panda_geometry
    theta = model.mid_configuration()
    tip = backend.tip_poses(theta)[0]
    hand = backend.frame_pose(theta, 'panda_hand')
    ball = Obstacle.of('ball', 'panda_link0', _translation(*hand[:3, 3]),
                       [Shape.of('sphere', (0.03,))])
    checker = CollisionChecker(model, geometry.for_model(model),
                               Scene(model.frame_names).add(ball), 0.0)
    result = Solver(backend).solve(tip, theta, OPTIONS.replace(timeout=0.05),
                                   collisions=checker)
    assert not result.success and result.reason == IN_COLLISION
    assert "vs obstacle 'ball'" in result.message
    assert result.position_error <= OPTIONS.position_tolerance  # the pose was reached


@pytest.fixture(scope='module')
def table_and_box(panda_geometry):
    """Return (model, backend, Solver, the judge's obstacles, a checker at padding 0)."""
    model, geometry, backend = panda_geometry
    scene, judge = _scene_and_judge(model)
    return (model, backend, Solver(backend), judge,
            CollisionChecker(model, geometry.for_model(model), scene, 0.0))


def free_targets(model, backend, judge, seed, count):
    """Yield the tcp poses (4, 4) of the collision-free ones of `count` random configurations."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        theta = model.random_configuration(rng)
        if not independent_collision(model, theta, judge):
            yield backend.tip_poses(theta)[0]


def test_a_colliding_answer_gets_a_collision_free_branch_when_one_exists(table_and_box):
    model, backend, solver, judge, checker = table_and_box
    found = 0
    for pose in free_targets(model, backend, judge, 5, 400):
        target = IKTarget(model.tip_frames[0], pose)
        mid = model.mid_configuration()
        plain = solver.solve(target, mid, OPTIONS)
        if not (plain.success and independent_collision(model, plain.theta, judge)):
            continue
        avoiding = solver.solve(target, mid, OPTIONS, collisions=checker)
        assert avoiding.success, avoiding.message  # theta itself is a free branch
        assert not independent_collision(model, avoiding.theta, judge)
        found += 1
        if found == 3:
            break
    assert found == 3


def test_padding_keeps_the_clearance(panda_geometry, table_and_box):
    model, backend, solver, judge, _ = table_and_box
    scene = _scene_and_judge(model)[0]
    padded = CollisionChecker(model, panda_geometry[1].for_model(model), scene, 0.02)
    rng = np.random.default_rng(8)
    checked = 0
    for _ in range(40):
        target = backend.tip_poses(model.random_configuration(rng))[0]
        result = solver.solve(target, model.mid_configuration(), OPTIONS, collisions=padded)
        if result.success:
            assert not independent_collision(model, result.theta, judge, padding=0.02)
            checked += 1
    assert checked >= 20


def test_a_line_through_an_obstacle_stops_where_it_meets_it(panda_geometry):
    from ik_service.solvers import solve_path

    model, geometry, backend = panda_geometry
    start_theta = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    start = backend.tip_poses(start_theta)[0]
    waypoints = []
    for offset in (0.1, 0.2, 0.3):
        waypoint = start.copy()
        waypoint[:3, 3] += [0.0, offset, 0.0]
        waypoints.append(waypoint)
    options = OPTIONS.replace(timeout=0.2)
    free = solve_path(backend, waypoints, start_theta, options, max_step=0.01,
                      jump_threshold=0.2)
    assert free.fraction == 1.0, free.message
    # a post on the line at 0.25 m: the hand, 0.2 m wide, meets it on the second segment
    post_position = start[:3, 3] + [0.0, 0.25, 0.0]
    post = Obstacle.of('post', 'panda_link0', _translation(*post_position),
                       [Shape.of('cylinder', (0.3, 0.02))])
    checker = CollisionChecker(model, geometry.for_model(model),
                               Scene(model.frame_names).add(post), 0.0)
    blocked = solve_path(backend, waypoints, start_theta, options, max_step=0.01,
                         jump_threshold=0.2, collisions=checker)
    assert blocked.reason in (IN_COLLISION, 'jump'), blocked.message
    assert blocked.failed_waypoint == 1 and 0.3 < blocked.fraction < 0.5, blocked.message
    for theta in blocked.theta[1:]:
        assert checker.colliding_pairs(theta) == ()
    if blocked.reason == IN_COLLISION:
        assert "vs obstacle 'post'" in blocked.message


@pytest.mark.parametrize('relative, geometries', [
    ('ur_description/urdf/ur5_robot.urdf', 8),
    ('baxter_description/urdf/baxter.urdf', 41),
    ('talos_data/robots/talos_full_v2.urdf', 52),  # writes package:///example-robot-data/...
])
def test_example_robot_data_meshes_resolve_from_the_folders_above_the_urdf(relative,
                                                                           geometries):
    path = os.path.join(ROBOTS, relative)
    geometry = RobotGeometry(*_read(path), path)  # no package_dirs: found above the file
    assert geometry.geometry_model.ngeoms == geometries
    assert geometry.pair_rule == 'adjacent' and len(geometry.geometry_model.collisionPairs) > 0


def test_every_success_in_a_fuzz_of_targets_and_obstacles_is_collision_free(panda_geometry):
    import coal

    model, geometry, backend = panda_geometry
    robot_geometry = geometry.for_model(model)
    solver = Solver(backend)
    rng = np.random.default_rng(23)
    options = OPTIONS.replace(timeout=0.05)
    outcomes = {'free': 0, IN_COLLISION: 0, 'other': 0}
    for case in range(60):
        scene, judge = Scene(model.frame_names), []
        for index in range(int(rng.integers(1, 4))):
            pose = np.eye(4)
            pose[:3, :3] = pin.exp3(rng.uniform(-np.pi, np.pi, 3))
            pose[:3, 3] = rng.uniform((-0.7, -0.7, 0.0), (0.7, 0.7, 1.0))
            kind = ('box', 'sphere', 'cylinder')[index % 3]
            if kind == 'box':
                size = tuple(rng.uniform(0.05, 0.3, 3))
                shape = coal.Box(*size)
            elif kind == 'sphere':
                size = (rng.uniform(0.03, 0.15),)
                shape = coal.Sphere(size[0])
            else:
                size = (rng.uniform(0.1, 0.5), rng.uniform(0.02, 0.1))
                shape = coal.Cylinder(size[1], size[0])
            scene = scene.add(Obstacle.of(f'o{index}', 'panda_link0', pose,
                                          [Shape.of(kind, size)]))
            judge.append((f'o{index}', pose, shape))
        checker = CollisionChecker(model, robot_geometry, scene, 0.0)
        target = backend.tip_poses(model.random_configuration(rng))[0]
        result = solver.solve(target, model.mid_configuration(), options, collisions=checker)
        if result.success:
            assert not independent_collision(model, result.theta, judge), (case, result.message)
            outcomes['free'] += 1
        else:
            outcomes[IN_COLLISION if result.reason == IN_COLLISION else 'other'] += 1
    assert outcomes['free'] >= 30 and outcomes[IN_COLLISION] >= 1, outcomes


def test_a_batch_keeps_clear_and_changes_only_the_colliding_answers(table_and_box):
    from ik_service.solvers import solve_batch

    model, backend, _, judge, checker = table_and_box
    rng = np.random.default_rng(31)
    poses = np.array([backend.tip_poses(model.random_configuration(rng))[0]
                      for _ in range(200)])
    plain = solve_batch(backend, poses, None, OPTIONS)
    clear = solve_batch(backend, poses, None, OPTIONS, collisions=checker)
    colliding = [i for i in np.flatnonzero(plain.success)
                 if independent_collision(model, plain.theta[i], judge)]
    assert len(colliding) >= 2  # the scene matters for these targets
    for i in range(len(poses)):
        if clear.success[i]:
            assert not independent_collision(model, clear.theta[i], judge)
        if i not in colliding and plain.success[i]:
            np.testing.assert_array_equal(clear.theta[i], plain.theta[i])
        if i in colliding:
            assert clear.success[i] or clear.reasons[i] == IN_COLLISION
            if clear.success[i]:
                assert not np.array_equal(clear.theta[i], plain.theta[i])


def _box_mesh(half):
    """Return (vertices (8, 3), triangles (12, 3)) of a box of half-extents half (3,) [m]."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return corners, np.array(faces)


def _checker(model, geometry, scene):
    return CollisionChecker(model, geometry.for_model(model), scene, 0.0)


@pytest.mark.parametrize('shape', ['cone', 'mesh'])
def test_cones_and_meshes_collide_where_they_are_and_not_elsewhere(panda_geometry, shape):
    model, geometry, backend = panda_geometry
    theta = model.mid_configuration()
    hand = backend.tip_poses(theta)[0]
    made = (Shape.of('cone', (0.2, 0.1)) if shape == 'cone'
            else Shape.mesh(*_box_mesh(np.array([0.1, 0.1, 0.1]))))
    scene = Scene(model.frame_names).add(Obstacle.of('thing', 'panda_link0', hand, [made]))
    checker = _checker(model, geometry, scene)
    assert any("obstacle 'thing'" in checker.describe(p) for p in checker.colliding_pairs(theta))
    away = hand.copy()
    away[:3, 3] += [2.0, 0.0, 0.0]
    assert not _checker(model, geometry, scene.move('thing', 'panda_link0', away)
                        ).colliding_pairs(theta)


def test_bad_meshes_are_refused_with_the_bound_or_the_reason():
    vertices, triangles = _box_mesh(np.array([0.1, 0.1, 0.1]))
    with pytest.raises(InvalidInputError, match='a triangle names vertex 8'):
        Shape.mesh(vertices, np.vstack([triangles, [[0, 1, 8]]]))
    with pytest.raises(InvalidInputError, match='vertices must be .V, 3.'):
        Shape.mesh(vertices[:, :2], triangles)
    with pytest.raises(InvalidInputError, match='finite'):
        Shape.mesh(np.where(vertices > 0, np.nan, vertices), triangles)
    many = np.zeros((MAX_MESH_TRIANGLES + 1, 3), dtype=int)
    with pytest.raises(InvalidInputError, match=f'at most {MAX_MESH_VERTICES} and'):
        Shape.mesh(vertices, many)
    big = Shape.mesh(vertices, np.zeros((MAX_MESH_TRIANGLES, 3), dtype=int))
    scene = Scene(['base']).add(Obstacle.of('a', 'base', np.eye(4), [big]))
    scene = scene.add(Obstacle.of('b', 'base', np.eye(4), [big]))
    with pytest.raises(InvalidInputError, match=f'at most {MAX_SCENE_TRIANGLES}'):
        scene.add(Obstacle.of('c', 'base', np.eye(4), [big]))


def test_an_attached_object_may_touch_its_touch_links_and_hits_the_world(panda_geometry):
    model, geometry, backend = panda_geometry
    theta = model.mid_configuration()
    # a ball held in the hand, big enough to reach the links behind the wrist
    ball = Obstacle.of('ball', 'panda_link0', np.eye(4), [Shape.of('sphere', (0.15,))])
    scene = Scene(model.frame_names).add(ball)
    held = scene.attach('ball', 'panda_hand', np.eye(4))
    checker = _checker(model, geometry, held)
    touched = {checker.describe(p).split(' vs ')[0] for p in checker.colliding_pairs(theta)}
    assert touched and 'panda_hand' not in touched  # it moves with the hand, may touch it
    gripped = scene.attach('ball', 'panda_hand', np.eye(4), touch_links=sorted(touched))
    assert gripped.obstacle('ball').touch_links == {'panda_hand', *touched}
    alone = _checker(model, geometry, gripped)
    assert not alone.colliding_pairs(theta) and alone.pairs < checker.pairs
    # a small world ball inside the held one (the tool point, 10 cm from the hand's origin)
    pebble = Obstacle.of('pebble', 'panda_link0', backend.tip_poses(theta)[0],
                         [Shape.of('sphere', (0.005,))])
    world = _checker(model, geometry, gripped.add(pebble))
    pairs = {world.describe(p) for p in world.colliding_pairs(theta)}
    assert "obstacle 'ball' vs obstacle 'pebble'" in pairs
    allowed = _checker(model, geometry, gripped.add(pebble).allow('ball', 'pebble'))
    assert "obstacle 'ball' vs obstacle 'pebble'" not in {
        allowed.describe(p) for p in allowed.colliding_pairs(theta)}
    back = gripped.detach('ball', 'panda_link0', np.eye(4))
    assert back.obstacle('ball').touch_links == frozenset()
    with pytest.raises(UnknownFrameError):
        scene.attach('ball', 'panda_hand', np.eye(4), touch_links=['gripper'])


def test_allowed_collisions_are_never_checked(panda_geometry):
    model, geometry, backend = panda_geometry
    theta = model.mid_configuration()
    hand = backend.tip_poses(theta)[0]
    scene = Scene(model.frame_names).add(
        Obstacle.of('blob', 'panda_link0', hand, [Shape.of('sphere', (0.15,))]))
    hits = [_checker(model, geometry, scene).describe(p)
            for p in _checker(model, geometry, scene).colliding_pairs(theta)]
    assert hits
    assert not _checker(model, geometry, scene.allow('blob')).colliding_pairs(theta)
    links = {pair.split(' vs ')[0] for pair in hits}
    some = scene
    for link in links:
        some = some.allow(link, 'blob')
    assert not _checker(model, geometry, some).colliding_pairs(theta)
    assert _checker(model, geometry, some.allow(links.pop(), 'blob', allowed=False)
                    ).colliding_pairs(theta)
    with pytest.raises(InvalidInputError, match="'ghost' is neither a link nor an obstacle"):
        scene.allow('ghost')
    rng = np.random.default_rng(0)
    folded = next(t for t in (model.random_configuration(rng) for _ in range(500))
                  if _checker(model, geometry, scene.clear()).colliding_pairs(t))
    checker = _checker(model, geometry, scene.clear())
    first, second = checker.describe(checker.colliding_pairs(folded)[0]).split(' vs ')
    assert checker.pairs > _checker(model, geometry, scene.clear().allow(first, second)).pairs


def test_append_adds_shapes_to_an_obstacle():
    scene = Scene(['base']).add(Obstacle.of('a', 'base', np.eye(4),
                                            [Shape.of('box', (1, 1, 1))]))
    scene = scene.append('a', [Shape.of('cone', (0.5, 0.2))])
    assert [shape.kind for shape in scene.obstacle('a').shapes] == ['box', 'cone']
    with pytest.raises(UnknownObstacleError):
        scene.append('b', [Shape.of('cone', (0.5, 0.2))])


def test_every_thread_checks_one_scene_geometry_built_once():
    """A session builds a scene's geometry and its data once; every thread checks on them."""
    import threading

    from ik_service.core.robots import example_robot
    from ik_service.session import RobotSession

    path, base, tips = example_robot('panda')
    with open(path, encoding='utf-8') as stream:
        session = RobotSession(stream.read(), base, tips[0], path, urdf_path=path)
    scene = Scene(session.model.frame_names).add(Obstacle.of(
        'box', session.base_frame, _translation(0.5, 0.0, 0.3),
        [Shape.of('box', (0.1, 0.1, 0.1), np.eye(4), 'box')]))
    assert session.prepare_scene(scene, 0.0) > 0.0
    built = session.scene_geometry(session.model, scene)
    assert session.scene_geometry(session.model, scene) is built
    checkers = []
    threads = [threading.Thread(target=lambda: checkers.append(
        session.checker_for(session.model, scene, 0.0))) for _ in range(3)]
    for thread in threads:
        thread.start()
        thread.join()
    assert len({id(checker) for checker in checkers}) == 3
    assert all(checker._geometry is built.geometry for checker in checkers)
    theta = session.model.mid_configuration()
    assert [checker.colliding_pairs(theta) for checker in checkers] == [
        CollisionChecker(session.model, RobotGeometry(*_read(path), path).for_model(
            session.model), scene, 0.0).colliding_pairs(theta)] * 3
