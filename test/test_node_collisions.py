"""
Collision avoidance through a real node: Panda's meshes and SRDF, obstacles over ROS.

The node is ik_node on example-robot-data's Panda with its SRDF (a file parameter); the
obstacles go through ~/apply_obstacles and the ~/obstacles topic, the solves through
/…/ik_service/solve with the request's collisions override.
"""

import math
import os

from geometry_msgs.msg import Pose
from ik_service.core.robots import example_robot_data_dir
from ik_service.ros.conversions import matrix_to_pose
from ik_service_interfaces.msg import Obstacle, Obstacles
from ik_service_interfaces.srv import ApplyObstacles, SolveIK
from ik_testing.clients import wait_for
from ik_testing.processes import example_node, NodeProcess
from ik_testing.robots import TWO_LINK_URDF
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from shape_msgs.msg import SolidPrimitive
from visualization_msgs.msg import MarkerArray

NAMESPACE = '/collide'
SOLVE = f'{NAMESPACE}/ik_service/solve'
APPLY = f'{NAMESPACE}/ik_service/apply_obstacles'
SRDF = os.path.join(example_robot_data_dir(), 'panda_description', 'srdf', 'panda.srdf')
# Panda at its mid configuration: where the hand is, and a reachable tcp pose there
MID = (0.0, 0.0, 0.0, -1.5708, 0.0, 1.8675, 0.0)


@pytest.fixture(scope='module')
def panda_node():
    """Yield a Panda node with its SRDF, collision.avoid off."""
    node = example_node('panda', NAMESPACE, ['-p', f'robot_description_semantic_file:={SRDF}'])
    yield node
    node.assert_stops_cleanly()


@pytest.fixture(scope='module')
def mid_poses(panda):
    """Return (mid theta, tcp pose at it, hand position at it) of Panda in its base."""
    model, backend = panda
    theta = model.mid_configuration()
    return theta, backend.tip_poses(theta)[0], backend.frame_pose(theta, 'panda_hand')[:3, 3]


def _obstacle(name, operation=Obstacle.ADD, kind=SolidPrimitive.SPHERE, dimensions=(0.03,),
              position=(0.0, 0.0, 0.0), frame=''):
    message = Obstacle(id=name, operation=operation)
    message.header.frame_id = frame
    message.pose.position.x, message.pose.position.y, message.pose.position.z = position
    if operation == Obstacle.ADD:
        message.primitives = [SolidPrimitive(type=kind, dimensions=list(dimensions))]
        message.primitive_poses = [Pose()]
    return message


def _apply(ros_client, *obstacles):
    request = ApplyObstacles.Request(obstacles=list(obstacles))
    return ros_client.call(ApplyObstacles, APPLY, request)


def _solve(ros_client, model, theta, tip_pose, collisions):
    request = SolveIK.Request(collisions=collisions)
    request.target.pose = matrix_to_pose(tip_pose)
    request.seed_names = list(model.joint_names)
    request.seed_positions = theta.tolist()
    return ros_client.call(SolveIK, SOLVE, request)


def test_an_obstacle_changes_the_answer_and_removing_it_restores_it(
        panda_node, ros_client, panda, mid_poses):
    model = panda[0]
    theta, tip, hand = mid_poses
    before = _solve(ros_client, model, theta, tip, SolveIK.Request.COLLISIONS_AVOID)
    assert before.success, before.message
    assert 'collision-free' in before.message
    added = _apply(ros_client, _obstacle('ball', position=tuple(hand)))
    assert added.success and added.ids == ['ball'], added.message
    blocked = _solve(ros_client, model, theta, tip, SolveIK.Request.COLLISIONS_AVOID)
    assert not blocked.success
    assert blocked.error_code == SolveIK.Response.GOAL_IN_COLLISION, blocked.message
    assert "vs obstacle 'ball'" in blocked.message
    ignored = _solve(ros_client, model, theta, tip, SolveIK.Request.COLLISIONS_IGNORE)
    assert ignored.success and ignored.positions == before.positions
    assert _apply(ros_client, _obstacle('ball', Obstacle.REMOVE)).ids == []
    after = _solve(ros_client, model, theta, tip, SolveIK.Request.COLLISIONS_AVOID)
    assert after.success and after.positions == before.positions


def test_a_cone_blocks_the_hand_and_shows_as_triangles(panda_node, ros_client, panda,
                                                       mid_poses):
    model = panda[0]
    theta, tip, hand = mid_poses
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    arrays = []
    subscription = ros_client.node.create_subscription(
        MarkerArray, f'{NAMESPACE}/ik_service/obstacle_markers', arrays.append, latched)
    try:
        cone = _obstacle('cone', kind=SolidPrimitive.CONE, dimensions=(0.1, 0.05),
                         position=tuple(hand))
        assert _apply(ros_client, cone).ids == ['cone']
        blocked = _solve(ros_client, model, theta, tip, SolveIK.Request.COLLISIONS_AVOID)
        assert blocked.error_code == SolveIK.Response.GOAL_IN_COLLISION, blocked.message
        assert "vs obstacle 'cone'" in blocked.message
        assert wait_for(lambda: any(m.ns == 'obstacle:cone' for a in arrays for m in a.markers),
                        timeout=10.0)
        (marker,) = [m for m in arrays[-1].markers if m.ns == 'obstacle:cone']
        assert marker.type == marker.TRIANGLE_LIST and len(marker.points) % 3 == 0
        assert max(abs(p.z) for p in marker.points) == pytest.approx(0.05)
        assert max(math.hypot(p.x, p.y) for p in marker.points) == pytest.approx(0.05)
    finally:
        ros_client.node.destroy_subscription(subscription)
        _apply(ros_client, _obstacle('', Obstacle.REMOVE))


def test_a_moved_obstacle_follows_its_new_pose(panda_node, ros_client, panda, mid_poses):
    model = panda[0]
    theta, tip, hand = mid_poses
    assert _apply(ros_client, _obstacle('ball', position=(0.0, 0.8, 0.2))).success
    assert _solve(ros_client, model, theta, tip, SolveIK.Request.COLLISIONS_AVOID).success
    moved = _apply(ros_client, _obstacle('ball', Obstacle.MOVE, position=tuple(hand)))
    assert moved.success, moved.message
    blocked = _solve(ros_client, model, theta, tip, SolveIK.Request.COLLISIONS_AVOID)
    assert blocked.error_code == SolveIK.Response.GOAL_IN_COLLISION, blocked.message
    assert _apply(ros_client, _obstacle('', Obstacle.REMOVE)).ids == []  # '' clears all


@pytest.mark.parametrize('obstacle, code, words', [
    (_obstacle('nan', position=(math.nan, 0.0, 0.0)), ApplyObstacles.Response.INVALID_REQUEST,
     'is not 3 finite numbers'),
    (_obstacle('flat', kind=SolidPrimitive.BOX, dimensions=(0.1, 0.0, 0.1)),
     ApplyObstacles.Response.INVALID_REQUEST, 'box y is 0.0'),
    (_obstacle('hole', dimensions=(-0.2,)), ApplyObstacles.Response.INVALID_REQUEST,
     'sphere radius is -0.2'),
    (_obstacle('away', frame='no_such_link'), ApplyObstacles.Response.FRAME_TRANSFORM_FAILURE,
     "unknown frame 'no_such_link'"),
    (_obstacle('ghost', Obstacle.REMOVE), ApplyObstacles.Response.INVALID_OBJECT_NAME,
     "unknown obstacle 'ghost'"),
    (_obstacle('ghost', Obstacle.MOVE), ApplyObstacles.Response.INVALID_OBJECT_NAME,
     "unknown obstacle 'ghost'"),
    (_obstacle('odd', operation=7), ApplyObstacles.Response.INVALID_REQUEST,
     'unknown operation 7'),
])
def test_a_bad_obstacle_is_refused_and_the_scene_is_left_as_it_was(
        panda_node, ros_client, obstacle, code, words):
    kept = _obstacle('kept', position=(0.0, 0.9, 0.0))
    assert _apply(ros_client, kept).ids == ['kept']
    response = _apply(ros_client, _obstacle('first', position=(0.0, -0.9, 0.0)), obstacle)
    assert not response.success and response.error_code == code, response.message
    assert words in response.message
    assert response.ids == ['kept']  # 'first' did not apply either: all or nothing
    assert _apply(ros_client, _obstacle('', Obstacle.REMOVE)).ids == []


def test_obstacles_from_the_latched_topic_reach_the_scene(panda_node, ros_client):
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publisher = ros_client.node.create_publisher(Obstacles, f'{NAMESPACE}/ik_service/obstacles',
                                                 latched)
    try:
        publisher.publish(Obstacles(obstacles=[
            _obstacle('', Obstacle.REMOVE),
            _obstacle('wall', kind=SolidPrimitive.BOX, dimensions=(0.05, 1.0, 1.0),
                      position=(-0.6, 0.0, 0.5))]))
        assert wait_for(lambda: _apply(ros_client).ids == ['wall'], timeout=10.0)
        arrays = []
        subscription = ros_client.node.create_subscription(
            MarkerArray, f'{NAMESPACE}/ik_service/obstacle_markers', arrays.append, latched)
        try:
            assert wait_for(lambda: arrays, timeout=10.0)  # latched: the scene as it is
            markers = [m for m in arrays[-1].markers if m.ns == 'obstacle:wall']
            assert len(markers) == 1 and markers[0].type == markers[0].CUBE
            assert (markers[0].scale.x, markers[0].scale.y, markers[0].scale.z) == (0.05, 1, 1)
            assert markers[0].header.frame_id == 'panda_link0'
            assert markers[0].pose.position.x == -0.6
        finally:
            ros_client.node.destroy_subscription(subscription)
    finally:
        ros_client.node.destroy_publisher(publisher)
        _apply(ros_client, _obstacle('', Obstacle.REMOVE))


def test_avoidance_without_collision_geometry_is_unavailable(ros_client):
    node = NodeProcess(['-r', '__ns:=/collide_two'])  # the bundled two-link arm
    try:
        _unavailable(ros_client)
    finally:
        node.assert_stops_cleanly()


def _unavailable(ros_client):
    request = SolveIK.Request(collisions=SolveIK.Request.COLLISIONS_AVOID)
    request.target.pose.position.x, request.target.pose.position.y = 1.2, 0.5
    request.target.pose.orientation.w = 1.0
    response = ros_client.call(SolveIK, '/collide_two/ik_service/solve', request)
    assert not response.success
    assert response.error_code == SolveIK.Response.COLLISION_CHECKING_UNAVAILABLE
    assert 'no <collision> geometry' in response.message
    request.collisions = 9
    response = ros_client.call(SolveIK, '/collide_two/ik_service/solve', request)
    assert response.error_code == SolveIK.Response.INVALID_REQUEST
    assert 'collisions is 9' in response.message


def _set(ros_client, node_name, **values):
    """Set string parameters of `node_name` at once (one atomic call); return its result."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParametersAtomically

    request = SetParametersAtomically.Request(parameters=[Parameter(
        name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value))
        for name, value in values.items()])
    return ros_client.call(SetParametersAtomically, f'{node_name}/set_parameters_atomically',
                           request).result


def test_a_robot_swap_carries_the_scene_or_drops_what_the_new_robot_lacks(
        ros_client, panda, mid_poses):
    model = panda[0]
    theta, tip, hand = mid_poses
    node = example_node('panda', '/collide_swap',
                        ['-p', f'robot_description_semantic_file:={SRDF}'])
    apply = '/collide_swap/ik_service/apply_obstacles'
    solve = '/collide_swap/ik_service/solve'
    try:
        ball = ApplyObstacles.Request(obstacles=[_obstacle('ball', position=tuple(hand))])
        assert ros_client.call(ApplyObstacles, apply, ball).ids == ['ball']
        request = SolveIK.Request(collisions=SolveIK.Request.COLLISIONS_AVOID)
        request.target.pose = matrix_to_pose(tip)
        request.seed_names, request.seed_positions = list(model.joint_names), theta.tolist()
        assert ros_client.call(SolveIK, solve, request).error_code == \
            SolveIK.Response.GOAL_IN_COLLISION
        # a new model of the same robot: the scene and the geometry come along
        assert _set(ros_client, '/collide_swap/ik_service', tip_frame='panda_hand').successful
        assert ros_client.call(ApplyObstacles, apply, ApplyObstacles.Request()).ids == ['ball']
        request.target.pose = matrix_to_pose(panda[1].frame_pose(theta, 'panda_hand'))
        answer = ros_client.call(SolveIK, solve, request)
        assert answer.error_code == SolveIK.Response.GOAL_IN_COLLISION, answer.message
        # another robot: the ball hung on panda_link0 goes, and there is no geometry
        assert _set(ros_client, '/collide_swap/ik_service', robot_description_file=TWO_LINK_URDF,
                    base_frame='', tip_frame='').successful
        assert ros_client.call(ApplyObstacles, apply, ApplyObstacles.Request()).ids == []
        request = SolveIK.Request(collisions=SolveIK.Request.COLLISIONS_AVOID)
        request.target.pose.position.x, request.target.pose.position.y = 1.2, 0.5
        answer = ros_client.call(SolveIK, solve, request)
        assert answer.error_code == SolveIK.Response.COLLISION_CHECKING_UNAVAILABLE
        assert 'removed' in node.output and "'ball'" in node.output
    finally:
        node.assert_stops_cleanly()


def test_following_and_the_srdf_topic_take_the_scene_and_the_semantics(
        ros_client, panda, mid_poses):
    import threading

    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    model = panda[0]
    theta, tip, hand = mid_poses
    namespace = '/collide_follow'
    node = example_node('panda', namespace, ['-p', 'collision.avoid:=true'])
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    states, lock = [], threading.Lock()

    def received(message):
        with lock:
            states.append(message)
    semantic = ros_client.node.create_publisher(String, f'{namespace}/robot_description_semantic',
                                                latched)
    targets = ros_client.node.create_publisher(PoseStamped, f'{namespace}/ik_service/target_pose',
                                               1)
    subscription = ros_client.node.create_subscription(JointState, f'{namespace}/joint_states',
                                                       received, 10)
    apply = f'{namespace}/ik_service/apply_obstacles'
    try:
        assert wait_for(lambda: 'no SRDF: every pair but adjacent links' in node.output)
        semantic.publish(String(data=open(SRDF).read()))
        assert wait_for(lambda: 'reloaded with the SRDF of the topic' in node.output,
                        timeout=20.0), node.output
        # the geometry's summary is the next log line: read as it arrives, not at once
        assert wait_for(lambda: 'the SRDF disables the others' in node.output), node.output
        ball = ApplyObstacles.Request(obstacles=[_obstacle('ball', position=tuple(hand))])
        assert ros_client.call(ApplyObstacles, apply, ball).ids == ['ball']
        target = PoseStamped(pose=matrix_to_pose(tip))
        for _ in range(5):  # every pose-reaching answer collides: nothing is published
            targets.publish(target)
            wait_for(lambda: False, timeout=0.2)
        assert wait_for(lambda: 'in_collision' in node.output, timeout=10.0), node.output
        with lock:
            assert not states
        ros_client.call(ApplyObstacles, apply, ApplyObstacles.Request(
            obstacles=[_obstacle('', Obstacle.REMOVE)]))

        def published():
            targets.publish(target)
            with lock:
                return list(states)
        got = wait_for(published, timeout=20.0)
        assert got and got[-1].name == list(model.joint_names)
    finally:
        ros_client.node.destroy_subscription(subscription)
        ros_client.node.destroy_publisher(targets)
        ros_client.node.destroy_publisher(semantic)
        node.assert_stops_cleanly()


def test_an_srdf_that_is_not_one_is_refused_and_the_robot_kept(panda_node, ros_client):
    for text, words in (('<robot', 'the SRDF is not XML'),
                        ('<semantic/>', 'root element is <semantic>, not <robot>')):
        result = _set(ros_client, f'{NAMESPACE}/ik_service', robot_description_semantic=text)
        assert not result.successful and words in result.reason, result.reason
    request = SolveIK.Request(collisions=SolveIK.Request.COLLISIONS_AVOID)
    request.target.pose.position.x, request.target.pose.position.z = 0.4, 0.4
    request.target.pose.orientation.x = 1.0
    assert ros_client.call(SolveIK, SOLVE, request).success  # still Panda, with its geometry


def test_a_huge_request_of_obstacles_is_refused_whole(panda_node, ros_client):
    many = [_obstacle(f'o{i}', position=(0.0, 2.0 + i, 0.0)) for i in range(10001)]
    response = _apply(ros_client, *many)
    assert response.error_code == ApplyObstacles.Response.INVALID_REQUEST
    assert 'at most 10000' in response.message and response.ids == []
    shapes = _obstacle('crowd', position=(0.0, 3.0, 0.0))
    shapes.primitives = [SolidPrimitive(type=SolidPrimitive.SPHERE, dimensions=[0.01])] * 100
    shapes.primitive_poses = [Pose()] * 100
    crowds = []
    for i in range(11):
        crowd = Obstacle(id=f'crowd{i}', operation=Obstacle.ADD, pose=shapes.pose,
                         primitives=shapes.primitives, primitive_poses=shapes.primitive_poses)
        crowds.append(crowd)
    response = _apply(ros_client, *crowds)
    assert response.error_code == ApplyObstacles.Response.INVALID_REQUEST
    assert 'at most 1000' in response.message and response.ids == []


def test_a_batch_over_ros_takes_the_scene(panda_node, ros_client, panda, mid_poses):
    from ik_service_interfaces.srv import SolveBatch

    model = panda[0]
    theta, tip, hand = mid_poses
    assert _apply(ros_client, _obstacle('ball', position=tuple(hand))).ids == ['ball']
    try:
        request = SolveBatch.Request(targets=[matrix_to_pose(tip)] * 3,
                                     seed_names=list(model.joint_names),
                                     seed_positions=theta.tolist(),
                                     collisions=SolveBatch.Request.COLLISIONS_AVOID)
        service = f'{NAMESPACE}/ik_service/solve_batch'
        blocked = ros_client.call(SolveBatch, service, request)
        assert not blocked.success and list(blocked.error_codes) == [
            SolveBatch.Response.GOAL_IN_COLLISION] * 3, blocked.message
        request.collisions = SolveBatch.Request.COLLISIONS_IGNORE
        assert ros_client.call(SolveBatch, service, request).solved == [True] * 3
    finally:
        _apply(ros_client, _obstacle('', Obstacle.REMOVE))


def test_an_srdf_group_chooses_the_tip_and_names_its_groups_on_every_interface(
        panda_node, ros_client, panda, mid_poses):
    from ik_service_interfaces.srv import SolveBatch, SolvePath

    model = panda[0]
    theta, tip, _ = mid_poses
    solved = _solve_in_group(ros_client, model, theta, tip, 'arm')
    assert solved.success, solved.message
    assert solved.joint_names == list(model.joint_names)
    unknown = _solve_in_group(ros_client, model, theta, tip, 'legs')
    assert unknown.error_code == SolveIK.Response.INVALID_GROUP_NAME
    assert 'groups are: arm, arm_and_hand, hand' in unknown.message
    away = _solve_in_group(ros_client, model, theta, tip, 'hand', tip_frame='panda_hand_tcp')
    assert away.error_code == SolveIK.Response.INVALID_LINK_NAME
    assert "group 'hand' moves none of the joints" in away.message
    target = Pose()
    target.orientation.w = 1.0
    for kind, service, request in (
            (SolvePath, 'solve_path', SolvePath.Request(group='legs',
                                                        waypoints=[SolveIK.Request().target])),
            (SolveBatch, 'solve_batch', SolveBatch.Request(group='legs', targets=[target]))):
        answer = ros_client.call(kind, f'{NAMESPACE}/ik_service/{service}', request)
        assert answer.error_code == kind.Response.INVALID_GROUP_NAME, answer.message
        assert 'groups are: arm, arm_and_hand, hand' in answer.message


def _solve_in_group(ros_client, model, theta, tip_pose, group, tip_frame=''):
    request = SolveIK.Request(group=group, tip_frame=tip_frame)
    request.target.pose = matrix_to_pose(tip_pose)
    request.seed_names = list(model.joint_names)
    request.seed_positions = theta.tolist()
    return ros_client.call(SolveIK, SOLVE, request)
