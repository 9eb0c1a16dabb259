"""
Shared fixtures: ROS isolation, an rclpy client spinning in a thread, the Panda model.

Every test session gets its own ROS domain, and discovery stays on this machine's loopback.
The support code (node processes, clients, the judge, the drills) is the package
ik_testing at the repository root, which pytest puts on the path (setup.cfg: pythonpath).
"""

import os
import random
import signal

from ik_testing.clients import RosClient
from ik_testing.robots import backend_of
import pytest

os.environ.setdefault('ROS_DOMAIN_ID', str(random.Random(os.getpid()).randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# SIGTERM interrupts the run as Ctrl-C does: the running test's clean-up runs, pytest reports
# the interruption, and ik_testing.processes stops the node processes still running at exit
signal.signal(signal.SIGTERM, signal.default_int_handler)


@pytest.fixture(scope='session')
def ros_client():
    """Yield a spinning RosClient for the whole session, shut rclpy down after it."""
    import rclpy

    client = RosClient()
    yield client
    client.close()
    rclpy.try_shutdown()


@pytest.fixture(scope='session')
def panda():
    """Return (model, backend) of example-robot-data's Panda, built apart from any node."""
    backend = backend_of('panda')
    return backend.model, backend
