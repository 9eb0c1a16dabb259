"""
The node's /diagnostics (diagnostic_msgs/DiagnosticArray), published once a second.

Three statuses, named `<node>: model`, `<node>: solver` and `<node>: following` (the node's
fully qualified name first, so two nodes in two namespaces stay apart), hardware_id the
robot's name, at these levels:
- model: ERROR when no robot model is loaded; WARN when a chain of 6 or more joints is
  solved position only (solver.orientation_weight 0), or when the load-time FK/Jacobian
  cross-check of the session (`cross_check_error`, when the session has one) exceeds
  CROSS_CHECK_LIMIT; OK otherwise.
- solver (the service's calls over the last WINDOW seconds): ERROR when one ended in an
  internal error (FAILURE); WARN when fewer than 90 % of at least 10 calls succeeded;
  OK otherwise. The last error code and message stay until a newer error replaces them.
- following (the followed targets over the last WINDOW seconds): WARN when fewer than
  90 % of at least 10 targets were solved; OK otherwise. Dropped targets (replaced by a
  newer one before they were solved, by design: the newest target wins) are counted from
  the gaps in the publisher's sequence numbers, not warned about.
"""

import collections
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np

WINDOW = 10.0  # [s] of the sliding window of the rates, the success rate and the times
MIN_COUNT = 10  # calls or targets in the window before a low success rate warns
MIN_SUCCESS_RATE = 0.9
CROSS_CHECK_LIMIT = 1e-9  # worst FK/Jacobian disagreement tolerated at load time
POSITION_ONLY_WARNING_JOINTS = 6
OK, WARN, ERROR = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)


class Window:
    """
    Outcomes over a sliding window, recorded from any thread, read by the diagnostics timer.

    `record` keeps (time, success, duration [s], code) and the last error; `note_sequence`
    counts the gaps in a stream's publication sequence numbers (the targets it never saw).
    """

    def __init__(self, window=WINDOW):
        """Start empty; `window` [s] is how far back `snapshot` looks."""
        self.window = window
        self._lock = threading.Lock()
        self._entries = collections.deque(maxlen=200000)
        self._last_error = (None, '')
        self._total = 0
        self._dropped = 0
        self._sequence = None

    def record(self, success, duration=0.0, code=None, message=''):
        """Record one outcome; a failure's `code` and `message` become the last error."""
        now = time.monotonic()
        with self._lock:
            self._entries.append((now, success, duration, code))
            self._total += 1
            if not success and code is not None:
                self._last_error = (code, message)

    def note_sequence(self, sequence):
        """Count the numbers skipped since the previous one (a new publisher restarts)."""
        with self._lock:
            if self._sequence is not None and sequence > self._sequence:
                self._dropped += sequence - self._sequence - 1
            self._sequence = sequence

    def snapshot(self):
        """Return the figures of the window as a dict (durations in [ms])."""
        horizon = time.monotonic() - self.window
        with self._lock:
            while self._entries and self._entries[0][0] < horizon:
                self._entries.popleft()
            entries = list(self._entries)
            figures = {'window': self.window, 'total': self._total,
                       'dropped': self._dropped, 'last_error': self._last_error}
        successes = sum(1 for entry in entries if entry[1])
        durations = np.array([entry[2] for entry in entries]) * 1e3
        figures.update(count=len(entries), rate=len(entries) / self.window,
                       successes=successes, codes={entry[3] for entry in entries},
                       success_rate=successes / len(entries) if entries else None,
                       p50_ms=float(np.percentile(durations, 50)) if entries else None,
                       p99_ms=float(np.percentile(durations, 99)) if entries else None)
        return figures


def _values(pairs):
    """Return KeyValue messages of (key, value) pairs; floats with 6 digits, None as n/a."""
    def text(value):
        if value is None:
            return 'n/a'
        return f'{value:.6g}' if isinstance(value, float) else str(value)
    return [KeyValue(key=key, value=text(value)) for key, value in pairs]


def _percent(rate):
    """Return a success rate [0, 1] as a percentage, or None for an empty window."""
    return None if rate is None else round(100.0 * rate, 3)


def _low_success(figures):
    """Return whether at least MIN_COUNT outcomes succeeded less than MIN_SUCCESS_RATE."""
    return figures['count'] >= MIN_COUNT and figures['success_rate'] < MIN_SUCCESS_RATE


def model_status(name, session, options):
    """Return the DiagnosticStatus of the loaded model (session None: not loaded)."""
    status = DiagnosticStatus(name=f'{name}: model')
    if session is None:
        status.level, status.message = ERROR, 'no robot model loaded'
        return status
    model = session.model
    robot = model.pinocchio_model.name
    status.hardware_id = robot
    cross_check = getattr(session, 'cross_check_error', None)
    position_only = options.orientation_weight == 0
    status.values = _values([
        ('robot', robot), ('source', session.source), ('base_frame', model.base_frame),
        ('tip_frame', model.tip_frames[0]), ('joints', model.m),
        ('joint_names', ' '.join(model.joint_names)),
        ('position_only', str(position_only).lower()),
        ('fk_jacobian_cross_check_max_error',
         'not measured' if cross_check is None else float(cross_check))])
    if model.m >= POSITION_ONLY_WARNING_JOINTS and position_only:
        status.level = WARN
        status.message = (f'{model.m}-joint chain solved position only '
                          '(solver.orientation_weight 0)')
    elif cross_check is not None and cross_check > CROSS_CHECK_LIMIT:
        status.level = WARN
        status.message = (f'FK/Jacobian cross-check differs by {cross_check:.3g} '
                          f'(> {CROSS_CHECK_LIMIT:g})')
    else:
        status.level = OK
        status.message = f'{robot}: {model.m} joints, {model.base_frame} -> ' \
            f'{model.tip_frames[0]}'
    return status


def collision_status(name, session, avoid, padding, scene):
    """
    Return the DiagnosticStatus `<name>: collisions`: the geometry, the scene, the settings.

    ERROR when collision.avoid is on and the robot has no collision geometry (every solve
    then answers COLLISION_CHECKING_UNAVAILABLE); OK otherwise (session None: no robot).
    """
    status = DiagnosticStatus(name=f'{name}: collisions')
    geometry = None if session is None else session.geometry
    problem = 'no robot model loaded' if session is None else session.geometry_problem
    status.values = _values([
        ('avoid', str(bool(avoid)).lower()), ('padding_m', float(padding)),
        ('geometry', geometry.summary if geometry is not None else problem),
        ('obstacles', 0 if scene is None else len(scene)),
        ('obstacle_ids', '' if scene is None else ' '.join(scene.ids))])
    if avoid and geometry is None:
        status.level, status.message = ERROR, f'avoidance on, but no collision checking: {problem}'
    else:
        status.level = OK
        status.message = ('avoiding collisions' if avoid else 'collisions ignored') + (
            f', {len(scene)} obstacles' if scene is not None else '')
    return status


def _window_status(name, part, figures, counts, extra, noun):
    """
    Return the status `<name>: <part>` of a `Window.snapshot`, OK or WARN by its success.

    counts: the keys of the rate and of the total; extra: more (key, value) pairs; noun:
    what was counted ('calls', 'targets').
    """
    status = DiagnosticStatus(name=f'{name}: {part}')
    rate_key, total_key = counts
    status.values = _values([
        ('window_s', figures['window']), (rate_key, figures['rate']),
        ('success_rate_percent', _percent(figures['success_rate'])),
        ('solve_time_p50_ms', figures['p50_ms']), ('solve_time_p99_ms', figures['p99_ms']),
        (total_key, figures['total'])] + list(extra))
    if _low_success(figures):
        status.level = WARN
        status.message = f"{_percent(figures['success_rate'])} % of the {noun} solved"
    else:
        status.level = OK
        status.message = f"{figures['count']} {noun} in the last {figures['window']:g} s"
    return status


def solver_status(name, figures, code_names, internal_code):
    """
    Return the DiagnosticStatus of the service's solves; ERROR after an internal error.

    figures: a `Window.snapshot`; code_names: {error code: name}; internal_code: the code of
    an internal error (SolveIK FAILURE).
    """
    code, message = figures['last_error']
    status = _window_status(name, 'solver', figures, ('solves_per_s', 'solves_total'), [
        ('last_error_code', 'none' if code is None else code_names.get(code, str(code))),
        ('last_error_message', message)], 'calls')
    if internal_code in figures['codes']:
        status.level = ERROR
        status.message = 'internal error in the window: see last_error_message'
    return status


def following_status(name, figures):
    """Return the DiagnosticStatus of target following (a `Window.snapshot`)."""
    return _window_status(name, 'following', figures, ('followed_per_s', 'targets_total'),
                          [('targets_dropped', figures['dropped'])], 'targets')


def diagnostic_array(stamp, statuses):
    """Return a DiagnosticArray of `statuses` stamped `stamp` (builtin_interfaces/Time)."""
    array = DiagnosticArray(status=list(statuses))
    array.header.stamp = stamp
    return array
