"""
The launch file's precedence (ik_service.ros.launch_arguments), and nodes started by it.

launch is not on PyPI: the launch file hands its arguments to `plan_launch`, so the plans
are checked here, then run as real nodes with the same parameters (a params file, then the
overrides), whose parameter services and loaded robots are read over ROS.
"""

import ast
import os
import signal

from ik_service.core.robots import example_robot
from ik_service.ros.launch_arguments import ARGUMENTS, LaunchArgumentError, plan_launch
from ik_service_interfaces.srv import SolveIK
from ik_testing.clients import wait_for
from ik_testing.processes import NodeProcess
from ik_testing.robots import REPOSITORY
import pytest
from rcl_interfaces.srv import GetParameters

CONFIG = os.path.join(REPOSITORY, 'config')
BUNDLED = os.path.join(CONFIG, 'ik_service.yaml')
PANDA_YAML = os.path.join(CONFIG, 'panda.yaml')
LAUNCH = os.path.join(REPOSITORY, 'launch', 'ik_service.launch.py')


def plan(terminal=False, **arguments):
    """Return the plan of launch arguments, with this repository as the share directory."""
    return plan_launch(arguments, REPOSITORY, terminal)


def ros_arguments(launch_plan):
    """Return (params file or None, ROS arguments) that start ik_node as the plan says."""
    files = [item for item in launch_plan.parameters if isinstance(item, str)]
    arguments = []
    if launch_plan.namespace:
        arguments += ['-r', f'__ns:={launch_plan.namespace}']
    for item in launch_plan.parameters:
        if isinstance(item, dict):
            for name, value in item.items():
                arguments += ['-p', f'{name}:=' + (str(value) if value else "''")]
    assert len(files) <= 1
    return (files[0] if files else None), arguments


def parameters_of(ros_client, node, names):
    """Return {name: value} of string parameters of a running node."""
    response = ros_client.call(GetParameters, f'{node}/get_parameters',
                               GetParameters.Request(names=list(names)))
    return {name: value.string_value for name, value in zip(names, response.values)}


def test_no_argument_is_the_bundled_arm_with_its_file():
    launch_plan = plan()
    assert launch_plan.parameters == [BUNDLED]
    assert launch_plan.robot_file == os.path.join(CONFIG, 'two_link.urdf')
    assert launch_plan.namespace == '' and not launch_plan.rviz


def test_a_urdf_alone_takes_the_node_defaults_not_the_two_link_file():
    launch_plan = plan(urdf='/robots/panda.urdf')
    assert launch_plan.parameters == [{'robot_description_file': '/robots/panda.urdf',
                                       'robot_description': ''}]
    assert launch_plan.robot_file == '/robots/panda.urdf'


def test_a_params_file_chooses_the_robot():
    launch_plan = plan(params_file=PANDA_YAML)
    assert launch_plan.parameters == [PANDA_YAML]
    assert launch_plan.robot_file == example_robot('panda')[0]


def test_launch_arguments_beat_the_params_file():
    launch_plan = plan(params_file=PANDA_YAML, urdf='/robots/other.urdf',
                       base_frame='base', tip_frame='tool', namespace='/arm')
    assert launch_plan.parameters == [PANDA_YAML, {
        'robot_description_file': '/robots/other.urdf', 'robot_description': '',
        'base_frame': 'base', 'tip_frame': 'tool'}]
    assert launch_plan.robot_file == '/robots/other.urdf'
    assert launch_plan.namespace == '/arm'


def test_frames_alone_override_the_bundled_file():
    launch_plan = plan(tip_frame='link2')
    assert launch_plan.parameters == [BUNDLED, {'tip_frame': 'link2'}]


def test_colours_only_on_a_terminal():
    assert plan(terminal=True).emulate_tty
    assert 'RCUTILS_COLORIZED_OUTPUT' not in plan(terminal=True).environment
    piped = plan(terminal=False)
    assert not piped.emulate_tty
    assert piped.environment['RCUTILS_COLORIZED_OUTPUT'] == '0'


def test_use_sim_time_reaches_every_node_only_when_asked():
    assert not plan().use_sim_time
    assert all('use_sim_time' not in item for item in plan().parameters if isinstance(item, dict))
    launch_plan = plan(use_sim_time='true', urdf=example_robot('panda')[0])
    assert launch_plan.use_sim_time and launch_plan.parameters[-1]['use_sim_time'] is True
    with pytest.raises(LaunchArgumentError, match="use_sim_time:='sometimes' must be"):
        plan(use_sim_time='sometimes')


def test_a_node_on_sim_time_serves_without_a_clock(ros_client):
    params_file, ros_args = ros_arguments(plan(namespace='/launch_sim', use_sim_time='true'))
    node = NodeProcess(ros_args, params_file=params_file)
    try:
        response = ros_client.call(GetParameters, '/launch_sim/ik_service/get_parameters',
                                   GetParameters.Request(names=['use_sim_time']))
        assert response.values[0].bool_value is True
        request = SolveIK.Request()
        request.target.pose.position.x, request.target.pose.position.y = 1.2, 0.5
        assert ros_client.call(SolveIK, '/launch_sim/ik_service/solve', request).success
    finally:
        node.assert_stops_cleanly(signal.SIGINT)


def test_rviz_comes_with_the_shipped_config():
    launch_plan = plan(rviz='true')
    assert launch_plan.rviz
    assert launch_plan.rviz_config == os.path.join(CONFIG, 'ik_service.rviz')
    assert os.path.isfile(launch_plan.rviz_config)


@pytest.mark.parametrize('arguments, words', [
    ({'robot': 'x'}, "unknown launch arguments ['robot']; they are: urdf"),
    ({'params_file': '/nonexistent.yaml'}, "params_file '/nonexistent.yaml' is not a file"),
    ({'rviz': 'maybe'}, "rviz:='maybe' must be true or false"),
])
def test_bad_arguments_are_refused_with_a_reason(arguments, words):
    with pytest.raises(LaunchArgumentError, match=words.replace('[', r'\[').replace(
            ']', r'\]')):
        plan(**arguments)


def test_launch_file_declares_the_arguments_and_uses_the_plan():
    tree = ast.parse(open(LAUNCH, encoding='utf-8').read())
    source = ast.unparse(tree)
    assert 'from ik_service.ros.launch_arguments import ARGUMENTS, plan_launch' in source
    assert 'OpaqueFunction(function=_nodes)' in source
    assert 'DeclareLaunchArgument(argument.name' in source
    assert {argument.name for argument in ARGUMENTS} == {
        'urdf', 'params_file', 'base_frame', 'tip_frame', 'namespace', 'rviz', 'use_sim_time',
        'managed'}
    assert "'use_sim_time': plan.use_sim_time" in source  # robot_state_publisher and RViz
    assert 'executable=plan.executable' in source


def test_managed_starts_the_lifecycle_node_and_the_plain_node_stays_the_default():
    assert plan().executable == 'ik_node'
    assert plan(managed='false').executable == 'ik_node'
    assert plan(managed='true').executable == 'ik_lifecycle_node'
    with pytest.raises(LaunchArgumentError, match="managed:='later' must be true or false"):
        plan(managed='later')


@pytest.mark.parametrize('arguments, namespace, expected', [
    ({}, '/launch_default', {'base_frame': '', 'tip_frame': ''}),
    ({'params_file': PANDA_YAML}, '/launch_file',
     {'base_frame': 'panda_link0', 'tip_frame': 'panda_hand_tcp'}),
    ({'urdf': example_robot('panda')[0], 'tip_frame': 'panda_hand_tcp'}, '/launch_urdf',
     {'robot_description_file': example_robot('panda')[0], 'tip_frame': 'panda_hand_tcp'}),
    ({'params_file': PANDA_YAML, 'tip_frame': 'panda_link8'}, '/launch_both',
     {'base_frame': 'panda_link0', 'tip_frame': 'panda_link8'}),
])
def test_nodes_started_from_a_plan_have_its_parameters(ros_client, arguments, namespace,
                                                       expected):
    params_file, ros_args = ros_arguments(plan(namespace=namespace, **arguments))
    node = NodeProcess(ros_args, params_file=params_file)
    try:
        assert wait_for(lambda: 'loaded robot' in node.output), node.output
        assert parameters_of(ros_client, f'{namespace}/ik_service', expected) == expected
        tip = expected['tip_frame'] or 'tool0'
        assert f'tip {tip},' in node.output, node.output
    finally:
        node.assert_stops_cleanly(signal.SIGINT)


def test_a_urdf_alone_solves_six_d_poses(ros_client):
    """The issue's case: urdf:=panda.urdf must not inherit the 2-link position-only set-up."""
    params_file, ros_args = ros_arguments(plan(namespace='/launch_6d',
                                               urdf=example_robot('panda')[0]))
    node = NodeProcess(ros_args, params_file=params_file)
    try:
        request = SolveIK.Request()
        request.target.pose.position.x, request.target.pose.position.z = 0.4, 0.4
        request.target.pose.orientation.x = 1.0  # tool pointing down
        response = ros_client.call(SolveIK, '/launch_6d/ik_service/solve', request)
        assert response.success, response.message
        assert list(response.free_axes) == []
        assert response.orientation_error < 1e-5
        assert 'tip panda_hand_tcp,' in node.output
    finally:
        node.assert_stops_cleanly(signal.SIGINT)
