"""
Where the planning interfaces' work runs: two lanes of one worker thread each, `Lanes`.

The long lane takes SolvePath goals and batches of more than LONG_BATCH targets, one at a
time, the rest waiting in its queue in order; the short lane takes the solve_path service
and small batches. A callback hands its work to a lane and awaits it as a coroutine, so the
planner's executor threads are never held by the work: an action's cancel is answered
while its goal runs, and a small request never waits behind long work. `stopping` is set
when the node stops, so a path in a lane ends at its next point.
"""

import concurrent.futures
import threading

from rclpy.task import Future

#: A batch of more targets than this runs on the long lane.
LONG_BATCH = 1000


def _wake(_):
    """Do nothing: a done callback, so that completing a Future wakes its executor."""


class Lanes:
    """The long and the short lane of a node's planning interfaces."""

    def __init__(self):
        """Start both lanes (their threads start with their first job)."""
        self.stopping = threading.Event()
        self._lanes = {lane: concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix=f'ik_{lane}_lane') for lane in ('long', 'short')}

    async def run(self, node, job, long):
        """
        Return job()'s value, run on the long lane (long) or the short one.

        node: the rclpy node whose executor runs the awaiting callback (it is woken when
        the job ends). An exception of job() is raised here.
        """
        done = Future(executor=node.executor)
        done.add_done_callback(_wake)

        def work():
            try:
                done.set_result(job())
            except BaseException as exc:  # noqa: B902 - handed to the awaiting callback
                done.set_exception(exc)

        self._lanes['long' if long else 'short'].submit(work)
        return await done

    def shutdown(self):
        """Stop taking jobs, drop the queued ones and tell running paths to end."""
        self.stopping.set()
        for lane in self._lanes.values():
            lane.shutdown(wait=False, cancel_futures=True)
