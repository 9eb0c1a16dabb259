"""
The callback boundary: nothing escapes a callback, every failure becomes a code once.

`serve` wraps a service's (or an action's) callback body: a request the pipeline refused
becomes its code and message (`ik_service.pipeline.errors.error_of`), anything unexpected
FAILURE with its message, logged once. `guard` does the same for topics and timers, which
answer nobody: it logs.
"""

import time

from ik_service.pipeline.errors import Code, error_of


class StartupError(Exception):
    """The node cannot start: a bad URDF, an unknown frame, a feedback loop."""


def fail(response, code, message, started):
    """Fill `response` as a failure with `code`, `message` and the time spent; return it."""
    response.success = False
    response.error_code = int(code)
    response.message = message
    if hasattr(response, 'solve_time'):
        response.solve_time = time.perf_counter() - started
    return response


def serve(logger, what, response_type, call, refused=None, failed=fail):
    """
    Return call() (a response), or a fresh `response_type` filled as the failure it raised.

    what: the interface, for the log line of an unexpected error; refused: None or a
    function filling a refused response further (e.g. the scene's ids); failed(response,
    code, message, started): fills a failure (`fail`: the node's flat fields).
    """
    started = time.perf_counter()
    try:
        return call()
    except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
        mapped = error_of(exc)
        if mapped is None:
            logger.error(f'{what} failed unexpectedly: {exc!r}')
            mapped = Code.FAILURE, f'internal error: {exc!r}'
        response = failed(response_type(), *mapped, started)
        if refused is not None:
            refused(response)
        return response


def guard(logger, what, call, refused):
    """
    Run call() for a topic or timer; log what it raised, nothing escapes.

    refused(code, message): what to do with a request the pipeline refused (log it,
    count it), None for a call that refuses nothing; an unexpected error is logged as one
    error line.
    """
    try:
        call()
    except Exception as exc:  # noqa: B902 - the boundary: a callback must not raise
        mapped = error_of(exc) if refused is not None else None
        if mapped is None:
            logger.error(f'{what} failed unexpectedly: {exc!r}')
        else:
            refused(*mapped)
