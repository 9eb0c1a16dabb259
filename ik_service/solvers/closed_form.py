"""
The search of method 'analytic': the in-limit closed-form solution nearest the seed.

For one target whose six axes all count (a full pose; per-axis tolerances allowed) on a
chain whose geometry admits a closed form (`ik_service.analytic`: three parallel inner
axes, a spherical wrist), the answer is `ClosedForm.closest` and, like every answer,
`verify`'s verdict decides its success. Otherwise the default numerical method solves the
same problem (the `fallback` search), and the result's `note` says why: the chain has no
closed form (with the reason), the target is not a full pose of one tip, or no closed-form
solution is within the limits (an unreachable target comes back as the numerical search's
best effort).
"""

import time

from ik_service.analytic import closed_form_for
from ik_service.core.errors import NoClosedFormError
from ik_service.solvers.registry import ANALYTIC
from ik_service.solvers.result import Criterion, search_result, verify


def _not_a_full_pose(problem):
    """Return why the closed form cannot take the problem's targets, or ''."""
    if problem.k != 1:
        return f'the closed form solves one tip, not {problem.k}'
    if not (problem.weights > 0).all():
        return 'the closed form solves full poses, and this target leaves axes free'
    return ''


class ClosedFormSearch:
    """
    The closed-form search of one problem; the same `run` as `Search`.

    problem: the `Problem`; options: the `SolverOptions` (method 'analytic');
    fallback: the search of the same problem with the default numerical method.
    Attributes: closed_form (the `ClosedForm`, or None), why (why there is none, or '').
    """

    name = ANALYTIC

    def __init__(self, problem, options, fallback):
        """Classify the chain once; keep the fallback search."""
        self.problem = problem
        self.options = options
        self.fallback = fallback
        self.criterion = Criterion(problem, options)
        self.closed_form = None
        self.why = _not_a_full_pose(problem)
        if not self.why:
            try:
                self.closed_form = closed_form_for(problem.model)
            except NoClosedFormError as error:
                self.why = f'no closed form for this chain ({error})'

    def run(self, seed, start_time=None):
        """
        Return the IKResult of the nearest in-limit closed-form solution, or the fallback's.

        start_time: [s] (perf_counter) the timeout runs from; None: now.
        """
        start_time = time.perf_counter() if start_time is None else start_time
        why = self.why
        if self.closed_form is not None:
            target = self.problem.targets[0].target_in_base
            solution = self.closed_form.closest(target, seed)
            if solution is not None:
                problem = self.problem
                checked = verify(problem.backend, problem.targets, solution.theta,
                                 self.criterion)
                if checked[0]:
                    return search_result(start_time, solution.theta, checked, True, False,
                                         0, 0, self.name)
            why = 'no closed-form solution within the limits'
        result = self.fallback.run(seed, start_time)
        return result._replace(note=f'{why}: solved by {result.method} instead')
