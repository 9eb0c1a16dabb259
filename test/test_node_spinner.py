"""The node's Spinner: a shutdown under a running callback ends the thread, nothing else."""

import threading
import time

from ik_service.ros.node import Spinner
import pytest
from rclpy.exceptions import InvalidHandle


class DestroyedGuardExecutor:
    """
    An executor whose spin raises what rclpy's raises once its guard condition is destroyed.

    rclpy's `Executor.shutdown` destroys the guard condition at once; a callback handler
    still running then triggers it as it ends, and spin raises InvalidHandle (seen in CI,
    on the node's main executor). Here spin waits until shutdown (or `release`), then raises.
    """

    def __init__(self):
        """Make the event spin waits on."""
        self.release = threading.Event()

    def spin(self):
        """Wait to be released, then raise InvalidHandle."""
        self.release.wait(10.0)
        raise InvalidHandle('cannot use Destroyable because destruction was requested')

    def shutdown(self, timeout_sec=None):
        """Release spin (as rclpy's shutdown wakes it)."""
        self.release.set()


@pytest.fixture
def thread_errors(monkeypatch):
    """Return the list the exceptions escaping any thread are appended to."""
    errors = []
    monkeypatch.setattr(threading, 'excepthook', lambda args: errors.append(args.exc_value))
    return errors


def test_after_stop_the_destroyed_guard_ends_the_thread_quietly(thread_errors):
    spinner = Spinner(DestroyedGuardExecutor(), 'ik_test')
    spinner.start()
    assert spinner.is_alive()
    spinner.stop()
    assert spinner.join(time.monotonic() + 5.0)
    assert thread_errors == []


def test_without_stop_an_invalid_handle_is_an_error(thread_errors):
    executor = DestroyedGuardExecutor()
    spinner = Spinner(executor, 'ik_test')
    spinner.start()
    executor.release.set()
    assert spinner.join(time.monotonic() + 5.0)
    assert [type(error) for error in thread_errors] == [InvalidHandle]
