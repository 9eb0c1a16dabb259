"""
A loaded robot, shared by the threads of a node.

A `RobotSession` is immutable once built: swapping robots means building a new session
and replacing the reference, so work already running on the old one finishes on it.
Models for other tip frames are built on first use and cached. Backends and solvers hold
scratch data (Pinocchio Data, cached problems), so each thread gets its own: thread safety
by ownership, no lock on the hot path. This module composes the core and the solvers and,
like them, never imports ROS.
"""

import threading

from ik_service.core.errors import UnknownFrameError
from ik_service.core.model import RobotModel
from ik_service.core.pinocchio_backend import PinocchioBackend
from ik_service.solvers import IKTarget, Solver
import numpy as np


class RobotSession:
    """A URDF with a base frame, a default tip, cached models and per-thread backends."""

    def __init__(self, urdf_xml, base_frame=None, tip_frame=None, source='string'):
        """
        Build the default model; raises the core's errors for a bad URDF or frame.

        source: where the URDF came from, for messages ('parameter', a path, 'topic').
        """
        self.source = source
        self.model = RobotModel.from_urdf_string(urdf_xml, base_frame or None,
                                                 tip_frame or None)
        self.urdf_xml = urdf_xml
        self.base_frame = self.model.base_frame
        self.tip_frame = self.model.tip_frames[0]
        self.all_joint_names = frozenset(self.model.joint_names) | frozenset(
            self.model.locked_joints)
        self._models = {self.model.tip_frames: self.model}
        self._lock = threading.Lock()
        self._local = threading.local()

    def model_for(self, tip_frames):
        """Return the RobotModel whose tips are `tip_frames` (a tuple), building it once."""
        model = self._models.get(tip_frames)
        if model is not None:
            return model
        for tip in tip_frames:
            if tip not in self.model.frame_names:
                raise UnknownFrameError(tip, self.model.frame_names)
        with self._lock:
            model = self._models.get(tip_frames)
            if model is None:
                model = RobotModel.from_urdf_string(self.urdf_xml, self.base_frame,
                                                    tip_frames)
                self._models[tip_frames] = model
        return model

    def solver_for(self, model):
        """Return this thread's Solver (over a PinocchioBackend) of `model`, one of ours."""
        solvers = getattr(self._local, 'solvers', None)
        if solvers is None:
            solvers = self._local.solvers = {}
        solver = solvers.get(id(model))
        if solver is None:
            solver = solvers[id(model)] = Solver(PinocchioBackend(model))
        return solver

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
