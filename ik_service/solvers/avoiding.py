"""
The collision-avoiding search: any search's answers, kept out of collision by a `CollisionChecker`.

`AvoidingSearch.run` runs the problem's search (reference, compiled or closed form) from the
seed and checks its verified answer with the checker's exact test (`colliding_pairs`, on the
real geometry at the padding). A colliding answer is followed by new attempts, each one the
same search from a new seed, until one is collision-free or the timeout or `max_restarts`
ends the solve:
- **Steering** (where the pose leaves at least `MIN_FREE_JOINTS` joints free, e.g. Panda
  solving a position only): the next seed is the colliding answer moved by the distance
  term, the hull distances d_p of its colliding pairs (rows G: their gradients with respect
  to theta, from `clearances`) raised toward `padding + STEER_MARGIN` in the null space of
  the pose's Jacobian J:
      N = I - J^T (J J^T + l I)^-1 J,   dtheta = N (G N)^T ((G N)(G N)^T + l I)^-1 (aim - d)
  times `STEER_GAIN`, at most `MAX_STEP` long, clipped to the limits; the search from there
  puts the pose back, and the arm has moved along its self-motion, away from the pairs. Up
  to `STEER_STEPS` steps in a row.
- **New branches.** Otherwise, or when steering runs out, a configuration of a
  `RestartSequence` of its own (seeded from random_seed + 1, so they differ from the
  search's own restarts), every other one drawn near the first colliding answer
  (`NEAR_SHARE` of the way toward the sequence's configuration).
Measured on Panda among a table and boxes (benchmark/collision_benchmark.py and the closing
note of issue 12): a full pose leaves one free joint, whose self-motion runs into a joint
limit or trades one pair for another, and steering there cost more attempts than new
branches; with three or more free joints it took fewer.
A success is verified twice, both on data of their own: `verify` (the pose, by the search)
and the exact collision check. Without a collision-free answer: the search's failure if no
attempt reached the pose (the target is unreachable), else reason 'in_collision', whose
detail names a colliding pair of the first pose-reaching answer.
"""

import time

from ik_service.solvers.result import IN_COLLISION
from ik_service.solvers.search import RestartSequence
import numpy as np

#: The steering aims at pairs this much [m] farther apart than the padding.
STEER_MARGIN = 0.02
#: Steering needs at least this many free joints (joints minus weighted pose rows).
MIN_FREE_JOINTS = 2
#: The most steering steps in a row (each one a search from the steered seed).
STEER_STEPS = 3
#: A steering step is this many times the linearised step to the aim ...
STEER_GAIN = 1.5
#: ... and at most this long [rad | m] (its norm).
MAX_STEP = 0.4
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
        self._seeds = RestartSequence(self.problem.model, options.random_seed + 1)
        self._lower, self._upper = self.problem.model.lower, self.problem.model.upper
        self._eye = np.eye(self.problem.n)
        self._mid = self.problem.model.mid_configuration()
        self._steers = self.problem.m - self.problem.n >= MIN_FREE_JOINTS

    def run(self, seed, start_time):
        """Search from seed (m,); return an IKResult that is collision-free if successful."""
        options, checker = self.options, self.checker
        deadline = start_time + options.timeout
        clock = time.perf_counter
        first_collision = None
        iterations = restarts = steps = 0
        attempt_seed = seed
        for attempt in range(options.max_restarts + 1):
            result = self.search.run(attempt_seed, start_time)
            iterations += result.iterations
            restarts += result.restarts + (attempt > 0)
            attempt_seed = None
            if result.success:
                pairs = checker.colliding_pairs(result.theta)
                if not pairs:
                    return self._free(result, iterations, restarts, start_time, steps)
                if first_collision is None:
                    first_collision = (result, checker.describe(pairs[0]))
                if self._steers and steps < STEER_STEPS:
                    attempt_seed = self.steered(result.theta, pairs)
                    steps += attempt_seed is not None
            elif first_collision is None:
                return result._replace(iterations=iterations, restarts=restarts)
            if clock() >= deadline:
                break
            if attempt_seed is None:
                steps = 0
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

    def _free(self, result, iterations, restarts, start_time, steps):
        """Return the successful result, with its counts and how it came clear of collisions."""
        note = (f'collision-free at padding {self.checker.padding:g} m'
                + (f', steered clear in {steps} steps' if steps else ''))
        return result._replace(iterations=iterations, restarts=restarts,
                               elapsed=time.perf_counter() - start_time,
                               note=f'{result.note}; {note}' if result.note else note)

    def steered(self, theta, pairs):
        """
        Return the seed (m,) one steering step from a colliding answer theta (m,), or None.

        pairs: the numbers of its colliding pairs (the exact check's); their hull distances
        are the near pairs' (one coal distance each, not a whole pass).

        The step of the module's formula (the pose held to first order, the near pairs'
        hull distances raised toward padding + STEER_MARGIN), clipped to MAX_STEP and the
        limits; None when no step is left (no free joint: a 6-joint arm on a full pose).
        """
        problem, checker = self.problem, self.checker
        aim = checker.padding + STEER_MARGIN
        distances, gradients, _ = checker.clearances(theta, aim, pairs)
        if distances.size == 0:
            return None
        jacobian = problem.evaluate(theta)[2]
        inverse = np.linalg.solve(jacobian @ jacobian.T + _DAMPING * self._eye, jacobian).T
        null = np.eye(problem.m) - inverse @ jacobian
        projected = gradients @ null
        step = null @ (projected.T @ np.linalg.solve(
            projected @ projected.T + _DAMPING * np.eye(distances.size), aim - distances))
        norm = float(np.linalg.norm(step))
        if not norm > 1e-9:
            return None
        step *= STEER_GAIN if norm * STEER_GAIN <= MAX_STEP else MAX_STEP / norm
        return np.minimum(np.maximum(theta + step, self._lower), self._upper)
