"""
Shared fixtures: ROS isolation, a real ik_node process, and an rclpy client spinning in a thread.

Every test session gets its own ROS domain, and discovery stays on this machine's loopback.
"""

import os
import random
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from reliability_support import CallingClient

os.environ.setdefault('ROS_DOMAIN_ID', str(random.Random(os.getpid()).randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

REPOSITORY = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPOSITORY, 'config', 'ik_service.yaml')
TWO_LINK_URDF = os.path.join(REPOSITORY, 'config', 'two_link.urdf')
IK_NODE = os.path.join(os.path.dirname(sys.executable), 'ik_node')


class NodeProcess:
    """An ik_node started from its installed entry point, with its output captured."""

    def __init__(self, ros_arguments=(), params_file=CONFIG, solver_timeout=5.0):
        """
        Start the node with `--params-file params_file` (if any) and extra ROS arguments.

        solver_timeout [s] overrides solver.timeout (None keeps the file's): tests check
        behaviour, not speed, and a loaded machine must not turn a solve into a timeout.
        """
        command = [IK_NODE, '--ros-args']
        if params_file:
            command += ['--params-file', params_file]
        if solver_timeout is not None:
            command += ['-p', f'solver.timeout:={solver_timeout}']
        command += list(ros_arguments)
        environment = dict(os.environ, PYTHONFAULTHANDLER='1', PYTHONUNBUFFERED='1')
        self.process = subprocess.Popen(command, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, env=environment)
        self._lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        """Collect the node's output lines."""
        for line in self.process.stdout:
            self._lines.append(line)

    @property
    def output(self):
        """Return everything the node printed so far."""
        return ''.join(self._lines)

    def stop(self, sig=signal.SIGINT, timeout=15.0):
        """Send `sig`, wait for the exit; return the exit code, or 'hung' (stacks dumped)."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
        try:
            code = self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.send_signal(signal.SIGABRT)
            try:
                self.process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
            self.process.wait()
            code = 'hung'
        self._reader.join(timeout=5.0)
        return code

    def assert_stops_cleanly(self, sig=signal.SIGINT):
        """Stop with `sig`; fail the test unless the node exits 0 without a traceback."""
        assert self.stop(sig) == 0, self.output
        assert 'Traceback' not in self.output, self.output


class RosClient(CallingClient):
    """A CallingClient on rclpy's default context whose calls fail the test if unanswered."""

    def __init__(self, name='ik_test_client'):
        """Initialise rclpy's default context if needed and start spinning a client node."""
        import rclpy

        if not rclpy.ok():
            rclpy.init()
        super().__init__(name)
        self._answered = set()

    def call(self, service_type, name, request, timeout=20.0):
        """
        Call a service and return its response; fail the test if it does not answer.

        The first call to a service name is sent again, after 1, 2, 4, ... s, until one copy
        is answered: just after discovery the server may not have matched this client's
        reply reader yet, and rmw_fastrtps drops a reply it cannot deliver within 100 ms
        (a fresh PR2 node's first reply was lost so on a busy CI machine). Later calls to
        the name are sent once, so a node that stops answering still fails the test.
        """
        deadline = time.monotonic() + timeout
        assert self.client(service_type, name).wait_for_service(timeout_sec=timeout), \
            f'{name} is not available'
        wait = timeout if name in self._answered else 1.0
        response = None
        while response is None and time.monotonic() < deadline:
            wait = min(wait, max(deadline - time.monotonic(), 0.0))
            response = super().call(service_type, name, request, wait)
            wait *= 2
        assert response is not None, f'{name} did not answer within {timeout} s'
        self._answered.add(name)
        return response


@pytest.fixture(scope='session')
def ros_client():
    """Yield a spinning RosClient for the whole session, shut rclpy down after it."""
    import rclpy

    client = RosClient()
    yield client
    client.close()
    rclpy.try_shutdown()


def central_difference(function, theta, h):
    """
    Return the central finite difference of `function` at theta (m,), on a last axis.

    (f(theta + h e_i) - f(theta - h e_i)) / 2h for each i: error O(h^2).
    """
    columns = []
    for i in range(theta.size):
        step = np.zeros_like(theta)
        step[i] = h
        columns.append((function(theta + step) - function(theta - step)) / (2 * h))
    return np.stack(columns, axis=-1)


def wait_for(predicate, timeout=20.0, interval=0.01):
    """Poll `predicate` until it is truthy or `timeout` passes; return its last value."""
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(interval)
        value = predicate()
    return value


_BACKENDS = {}


def backend_of(robot):
    """
    Return a PinocchioBackend of a robot, cached for the session (tests do not write to it).

    robot: a name of `ik_service.core.robots.EXAMPLE_ROBOTS` (its standard base and tips),
    'two_link' (the bundled arm, tip tool0), or 'panda_from_link2' (Panda with base
    panda_link2, a base that is not the root: a base transform).
    """
    if robot not in _BACKENDS:
        from ik_service.core.model import RobotModel
        from ik_service.core.pinocchio_backend import PinocchioBackend
        from ik_service.core.robots import example_robot, load_example_robot

        if robot == 'two_link':
            model = RobotModel.from_urdf_file(TWO_LINK_URDF, 'base_link', 'tool0')
        elif robot == 'panda_from_link2':
            path, _, tips = example_robot('panda')
            model = RobotModel.from_urdf_file(path, 'panda_link2', tips)
        else:
            model = load_example_robot(robot)
        _BACKENDS[robot] = PinocchioBackend(model)
    return _BACKENDS[robot]


def example_node(robot, namespace, extra=()):
    """
    Return a NodeProcess of ik_node on an example robot, in `namespace`.

    The robot's standard base and tip, solving 6-D poses (orientation_weight 1); extra:
    more ROS arguments.
    """
    from ik_service.core.robots import example_robot

    path, base, tips = example_robot(robot)
    return NodeProcess(['-r', f'__ns:={namespace}', '-p', f'robot_description_file:={path}',
                        '-p', f'base_frame:={base}', '-p', f'tip_frame:={tips[0]}',
                        '-p', 'solver.orientation_weight:=1.0', *extra])


@pytest.fixture(scope='session')
def panda():
    """Return (model, backend) of example-robot-data's Panda, built apart from any node."""
    backend = backend_of('panda')
    return backend.model, backend
