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
    on the node's main executor); a wait being set up after shutdown has dropped the guard
    meets None instead, an AttributeError (seen on a lifecycle node's monitor executor).
    Here spin waits until shutdown (or `release`), then raises `error`.
    """

    def __init__(self, error=None):
        """Make the event spin waits on; error: what spin raises (InvalidHandle)."""
        self.release = threading.Event()
        self.error = error or InvalidHandle(
            'cannot use Destroyable because destruction was requested')

    def spin(self):
        """Wait to be released, then raise the error."""
        self.release.wait(10.0)
        raise self.error

    def shutdown(self, timeout_sec=None):
        """Release spin (as rclpy's shutdown wakes it)."""
        self.release.set()


@pytest.fixture
def thread_errors(monkeypatch):
    """Return the list the exceptions escaping any thread are appended to."""
    errors = []
    monkeypatch.setattr(threading, 'excepthook', lambda args: errors.append(args.exc_value))
    return errors


DROPPED_GUARD = AttributeError("'NoneType' object has no attribute 'handle'")


@pytest.mark.parametrize('error', [None, DROPPED_GUARD], ids=['destroyed', 'dropped'])
def test_after_stop_the_destroyed_guard_ends_the_thread_quietly(thread_errors, error):
    spinner = Spinner(DestroyedGuardExecutor(error), 'ik_test')
    spinner.start()
    assert spinner.is_alive()
    spinner.stop()
    assert spinner.join(time.monotonic() + 5.0)
    assert thread_errors == []


@pytest.mark.parametrize('error', [None, DROPPED_GUARD], ids=['destroyed', 'dropped'])
def test_without_stop_an_invalid_handle_is_an_error(thread_errors, error):
    executor = DestroyedGuardExecutor(error)
    spinner = Spinner(executor, 'ik_test')
    spinner.start()
    executor.release.set()
    assert spinner.join(time.monotonic() + 5.0)
    assert [type(error) for error in thread_errors] == [type(executor.error)]
