"""
What the benchmarks share: the machine notes, a private ROS domain, the results files' parts.

The support code the benchmarks share with test/ is the package ik_testing at the
repository root.

A package, so `make benchmark` (which runs benchmark/*.py) does not run it; the scripts are
run as `python benchmark/<name>.py`, which puts benchmark/ on the path.
"""

import os
import platform
import random
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def machine_notes():
    """Return a short description of this machine, the software and the ROS set-up."""
    cpu = platform.processor()
    try:
        with open('/proc/cpuinfo') as cpuinfo:
            cpu = next(line.split(':', 1)[1].strip() for line in cpuinfo
                       if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    commit = subprocess.run(['git', '-C', REPO, 'rev-parse', '--short', 'HEAD'],
                            capture_output=True, text=True).stdout.strip()
    return {'cpu': cpu, 'cores': os.cpu_count(), 'python': platform.python_version(),
            'system': platform.platform(),
            'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
            'ros_domain_id': os.environ.get('ROS_DOMAIN_ID', '0'), 'commit': commit,
            'load_average_at_start': [round(value, 2) for value in os.getloadavg()]}


def relative_commands(commands):
    """Return the commands (strings) with this repository's path left out of them."""
    return [command.replace(REPO + os.sep, '') for command in commands]


def private_ros_domain():
    """
    Put this process and its children on a loopback ROS domain of their own; return its command.

    ROS_DOMAIN_ID is kept if set, else drawn in 1..101; discovery stays on this machine.
    Returns the line that reruns this script so ('ROS_DOMAIN_ID=... python script args').
    """
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return (f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "
            f"{sys.executable} {' '.join(sys.argv)}")


def command_block(commands):
    """Return the markdown 'Commands:' section: the commands, relative, in a fenced block."""
    lines = '\n'.join(relative_commands(commands))
    return f'Commands:\n```\n{lines}\n```\n'


def target_lines(targets):
    """Return the markdown lines of {target name: met}: '- name: met' or 'NOT met'."""
    return '\n'.join(f"- {name}: {'met' if met else 'NOT met'}" for name, met in targets.items())
