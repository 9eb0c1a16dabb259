"""
The ROS client side of the tests and benchmarks: one spinning client, requests, waiting.

`CallingClient` is the one rclpy client: a node of its own spun by a SingleThreadedExecutor
in a thread, whose calls wait on the future from the caller's thread and time out (None),
so a dead server is counted rather than fatal. `RosClient` is the tests' kind: its calls
fail the test when unanswered. (rclpy's MultiThreadedExecutor delivered joint states tens
to thousands of milliseconds late to such a client; the single-threaded one does not.)
"""

import threading
import time

from ik_service.ros.conversions import matrix_to_pose
from ik_service_interfaces.srv import SolveIK
import numpy as np
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.qos import HistoryPolicy, QoSProfile

# rmw_fastrtps hands every reply of a service to the reader of every client, each taking
# them one per executor wake-up and keeping its own; a client whose executor is starved
# while other clients keep calling finds its reply pushed out of a keep-last queue
# (4 processes x 2,500 calls on 2 busy cores: 4-6 lost at the default depth 10, 0-2 at
# depth 100, none with keep all; benchmark/results/reliability_hardening.md).
KEEP_ALL_REPLIES = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1)


class CallingClient:
    """An rclpy node of its own, spun by its own executor in a thread; calls time out."""

    def __init__(self, name, context=None, reply_qos=KEEP_ALL_REPLIES):
        """
        Create the node and start spinning it (rclpy must be initialised).

        reply_qos: the QoS of the service clients `client` makes (None: rclpy's services
        default, keep last 10).
        """
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._reply_qos = {} if reply_qos is None else {'qos_profile': reply_qos}
        self._clients = {}

    def _spin(self):
        """
        Spin until `close`; an entity destroyed from another thread mid-wait is waited past.

        Tests make and destroy publishers and clients on this node from their own thread
        while it spins; one destroyed as rclpy adds it to its wait set raises there:
        InvalidHandle (a publisher, a service client), or an RCLError "action client pointer
        is invalid" (an ActionClient). Either ended the thread, and every later call of the
        session timed out (twice in full runs). The next spin builds its wait set anew,
        without it.
        """
        from rclpy.impl.implementation_singleton import rclpy_implementation

        destroyed_mid_wait = (rclpy_implementation.InvalidHandle, rclpy_implementation.RCLError)
        while not self._closing.is_set():
            try:
                self.executor.spin()
                return
            except destroyed_mid_wait:
                continue

    def client(self, service_type, name):
        """Return the cached service client of `name`, with this client's reply QoS."""
        key = (service_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(service_type, name,
                                                         **self._reply_qos)
        return self._clients[key]

    @staticmethod
    def send(client, request, timeout=10.0):
        """
        Call through an rclpy service client and wait for the answer from this thread.

        Returns the response, or None if none arrived within `timeout` [s] (the request is
        then forgotten). The node must be spun (it is, by this object's thread).
        """
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            client.remove_pending_request(future)
            return None
        return future.result()

    def call(self, service_type, name, request, timeout=10.0):
        """Return the response, or None if none arrived within `timeout` [s] (or rclpy is down)."""
        if not self.node.context.ok():
            return None
        client = self.client(service_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        return self.send(client, request, timeout)

    def close(self):
        """Stop spinning and destroy the node."""
        self._closing.set()
        self.executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        self._thread.join(timeout=5.0)


class RosClient(CallingClient):
    """A CallingClient on rclpy's default context whose calls fail the test if unanswered."""

    def __init__(self, name='ik_test_client'):
        """
        Initialise rclpy's default context if needed and start spinning a client node.

        rclpy installs no signal handlers here: its SIGINT and SIGTERM handlers shut the
        context down and return, so an interrupted test run went on with every later call
        failing, and left the nodes of the failed tests running.
        """
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        if not rclpy.ok():
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        super().__init__(name)
        self._answered = set()

    def call(self, service_type, name, request, timeout=20.0):
        """
        Call a service and return its response; fail the test if it does not answer.

        The first call to a service name is sent again, after 1, 2, 4, ... s, until one copy
        is answered: just after discovery the server may not have matched this client's
        reply reader yet, and rmw_fastrtps drops a reply it cannot deliver within 100 ms
        (a fresh PR2 node's first reply was lost so on a busy CI machine). Every copy stays
        pending until the first answer or `timeout` [s], so a slow first answer (a solve
        that runs to its solver timeout, the copies queued behind it) is still taken.
        Later calls to the name are sent once, so a node that stops answering still fails
        the test.
        """
        deadline = time.monotonic() + timeout
        client = self.client(service_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f'{name} is not available'
        assert self.node.context.ok(), 'rclpy is shut down'
        done = threading.Event()
        futures = []

        def send():
            future = client.call_async(request)
            future.add_done_callback(lambda _: done.set())
            futures.append(future)

        send()
        wait = timeout if name in self._answered else 1.0
        while not done.wait(max(min(wait, deadline - time.monotonic()), 0.0)):
            if time.monotonic() >= deadline:
                break
            send()
            wait *= 2
        answered = next((future for future in futures if future.done()), None)
        for future in futures:
            if not future.done():
                client.remove_pending_request(future)
        assert answered is not None, f'{name} did not answer within {timeout} s'
        self._answered.add(name)
        return answered.result()

    def solve(self, request, service='/ik_service/solve'):
        """Call the SolveIK service `service`; return its response."""
        return self.call(SolveIK, service, request)


def solve_request(target, quaternion=(0.0, 0.0, 0.0, 1.0), **fields):
    """
    Return a SolveIK request of a target in the base frame, without a seed.

    target: a (4, 4) tip_in_base matrix, or a position (x, y, z) [m] with `quaternion`
    (x, y, z, w; not normalised here); fields: other fields of the request by name
    (tip_frame=..., method=...).
    """
    request = SolveIK.Request()
    target = np.asarray(target, dtype=float)
    if target.shape == (4, 4):
        request.target.pose = matrix_to_pose(target)
    else:
        position, orientation = request.target.pose.position, request.target.pose.orientation
        position.x, position.y, position.z = (float(v) for v in target)
        orientation.x, orientation.y, orientation.z, orientation.w = quaternion
    for name, value in fields.items():
        setattr(request, name, value)
    return request


def value_of(python_value):
    """Return the rcl_interfaces ParameterValue of a Python value."""
    if isinstance(python_value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=python_value)
    if isinstance(python_value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=python_value)
    if isinstance(python_value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=python_value)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=python_value)


def set_parameter(ros_client, node, name, python_value):
    """Set one parameter of `node` through its set_parameters service; return the result."""
    request = SetParameters.Request(parameters=[Parameter(name=name,
                                                          value=value_of(python_value))])
    return ros_client.call(SetParameters, f'{node}/set_parameters', request).results[0]


def get_parameter(ros_client, node, name):
    """Return the ParameterValue of one parameter of `node`."""
    request = GetParameters.Request(names=[name])
    return ros_client.call(GetParameters, f'{node}/get_parameters', request).values[0]


def wait_for(predicate, timeout=20.0, interval=0.01):
    """Poll `predicate` until it is truthy or `timeout` passes; return its last value."""
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(interval)
        value = predicate()
    return value


def goal_result(client, goal, feedback_callback=None):
    """
    Send `goal` on `client` (an rclpy ActionClient whose server is up); return its Result.

    Asserts that the goal is accepted within 20 s and that its result comes within 30 s.
    feedback_callback: None, or what each feedback message is handed to.
    """
    accepted = threading.Event()
    sent = client.send_goal_async(goal, feedback_callback=feedback_callback)
    sent.add_done_callback(lambda _: accepted.set())
    assert accepted.wait(20.0) and sent.result().accepted
    finished = threading.Event()
    result = sent.result().get_result_async()
    result.add_done_callback(lambda _: finished.set())
    assert finished.wait(30.0)
    return result.result().result
