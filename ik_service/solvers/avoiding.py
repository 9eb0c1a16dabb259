"""
The collision-avoiding search: any search's answers, kept out of collision by a `CollisionChecker`.

`AvoidingSearch.run` runs the problem's search (reference, compiled or closed form) and
checks its verified answer with the checker's exact test (`first_collision`, at the
padding). A colliding answer is then steered out of collision, and only if that fails is
another branch sought from a new seed:
- **Steering.** From the colliding theta, iterations of a task-priority step: a damped
  Gauss-Newton step on the pose residual e (J: its Jacobian), plus, in the null space of
  J, the least-squares step that raises every near pair's hull distance d_p toward
  `padding + STEER_MARGIN` (rows G: the gradients of d_p, from `clearances`):
      dtheta = -J^T (J J^T + l I)^-1 e + N z,   N = I - J^T (J J^T + l I)^-1 J,
      z = (G N)^T ((G N)(G N)^T + l I)^-1 (padding + STEER_MARGIN - d)
  so the pose converges while the free joints move the arm away (a 7-joint arm has one
  such joint for a full pose; a 6-joint arm has none, and goes on to a new branch). Every
  step is clipped to `MAX_STEP` and to the limits. Once the search's `Criterion` holds, the
  exact check decides; at most `STEER_ITERATIONS` iterations.
- **New branches.** Restarts from the configurations of a `RestartSequence` of its own
  (seeded from random_seed + 1, so they differ from the search's own restarts), up to
  `max_restarts` and within the timeout, each searched and steered the same way.
A success is verified twice, both on data of their own: `verify` (the pose, by the search)
and the exact collision check. Without a collision-free answer: the search's failure if no
attempt reached the pose (the target is unreachable), else reason 'in_collision', whose
detail names the colliding pair of the first pose-reaching answer.
"""

import time

from ik_service.solvers.result import IN_COLLISION, verify
from ik_service.solvers.search import Criterion, RestartSequence
import numpy as np

#: The steering aims at pairs this much [m] farther apart than the padding.
STEER_MARGIN = 0.02
#: Pairs this much [m] farther than the aim when steering starts are watched while it runs
#: (a step moves the arm by centimetres); the others are left to the exact check.
WATCH_BAND = 0.1
#: The most steering iterations from one colliding answer.
STEER_ITERATIONS = 10
#: The largest steering step [rad | m] (its norm).
MAX_STEP = 0.2
_DAMPING = 1e-6
#: How far toward a new configuration a seed near a colliding answer lies.
NEAR_SHARE = 0.6


class AvoidingSearch:
    """
    A search that answers only collision-free; the same `run` as `Search`. See the module.

    search: the problem's search (Search, CompiledSearch or ClosedFormSearch); checker: the
    `CollisionChecker` of the problem's model in the scene, at the padding; options: the
    SolverOptions. One per thread, like its search.
    """

    def __init__(self, search, checker, options):
        """Keep the search and the checker; prepare the criterion and the new seeds."""
        self.search = search
        self.problem = search.problem
        self.checker = checker
        self.options = options
        self.name = search.name
        self._criterion = Criterion(self.problem, options)
        self._seeds = RestartSequence(self.problem.model, options.random_seed + 1)
        self._lower, self._upper = self.problem.model.lower, self.problem.model.upper
        self._eye = np.eye(self.problem.n)
        self._mid = self.problem.model.mid_configuration()

    def run(self, seed, start_time):
        """Search from seed (m,); return an IKResult that is collision-free if successful."""
        options, checker = self.options, self.checker
        deadline = start_time + options.timeout
        clock = time.perf_counter
        first_collision = None
        iterations = restarts = 0
        attempt_seed = seed
        for attempt in range(options.max_restarts + 1):
            result = self.search.run(attempt_seed, start_time)
            iterations += result.iterations
            restarts += result.restarts + (attempt > 0)
            if result.success:
                pair = checker.first_collision(result.theta)
                if pair is None:
                    return self._free(result, iterations, restarts, start_time, 'found')
                steered, steps = self.steer(result.theta, deadline)
                iterations += steps
                if steered is not None:
                    checked = self._verify(steered)
                    if checked[0]:
                        return self._free(result._replace(theta=steered), iterations, restarts,
                                          start_time, 'steered', checked)
                if first_collision is None:
                    first_collision = (result, pair)
            elif first_collision is None:
                return result._replace(iterations=iterations, restarts=restarts)
            if clock() >= deadline:
                break
            attempt_seed = self._next_seed(attempt, first_collision)
        result, pair = first_collision
        return result._replace(
            success=False, reason=IN_COLLISION, iterations=iterations, restarts=restarts,
            elapsed=clock() - start_time,
            detail=f'every pose-reaching solution found collides: {pair} (padding '
                   f'{checker.padding:g} m)')

    def _next_seed(self, attempt, first_collision):
        """
        Return the seed (m,) of attempt `attempt` + 1.

        A new configuration of the sequence, every other one drawn near the first colliding
        answer (NEAR_SHARE of the way from it toward the sequence's configuration), where a
        free branch is likeliest.
        """
        row = self._seeds.row(attempt)
        if first_collision is None or attempt % 2:
            return row.copy()
        near = first_collision[0].theta
        return near + NEAR_SHARE * (row - self._mid)

    def _verify(self, theta):
        """Return `verify`'s tuple of theta (m,) for the problem's targets."""
        problem, options = self.problem, self.options
        return verify(problem.backend, problem.targets, problem.weights, theta,
                      options.position_tolerance, options.orientation_tolerance)

    def _free(self, result, iterations, restarts, start_time, how, checked=None):
        """Return the successful result, with its counts and how it came clear of collisions."""
        note = (f'collision-free at padding {self.checker.padding:g} m'
                + (', steered clear of a collision' if how == 'steered' else ''))
        fields = {'iterations': iterations, 'restarts': restarts,
                  'elapsed': time.perf_counter() - start_time,
                  'note': f'{result.note}; {note}' if result.note else note}
        if checked is not None:
            fields.update(position_error=checked[1], orientation_error=checked[2],
                          tip_errors=checked[3])
        return result._replace(**fields)

    def steer(self, theta, deadline):
        """
        Steer a colliding theta (m,) out of collision, keeping its pose; see the module.

        Returns (theta (m,) that meets the criterion and passes the exact check, or None;
        the iterations run).
        """
        problem, checker, met = self.problem, self.checker, self._criterion.met
        aim = checker.padding + STEER_MARGIN
        theta = theta.copy()
        clock = time.perf_counter
        candidates = checker.clearances(theta, aim + WATCH_BAND)[2]
        for iteration in range(1, STEER_ITERATIONS + 1):
            if clock() >= deadline:
                return None, iteration - 1
            raw, e, jacobian = problem.evaluate(theta)
            distances, gradients, _ = checker.clearances(theta, aim, candidates)
            if met(raw) and not (distances < checker.padding).any():
                if checker.first_collision(theta) is None:
                    return theta, iteration - 1
            inverse = np.linalg.solve(jacobian @ jacobian.T + _DAMPING * self._eye, jacobian).T
            step = -inverse @ e
            if distances.size:
                null = np.eye(problem.m) - inverse @ jacobian
                projected = gradients @ null
                away = projected.T @ np.linalg.solve(
                    projected @ projected.T + _DAMPING * np.eye(distances.size), aim - distances)
                step += null @ away
            norm = float(np.linalg.norm(step))
            if norm > MAX_STEP:
                step *= MAX_STEP / norm
            theta = np.minimum(np.maximum(theta + step, self._lower), self._upper)
        raw, _, _ = problem.evaluate(theta)
        if met(raw) and checker.first_collision(theta) is None:
            return theta, STEER_ITERATIONS
        return None, STEER_ITERATIONS
