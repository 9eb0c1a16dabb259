"""
The collision-avoiding search: any search's answers, kept out of collision by a `CollisionChecker`.

`AvoidingSearch.run` runs the problem's search (reference, compiled or closed form) from the
seed and checks its verified answer with the checker's exact test (`colliding_pairs`, on the
real geometry at the padding). A colliding answer is followed by new attempts, each the same
search from the next configuration of a `RestartSequence` of its own (uniform within the
limits, seeded from random_seed + 1, so they differ from the search's own restarts), until
one is collision-free, or the timeout or `max_restarts` ends the solve: each attempt lands
on a branch of the pose's solutions, and the first free one is returned. The pairs that
collided at earlier answers are checked first, so a branch that collides the same way is
refused without a whole pass.

Measured on Panda among a table and boxes (the closing note of issue 12), new branches from
uniform seeds found free answers sooner than every local variant tried: a distance term on
the colliding pairs' convex hulls steering the answer in the null space of the pose (a
full pose leaves Panda one free joint, whose self-motion runs into a joint limit or trades
one pair for another), the same with four free joints (position only), seeds drawn near the
colliding answer, and a penalty on the hull distances inside the iteration.

A success is verified twice, both on data of their own: `verify` (the pose, by the search)
and the exact collision check. Without a collision-free answer: the search's failure if no
attempt reached the pose (the target is unreachable), else reason 'in_collision', whose
detail names a colliding pair of the first pose-reaching answer.
"""

import time

from ik_service.solvers.result import IN_COLLISION
from ik_service.solvers.search import RestartSequence


class AvoidingSearch:
    """
    A search that answers only collision-free; the same `run` as `Search`. See the module.

    search: the problem's search (Search, CompiledSearch or ClosedFormSearch); checker: the
    `CollisionChecker` of the problem's model in the scene, at the padding; options: the
    SolverOptions. One per thread, like its search.
    """

    def __init__(self, search, checker, options):
        """Keep the search and the checker; prepare the new branches' seeds."""
        self.search = search
        self.problem = search.problem
        self.checker = checker
        self.options = options
        self.name = search.name
        self._seeds = RestartSequence(self.problem.model, options.random_seed + 1)

    def run(self, seed, start_time=None):
        """
        Search from seed (m,); return an IKResult that is collision-free if successful.

        start_time: [s] (perf_counter) the timeout of all its attempts runs from; None: now.
        """
        options, checker = self.options, self.checker
        clock = time.perf_counter
        start_time = clock() if start_time is None else start_time
        deadline = start_time + options.timeout
        first_collision = None
        suspects = {}  # pairs that collided at earlier answers, checked first (in order)
        iterations = restarts = 0
        attempt_seed = seed
        for attempt in range(options.max_restarts + 1):
            result = self.search.run(attempt_seed, start_time)
            iterations += result.iterations
            restarts += result.restarts + (attempt > 0)
            if result.success:
                pairs = checker.colliding_pairs(result.theta, tuple(suspects))
                if not pairs:
                    note = f'collision-free at padding {checker.padding:g} m'
                    return result._replace(
                        iterations=iterations, restarts=restarts,
                        elapsed=clock() - start_time,
                        note=f'{result.note}; {note}' if result.note else note)
                suspects.update(dict.fromkeys(pairs))
                if first_collision is None:
                    first_collision = (result, checker.describe(pairs[0]))
            elif first_collision is None:
                return result._replace(iterations=iterations, restarts=restarts)
            if clock() >= deadline:
                break
            attempt_seed = self._seeds.row(attempt).copy()
        result, pair = first_collision
        return result._replace(
            success=False, reason=IN_COLLISION, iterations=iterations, restarts=restarts,
            elapsed=clock() - start_time,
            detail=f'every pose-reaching solution found collides: {pair} (padding '
                   f'{checker.padding:g} m)')
