"""
ik_client: call /ik_service/solve from a shell, where ros2cli is not installed.

    ik_client 1.2 0.5                       # position only, on the default robot
    ik_client 0.4 0.1 0.5 --rpy 3.14 0 0 --method newton --seed joint1=0.1 ...

Prints the answer (`--json`: the whole response as one JSON object) and exits 0 when
solved, 1 when the service answered with a failure, 2 for bad arguments (argparse) and 3
when the service did not answer in time. A request the service refused (no solve ran)
prints its error code and message only.
"""

import argparse
import json
import math
import sys

from ik_service.core.pose import matrix_to_quaternion
from ik_service.ros.conversions import CODE_NAMES, message_to_dict
from ik_service_interfaces.srv import SolveIK
import pinocchio as pin
import rclpy
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

EXIT_SOLVED, EXIT_FAILED, EXIT_UNAVAILABLE = 0, 1, 3


def parse_arguments(argv):
    """Return the parsed command line."""
    parser = argparse.ArgumentParser(prog='ik_client', description=__doc__.split('\n')[1])
    parser.add_argument('position', type=float, nargs='+', metavar='XYZ',
                        help='target position x y [z] [m]; z defaults to 0')
    rotation = parser.add_mutually_exclusive_group()
    rotation.add_argument('--quaternion', type=float, nargs=4, metavar=('X', 'Y', 'Z', 'W'),
                          help='target orientation (default: identity)')
    rotation.add_argument('--rpy', type=float, nargs=3, metavar=('R', 'P', 'Y'),
                          help='target orientation as roll pitch yaw [rad]')
    parser.add_argument('--frame', default='', help='frame_id of the target (default: base)')
    parser.add_argument('--tip', default='', help='tip frame (default: the node parameter)')
    parser.add_argument('--method', default='', help='IK method (default: the parameter)')
    parser.add_argument('--damping', type=float, default=-1.0, help='damping (-1: parameter)')
    parser.add_argument('--timeout', type=float, default=-1.0,
                        help='solver timeout [s] (-1: parameter)')
    parser.add_argument('--seed', nargs='*', default=[], metavar='JOINT=VALUE',
                        help='seed joint positions, every joint of the chain')
    parser.add_argument('--service', default='/ik_service/solve', help='service name')
    parser.add_argument('--wait', type=float, default=10.0,
                        help='seconds to wait for the service and its answer')
    parser.add_argument('--json', action='store_true',
                        help='print the whole response as JSON (for scripts)')
    arguments = parser.parse_args(argv)
    if len(arguments.position) not in (2, 3):
        parser.error('give the position as x y or x y z')
    try:
        arguments.seed = [(name, float(value)) for name, value in
                          (item.split('=', 1) for item in arguments.seed)]
    except ValueError:
        parser.error('seeds are JOINT=VALUE pairs')
    return arguments


def build_request(arguments):
    """Return the SolveIK request the arguments describe."""
    request = SolveIK.Request()
    position = list(arguments.position) + [0.0] * (3 - len(arguments.position))
    target = request.target
    target.header.frame_id = arguments.frame
    target.pose.position.x, target.pose.position.y, target.pose.position.z = position
    if arguments.rpy:
        quaternion = matrix_to_quaternion(pin.rpy.rpyToMatrix(*arguments.rpy))
    else:
        quaternion = arguments.quaternion or (0.0, 0.0, 0.0, 1.0)
    orientation = target.pose.orientation
    orientation.x, orientation.y, orientation.z, orientation.w = (float(v) for v in quaternion)
    request.tip_frame = arguments.tip
    request.method = arguments.method
    request.damping = arguments.damping
    request.timeout = arguments.timeout
    request.seed_names = [name for name, _ in arguments.seed]
    request.seed_positions = [value for _, value in arguments.seed]
    return request


def format_response(response):
    """
    Return the answer as readable lines.

    A refused request (no joints in the reply: nothing was solved) is its code and message
    alone; a solve, successful or not, also lists the joints (the best effort when not
    solved), the residuals, the free axes and the counts.
    """
    code = CODE_NAMES.get(response.error_code, str(response.error_code))
    lines = [f"{'solved' if response.success else 'not solved'} ({code}): {response.message}"]
    if not response.joint_names:
        return lines[0]
    if not response.success:
        lines.append('  best effort:')
    for name, value in zip(response.joint_names, response.positions):
        lines.append(f'  {name:<24} {value: .6f}   ({math.degrees(value): .3f} deg)')
    free = f" ({' '.join(response.free_axes)} free)" if response.free_axes else ''
    lines.append(f'position error {response.position_error:.3g} m, orientation error '
                 f'{response.orientation_error:.3g} rad{free}, {response.iterations} '
                 f'iterations, {response.restarts} restarts, '
                 f'{response.solve_time * 1e3:.2f} ms')
    return '\n'.join(lines)


def call(request, service, wait):
    """Call the service once; return the response, or None if it did not answer in time."""
    node = Node('ik_client')
    try:
        client = node.create_client(SolveIK, service)
        if not client.wait_for_service(timeout_sec=wait):
            return None
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=wait)
        return future.result() if future.done() else None
    finally:
        node.destroy_node()


def main(argv=None):
    """Parse, call, print; return the exit code."""
    argv = sys.argv if argv is None else ['ik_client'] + list(argv)
    arguments = parse_arguments(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    try:
        response = call(build_request(arguments), arguments.service, arguments.wait)
    except KeyboardInterrupt:
        response = None
    finally:
        rclpy.try_shutdown()
    if response is None:
        print(f'no answer from {arguments.service} within {arguments.wait} s', file=sys.stderr)
        return EXIT_UNAVAILABLE
    print(json.dumps(message_to_dict(response)) if arguments.json
          else format_response(response))
    return EXIT_SOLVED if response.success else EXIT_FAILED


if __name__ == '__main__':
    sys.exit(main())
