"""
A loaded robot, shared by the threads of a node.

A `RobotSession` is immutable once built: swapping robots means building a new session
and replacing the reference, so work already running on the old one finishes on it.
Building it reads and checks the URDF once (`ik_service.core.urdf`), builds the
default model and cross-checks Pinocchio against the oracle's numpy kinematics on it
(`ik_service.reference.cross_check`): a robot the two read differently is refused.

Models for other tip frames are built on first use, cross-checked at their tips, and kept
in a least-recently-used cache of `MODEL_CACHE_SIZE` entries, so that a client naming ever
new tip combinations cannot grow the node without bound. Backends and solvers hold scratch
data (Pinocchio Data, cached problems), so each thread gets its own, in a cache of the same
bound: thread safety by ownership, no lock on the hot path. This module composes the core,
the oracle and the solvers and, like them, never imports ROS.
"""

import collections
import ctypes
import threading
import time

from ik_service.collision.checker import CollisionChecker, SceneGeometry
from ik_service.collision.geometry import RobotGeometry
from ik_service.core.errors import CollisionGeometryError, CollisionUnavailableError
from ik_service.core.model import build_full_model, RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.core.srdf import parse_srdf
from ik_service.core.urdf import parse_urdf
from ik_service.reference.cross_check import cross_check
from ik_service.solvers import IKTarget, Solver
import numpy as np

#: Models (one per tip combination) kept per session, and solvers kept per thread. A PR2
#: two-tip model with its solved solver takes about 0.7 MiB.
MODEL_CACHE_SIZE = 8
#: Scene geometries kept per session: the current scene's and the one before (solves may
#: still run on it). A 1,000-box Panda scene's takes 86 MiB with its data (per padding).
SCENE_GEOMETRIES = 2
#: `RobotSession.geometry_problem` of a URDF without collision elements.
NO_COLLISION_GEOMETRY = 'the URDF has no <collision> geometry'


def _glibc_malloc_trim():
    """Return glibc's malloc_trim, or None where the C library has none."""
    try:
        return ctypes.CDLL(None).malloc_trim
    except (AttributeError, OSError):
        return None


_MALLOC_TRIM = _glibc_malloc_trim()


def _release_free_memory():
    """
    Hand the C heap's free pages back to the system (glibc's malloc_trim; else nothing).

    Called once per `cache_size` forgotten solvers. Models and solvers are many small C++
    and numpy blocks; freed among the cached ones they leave the heap fragmented, and RSS
    keeps the high-water mark of every tip set ever built (a PR2 node over 3000 tip pairs:
    +12.9 MiB without this, +7.3 MiB with it).
    """
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


class _LeastRecentlyUsed:
    """A dict of at most `size` entries that forgets the least recently used one first."""

    def __init__(self, size):
        """Start empty; `size` >= 1."""
        self._entries = collections.OrderedDict()
        self._size = size

    def get(self, key):
        """Return the value of `key` (now the most recent) or None."""
        value = self._entries.get(key)
        if value is not None:
            self._entries.move_to_end(key)
        return value

    def put(self, key, value):
        """Keep `value` under `key`; forget the least recent entries beyond the size (count)."""
        self._entries[key] = value
        self._entries.move_to_end(key)
        forgotten = 0
        while len(self._entries) > self._size:
            self._entries.popitem(last=False)
            forgotten += 1
        return forgotten

    def __len__(self):
        """Return the number of entries."""
        return len(self._entries)


class RobotSession:
    """A URDF with a base frame, a default tip, cached models and per-thread backends."""

    def __init__(self, urdf_xml, base_frame=None, tip_frame=None, source='string',
                 cache_size=MODEL_CACHE_SIZE, srdf_xml=None, package_dirs=(), urdf_path=None):
        """
        Read the URDF, build the default model and cross-check it; raise the core's errors.

        source: where the URDF came from, for messages ('parameter', a path, 'topic').
        srdf_xml, package_dirs, urdf_path: for the collision geometry (`RobotGeometry`):
        the SRDF text or None, folders of packages for package:// meshes, the URDF's file
        (None if it came as text). A robot whose geometry cannot be loaded still loads, for
        solves that ignore collisions: `geometry` is then None and `geometry_problem` says
        why (a mesh not found names its link and path). An SRDF that is not one raises
        SemanticDescriptionError: the robot is refused with the reason. `semantics` is the
        SRDF's groups and states (`parse_srdf`), or None without an SRDF.
        A KinematicsMismatchError (a URDFError) refuses a robot Pinocchio and the
        reference read differently; `agreement` says how closely they agreed otherwise,
        and `cross_check_error` is its largest difference (for the diagnostics).
        """
        self.source = source
        self.urdf_tree = parse_urdf(urdf_xml)
        self._full = build_full_model(urdf_xml, self.urdf_tree)
        self.model = RobotModel(urdf_xml, base_frame or None, tip_frame or None,
                                tree=self.urdf_tree, full=self._full)
        self.agreement = cross_check(self.model, PinocchioBackend(self.model), self.urdf_tree)
        self.cross_check_error = max(self.agreement.fk_error, self.agreement.jacobian_error)
        self.urdf_xml = urdf_xml
        self.base_frame = self.model.base_frame
        self.tip_frame = self.model.tip_frames[0]
        self.all_joint_names = frozenset(self.model.joint_names) | frozenset(
            self.model.locked_joints)
        self.semantics = None if not srdf_xml else parse_srdf(srdf_xml, self.urdf_tree)
        self.geometry, self.geometry_problem = None, ''
        try:
            self.geometry = RobotGeometry(self.urdf_tree, self._full, urdf_path, package_dirs,
                                          srdf_xml)
            if not self.geometry.has_geometry:
                self.geometry, self.geometry_problem = None, NO_COLLISION_GEOMETRY
        except CollisionGeometryError as exc:
            self.geometry_problem = str(exc)
        self._cache_size = cache_size
        self._models = _LeastRecentlyUsed(cache_size)
        self._robot_geometries = _LeastRecentlyUsed(cache_size + 1)
        self._scene_geometries = _LeastRecentlyUsed(SCENE_GEOMETRIES)
        self._lock = threading.Lock()
        self._build_lock = threading.Lock()
        self._local = threading.local()

    def model_for(self, tip_frames, bounds=None):
        """
        Return the RobotModel whose tips are `tip_frames` (a tuple), built once if kept.

        The default tips are always at hand; others are cross-checked at their tips when
        built and kept in the LRU cache. The core's errors for tips the robot cannot
        solve (`RobotModel`); a request's tips are checked before, by the pipeline.
        bounds: None, or (lower, upper) tuples (m,) [rad | m] narrowing that model's limits
        (`RobotModel.bounded`), kept in the same cache, so repeated bounds reuse one
        model and its solver.
        """
        if bounds is not None:
            key = (tip_frames, bounds)
            with self._lock:
                model = self._models.get(key)
            if model is None:
                model = self.model_for(tip_frames).bounded(*bounds)
                with self._lock:
                    self._models.put(key, model)
            return model
        if tip_frames == self.model.tip_frames:
            return self.model
        with self._lock:
            model = self._models.get(tip_frames)
        if model is not None:
            return model
        model = RobotModel(self.urdf_xml, self.base_frame, tip_frames, tree=self.urdf_tree,
                           full=self._full)
        cross_check(model, PinocchioBackend(model), self.urdf_tree, every_link=False)
        with self._lock:
            kept = self._models.get(tip_frames)
            if kept is not None:
                return kept
            self._models.put(tip_frames, model)
        return model

    def solver_for(self, model):
        """Return this thread's Solver (over a PinocchioBackend) of `model`, one of ours."""
        solvers = getattr(self._local, 'solvers', None)
        if solvers is None:
            solvers = self._local.solvers = _LeastRecentlyUsed(self._cache_size + 1)
            self._local.forgotten = 0
        solver = solvers.get(model)
        if solver is None:
            solver = Solver(PinocchioBackend(model))
            self._local.forgotten += solvers.put(model, solver)
            if self._local.forgotten >= self._cache_size:
                self._local.forgotten = 0
                _release_free_memory()
        return solver

    def checker_for(self, model, scene, padding):
        """
        Return a CollisionChecker of `model` (one of ours) in `scene` at `padding` [m].

        Raises CollisionUnavailableError (with `geometry_problem`) if the robot has no
        collision geometry. Its geometry and data are the scene's (`scene_geometry`),
        shared by every thread.
        """
        built = self.scene_geometry(model, scene)  # CollisionUnavailableError first
        return CollisionChecker(model, None, scene, padding, built)

    def _robot_geometry(self, model):
        """Return the reduced geometry of `model` (`RobotGeometry.for_model`), kept."""
        with self._lock:
            robot_geometry = self._robot_geometries.get(model)
        if robot_geometry is None:
            robot_geometry = self.geometry.for_model(model)
            with self._lock:
                self._robot_geometries.put(model, robot_geometry)
        return robot_geometry

    def scene_geometry(self, model, scene):
        """
        Return the SceneGeometry of `model` (one of ours) in `scene`, built once for all threads.

        The last SCENE_GEOMETRIES are kept; one thread builds, others wanting it wait.
        CollisionUnavailableError as `checker_for`.
        """
        if self.geometry is None:
            raise CollisionUnavailableError(
                f'collision checking is unavailable for this robot: {self.geometry_problem}')
        with self._build_lock:
            built = self._scene_geometries.get((model, scene))
            if built is None:
                built = SceneGeometry(model, self._robot_geometry(model), scene)
                self._scene_geometries.put((model, scene), built)
        return built

    def prepare_scene(self, scene, padding):
        """
        Build the default model's SceneGeometry of `scene` now; return the seconds it took.

        Called before a new scene is served, so that no solve's clock pays for the build:
        the geometry model and its data at `padding` [m] (0.0 for a robot without
        collision geometry).
        """
        started = time.perf_counter()
        if self.geometry is not None:
            built = self.scene_geometry(self.model, scene)
            with built.lock:
                built.data(float(padding))
        return time.perf_counter() - started

    def warm_up(self, options):
        """
        Solve once on the calling thread, so that its first real solve starts warm.

        Builds this thread's backend and solver of the default model and runs a whole
        solve with `options` (SolverOptions), so every lazy set-up (method, problem,
        verification, compiled search) is done: the target is the FK of a random
        configuration (fixed seed), the seed the mid-range configuration. Returns the result.
        """
        model = self.model
        solver = self.solver_for(model)
        theta = model.random_configuration(np.random.default_rng(0))
        target = IKTarget(self.tip_frame, solver.backend.tip_poses(theta)[0])
        return solver.solve(target, seed=model.mid_configuration(), options=options)
