"""
Child processes of the tests and benchmarks: any command, or a real ik_node.

A process's output (stdout and stderr together) is read by a thread into memory, so the
child never blocks on a full pipe and `output` is everything it printed so far. A child
still running when this process exits is stopped then (SIGTERM, then SIGKILL): a test that
fails before it stops its node, or a run interrupted by Ctrl-C or SIGTERM, leaves no node
behind.
"""

import atexit
import os
import signal
import subprocess
import sys
import threading

from ik_testing.robots import CONFIG

IK_NODE = os.path.join(os.path.dirname(sys.executable), 'ik_node')
IK_LIFECYCLE_NODE = os.path.join(os.path.dirname(sys.executable), 'ik_lifecycle_node')

_RUNNING = set()  # the Popen of every ChildProcess started and not yet waited for


@atexit.register
def _stop_survivors(grace=5.0):
    """Stop the children still running at exit: SIGTERM, and SIGKILL after `grace` [s]."""
    survivors = [process for process in _RUNNING if process.poll() is None]
    for process in survivors:
        process.terminate()
    for process in survivors:
        try:
            process.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


class ChildProcess:
    """A child process with its output captured; stopped by a signal, dumped if it hangs."""

    def __init__(self, command, env=None):
        """
        Start `command` (a list) with `env` (None: this process's environment).

        PYTHONFAULTHANDLER and PYTHONUNBUFFERED are set, so a Python child prints its
        output as it goes and its stacks on SIGABRT.
        """
        self.command = list(command)
        environment = dict(os.environ if env is None else env, PYTHONFAULTHANDLER='1',
                           PYTHONUNBUFFERED='1')
        self.process = subprocess.Popen(self.command, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, env=environment)
        _RUNNING.difference_update([process for process in _RUNNING
                                    if process.poll() is not None])
        _RUNNING.add(self.process)
        self._lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        """Collect the child's output lines."""
        for line in self.process.stdout:
            self._lines.append(line)

    @property
    def output(self):
        """Return everything the child printed so far."""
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
        _RUNNING.discard(self.process)
        self._reader.join(timeout=5.0)
        return code

    def assert_stops_cleanly(self, sig=signal.SIGINT):
        """Stop with `sig`; fail unless the child exits 0 without a traceback."""
        assert self.stop(sig) == 0, self.output
        assert 'Traceback' not in self.output, self.output


class NodeProcess(ChildProcess):
    """An ik_node started from its installed entry point, with its output captured."""

    def __init__(self, ros_arguments=(), params_file=CONFIG, solver_timeout=5.0, env=None,
                 executable=IK_NODE):
        """
        Start the node with `--params-file params_file` (if any) and extra ROS arguments.

        solver_timeout [s] overrides solver.timeout (None keeps the file's): tests check
        behaviour, not speed, and a loaded machine must not turn a solve into a timeout.
        """
        command = [executable, '--ros-args']
        if params_file:
            command += ['--params-file', params_file]
        if solver_timeout is not None:
            command += ['-p', f'solver.timeout:={solver_timeout}']
        super().__init__(command + list(ros_arguments), env)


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


def topic_node(namespace, solver_timeout=5.0):
    """Start ik_node with no robot named: it reads `namespace`/robot_description."""
    return NodeProcess(['-r', f'__ns:={namespace}',
                        '-p', f'robot_description_topic:={namespace}/robot_description',
                        '-p', 'solver.orientation_weight:=0.0'], params_file=None,
                       solver_timeout=solver_timeout)
