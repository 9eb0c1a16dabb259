"""
MoveIt's interfaces through a real node, with pymoveit2 as the real client.

The node is ik_node on example-robot-data's Panda with its SRDF (group arm, base
panda_link0, end effector panda_hand_tcp, as pymoveit2.robots.panda), moveit.require set; the
client is pymoveit2's MoveIt2 on a node of its own, calling move_group's names
(/compute_ik, /compute_fk, /compute_cartesian_path, /collision_object ...) unchanged. Every
answer is judged apart from ik_service: poses by the whole-URDF judge
(ik_testing.judge.RobotCheck), collisions by Pinocchio and coal
(ik_testing.collision_judge). Without moveit_msgs or pymoveit2 the module skips, saying
why; under IK_SERVICE_REQUIRE_MOVEIT=1 (CI) it fails instead.
"""

from ik_testing.moveit import require_moveit

require_moveit()

import os  # noqa: E402, I100 - after the precondition, which may skip the module
import sys  # noqa: E402

from builtin_interfaces.msg import Duration  # noqa: E402
from geometry_msgs.msg import Point, Pose, PoseStamped  # noqa: E402
from ik_service.core.robots import example_robot_data_dir  # noqa: E402
from ik_service_interfaces.srv import SolveIK  # noqa: E402
from ik_testing.clients import CallingClient, wait_for  # noqa: E402
from ik_testing.collision_judge import independent_collision, PANDA_URDF  # noqa: E402
from ik_testing.judge import matrix_quaternion, pose_matrix_of, RobotCheck  # noqa: E402
from ik_testing.processes import ChildProcess, example_node  # noqa: E402
from moveit_msgs.msg import (  # noqa: E402
    AllowedCollisionEntry,
    AllowedCollisionMatrix,
    CollisionObject,
    JointConstraint,
    MoveItErrorCodes,
    PlanningScene,
)
from moveit_msgs.srv import (  # noqa: E402
    ApplyPlanningScene,
    GetPlanningScene,
    GetPositionFK,
    GetPositionIK,
)
import numpy as np  # noqa: E402
from pymoveit2 import MoveIt2  # noqa: E402
from pymoveit2.robots import panda as preset  # noqa: E402
import pytest  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from shape_msgs.msg import Mesh, MeshTriangle, SolidPrimitive  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

NAMESPACE = '/moveit_node'
SRDF = os.path.join(example_robot_data_dir(), 'panda_description', 'srdf', 'panda.srdf')
TIP = preset.end_effector_name()
ARM = preset.joint_names()
# every movable joint of the URDF: the arm's, then the fingers' (the second a mimic)
WHOLE_ROBOT = ARM + ['panda_finger_joint1', 'panda_finger_joint2']
MID = [0.0, 0.0, 0.0, -1.5708, 0.0, 1.8675, 0.0]
CALL_TIMEOUT = 30.0


@pytest.fixture(scope='module')
def node():
    """Yield a Panda node with its SRDF that must serve MoveIt's interfaces."""
    process = example_node('panda', NAMESPACE, [
        '-p', f'robot_description_semantic_file:={SRDF}', '-p', 'moveit.require:=true'])
    yield process
    process.assert_stops_cleanly()


@pytest.fixture(scope='module')
def check():
    """Return the independent judge of Panda's poses (6-D: orientation counts)."""
    return RobotCheck.from_file(PANDA_URDF, 'panda_link0', TIP, orientation_weight=1.0)


@pytest.fixture(scope='module')
def arm(node, ros_client):
    """Yield pymoveit2's MoveIt2 of the arm on a spinning node, its first calls answered."""
    client = CallingClient('pymoveit2_client')
    moveit2 = MoveIt2(client.node, ARM, base_link_name=preset.base_link_name(),
                      end_effector_name=TIP, group_name=preset.MOVE_GROUP_ARM)
    # the first replies of a new client may be lost just after discovery: call until answered
    assert wait_for(lambda: moveit2.compute_fk(MID, timeout_sec=2.0), timeout=60.0), node.output
    assert wait_for(lambda: moveit2.compute_ik((0.3, 0.0, 0.5), (1.0, 0.0, 0.0, 0.0),
                                               start_joint_state=MID, timeout_sec=5.0),
                    timeout=60.0), node.output
    yield moveit2
    moveit2.destroy()
    client.close()


def _pose_of(matrix):
    """Return (position, quaternion xyzw) of a (4, 4) pose."""
    return tuple(matrix[:3, 3]), tuple(matrix_quaternion(matrix[:3, :3]))


def _stamped(matrix, frame='panda_link0'):
    stamped = PoseStamped()
    stamped.header.frame_id = frame
    position, (x, y, z, w) = _pose_of(matrix)
    stamped.pose.position.x, stamped.pose.position.y, stamped.pose.position.z = position
    stamped.pose.orientation.x, stamped.pose.orientation.y = x, y
    stamped.pose.orientation.z, stamped.pose.orientation.w = z, w
    return stamped


def _arm_positions(joint_state):
    """Return the arm's 7 positions of a whole-robot JointState (checking it is whole)."""
    assert list(joint_state.name) == WHOLE_ROBOT
    by_name = dict(zip(joint_state.name, joint_state.position))
    return np.array([by_name[name] for name in ARM])


def _ik_request(target, seed=MID, **fields):
    request = GetPositionIK.Request()
    ik = request.ik_request
    ik.group_name, ik.ik_link_name, ik.avoid_collisions = 'arm', TIP, False
    ik.pose_stamped = _stamped(target)
    ik.robot_state.joint_state.name, ik.robot_state.joint_state.position = ARM, list(seed)
    for name, value in fields.items():
        setattr(ik, name, value)
    return request


def _scene(ros_client):
    return ros_client.call(GetPlanningScene, '/get_planning_scene',
                           GetPlanningScene.Request()).scene


def _world_ids(ros_client):
    return [o.id for o in _scene(ros_client).world.collision_objects]


def test_compute_ik_of_fk_poses_is_right_by_an_independent_fk(arm, check):
    rng = np.random.default_rng(22)
    cases = []
    while len(cases) < 6:
        theta = check.random_theta(rng)
        if not independent_collision(check.model, theta, []):  # pymoveit2 avoids collisions
            cases.append(theta)
    for theta in cases:
        target = check.fk(theta, TIP)
        answer = arm.compute_ik(*_pose_of(target), start_joint_state=MID,
                                timeout_sec=CALL_TIMEOUT)
        assert answer is not None, arm.last_failure
        positions = _arm_positions(answer)
        assert check.reaches(ARM, positions, [(TIP, _stamped(target))]) == ''
        assert not independent_collision(check.model, positions, [])


def test_compute_fk_gives_the_independent_poses_in_the_base_and_in_a_link(
        arm, check, ros_client):
    theta = check.random_theta(np.random.default_rng(5))
    links = [TIP, 'panda_link4', 'panda_link0']
    poses = arm.compute_fk(theta.tolist(), fk_link_names=links, timeout_sec=CALL_TIMEOUT)
    assert [p.header.frame_id for p in poses] == ['panda_link0'] * 3
    for link, stamped in zip(links, poses):
        np.testing.assert_allclose(pose_matrix_of(stamped.pose), check.fk(theta, link),
                                   atol=1e-9)
    request = GetPositionFK.Request(fk_link_names=[TIP])
    request.header.frame_id = 'panda_link3'
    request.robot_state.joint_state.name, request.robot_state.joint_state.position = (
        ARM, theta.tolist())
    response = ros_client.call(GetPositionFK, '/compute_fk', request)
    assert response.error_code.val == MoveItErrorCodes.SUCCESS, response.error_code.message
    in_link3 = np.linalg.inv(check.fk(theta, 'panda_link3')) @ check.fk(theta, TIP)
    np.testing.assert_allclose(pose_matrix_of(response.pose_stamped[0].pose), in_link3,
                               atol=1e-9)
    assert response.pose_stamped[0].header.frame_id == 'panda_link3'


def test_a_collision_box_changes_the_answer_to_one_free_by_an_independent_check(
        arm, check, ros_client, node):
    import coal

    target = check.fk(np.array(MID), TIP)
    first = _arm_positions(arm.compute_ik(*_pose_of(target), start_joint_state=MID,
                                          timeout_sec=CALL_TIMEOUT))
    elbow = check.fk(first, 'panda_link4')[:3, 3]
    box = [('box', np.block([[np.eye(3), elbow[:, None]], [0, 0, 0, 1]]),
            coal.Box(0.06, 0.06, 0.06))]
    assert independent_collision(check.model, first, box)  # the box blocks the first answer
    arm.add_collision_box('box', (0.06, 0.06, 0.06), position=tuple(elbow),
                          quat_xyzw=(0.0, 0.0, 0.0, 1.0))
    try:
        assert wait_for(lambda: _world_ids(ros_client) == ['box'], timeout=10.0), node.output
        answer = arm.compute_ik(*_pose_of(target), start_joint_state=first.tolist(),
                                timeout_sec=CALL_TIMEOUT)
        assert answer is not None, arm.last_failure
        second = _arm_positions(answer)
        assert check.reaches(ARM, second, [(TIP, _stamped(target))]) == ''
        assert not independent_collision(check.model, second, box)
        # moved onto the hand's place at the target, no posture can reach it
        hand = check.fk(np.array(MID), 'panda_hand')[:3, 3]
        arm.move_collision('box', tuple(hand), (0.0, 0.0, 0.0, 1.0))
        assert wait_for(lambda: np.allclose(
            [getattr(_scene(ros_client).world.collision_objects[0].pose.position, axis)
             for axis in 'xyz'], hand), timeout=10.0)
        blocked = ros_client.call(GetPositionIK, '/compute_ik', _ik_request(
            target, avoid_collisions=True, timeout=Duration(sec=0, nanosec=200_000_000)))
        assert blocked.error_code.val == MoveItErrorCodes.NO_IK_SOLUTION
        assert blocked.error_code.source == 'ik_service' and blocked.error_code.message
    finally:
        arm.remove_collision_object('box')
    assert wait_for(lambda: _world_ids(ros_client) == [], timeout=10.0)
    assert arm.compute_ik(*_pose_of(target), start_joint_state=MID,
                          timeout_sec=CALL_TIMEOUT) is not None


def test_an_attached_object_moves_with_the_hand_and_detaching_leaves_it_there(
        arm, check, ros_client):
    target = check.fk(np.array(MID), TIP)
    hand = check.fk(np.array(MID), 'panda_hand')[:3, 3]
    assert arm.compute_ik(*_pose_of(target), start_joint_state=MID,
                          timeout_sec=CALL_TIMEOUT) is not None  # the hand is there now
    arm.add_collision_sphere('held', 0.02, position=tuple(hand),
                             quat_xyzw=(0.0, 0.0, 0.0, 1.0))
    assert wait_for(lambda: _world_ids(ros_client) == ['held'], timeout=10.0)
    touch = ['panda_leftfinger', 'panda_rightfinger']
    arm.attach_collision_object('held', 'panda_hand', touch_links=touch)
    try:
        assert wait_for(lambda: _scene(ros_client).robot_state.attached_collision_objects,
                        timeout=10.0)
        scene = _scene(ros_client)
        (attached,) = scene.robot_state.attached_collision_objects
        assert scene.world.collision_objects == []
        assert attached.link_name == 'panda_hand' and attached.object.id == 'held'
        assert sorted(attached.touch_links) == touch
        # in the hand: it may touch it, so the pose is still reachable with avoidance
        held = ros_client.call(GetPositionIK, '/compute_ik', _ik_request(
            target, avoid_collisions=True))
        assert held.error_code.val == MoveItErrorCodes.SUCCESS, held.error_code.message
    finally:
        arm.detach_collision_object('held')
    assert wait_for(lambda: _world_ids(ros_client) == ['held'], timeout=10.0)
    (left,) = _scene(ros_client).world.collision_objects
    np.testing.assert_allclose([left.pose.position.x, left.pose.position.y,
                                left.pose.position.z], hand, atol=1e-9)
    blocked = ros_client.call(GetPositionIK, '/compute_ik', _ik_request(
        target, avoid_collisions=True, timeout=Duration(sec=0, nanosec=200_000_000)))
    assert blocked.error_code.val == MoveItErrorCodes.NO_IK_SOLUTION
    arm.remove_collision_object('held')
    assert wait_for(lambda: _world_ids(ros_client) == [], timeout=10.0)


def test_a_cartesian_path_moves_the_tool_origin_on_a_straight_line(arm, check):
    start = check.fk(np.array(MID), TIP)
    goal = start.copy()
    goal[:3, 3] += (0.0, 0.1, -0.05)
    trajectory = arm.plan(position=tuple(goal[:3, 3]),
                          quat_xyzw=_pose_of(goal)[1], start_joint_state=MID,
                          cartesian=True, cartesian_max_step=0.01,
                          timeout_sec=CALL_TIMEOUT)
    assert trajectory is not None, arm.last_failure
    assert list(trajectory.joint_names) == ARM and len(trajectory.points) >= 12
    line = goal[:3, 3] - start[:3, 3]
    for point in trajectory.points:
        origin = check.fk(np.array(point.positions), TIP)[:3, 3] - start[:3, 3]
        off_line = origin - (origin @ line) / (line @ line) * line
        assert np.linalg.norm(off_line) < 1e-5
    assert check.reaches(ARM, trajectory.points[-1].positions, [(TIP, _stamped(goal))]) == ''
    times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
             for p in trajectory.points]
    assert times[0] == 0.0 and all(b > a for a, b in zip(times, times[1:]))


def _apply_scene(ros_client, objects=(), matrix=None, is_diff=True):
    scene = PlanningScene(is_diff=is_diff)
    scene.robot_state.is_diff = is_diff
    scene.world.collision_objects = list(objects)
    if matrix is not None:
        scene.allowed_collision_matrix = matrix
    return ros_client.call(ApplyPlanningScene, '/apply_planning_scene',
                           ApplyPlanningScene.Request(scene=scene)).success


def test_apply_planning_scene_takes_meshes_append_and_allowed_collisions_as_one_diff(
        node, ros_client):
    arrays = []
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    subscription = ros_client.node.create_subscription(
        MarkerArray, f'{NAMESPACE}/ik_service/obstacle_markers', arrays.append, latched)
    tetrahedron = Mesh(vertices=[Point(x=x, y=y, z=z) for x, y, z in (
        (0, 0, 0), (0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1))],
        triangles=[MeshTriangle(vertex_indices=t) for t in (
            (0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))])
    mesh = CollisionObject(id='tri', operation=CollisionObject.ADD, meshes=[tetrahedron],
                           mesh_poses=[Pose()])
    mesh.header.frame_id = 'panda_link0'
    mesh.pose.position.x, mesh.pose.position.y, mesh.pose.orientation.w = 0.6, 0.6, 1.0
    matrix = AllowedCollisionMatrix(entry_names=['tri', 'panda_link0'], entry_values=[
        AllowedCollisionEntry(enabled=[False, True]),
        AllowedCollisionEntry(enabled=[True, False])])
    try:
        assert _apply_scene(ros_client, [mesh], matrix)
        ball = CollisionObject(id='tri', operation=CollisionObject.APPEND,
                               primitives=[SolidPrimitive(type=SolidPrimitive.SPHERE,
                                                          dimensions=[0.02])],
                               primitive_poses=[Pose()])
        ball.header.frame_id, ball.pose.orientation.w = 'panda_link0', 1.0
        assert _apply_scene(ros_client, [ball])
        moved = CollisionObject(id='no_such_object', operation=CollisionObject.MOVE)
        assert not _apply_scene(ros_client, [ball, moved])  # all or nothing
        scene = _scene(ros_client)
        (tri,) = scene.world.collision_objects
        assert tri.id == 'tri' and len(tri.meshes[0].vertices) == 4
        assert len(tri.primitives) == 1  # appended once: the refused diff added nothing
        # the ball was given at the base's origin: it stays there, in the object's frame
        np.testing.assert_allclose([tri.primitive_poses[0].position.x,
                                    tri.primitive_poses[0].position.y], [-0.6, -0.6])
        acm = scene.allowed_collision_matrix
        assert list(acm.entry_names) == ['panda_link0', 'tri']
        assert list(acm.entry_values[0].enabled) == [False, True]
        assert wait_for(lambda: {m.ns for a in arrays[-1:] for m in a.markers} == {
            '', 'obstacle:tri'}, timeout=10.0)  # '': the DELETEALL before them
        assert len([m for m in arrays[-1].markers if m.ns == 'obstacle:tri']) == 2
    finally:
        ros_client.node.destroy_subscription(subscription)
        assert _apply_scene(ros_client, is_diff=False)  # a whole scene: empty
    assert _scene(ros_client).world.collision_objects == []


@pytest.mark.parametrize('fields, code, words', [
    ({'group_name': 'no_such_group'}, MoveItErrorCodes.INVALID_GROUP_NAME,
     'groups are: arm, arm_and_hand, hand'),
    ({'ik_link_name': 'no_such_link'}, MoveItErrorCodes.INVALID_LINK_NAME,
     "unknown tip frame 'no_such_link'"),
])
def test_a_bad_group_or_link_gets_its_moveit_code(arm, check, ros_client, fields, code,
                                                  words):
    request = _ik_request(check.fk(np.array(MID), TIP), **fields)
    response = ros_client.call(GetPositionIK, '/compute_ik', request)
    assert response.error_code.val == code, response.error_code.message
    assert words in response.error_code.message
    assert response.solution.joint_state.name == []


def test_an_unreachable_pose_is_no_ik_solution_after_its_timeout(arm, check, ros_client):
    far = np.eye(4)
    far[:3, 3] = (2.0, 0.0, 0.5)
    timeout = Duration(sec=0, nanosec=300_000_000)
    response = ros_client.call(GetPositionIK, '/compute_ik', _ik_request(far, timeout=timeout))
    assert response.error_code.val == MoveItErrorCodes.NO_IK_SOLUTION
    assert 'no verified solution' in response.error_code.message
    assert arm.compute_ik((2.0, 0.0, 0.5), (1.0, 0.0, 0.0, 0.0), start_joint_state=MID,
                          timeout_sec=CALL_TIMEOUT) is None


def test_joints_outside_the_group_and_joint_constraints_bound_the_answer(
        node, check, ros_client):
    target = check.fk(np.array(MID), TIP)
    seed = list(MID)
    seed[6] = 0.4
    constraint = JointConstraint(joint_name='panda_joint1', position=0.05,
                                 tolerance_above=0.1, tolerance_below=0.1)
    request = _ik_request(target, seed=seed)
    request.ik_request.constraints.joint_constraints = [constraint]
    request.ik_request.robot_state.joint_state.name = ARM + ['panda_finger_joint1']
    request.ik_request.robot_state.joint_state.position = seed + [0.03]
    response = ros_client.call(GetPositionIK, '/compute_ik', request)
    assert response.error_code.val == MoveItErrorCodes.SUCCESS, response.error_code.message
    state = response.solution.joint_state
    positions = _arm_positions(state)
    assert -0.05 <= positions[0] <= 0.15
    assert dict(zip(state.name, state.position))['panda_finger_joint1'] == 0.03
    assert check.reaches(ARM, positions, [(TIP, _stamped(target))]) == ''


def test_several_tips_are_solved_together_by_ik_link_names(node, check, ros_client):
    theta = check.random_theta(np.random.default_rng(9))
    tips = [TIP, 'panda_link4']
    request = _ik_request(np.eye(4))
    request.ik_request.ik_link_name = ''
    request.ik_request.ik_link_names = tips
    request.ik_request.pose_stamped_vector = [_stamped(check.fk(theta, tip)) for tip in tips]
    response = ros_client.call(GetPositionIK, '/compute_ik', request)
    assert response.error_code.val == MoveItErrorCodes.SUCCESS, response.error_code.message
    positions = _arm_positions(response.solution.joint_state)
    assert check.reaches(ARM, positions, [(tip, _stamped(check.fk(theta, tip)))
                                          for tip in tips]) == ''
    request.ik_request.ik_link_names = tips[:1]
    response = ros_client.call(GetPositionIK, '/compute_ik', request)
    assert response.error_code.val == MoveItErrorCodes.INVALID_LINK_NAME
    assert 'they pair one to one' in response.error_code.message


def test_moveit_namespace_moves_the_interfaces_and_enabled_false_turns_them_off(ros_client):
    moved = example_node('panda', '/moved', ['-p', 'moveit.namespace:=/arm2'])
    off = example_node('panda', '/off', ['-p', 'moveit.enabled:=false'])
    try:
        request = GetPositionFK.Request(fk_link_names=[TIP])
        request.robot_state.joint_state.name = ARM
        request.robot_state.joint_state.position = MID
        response = ros_client.call(GetPositionFK, '/arm2/compute_fk', request, timeout=60.0)
        assert response.error_code.val == MoveItErrorCodes.SUCCESS, moved.output
        assert wait_for(lambda: 'moveit.enabled is false' in off.output, timeout=60.0), \
            off.output
        assert '/arm2/compute_ik' in moved.output
    finally:
        moved.assert_stops_cleanly()
        off.assert_stops_cleanly()


def test_position_constraints_are_refused_not_ignored(node, check, ros_client):
    from moveit_msgs.msg import PositionConstraint

    request = _ik_request(check.fk(np.array(MID), TIP))
    request.ik_request.constraints.position_constraints = [PositionConstraint(link_name=TIP)]
    response = ros_client.call(GetPositionIK, '/compute_ik', request)
    assert response.error_code.val == MoveItErrorCodes.INVALID_GOAL_CONSTRAINTS
    assert 'position_constraints' in response.error_code.message


def test_without_moveit_msgs_the_node_logs_one_line_and_serves_the_rest(
        tmp_path, check, ros_client):
    blocker = tmp_path / 'moveit_msgs'
    blocker.mkdir()
    (blocker / '__init__.py').write_text("raise ImportError('blocked by the test')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tmp_path)] + [p for p in sys.path if p]))
    from ik_testing.processes import IK_NODE

    process = ChildProcess([IK_NODE, '--ros-args', '-r', '__ns:=/bare', '-p',
                            'robot_description_file:=' + PANDA_URDF], env=env)
    try:
        assert wait_for(lambda: 'are off' in process.output, timeout=60.0), process.output
        lines = [line for line in process.output.splitlines() if 'moveit' in line.lower()]
        assert len(lines) == 1 and 'blocked by the test' in lines[0], lines
        request = SolveIK.Request(tip_frame=TIP)
        request.target = _stamped(check.fk(np.array(MID), TIP))
        solved = ros_client.solve(request, '/bare/ik_service/solve')
        assert solved.success, solved.message
    finally:
        assert process.stop() == 0, process.output
    required = ChildProcess([IK_NODE, '--ros-args', '-r', '__ns:=/bare', '-p',
                             'robot_description_file:=' + PANDA_URDF, '-p',
                             'moveit.require:=true'], env=env)
    assert required.process.wait(timeout=60.0) == 1, required.output
    assert 'moveit.require is true but moveit_msgs cannot be imported' in required.output
