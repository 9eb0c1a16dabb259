"""
The compiled search (src/compiled_search.cpp) against the reference search it mirrors.

The reference is the Python search, `ik_service.solvers.search.Search` with each method's
step (`ik_service.solvers.levenberg_marquardt` and the others); the compiled search
(`ik_service.solvers.compiled.CompiledSearch`) is held to it: for every method, the
iterates of a bounded number of iterations agree to rounding and whole solves give the same
answers; on single attempts with no timeout cut they must agree on theta (to 1e-9) and on
the iteration count, over many solves on the success sets, and its verification must be
`verify` exactly. The compiled module must be built (`pip install -e .`): a missing module
fails these tests, it does not skip them.
"""

import json
import subprocess
import sys
import threading
import time

from ik_service.core.model import RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.pose import pose_error
from ik_service.reference.numpy_backend import NumpyBackend
from ik_service.solvers import compiled
from ik_service.solvers import IKTarget, solve_batch, solve_path, Solver, SolverOptions
from ik_service.solvers.compiled import CompiledSearch
from ik_service.solvers.problem import Problem
from ik_service.solvers.registry import method_class, STEP_METHODS
from ik_service.solvers.result import Criterion, verify
from ik_service.solvers.targets import as_targets
from ik_testing.robots import backend_of, TWO_LINK_URDF
import numpy as np
import pinocchio as pin
import pytest


def targets_at(backend, theta, position_only=False, weights=None):
    """Return the IKTargets of every tip frame at theta (m,)."""
    poses = backend.tip_poses(theta)
    if position_only:
        weights = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    return [IKTarget(frame, poses[i], weights=weights)
            for i, frame in enumerate(backend.model.tip_frames)]


def pair(backend, **changes):
    """Return (compiled Solver, Python Solver) with the same options."""
    options = SolverOptions(**changes)
    return (Solver(backend, options), Solver(backend, options.replace(compiled=False)))


def search_of(solver, targets):
    """Return the search the solver runs for `targets`."""
    return solver.search_for(targets)


def is_compiled(solver, targets):
    """Return whether the solver runs the compiled search for `targets`."""
    return isinstance(search_of(solver, targets), CompiledSearch)


@pytest.mark.parametrize('method', STEP_METHODS)
def test_the_compiled_module_is_built_and_used_by_default(method):
    assert compiled._compiled is not None, (
        'ik_service.solvers._compiled is not built: run scripts/setup.sh (pip install -e .)')
    assert set(compiled._compiled.METHODS) == set(STEP_METHODS)
    backend = backend_of('ur5')
    native, python = pair(backend, method=method)
    target = targets_at(backend, backend.model.mid_configuration() + 0.1)
    assert is_compiled(native, target)
    assert search_of(native, target).spec.method == method
    assert not is_compiled(python, target)
    assert search_of(python, target).step.name == method


# the methods whose whole solves take the very same path on both loops here
EXACT_METHODS = ('gauss_newton', 'levenberg_marquardt', 'newton')
# (robot, position_only, weights): a 6-joint arm, a redundant one, a tree with two tips
# (talos_arms), a continuous joint (kinova), position only, uneven weights
PARITY_CASES = [('ur5', False, None), ('panda', False, None), ('kinova', False, None),
                ('two_link', True, None), ('talos_arms', False, None),
                ('xarm7', False, [1.0, 0.5, 2.0, 0.3, 0.0, 1.0])]


@pytest.mark.parametrize('method', STEP_METHODS)
@pytest.mark.parametrize('robot,position_only,weights', PARITY_CASES)
def test_each_method_iterates_as_its_python_step(method, robot, position_only, weights,
                                                 monkeypatch):
    """
    The first 1, 2, 5 and 15 iterates of the compiled step are the Python step's, to rounding.

    jacobian_transpose's attempts take iteration_factor (50) times max_iterations: here the
    factor is 1 (both loops read it from the step class), so its first iterates are compared
    too; past some tens of Barzilai-Borwein steps its rounding has grown beyond 1e-8.

    A single attempt (no restarts) that cannot converge (tolerances of 1e-12) runs exactly
    max_iterations trials unless its step gives up; it returns its last state, so theta after
    K trials is the K-th iterate. Both loops must count the same trials and land on the same
    theta (the rounding of BLAS against Eigen, 1e-16, amplified by a few steps: 1e-8).
    """
    monkeypatch.setattr(method_class(method), 'iteration_factor', 1)
    backend = backend_of(robot)
    model = backend.model
    rng = np.random.default_rng(11)
    for _ in range(4):
        targets = targets_at(backend, model.random_configuration(rng), position_only, weights)
        seed = model.random_configuration(rng)
        for count in (1, 2, 5, 15):
            native, python = pair(backend, method=method, max_restarts=0, timeout=60.0,
                                  max_iterations=count, position_tolerance=1e-12,
                                  orientation_tolerance=1e-12,
                                  orientation_weight=0.0 if position_only else 1.0)
            assert is_compiled(native, targets) and not is_compiled(python, targets)
            a, b = native.solve(targets, seed), python.solve(targets, seed)
            assert a.iterations == b.iterations <= count
            np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-8)


@pytest.mark.parametrize('method', STEP_METHODS)
@pytest.mark.parametrize('robot', ['ur5', 'panda', 'talos_arms'])
def test_each_method_answers_as_the_python_search(method, robot):
    """
    Whole solves with restarts: the same successes, and the same answers.

    Rounding (1e-16) can still tip a decision late in a long attempt (a stall-window test or
    a backtracking test on the edge), after which the loops go different ways to a verified
    answer; damped_least_squares' slow linear tail (50-trial stall windows) meets such edges
    most. jacobian_transpose's Barzilai-Borwein length is a ratio of differences of nearly
    equal gradients, so its rounding grows along the path: past a hundred iterations its two
    loops agree on success, not on the last digits (its iterates are held exactly by
    test_each_method_iterates_as_its_python_step). The answers must be the same where the
    two loops took the same number of trials: to 1e-8 for the methods that take the same
    path (EXACT_METHODS), to the tolerance's order (1e-5) for damped_least_squares; for
    jacobian_transpose only the successes are compared.
    """
    backend = backend_of(robot)
    model = backend.model
    native, python = pair(backend, method=method, max_restarts=5, timeout=60.0,
                          max_iterations=20 if method == 'jacobian_transpose' else 100,
                          position_tolerance=1e-5, orientation_tolerance=1e-5)
    rng = np.random.default_rng(12)
    count = 6 if robot == 'talos_arms' else 12
    successes = same = 0
    for _ in range(count):
        targets = targets_at(backend, model.random_configuration(rng))
        a, b = native.solve(targets), python.solve(targets)
        assert a.success == b.success
        assert model.within_limits(a.theta)
        if not a.success:
            continue
        successes += 1
        if (a.iterations == b.iterations and a.restarts == b.restarts
                and method != 'jacobian_transpose'):
            same += 1
            np.testing.assert_allclose(a.theta, b.theta, rtol=0,
                                       atol=1e-8 if method in EXACT_METHODS else 1e-5)
    assert successes >= count // 2
    if method in EXACT_METHODS:
        assert same == successes
    elif method == 'damped_least_squares':
        assert same >= successes // 3


@pytest.mark.parametrize('method', STEP_METHODS)
@pytest.mark.parametrize('robot,position_only,posture', [('panda', False, True),
                                                         ('ur5', False, False),
                                                         ('two_link', True, True)])
def test_a_rest_pull_iterates_as_the_python_search(method, robot, position_only, posture,
                                                   monkeypatch):
    """
    With a rest pull, the compiled loop appends and drops its rows as the Python loop does.

    The pull 1/2 r |theta - rest|^2 (rest: a posture given, or the seed) is on while an
    attempt runs and dropped once it stalls; a single attempt that cannot converge
    (tolerances 1e-12) runs with it, drops it and polishes alone. The first 1, 5, 15 and 40
    trials land on the same theta, to rounding (1e-8), after the same count; whole solves
    with restarts give the same successes, and the same answers for EXACT_METHODS.
    """
    monkeypatch.setattr(method_class(method), 'iteration_factor', 1)
    backend = backend_of(robot)
    model = backend.model
    rng = np.random.default_rng(5)
    weight = 0.0 if position_only else 1.0
    for _ in range(3):
        targets = targets_at(backend, model.random_configuration(rng), position_only)
        seed = model.random_configuration(rng)
        rest = tuple(model.random_configuration(rng).tolist()) if posture else None
        for count in (1, 5, 15, 40):
            native, python = pair(backend, method=method, max_restarts=0, timeout=60.0,
                                  max_iterations=count, position_tolerance=1e-12,
                                  orientation_tolerance=1e-12, orientation_weight=weight,
                                  rest_weight=1e-2, rest_posture=rest)
            assert is_compiled(native, targets) and not is_compiled(python, targets)
            a, b = native.solve(targets, seed), python.solve(targets, seed)
            assert a.iterations == b.iterations <= count
            np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-8)
        native, python = pair(backend, method=method, max_restarts=3, timeout=60.0,
                              max_iterations=20 if method == 'jacobian_transpose' else 100,
                              orientation_weight=weight, rest_weight=1e-2, rest_posture=rest)
        a, b = native.solve(targets, seed), python.solve(targets, seed)
        assert a.success == b.success
        if method in EXACT_METHODS and a.iterations == b.iterations:
            np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-8)


def test_a_rest_pull_moves_a_redundant_arm_toward_its_posture_compiled():
    """On the 7-joint Panda the pull picks, among exact answers, one nearer its posture."""
    backend = backend_of('panda')
    model = backend.model
    rng = np.random.default_rng(8)
    nearer = 0
    for _ in range(10):
        theta = model.random_configuration(rng)
        target = targets_at(backend, theta)
        rest = np.clip(theta + rng.normal(0.0, 0.3, model.m), model.lower, model.upper)
        seed = model.random_configuration(rng)
        pulled = Solver(backend, SolverOptions(rest_weight=1e-2, rest_posture=tuple(rest)))
        plain = Solver(backend, SolverOptions())
        assert is_compiled(pulled, target)
        a, b = pulled.solve(target, seed), plain.solve(target, seed)
        assert a.success and a.position_error < 1e-5 and a.orientation_error < 1e-5
        if b.success:
            nearer += np.linalg.norm(a.theta - rest) < np.linalg.norm(b.theta - rest)
    assert nearer >= 7


def test_a_numpy_backend_runs_the_python_search():
    backend = backend_of('ur5')
    model = backend.model
    target = targets_at(backend, model.mid_configuration() + 0.2)
    numpy_solver = Solver(NumpyBackend(model), SolverOptions())
    assert numpy_solver.solve(target).success
    assert not is_compiled(numpy_solver, target)


@pytest.mark.parametrize('robot', ['two_link', 'ur5', 'panda', 'kinova', 'allegro',
                                   'talos_arms', 'panda_from_link2'])
def test_compiled_model_kinematics_equal_pinocchio_python(robot):
    backend = backend_of(robot)
    model = backend.model
    position_only = robot == 'two_link'
    rng = np.random.default_rng(1)
    targets = as_targets(model, targets_at(backend, model.random_configuration(rng),
                                           position_only))
    solver = Solver(backend, SolverOptions(orientation_weight=0.0 if position_only else 1.0))
    solver.solve(targets)  # aims the compiled search at the targets
    native = search_of(solver, targets).kernel
    pin_model = model.pinocchio_model
    data = pin_model.createData()
    k = len(targets)
    for _ in range(20):
        theta = model.random_configuration(rng)
        q = model.to_pinocchio_q(theta)
        pin.computeJointJacobians(pin_model, data, q)
        for frame in model.tip_frames + (model.base_frame,):
            frame_id = pin_model.getFrameId(frame, pin.BODY)
            placement, jacobian = np.empty((4, 4)), np.empty((6, model.m))
            native.frame_kinematics(q, frame_id, placement, jacobian)
            expected = pin.updateFramePlacement(pin_model, data, frame_id).homogeneous
            np.testing.assert_allclose(placement, expected, rtol=0, atol=1e-12)
            expected = pin.getFrameJacobian(pin_model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(jacobian, expected, rtol=0, atol=1e-12)
        raw, stacked = np.empty(6 * k), np.empty((6 * k, model.m))
        native.stacked_kinematics(theta, raw, stacked)
        problem = Problem(backend, targets, solver.options.orientation_weight)
        expected_raw, _, expected_stacked = problem.evaluate(theta)
        np.testing.assert_allclose(raw, expected_raw, rtol=0, atol=1e-12)
        rows = problem.rows
        np.testing.assert_allclose(stacked[rows], expected_stacked, rtol=0, atol=1e-12)


SINGLE_ATTEMPT_CASES = [
    ('two_link', True, None),
    ('ur5', False, None),
    ('panda', False, None),
    ('kinova', False, None),
    ('allegro', False, None),
    ('talos_arms', False, None),
    ('panda_from_link2', False, None),
    ('panda', False, [1.0, 0.5, 2.0, 0.3, 0.0, 1.0]),
]


@pytest.mark.parametrize('robot,position_only,weights', SINGLE_ATTEMPT_CASES)
def test_single_attempts_match_the_python_loop(robot, position_only, weights):
    """
    Converged attempts: same iterations and theta to 1e-9; every attempt: same outcome.

    An attempt that stalls (a local minimum, a flat valley, joints held on their limits)
    ends where rounding differences (BLAS against Eigen, 1e-16) have been amplified by the
    conditioning of J^T J for up to max_iterations steps, so only its outcome must agree.
    """
    backend = backend_of(robot)
    model = backend.model
    native, python = pair(backend, max_restarts=0, timeout=60.0,
                          orientation_weight=0.0 if position_only else 1.0)
    rng = np.random.default_rng(2)
    converged = same = 0
    count = 60
    for _ in range(count):
        targets = targets_at(backend, model.random_configuration(rng), position_only, weights)
        seed = model.random_configuration(rng)
        a, b = native.solve(targets, seed), python.solve(targets, seed)
        assert a.restarts == b.restarts == 0
        assert a.success == b.success and a.reason == b.reason, (a.message, b.message)
        assert model.within_limits(a.theta)
        same += a.iterations == b.iterations
        if a.success and a.iterations == b.iterations:
            converged += 1
            np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-9)
    assert converged >= 10  # the comparison covers converged attempts, not only stalls
    assert same >= 0.95 * count


@pytest.mark.parametrize('robot', ['ur5', 'panda', 'kinova', 'talos_arms'])
def test_same_success_sets_with_restarts(robot):
    """
    Same successes and restarts over many targets; the same solutions, nearly always.

    A long converging attempt on a redundant arm can drift apart along the null space
    (seen once in 150 Panda targets: 6e-6 rad after 72 iterations, both solutions exact);
    so 1e-9 agreement is asserted for 95% of the successes, 1e-4 for all.
    """
    backend = backend_of(robot)
    model = backend.model
    native, python = pair(backend, max_restarts=20, timeout=60.0)
    rng = np.random.default_rng(3)
    count = 40 if robot == 'talos_arms' else 150
    same_path = successes = close = 0
    for _ in range(count):
        targets = targets_at(backend, model.random_configuration(rng))
        a, b = native.solve(targets), python.solve(targets)
        assert a.success == b.success
        assert a.restarts == b.restarts
        assert model.within_limits(a.theta)
        same_path += a.iterations == b.iterations
        if a.success and a.iterations == b.iterations:
            successes += 1
            difference = np.abs(a.theta - b.theta).max()
            assert difference <= 1e-4
            close += difference <= 1e-9
    assert same_path >= 0.9 * count
    assert successes >= 0.5 * count and close >= 0.95 * successes


def test_limits_hold_on_targets_beyond_the_limits():
    backend = backend_of('panda')
    model = backend.model
    native, python = pair(backend, max_restarts=3, timeout=60.0)
    rng = np.random.default_rng(4)
    for _ in range(30):
        beyond = model.random_configuration(rng) * 1.5  # mostly outside the limits
        targets = targets_at(backend, beyond)
        a, b = native.solve(targets), python.solve(targets)
        assert model.within_limits(a.theta) and model.within_limits(b.theta)
        assert a.success == b.success
        if a.success and a.iterations == b.iterations:
            np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-8)


def test_deterministic_and_closest_choice():
    backend = backend_of('panda')
    model = backend.model
    rng = np.random.default_rng(5)
    targets = targets_at(backend, model.random_configuration(rng))
    for choice in ('first', 'closest'):
        native, python = pair(backend, max_restarts=8, timeout=60.0, solution_choice=choice)
        first, second = native.solve(targets), native.solve(targets)
        assert first.success and second.success
        np.testing.assert_array_equal(first.theta, second.theta)
        assert first.iterations == second.iterations and first.restarts == second.restarts
        reference = python.solve(targets)
        assert reference.restarts == first.restarts
        np.testing.assert_allclose(first.theta, reference.theta, rtol=0, atol=1e-8)


def test_continuous_joints_unwrap_toward_the_seed():
    backend = backend_of('kinova')
    model = backend.model
    continuous = np.array([kind == 'continuous' for kind in model.joint_types])
    native, python = pair(backend, max_restarts=50, timeout=60.0)
    rng = np.random.default_rng(6)
    for _ in range(10):
        targets = targets_at(backend, model.random_configuration(rng))
        seed = model.random_configuration(rng)
        seed[continuous] += rng.choice([-4 * np.pi, 2 * np.pi, 6 * np.pi], continuous.sum())
        a, b = native.solve(targets, seed), python.solve(targets, seed)
        assert a.success and b.success
        assert np.all(np.abs(a.theta[continuous] - seed[continuous]) <= np.pi + 1e-12)
        if a.iterations == b.iterations:
            np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-8)


def test_restart_configurations_are_the_seeded_rng_draws():
    backend = backend_of('kinova')
    model = backend.model
    solver = Solver(backend, SolverOptions(random_seed=7, max_restarts=300))
    restarts = search_of(solver, targets_at(backend, model.mid_configuration())).restarts
    rng = np.random.default_rng(7)
    expected = [model.random_configuration(rng) for _ in range(300)]
    for restart in range(300):  # past the kept rows too (256)
        np.testing.assert_array_equal(restarts.row(restart), expected[restart])
    for restart in (280, 3, 290, 291):  # out of order: drawn again
        np.testing.assert_array_equal(restarts.row(restart), expected[restart])
    np.testing.assert_array_equal(restarts.first(300), expected[:256])  # the kept rows


GIL_PROBE = """
import json, threading, time
import numpy as np
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.robots import load_example_robot
from ik_service.solvers import IKTarget, Solver, SolverOptions
from ik_service.solvers.compiled import CompiledSearch

model = load_example_robot('panda')
solver = Solver(PinocchioBackend(model), SolverOptions(timeout=1.0, max_restarts=10 ** 6))
unreachable = np.eye(4)
unreachable[:3, 3] = [3.0, 0.0, 0.0]
target = IKTarget(model.tip_frames[0], unreachable)
solver.solve(target)  # build the search first
ticks, done = [], threading.Event()

def count():
    while not done.is_set():
        ticks.append(time.perf_counter())
        time.sleep(0.001)

counter = threading.Thread(target=count)
counter.start()
start = time.perf_counter()
result = solver.solve(target)
end = time.perf_counter()
done.set()
counter.join()
print(json.dumps({'compiled': isinstance(solver.search_for(target), CompiledSearch),
                  'success': bool(result.success), 'reason': result.reason,
                  'restarts': int(result.restarts), 'seconds': end - start,
                  'ticks': len([t for t in ticks if start + 0.1 < t < end - 0.1])}))
"""


def test_timeout_is_honoured_and_the_gil_released():
    """
    A 1 s compiled search that times out lets another Python thread run meanwhile.

    Run in a process of its own: in the test session, other threads (the session's ROS
    client among them) also take the GIL, which would measure them rather than the search.
    """
    probe = subprocess.run([sys.executable, '-c', GIL_PROBE], capture_output=True,
                           text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    outcome = json.loads(probe.stdout.strip().splitlines()[-1])
    assert outcome['compiled']
    assert not outcome['success'] and outcome['reason'] == 'timed_out'
    assert outcome['restarts'] > 10
    assert 1.0 <= outcome['seconds'] < 2.5
    # the other thread ran while the compiled loop did (with the GIL held it could not tick
    # at all): 1 ms sleeps over 0.8 s
    assert outcome['ticks'] >= 10, outcome


def test_bad_buffers_raise_value_error():
    backend = backend_of('ur5')
    solver = Solver(backend, SolverOptions())
    native = search_of(solver, targets_at(backend, backend.model.mid_configuration())).kernel
    m = backend.model.m
    pose, good, rows = np.eye(4), np.zeros(m), np.zeros((2, m))
    theta, errors = np.empty(m), np.empty(6)
    with pytest.raises(ValueError, match='resume needs a search'):
        native.resume(rows, 1.0, theta, errors)
    with pytest.raises(ValueError, match='seed'):
        native.search(pose, np.zeros(3), rows, 3, 1.0, theta, errors)
    with pytest.raises(ValueError, match='seed must be finite'):
        native.search(pose, np.full(m, np.nan), rows, 3, 1.0, theta, errors)
    with pytest.raises(ValueError, match='starts'):
        native.search(pose, good, rows.astype(np.float32), 3, 1.0, theta, errors)
    with pytest.raises(ValueError, match='out_theta'):
        native.search(pose, good, rows, 3, 1.0, np.zeros(3), errors)
    with pytest.raises(ValueError, match='out_errors'):
        native.search(pose, good, rows, 3, 1.0, theta, np.zeros(5))
    with pytest.raises(ValueError, match='poses'):
        native.search(np.eye(3), good, rows, 3, 1.0, theta, errors)
    far = np.eye(4)
    far[:3, 3] = [5.0, 0.0, 0.0]  # unreachable: every attempt runs
    fields = compiled._compiled.OUTCOME_FIELDS
    outcome = dict(zip(fields, native.search(far, good, rows, 5, 1.0, theta, errors)))
    assert (outcome['attempts_started'], outcome['complete']) == (3, False)  # 2 rows, 5 tries
    assert not outcome['found'] and np.isnan(outcome['position_error'])  # nothing written yet
    outcome = dict(zip(fields, native.resume(rows, 1.0, theta, errors)))
    assert outcome['attempts_started'] == 5 and outcome['complete'] and not outcome['found']
    assert not outcome['success'] and outcome['position_error'] > 1.0
    with pytest.raises(ValueError, match='resume needs a search'):
        native.resume(rows, 1.0, theta, errors)


VERIFY_CASES = [('ur5', None, None), ('panda_from_link2', None, None),
                ('kinova', [1.0, 1.0, 1.0, 0.0, 0.0, 0.0], None),
                ('xarm7', [1.0, 0.0, 1.0, 2.0, 2.0, 0.0], [1e-4, 1.0, 1e-4, 1e-3, 1e-3, 1.0]),
                ('talos_arms', None, None)]


@pytest.mark.parametrize('robot,weights,tolerances', VERIFY_CASES)
def test_the_compiled_verification_is_python_verify(robot, weights, tolerances):
    """
    The compiled search decides success with its own FK: it must be `verify`, exactly.

    Checked near the tolerance boundary (targets a few tolerances away from a
    configuration), on configurations outside the limits, and on a NaN joint.
    """
    backend = backend_of(robot)
    model = backend.model
    options = SolverOptions(position_tolerance=1e-4, orientation_tolerance=1e-3)
    solver = Solver(backend, options)
    rng = np.random.default_rng(8)
    base = targets_at(backend, model.mid_configuration(), weights=weights)
    targets = [IKTarget(t.frame, t.target_in_base, t.weights, tolerances) for t in base]
    search = search_of(solver, targets)
    native = search.kernel
    outcomes = set()
    for case in range(120):
        theta = model.random_configuration(rng)
        offset = rng.normal(size=model.m) * 10.0 ** rng.uniform(-6, -3)
        aimed = targets_at(backend, theta + offset, weights=weights)
        aimed = tuple(IKTarget(t.frame, t.target_in_base, t.weights, tolerances)
                      for t in aimed)
        if case % 10 == 0:
            theta = theta * 1.5  # mostly outside the limits
        if case == 7:
            theta[0] = np.nan
        solver.solve(aimed)  # aims the compiled loop and the problem at these targets
        errors = np.empty(6 * len(aimed))
        success, position, orientation = native.check(theta, errors)
        if np.isnan(theta).any():
            assert not success
            continue
        expected = verify(backend, aimed, theta, Criterion(search.problem, options))
        assert success == expected[0]
        np.testing.assert_allclose([position, orientation], expected[1:3], rtol=1e-12,
                                   atol=1e-15)
        np.testing.assert_allclose(errors.reshape(-1, 6), expected[3], rtol=0, atol=1e-12)
        outcomes.add(success)
    assert outcomes == {True, False}  # both sides of the boundary were checked


def test_results_carry_the_errors_of_their_own_theta():
    """Success, residuals and tip errors of a compiled solve are those of the returned theta."""
    backend = backend_of('panda')
    model = backend.model
    solver = Solver(backend, SolverOptions(max_restarts=2))
    rng = np.random.default_rng(9)
    unreachable = np.eye(4)
    unreachable[:3, 3] = [2.0, 0.0, 0.5]
    cases = [targets_at(backend, model.random_configuration(rng)) for _ in range(20)]
    cases.append([IKTarget(model.tip_frames[0], unreachable)])
    for targets in cases:
        result = solver.solve(targets)
        problem = search_of(solver, targets).problem
        expected = verify(backend, tuple(targets), result.theta,
                          Criterion(problem, solver.options))
        assert result.success == expected[0]
        assert result.position_error == pytest.approx(expected[1], rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(result.tip_errors, expected[3], rtol=0, atol=1e-12)
    assert not result.success and result.position_error > 0.5


@pytest.mark.parametrize('method', STEP_METHODS)
def test_a_one_joint_chain_solves_on_both_loops(method):
    model = RobotModel.from_urdf_file(TWO_LINK_URDF, 'base_link', 'link1')
    backend = PinocchioBackend(model)
    assert model.m == 1
    native, python = pair(backend, method=method, timeout=60.0)
    for angle in (-2.0, 0.3, 2.9):
        targets = targets_at(backend, np.array([angle]))
        a, b = native.solve(targets), python.solve(targets)
        assert a.success and b.success, (a.message, b.message)
        assert a.iterations == b.iterations
        np.testing.assert_allclose(a.theta, [angle], atol=1e-5)
        np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-9)


def test_threads_with_their_own_solvers_search_side_by_side():
    """Two long compiled searches on two threads (one solver each) both end, timed out."""
    backend = backend_of('panda')
    model = backend.model
    unreachable = np.eye(4)
    unreachable[:3, 3] = [3.0, 0.0, 0.0]
    target = IKTarget(model.tip_frames[0], unreachable)
    results = []

    def search():
        solver = Solver(PinocchioBackend(model), SolverOptions(timeout=0.3,
                                                               max_restarts=10 ** 6))
        results.append(solver.solve(target))

    threads = [threading.Thread(target=search) for _ in range(2)]
    start = time.perf_counter()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=30.0)
    assert not any(thread.is_alive() for thread in threads), 'a search never ended'
    assert len(results) == 2
    assert all(r.reason == 'timed_out' and not r.success and r.restarts > 10 for r in results)
    assert time.perf_counter() - start >= 0.3


@pytest.mark.parametrize('method', STEP_METHODS)
def test_batches_and_paths_run_each_method_compiled(method):
    """solve_batch and solve_path search with the compiled search of the chosen method."""
    backend = backend_of('panda')
    model = backend.model
    solver = Solver(backend, SolverOptions(method=method, timeout=1.0))
    rng = np.random.default_rng(13)
    poses = np.array([backend.tip_poses(model.random_configuration(rng))[0]
                      for _ in range(20)])
    target = IKTarget(model.tip_frames[0], poses[0])
    search = solver.search_for(target)
    assert isinstance(search, CompiledSearch) and search.spec.method == method
    batch = solve_batch(solver, poses, options=solver.options, workers=2)
    assert batch.success.all()
    for theta, pose in zip(batch.theta, poses):
        error = pose_error(backend.tip_poses(theta)[0], pose)
        assert np.abs(error).max() < 1e-5
    start = backend.tip_poses(model.mid_configuration())[0]
    end = start.copy()
    end[:3, 3] += [0.0, 0.05, 0.0]
    path = solve_path(solver, [end], model.mid_configuration(), solver.options,
                      max_step=0.01)
    assert path.reason == 'success' and path.fraction == 1.0
    assert solver.search_for(IKTarget(model.tip_frames[0], end)) is search
