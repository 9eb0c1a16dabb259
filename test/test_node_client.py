"""ik_client, the shell client of the venv, against a real node."""

import json
import os
import signal
import subprocess
import sys

from ik_service_interfaces.srv import SolveIK
from ik_testing.processes import NodeProcess
import pytest

IK_CLIENT = os.path.join(os.path.dirname(sys.executable), 'ik_client')


@pytest.fixture(scope='module')
def node():
    """Start ik_node on the bundled robot in the /client namespace."""
    process = NodeProcess(['-r', '__ns:=/client'])
    yield process
    process.assert_stops_cleanly(signal.SIGINT)


def run_client(*arguments):
    """Run ik_client and return (exit code, output)."""
    done = subprocess.run([IK_CLIENT, *arguments], capture_output=True, text=True,
                          timeout=60)
    return done.returncode, done.stdout + done.stderr


def test_solves_and_prints_the_joints(node):
    code, output = run_client('1.2', '0.5', '--service', '/client/ik_service/solve')
    assert code == 0, output
    assert 'solved (SUCCESS)' in output
    assert 'joint1' in output and 'joint2' in output


def test_overrides_reach_the_service(node):
    code, output = run_client('0.5', '1.2', '--method', 'newton', '--seed', 'joint1=0.1',
                              'joint2=0.2', '--service', '/client/ik_service/solve')
    assert code == 0, output
    assert 'solved by newton' in output


def test_failures_set_the_exit_code(node):
    code, output = run_client('4.0', '0.0', '--service', '/client/ik_service/solve')
    assert code == 1, output
    assert 'not solved (NO_IK_SOLUTION)' in output or 'not solved (TIMED_OUT)' in output
    code, output = run_client('1.0', '0.0', '--tip', 'hand', '--service',
                              '/client/ik_service/solve')
    assert code == 1 and 'INVALID_LINK_NAME' in output, output


def test_a_refused_request_prints_its_code_and_message_only(node):
    code, output = run_client('1.0', '0.0', '--tip', 'hand', '--service',
                              '/client/ik_service/solve')
    assert code == 1
    assert output.startswith("not solved (INVALID_LINK_NAME): unknown tip frame 'hand'")
    assert output.strip().count('\n') == 0, output
    assert 'position error' not in output and 'iterations' not in output


def test_an_unreachable_target_prints_the_best_effort_and_its_residuals(node):
    code, output = run_client('4.0', '0.0', '--service', '/client/ik_service/solve')
    assert code == 1
    assert 'best effort:' in output and 'joint1' in output
    assert 'iterations' in output and 'restarts' in output, output
    assert '(rx ry rz free)' in output  # the bundled YAML solves position only


def test_json_prints_the_whole_response(node):
    code, output = run_client('1.2', '0.5', '--json', '--service', '/client/ik_service/solve')
    assert code == 0, output
    response = json.loads(output)
    assert set(response) == set(SolveIK.Response.get_fields_and_field_types())
    assert response['success'] is True and response['error_code'] == 1
    assert response['joint_names'] == ['joint1', 'joint2']
    assert len(response['positions']) == 2 and len(response['tip_errors']) == 6
    assert response['free_axes'] == ['rx', 'ry', 'rz']


def test_no_service_is_exit_code_3():
    code, output = run_client('1.0', '0.0', '--service', '/nobody/solve', '--wait', '1')
    assert code == 3
    assert 'no answer from /nobody/solve' in output


def test_bad_arguments_are_exit_code_2():
    code, output = run_client('1.0')
    assert code == 2 and 'x y or x y z' in output
