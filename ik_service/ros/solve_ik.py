"""
The SolveIK service (~/solve): its message onto the pipeline's `solve`, the result back.

`SolveIKService` creates the service; `request_of` maps a request to the pipeline's
`Request`, `fill` maps a Solved into the response. Every refusal is the pipeline's code and
message (`ik_service.ros.boundary.serve`), so the node keeps serving.
"""

from array import array
import math
import time

from ik_service.pipeline import run
from ik_service.pipeline.errors import Code, code_of_reason
from ik_service.pipeline.options import SOLVER_FIELDS
from ik_service.pipeline.requests import Request
from ik_service.ros.boundary import guard, serve
from ik_service.ros.conversions import stamped_pose
from ik_service_interfaces.srv import SolveIK
import numpy as np

Response = SolveIK.Response

# The axes of a tip's error twist, as the response's free_axes names them.
AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')


class SolveIKService:
    """~/solve on a node of its own thread, over the host node's context."""

    def __init__(self, host, node, qos, answered):
        """
        Create ~/solve (resolved by `host`, the IKServiceNode) on `node`, queue `qos`.

        answered(session, request, response): called with every answer (diagnostics,
        markers); session is the one the call ran on (or None).
        """
        self._host, self._answered = host, answered
        node.create_service(SolveIK, host.resolve_service_name('~/solve'), self._on_call,
                            qos_profile=qos)

    def _on_call(self, message, response):
        """Serve one call; every failure becomes an error code, never an exception."""
        started = time.perf_counter()
        context = self._host.call_context()

        def call():
            solved = run.solve(context, request_of(message))
            if solved.result.success:
                self._host.remember((solved.model, solved.result.theta))
            return fill(response, solved, started)

        logger = self._host.get_logger()
        answer = serve(logger, 'solve', Response, call)
        guard(logger, 'solve diagnostics',
              lambda: self._answered(context.session, message, answer), None)
        return answer


def request_of(message):
    """Return the pipeline's Request of a SolveIK request message."""
    return Request(
        tips=(message.tip_frame,) + tuple(message.extra_tip_frames),
        targets=(stamped_pose(message.target, 'target'),) + tuple(
            stamped_pose(pose, f'extra_targets[{i}]')
            for i, pose in enumerate(message.extra_targets)),
        seed_names=tuple(message.seed_names), seed_positions=tuple(message.seed_positions),
        settings={name: getattr(message, name) for name in SOLVER_FIELDS},
        collisions=message.collisions, group=message.group)


def fill(response, solved, started):
    """Fill `response` (a fresh SolveIK.Response) from a Solved; return it."""
    model, options, result = solved
    success = bool(result.success)
    response.success = success
    response.error_code = int(Code.SUCCESS if success else code_of_reason(result.reason))
    fill_residuals(response, result.tip_errors)
    response.free_axes = free_axes(options)
    response.message = _message(result, response)
    response.joint_names = list(model.joint_names)
    response.positions = result.theta.tolist()
    response.iterations = int(result.iterations)
    response.restarts = int(result.restarts)
    response.solve_time = time.perf_counter() - started
    return response


def free_axes(options):
    """
    Return the names of the axes a solve with `options` leaves free (weight 0).

    The service's targets take their weights from the options: position (x y z) always
    counts, rotation (rx ry rz) unless orientation_weight is 0 (a position-only solve).
    """
    return [] if options.orientation_weight > 0 else list(AXES[3:])


def fill_residuals(response, tip_errors):
    """
    Fill the response's residuals from a solve's verification twists, every axis counted.

    tip_errors: (k, 6) reached minus target in the base frame [m, m, m, rad, rad, rad].
    position_error and orientation_error are the largest norms over the tips, free axes
    included, so a position-only solve reports how far off its orientation really is.
    """
    values = array('d', np.asarray(tip_errors, dtype=np.float64).tobytes())  # no per-item copy
    response.tip_errors = values
    position = orientation = 0.0
    for i in range(0, len(values), 6):  # a NaN stays NaN: `not x <= largest` keeps it
        norm = math.hypot(values[i], values[i + 1], values[i + 2])
        position = norm if not norm <= position else position
        norm = math.hypot(values[i + 3], values[i + 4], values[i + 5])
        orientation = norm if not norm <= orientation else orientation
    response.position_error, response.orientation_error = position, orientation


def _message(result, response):
    """Return the human-readable message of a solver result whose residuals `response` has."""
    residual = (f'position error {response.position_error:.3g} m, orientation error '
                f'{response.orientation_error:.3g} rad')
    if response.free_axes:
        residual += (f"; {' '.join(response.free_axes)} left free (position only: "
                     'orientation_weight 0), the orientation error is not solved for')
    note = f'; {result.note}' if result.note else ''
    if result.success:
        return (f'solved by {result.method} in {result.iterations} iterations '
                f'({residual}{note})')
    detail = f' ({result.detail})' if result.detail else ''
    return f'{result.reason}{detail}: best effort has {residual}{note}'
