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
A real `colcon build` of ik_service and ik_service_interfaces.

Both packages are copied from the working tree into a temporary workspace and
built by colcon with the virtualenv as the underlay, as a ROS 2 user would
build them; then the install tree is checked for what `ros2 run` and
`ros2 launch` need.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)
INTERFACES_SRC = REPO_ROOT / 'interfaces' / 'ik_service_interfaces'
# Never copied into the workspace: not part of the package sources.
NOT_SOURCES = ('.git', '.venv', 'build', 'install', 'log', 'interfaces',
               '__pycache__', '*.egg-info', '.pytest_cache', '.hypothesis')
PY_VERSION = 'python%d.%d' % sys.version_info[:2]


def _colcon_env():
    env = dict(os.environ)
    env['PATH'] = str(VENV / 'bin') + os.pathsep + env.get('PATH', '')
    env['AMENT_PREFIX_PATH'] = str(VENV)
    env['CMAKE_PREFIX_PATH'] = str(VENV)
    env.pop('COLCON_PREFIX_PATH', None)
    return env


@pytest.fixture(scope='module')
def install_base(tmp_path_factory):
    """Build both packages with colcon; return the install directory."""
    workspace = tmp_path_factory.mktemp('colcon_ws')
    src = workspace / 'src'
    shutil.copytree(REPO_ROOT, src / 'ik_service',
                    ignore=shutil.ignore_patterns(*NOT_SOURCES))
    shutil.copytree(INTERFACES_SRC, src / 'ik_service_interfaces')
    command = [
        sys.executable, '-m', 'colcon', '--log-base', str(workspace / 'log'),
        'build',
        '--base-paths', str(src),
        '--build-base', str(workspace / 'build'),
        '--install-base', str(workspace / 'install'),
        '--event-handlers', 'console_cohesion+', 'summary+',
        '--cmake-args', '-DBUILD_TESTING=OFF',
        '-DPython3_EXECUTABLE=' + sys.executable,
    ]
    start = time.monotonic()
    result = subprocess.run(command, cwd=workspace, env=_colcon_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, timeout=900)
    print('colcon build took %.1f s' % (time.monotonic() - start))
    assert result.returncode == 0, 'colcon build failed:\n' + result.stdout
    assert 'Summary: 2 packages finished' in result.stdout, result.stdout
    return workspace / 'install'


def test_executables_installed_where_ros2_run_finds_them(install_base):
    prefix = install_base / 'ik_service'
    for executable in ('ik_node', 'ik_client'):
        script = prefix / 'lib' / 'ik_service' / executable
        assert script.is_file(), script
        assert os.access(script, os.X_OK), script
        text = script.read_text()
        assert text.startswith('#!'), text
        assert "'console_scripts', '%s'" % executable in text, text
    entry_points = list(
        (prefix / 'lib' / PY_VERSION / 'site-packages').glob('ik_service-*/entry_points.txt'))
    assert len(entry_points) == 1, entry_points
    text = entry_points[0].read_text()
    assert 'ik_node = ik_service.ros.node:main' in text, text
    assert 'ik_client = ik_service.ros.client:main' in text, text


def test_package_registered_in_ament_index(install_base):
    share = install_base / 'ik_service' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'ik_service').is_file()
    assert (share / 'ik_service' / 'package.xml').read_text() == \
        (REPO_ROOT / 'package.xml').read_text()


def test_launch_config_and_urdf_installed(install_base):
    share = install_base / 'ik_service' / 'share' / 'ik_service'
    for relative in ('launch/ik_service.launch.py', 'config/ik_service.yaml',
                     'config/two_link.urdf'):
        installed = share / relative
        assert installed.is_file(), installed
        assert installed.read_bytes() == (REPO_ROOT / relative).read_bytes(), relative


def test_python_package_installed(install_base):
    site_packages = install_base / 'ik_service' / 'lib' / PY_VERSION / 'site-packages'
    assert (site_packages / 'ik_service' / '__init__.py').is_file()
    assert not (site_packages / 'test').exists(), 'test/ must not be installed'
    assert not (site_packages / 'ik_testing').exists(), 'ik_testing/ must not be installed'


def test_interface_type_installed_and_importable(install_base):
    prefix = install_base / 'ik_service_interfaces'
    srv = prefix / 'share' / 'ik_service_interfaces' / 'srv' / 'SolveIK.srv'
    assert srv.read_text() == (INTERFACES_SRC / 'srv' / 'SolveIK.srv').read_text()
    site_packages = prefix / 'lib' / PY_VERSION / 'site-packages'
    assert (site_packages / 'ik_service_interfaces' / 'srv' / '_solve_ik.py').is_file()
    assert list((site_packages / 'ik_service_interfaces').glob('*__rosidl_typesupport_c*.so'))

    # Import the generated module from the colcon install tree (not the venv's
    # copy) and build a request and a response of the generated type.
    env = _colcon_env()
    env['PYTHONPATH'] = str(site_packages)
    env['LD_LIBRARY_PATH'] = str(prefix / 'lib') + os.pathsep + env.get('LD_LIBRARY_PATH', '')
    probe = (
        'import ik_service_interfaces.srv as srv\n'
        'from ik_service_interfaces.srv import SolveIK\n'
        'request = SolveIK.Request()\n'
        'response = SolveIK.Response()\n'
        'print(srv.__file__)\n'
        'print(request.damping, request.timeout, request.orientation_weight)\n'
        'print(SolveIK.Response.SUCCESS, SolveIK.Response.NO_ROBOT_MODEL)\n'
    )
    result = subprocess.run([sys.executable, '-c', probe], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=60)
    assert result.returncode == 0, result.stdout
    lines = result.stdout.strip().splitlines()
    assert lines[-3].startswith(str(site_packages)), lines
    assert lines[-2] == '-1.0 -1.0 -1.0'
    assert lines[-1] == '1 -202'
