# Copyright 2025 ik_service developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The package's own files mean what they say.

The manifests parse with catkin_pkg and declare the real dependencies, the
bundled URDF is the 2-link planar arm of our notes (checked against the
closed-form forward kinematics through Pinocchio), the YAML holds every node
parameter, the Panda YAML solves 6-D poses of panda_hand_tcp, the launch file compiles
and takes its arguments from ik_service.ros.launch_arguments (whose precedence
test_launch_arguments.py checks), and the generated SolveIK type has the fields, defaults
and codes of the contract.
"""

import ast
import math
from pathlib import Path
import py_compile
import re
import xml.etree.ElementTree as ET

from catkin_pkg.package import parse_package
from ik_service.solvers import SolverOptions
from ik_service.solvers.registry import METHOD_NAMES
import numpy as np
import pinocchio
import pytest
import yaml

REPO_ROOT = Path(__file__).resolve().parents[1]
INTERFACES = REPO_ROOT / 'interfaces' / 'ik_service_interfaces'
URDF = REPO_ROOT / 'config' / 'two_link.urdf'
LAUNCH = REPO_ROOT / 'launch' / 'ik_service.launch.py'
PARAMS = REPO_ROOT / 'config' / 'ik_service.yaml'
PANDA_PARAMS = REPO_ROOT / 'config' / 'panda.yaml'


def _names(dependencies):
    return {dependency.name for dependency in dependencies}


def test_package_xml_declares_real_dependencies():
    package = parse_package(str(REPO_ROOT / 'package.xml'))
    assert package.name == 'ik_service'
    assert package.package_format == 3
    assert package.get_build_type() == 'ament_python'
    run = {'rclpy', 'geometry_msgs', 'sensor_msgs', 'std_msgs', 'visualization_msgs',
           'diagnostic_msgs', 'ik_service_interfaces', 'python3-numpy', 'python3-yaml',
           'ament_index_python', 'launch', 'launch_ros'}
    assert run <= _names(package.exec_depends)
    assert {'ik_service_interfaces', 'rclpy'} <= _names(package.build_depends)
    assert {'ament_flake8', 'ament_pep257', 'python3-pytest'} <= _names(package.test_depends)
    assert package.licenses and package.maintainers


def test_setup_py_matches_package_xml():
    package = parse_package(str(REPO_ROOT / 'package.xml'))
    setup_py = (REPO_ROOT / 'setup.py').read_text()
    assert re.search(r"version='%s'" % re.escape(package.version), setup_py)
    assert "package_name = '%s'" % package.name in setup_py
    assert (REPO_ROOT / 'resource' / package.name).is_file()


def test_interface_package_xml_is_a_rosidl_interface_package():
    package = parse_package(str(INTERFACES / 'package.xml'))
    assert package.name == 'ik_service_interfaces'
    assert package.package_format == 3
    assert package.get_build_type() == 'ament_cmake'
    assert [group.name for group in package.member_of_groups] == ['rosidl_interface_packages']
    assert {'ament_cmake', 'rosidl_default_generators'} <= _names(package.buildtool_depends)
    assert 'geometry_msgs' in _names(package.build_depends)
    assert {'geometry_msgs', 'rosidl_default_runtime'} <= _names(package.exec_depends)
    cmake = (INTERFACES / 'CMakeLists.txt').read_text()
    assert '"srv/SolveIK.srv"' in cmake
    assert '"srv/SolveAll.srv"' in cmake
    assert 'DEPENDENCIES geometry_msgs' in cmake


def test_urdf_is_the_planar_two_link_arm():
    robot = ET.parse(URDF).getroot()
    assert robot.tag == 'robot'
    links = {link.get('name') for link in robot.findall('link')}
    assert links == {'base_link', 'link1', 'link2', 'tool0'}
    joints = {joint.get('name'): joint for joint in robot.findall('joint')}
    revolute = [name for name, joint in joints.items() if joint.get('type') == 'revolute']
    assert revolute == ['joint1', 'joint2']
    chain = [('joint1', 'base_link', 'link1', 0.0),
             ('joint2', 'link1', 'link2', 1.0),
             ('tool0_joint', 'link2', 'tool0', 1.0)]
    for name, parent, child, x in chain:
        joint = joints[name]
        assert joint.find('parent').get('link') == parent
        assert joint.find('child').get('link') == child
        xyz = [float(v) for v in joint.find('origin').get('xyz').split()]
        assert xyz == [x, 0.0, 0.0], name
    assert joints['tool0_joint'].get('type') == 'fixed'
    for name in revolute:
        axis = [float(v) for v in joints[name].find('axis').get('xyz').split()]
        assert axis == [0.0, 0.0, 1.0], name
        limit = joints[name].find('limit')
        lower, upper = float(limit.get('lower')), float(limit.get('upper'))
        assert lower == pytest.approx(-math.pi) and upper == pytest.approx(math.pi)
        assert float(limit.get('effort')) > 0 and float(limit.get('velocity')) > 0


def test_urdf_gives_the_closed_form_kinematics_in_pinocchio():
    """Closed form: x = l1 c1 + l2 c12, y = l1 s1 + l2 s12 (l1 = l2 = 1 m), and J."""
    model = pinocchio.buildModelFromXML(URDF.read_text())
    data = model.createData()
    assert model.nq == 2 and model.nv == 2
    assert list(model.names)[1:] == ['joint1', 'joint2']
    np.testing.assert_allclose(model.lowerPositionLimit, [-math.pi] * 2)
    np.testing.assert_allclose(model.upperPositionLimit, [math.pi] * 2)
    tool0 = model.getFrameId('tool0')
    rng = np.random.default_rng(7)
    for q in rng.uniform(-math.pi, math.pi, size=(50, 2)):
        pinocchio.computeJointJacobians(model, data, q)
        pinocchio.updateFramePlacements(model, data)
        t1, t12 = q[0], q[0] + q[1]
        expected = [math.cos(t1) + math.cos(t12), math.sin(t1) + math.sin(t12), 0.0]
        np.testing.assert_allclose(data.oMf[tool0].translation, expected, atol=1e-12)
        jacobian = pinocchio.getFrameJacobian(
            model, data, tool0, pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        expected_jacobian = [[-math.sin(t1) - math.sin(t12), -math.sin(t12)],
                             [math.cos(t1) + math.cos(t12), math.cos(t12)]]
        np.testing.assert_allclose(jacobian[:2], expected_jacobian, atol=1e-12)
        np.testing.assert_allclose(jacobian[5], [1.0, 1.0], atol=1e-12)


def _flatten(parameters, prefix=''):
    flat = {}
    for key, value in parameters.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, prefix + key + '.'))
        else:
            flat[prefix + key] = value
    return flat


def test_yaml_holds_every_parameter_for_a_position_only_arm():
    document = yaml.safe_load(PARAMS.read_text())
    # The node is named ik_service; '/**/ik_service' matches it in any namespace.
    (node_key,) = document
    assert node_key in ('ik_service', '/ik_service', '/**/ik_service'), node_key
    parameters = _flatten(document[node_key]['ros__parameters'])
    expected = {
        'robot_description', 'robot_description_file', 'robot_description_file_max_bytes',
        'robot_description_topic', 'base_frame', 'tip_frame', 'solver.method', 'solver.damping',
        'solver.max_iterations', 'solver.position_tolerance',
        'solver.orientation_tolerance', 'solver.timeout', 'solver.max_restarts',
        'solver.random_seed', 'solver.orientation_weight', 'solver.solution_choice',
        'following.max_joint_step', 'following.publish_best_effort',
        'following.joint_states_input_topic', 'markers.max_rate',
    }
    assert expected <= set(parameters), expected - set(parameters)
    assert parameters['solver.orientation_weight'] == 0.0
    assert parameters['solver.method'] in METHOD_NAMES
    assert parameters['solver.solution_choice'] in ('first', 'closest')
    assert parameters['solver.damping'] == SolverOptions().damping  # the method's own
    assert parameters['solver.timeout'] > 0
    assert parameters['robot_description_topic'] == 'robot_description'  # namespaced
    # Every parameter is documented by a comment in the file.
    lines = PARAMS.read_text().splitlines()
    for index, line in enumerate(lines):
        if re.match(r'^\s+\w+:\s*\S', line) and not line.strip().startswith('#'):
            assert lines[index - 1].strip().startswith('#'), 'undocumented: ' + line


def test_panda_yaml_solves_six_d_poses_of_the_tcp():
    from ik_service.core.model import RobotModel
    from ik_service.ros.parameters import BY_NAME
    from ik_service.ros.resources import resolve_path

    (node_key,) = yaml.safe_load(PANDA_PARAMS.read_text())
    parameters = _flatten(yaml.safe_load(PANDA_PARAMS.read_text())[node_key]['ros__parameters'])
    assert set(parameters) <= set(BY_NAME), set(parameters) - set(BY_NAME)
    assert parameters['solver.orientation_weight'] == 1.0
    assert parameters['solver.max_restarts'] == BY_NAME['solver.max_restarts'].default
    path = resolve_path(parameters['robot_description_file'])
    model = RobotModel.from_urdf_file(path, parameters['base_frame'],
                                      (parameters['tip_frame'],))
    assert model.tip_frames == ('panda_hand_tcp',) and model.m == 7


def test_launch_file_compiles_and_starts_the_node_of_the_plan(tmp_path):
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / 'launch.pyc'), doraise=True)
    tree = ast.parse(LAUNCH.read_text())
    functions = [node.name for node in tree.body if isinstance(node, ast.FunctionDef)]
    assert 'generate_launch_description' in functions
    calls = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            calls.setdefault(node.func.id, []).append(node)
    node_call = calls['Node'][0]
    keywords = {kw.arg: kw.value for kw in node_call.keywords}
    assert ast.literal_eval(keywords['package']) == 'ik_service'
    assert ast.literal_eval(keywords['executable']) == 'ik_node'
    assert ast.literal_eval(keywords['name']) == 'ik_service'
    for name in ('namespace', 'emulate_tty', 'parameters'):
        assert ast.unparse(keywords[name]) == f'plan.{name}'
    assert ast.unparse(keywords['additional_env']) == 'plan.environment'


def test_generated_solve_ik_type_matches_the_contract():
    from ik_service_interfaces.srv import SolveIK
    request_fields = SolveIK.Request.get_fields_and_field_types()
    assert request_fields == {
        'target': 'geometry_msgs/PoseStamped',
        'tip_frame': 'string',
        'extra_targets': 'sequence<geometry_msgs/PoseStamped>',
        'extra_tip_frames': 'sequence<string>',
        'seed_names': 'sequence<string>',
        'seed_positions': 'sequence<double>',
        'method': 'string',
        'damping': 'double',
        'timeout': 'double',
        'orientation_weight': 'double',
        'collisions': 'uint8',
    }
    request = SolveIK.Request()
    assert (request.damping, request.timeout, request.orientation_weight) == (-1.0, -1.0, -1.0)
    assert request.collisions == SolveIK.Request.COLLISIONS_PARAMETER == 0
    assert (SolveIK.Response.GOAL_IN_COLLISION, SolveIK.Response.INVALID_LINK_NAME,
            SolveIK.Response.COLLISION_CHECKING_UNAVAILABLE) == (-12, -18, -22)
    assert request.method == '' and request.tip_frame == ''
    assert SolveIK.Response.get_fields_and_field_types() == {
        'success': 'boolean',
        'error_code': 'int32',
        'message': 'string',
        'joint_names': 'sequence<string>',
        'positions': 'sequence<double>',
        'position_error': 'double',
        'orientation_error': 'double',
        'tip_errors': 'sequence<double>',
        'free_axes': 'sequence<string>',
        'iterations': 'int32',
        'restarts': 'int32',
        'solve_time': 'double',
    }
    codes = {'SUCCESS': 1, 'FAILURE': 99999, 'TIMED_OUT': -6, 'INVALID_ROBOT_STATE': -17,
             'INVALID_LINK_NAME': -18, 'FRAME_TRANSFORM_FAILURE': -21, 'NO_IK_SOLUTION': -31,
             'INVALID_REQUEST': -200, 'UNKNOWN_METHOD': -201, 'NO_ROBOT_MODEL': -202}
    for name, value in codes.items():
        assert getattr(SolveIK.Response, name) == value, name


def test_rviz_config_shows_the_robot_tf_the_markers_and_the_obstacles_in_any_namespace():
    config = yaml.safe_load((REPO_ROOT / 'config' / 'ik_service.rviz').read_text())
    manager = config['Visualization Manager']
    displays = {display['Name']: display for display in manager['Displays']}
    assert {'rviz_default_plugins/RobotModel', 'rviz_default_plugins/TF',
            'rviz_default_plugins/MarkerArray'} <= {d['Class'] for d in displays.values()}
    robot = displays['RobotModel']
    # relative names: RViz runs in the node's namespace (the launch file puts it there)
    assert robot['Description Topic']['Value'] == 'robot_description'
    assert robot['Description Topic']['Durability Policy'] == 'Transient Local'
    markers, obstacles = displays['IK markers'], displays['Obstacles']
    assert markers['Topic']['Value'] == 'ik_service/markers'
    assert set(markers['Namespaces']) == {'target', 'reached', 'error', 'label'}
    assert obstacles['Topic']['Value'] == 'ik_service/obstacle_markers'
    assert obstacles['Topic']['Durability Policy'] == 'Transient Local'
    launch = ast.parse((REPO_ROOT / 'launch' / 'ik_service.launch.py').read_text())
    (rviz,) = [call for call in ast.walk(launch) if isinstance(call, ast.Call)
               and any(k.arg == 'executable' and getattr(k.value, 'value', '') == 'rviz2'
                       for k in call.keywords)]
    assert ast.unparse({k.arg: k for k in rviz.keywords}['namespace'].value) == 'plan.namespace'
    root = ET.parse(URDF).getroot()
    children = {joint.find('child').get('link') for joint in root.iter('joint')}
    (base,) = [link.get('name') for link in root.iter('link') if link.get('name') not in children]
    assert manager['Global Options']['Fixed Frame'] == base
