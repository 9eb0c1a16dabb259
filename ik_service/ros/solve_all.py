"""
The SolveAll service: every closed-form IK solution of one target, nearest the seed first.

`SolveAllService.handle` never raises for a bad request: each failure maps to an error code
(SolveIK's values) and a message, and a chain with no closed form answers FAILURE with the
reason. The closed form of a model is built on its first request and kept (for the current
session); with locked joints it is built per request, since it depends on their values.
"""

import time

from builtin_interfaces.msg import Time
from ik_service.analytic import closed_form_for
from ik_service.core import InvalidInputError, NoClosedFormError, UnknownJointError
from ik_service.ros.conversions import joint_state_message, RequestError
from ik_service.ros.planning import _tip as tip_of
from ik_service.ros.service import error_response, model_for_tips, seed_of, target_of
from ik_service_interfaces.srv import SolveAll

Response = SolveAll.Response


class SolveAllService:
    """The handler of ~/solve_all, with the closed forms it has built (one thread only)."""

    def __init__(self, session_of):
        """session_of: a callable returning the node's current RobotSession (or None)."""
        self._session_of = session_of
        self._session = None
        self._closed_forms = {}

    def serve(self, node, name, qos_profile):
        """Create the SolveAll service `name` on `node` (whose executor runs it)."""
        self._logger = node.get_logger()
        return node.create_service(SolveAll, name, self._on_call, qos_profile=qos_profile)

    def _on_call(self, request, response):
        """Serve one call; every failure becomes an error code, never an exception."""
        try:
            return self.handle(self._session_of(), request, response)
        except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
            self._logger.error(f'solve_all failed unexpectedly: {exc!r}')
            return error_response(Response(), Response.FAILURE, f'internal error: {exc!r}',
                                  time.perf_counter())

    def handle(self, session, request, response):
        """Answer one SolveAll request by filling `response` (a fresh SolveAll.Response)."""
        started = time.perf_counter()
        if session is None:
            return error_response(response, Response.NO_ROBOT_MODEL,
                                  'no robot model is loaded yet', started)
        try:
            tip = tip_of(session, request)
            model = model_for_tips(session, (tip,))
            seed = seed_of(session, model, request, None)
            target = target_of(session, model, seed, tip, request.target,
                               'target').target_in_base
            locked = {name: float(seed[model.joint_index(name)])
                      for name in request.locked_joints}
            closed_form = self._closed_form(session, model, locked)
            solutions = closed_form.solve_all(target, seed=seed)
        except RequestError as exc:
            return error_response(response, exc.code, str(exc), started)
        except NoClosedFormError as exc:
            return error_response(response, Response.FAILURE, str(exc), started)
        except (InvalidInputError, UnknownJointError) as exc:
            return error_response(response, Response.INVALID_REQUEST, str(exc), started)
        response.family = closed_form.family
        response.joint_names = list(model.joint_names)
        response.count = len(solutions)
        response.solutions = [joint_state_message(model, s.theta, Time()) for s in solutions]
        response.branches = [str(s.branch) for s in solutions]
        response.success = bool(solutions)
        if solutions:
            response.error_code = Response.SUCCESS
            singular = sum(s.singular for s in solutions)
            response.message = (f'{len(solutions)} solutions ({closed_form.family}), nearest '
                                'the seed first' + (f'; {singular} at a singular pose'
                                                    if singular else ''))
        else:
            response.error_code = Response.NO_IK_SOLUTION
            outside = len(closed_form.solve_all(target, limits=False))
            response.message = (f'{outside} solutions, none within the joint limits'
                                if outside else 'no solution: the target is out of reach')
        response.solve_time = time.perf_counter() - started
        return response

    def _closed_form(self, session, model, locked):
        """Return the ClosedForm of `model` (kept when nothing is locked); raise its errors."""
        if locked:
            return closed_form_for(model, locked)
        if session is not self._session:
            self._session, self._closed_forms = session, {}
        found = self._closed_forms.get(model.tip_frames)
        if found is None:
            try:
                found = closed_form_for(model)
            except NoClosedFormError as exc:
                found = str(exc)
            self._closed_forms[model.tip_frames] = found
        if isinstance(found, str):
            raise NoClosedFormError(found)
        return found
