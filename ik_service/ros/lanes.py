"""
Where the planning interfaces' work runs: two lanes of one worker thread each, `Lanes`.

The long lane takes SolvePath goals and batches of more than LONG_BATCH targets, one at a
time, the rest waiting in its queue in order; the short lane takes the solve_path service
and small batches. A callback hands its work to a lane and awaits it as a coroutine, so the
planner's executor threads are never held by the work: an action's cancel is answered
while its goal runs, and a small request never waits behind long work. `stopping` is set
when the node stops, so a path in a lane ends at its next point; the lanes' threads are
daemons, so work that cannot stop midway (a batch's solve) never holds up the process's exit.
"""

import queue
import threading

from rclpy.task import Future

#: A batch of more targets than this runs on the long lane.
LONG_BATCH = 1000


def _wake(_):
    """Do nothing: a done callback, so that completing a Future wakes its executor."""


class Lanes:
    """The long and the short lane of a node's planning interfaces."""

    def __init__(self):
        """Make both lanes (each one's thread starts with its first job)."""
        self.stopping = threading.Event()
        self._jobs = {lane: queue.SimpleQueue() for lane in ('long', 'short')}
        self._threads = {}
        self._lock = threading.Lock()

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

        self._submit('long' if long else 'short', work)
        return await done

    def _submit(self, lane, work):
        """Queue work() on `lane`, starting its thread with its first job."""
        with self._lock:
            if lane not in self._threads:
                self._threads[lane] = threading.Thread(
                    target=self._serve, args=(self._jobs[lane],), name=f'ik_{lane}_lane',
                    daemon=True)
                self._threads[lane].start()
        self._jobs[lane].put(work)

    def _serve(self, jobs):
        """Run a lane's jobs in order until the lanes stop (the queued ones are dropped)."""
        while True:
            work = jobs.get()
            if work is None or self.stopping.is_set():
                return
            work()

    def shutdown(self):
        """Stop taking jobs, drop the queued ones and tell running paths to end."""
        self.stopping.set()
        for jobs in self._jobs.values():
            jobs.put(None)
