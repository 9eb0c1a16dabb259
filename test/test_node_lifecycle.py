"""The managed node (ik_lifecycle_node) through the standard lifecycle services, over real ROS."""

import math
import signal

from geometry_msgs.msg import PoseStamped
from ik_service_interfaces.srv import SolveIK
from ik_testing.clients import set_parameter, wait_for
from ik_testing.processes import IK_LIFECYCLE_NODE, NodeProcess
from ik_testing.robots import three_link_urdf
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
import pytest
from sensor_msgs.msg import JointState

NODE = '/managed/ik_service'


def two_link_reach(theta):
    """Return the tip position (x, y) of the 2-link arm at theta."""
    t1, t2 = theta
    return math.cos(t1) + math.cos(t1 + t2), math.sin(t1) + math.sin(t1 + t2)


@pytest.fixture(scope='module')
def managed():
    """Start ik_lifecycle_node on the bundled arm in /managed; it starts unconfigured."""
    process = NodeProcess(['-r', '__ns:=/managed'], executable=IK_LIFECYCLE_NODE)
    yield process
    process.assert_stops_cleanly(signal.SIGINT)


def state_of(ros_client):
    """Return the node's lifecycle state id (lifecycle_msgs/State)."""
    return ros_client.call(GetState, f'{NODE}/get_state', GetState.Request()).current_state.id


def change(ros_client, transition):
    """Ask for a lifecycle transition (lifecycle_msgs/Transition id); return its success."""
    request = ChangeState.Request(transition=Transition(id=transition))
    return ros_client.call(ChangeState, f'{NODE}/change_state', request).success


def serving(ros_client):
    """Return whether ~/solve is offered (after the graph settles)."""
    return ros_client.client(SolveIK, f'{NODE}/solve').wait_for_service(timeout_sec=1.0)


def solve_at(ros_client, x, y):
    """Call ~/solve on a position target; return the response."""
    request = SolveIK.Request()
    request.target.pose.position.x, request.target.pose.position.y = x, y
    return ros_client.call(SolveIK, f'{NODE}/solve', request)


def test_each_transition_through_the_lifecycle_services(managed, ros_client):
    assert state_of(ros_client) == State.PRIMARY_STATE_UNCONFIGURED
    assert not serving(ros_client)
    assert change(ros_client, Transition.TRANSITION_CONFIGURE)
    assert state_of(ros_client) == State.PRIMARY_STATE_INACTIVE
    assert 'configured: robot from' in managed.output
    assert not serving(ros_client), 'inactive: nothing is served'

    assert change(ros_client, Transition.TRANSITION_ACTIVATE)
    assert state_of(ros_client) == State.PRIMARY_STATE_ACTIVE
    response = solve_at(ros_client, 1.2, 0.5)
    assert response.success and list(response.joint_names) == ['joint1', 'joint2']
    assert math.dist(two_link_reach(response.positions), (1.2, 0.5)) < 1e-5
    followed = []
    subscription = ros_client.node.create_subscription(
        JointState, '/managed/joint_states', followed.append, 10)
    target = ros_client.node.create_publisher(PoseStamped, f'{NODE}/target_pose', 1)
    try:
        message = PoseStamped()
        message.pose.position.x, message.pose.position.y = 0.3, 1.6
        assert wait_for(lambda: (target.publish(message), followed)[1], timeout=10.0,
                        interval=0.1), 'active: following follows'
        assert math.dist(two_link_reach(followed[-1].position), (0.3, 1.6)) < 1e-5

        assert change(ros_client, Transition.TRANSITION_DEACTIVATE)
        assert state_of(ros_client) == State.PRIMARY_STATE_INACTIVE
        assert wait_for(lambda: not serving(ros_client), timeout=10.0), 'deactivated: gone'
        assert wait_for(lambda: target.get_subscription_count() == 0, timeout=10.0), \
            'deactivated: no target subscription'
    finally:
        ros_client.node.destroy_subscription(subscription)
        ros_client.node.destroy_publisher(target)

    assert change(ros_client, Transition.TRANSITION_ACTIVATE), 'active again'
    assert wait_for(lambda: serving(ros_client), timeout=10.0)
    assert solve_at(ros_client, 0.8, 1.1).success
    assert change(ros_client, Transition.TRANSITION_DEACTIVATE)
    assert change(ros_client, Transition.TRANSITION_CLEANUP)
    assert state_of(ros_client) == State.PRIMARY_STATE_UNCONFIGURED
    assert 'the robot is released' in managed.output


def test_cleanup_releases_the_robot_and_configure_loads_the_one_named_now(managed,
                                                                          ros_client):
    assert state_of(ros_client) == State.PRIMARY_STATE_UNCONFIGURED
    # unconfigured: a robot change is checked (a broken one refused), not loaded
    refused = set_parameter(ros_client, NODE, 'robot_description', '<robot name="x">')
    assert not refused.successful and 'not well-formed' in refused.reason
    assert set_parameter(ros_client, NODE, 'robot_description', three_link_urdf()).successful
    assert set_parameter(ros_client, NODE, 'tip_frame', 'tip').successful
    assert change(ros_client, Transition.TRANSITION_CONFIGURE)
    assert change(ros_client, Transition.TRANSITION_ACTIVATE)
    assert wait_for(lambda: serving(ros_client), timeout=10.0)
    response = solve_at(ros_client, 0.6, 0.9)
    assert response.success and list(response.joint_names) == ['a', 'b', 'c'], response.message
    a, b, c = response.positions
    reach = (0.5 * (math.cos(a) + math.cos(a + b) + math.cos(a + b + c)),
             0.5 * (math.sin(a) + math.sin(a + b) + math.sin(a + b + c)))
    assert math.dist(reach, (0.6, 0.9)) < 1e-5
    # shutdown from active: finalized, nothing served, and the process still stops cleanly
    assert change(ros_client, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert state_of(ros_client) == State.PRIMARY_STATE_FINALIZED
    assert wait_for(lambda: not serving(ros_client), timeout=10.0)


def test_a_configure_that_cannot_start_following_fails_with_the_reason(ros_client):
    process = NodeProcess(['-r', '__ns:=/unmanaged',
                           '-p', 'following.output:=float64_multi_array'],
                          executable=IK_LIFECYCLE_NODE)
    try:
        request = ChangeState.Request(transition=Transition(
            id=Transition.TRANSITION_CONFIGURE))
        assert not ros_client.call(ChangeState, '/unmanaged/ik_service/change_state',
                                   request).success
        state = ros_client.call(GetState, '/unmanaged/ik_service/get_state', GetState.Request())
        assert state.current_state.id == State.PRIMARY_STATE_UNCONFIGURED
        assert wait_for(lambda: 'set following.command_rate' in process.output, timeout=5.0)
    finally:
        process.assert_stops_cleanly(signal.SIGINT)
