"""
The SolveAll service (~/solve_all): every closed-form solution of one target.

The solutions come nearest the seed first, through the pipeline's `solve_all`.

`request_of` maps a request to the pipeline's `Request`, `fill` maps AllSolutions into the
response. A chain with no closed form answers FAILURE with the reason (the error map's
code of NoClosedFormError). It runs on the solve thread: the closed forms it keeps
(`ik_service.pipeline.closed_forms`) hold Pinocchio Data of their own.
"""

import time

from ik_service.analytic import BRANCHES
from ik_service.pipeline import run
from ik_service.pipeline.closed_forms import ClosedForms
from ik_service.pipeline.errors import Code
from ik_service.pipeline.requests import Request
from ik_service.ros.boundary import serve
from ik_service.ros.conversions import joint_state_messages, stamped_pose
from ik_service_interfaces.srv import SolveAll
import numpy as np

Response = SolveAll.Response
# each branch's text (e.g. 'shoulder+ elbow- wrist+'), by rank: made once
BRANCH_TEXTS = tuple(str(branch) for branch in BRANCHES)


class SolveAllService:
    """~/solve_all of a host IKServiceNode on `node`, with the closed forms it has built."""

    def __init__(self, host, node, qos):
        """Create the service on `node` (whose one thread runs it), queue `qos`."""
        self._host = host
        self._closed_forms = ClosedForms()
        node.create_service(SolveAll, host.resolve_service_name('~/solve_all'), self._on_call,
                            qos_profile=qos)

    def _on_call(self, message, response):
        """Serve one call; every failure becomes an error code, never an exception."""
        started = time.perf_counter()
        context = self._host.call_context()
        return serve(self._host.get_logger(), 'solve_all', Response, lambda: fill(
            response, run.solve_all(context, request_of(message), self._closed_forms),
            started))


def request_of(message):
    """Return the pipeline's Request of a SolveAll request."""
    return Request(tips=(message.tip_frame,), targets=(stamped_pose(message.target, 'target'),),
                   seed_names=tuple(message.seed_names),
                   seed_positions=tuple(message.seed_positions),
                   locked_joints=tuple(message.locked_joints))


def fill(response, found, started):
    """Fill `response` (a fresh SolveAll.Response) from AllSolutions; return it."""
    model, closed_form, solutions, outside = found
    response.family = closed_form.family
    response.joint_names = list(model.joint_names)
    response.count = len(solutions)
    response.solutions = joint_state_messages(model.joint_names, solutions.thetas)
    response.branches = [BRANCH_TEXTS[rank] for rank in solutions.ranks.tolist()]
    response.success = bool(solutions)
    if solutions:
        response.error_code = int(Code.SUCCESS)
        singular = int(np.count_nonzero(solutions.singular))
        response.message = (f'{len(solutions)} solutions ({closed_form.family}), nearest '
                            'the seed first' + (f'; {singular} at a singular pose'
                                                if singular else ''))
    else:
        response.error_code = int(Code.NO_IK_SOLUTION)
        response.message = (f'{outside} solutions, none within the joint limits'
                            if outside else 'no solution: the target is out of reach')
    response.solve_time = time.perf_counter() - started
    return response
