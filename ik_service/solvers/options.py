"""
Options of a solve: method, damping, tolerances, budgets, restarts and the rest posture.

Every field is validated when the options are built (or `replace`d); a bad value raises
InvalidInputError whose message gives the valid range, an unknown method UnknownMethodError.
"""

import dataclasses
import math
import numbers

from ik_service.core.errors import InvalidInputError
import numpy as np

SOLUTION_CHOICES = ('first', 'closest')


def _number(name, value, low=0.0, low_open=False, high=math.inf):
    """Return value as a float, or raise InvalidInputError naming its valid range."""
    bound = f'> {low:g}' if low_open else f'>= {low:g}'
    if high != math.inf:
        bound += f' and <= {high:g}'
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidInputError(f'{name} must be a finite number {bound}, got {value!r}')
    value = float(value)
    if (not math.isfinite(value) or value < low or (low_open and value == low)
            or value > high):
        raise InvalidInputError(f'{name} must be a finite number {bound}, got {value!r}')
    return value


def _integer(name, value, low):
    """Return value as an int, or raise InvalidInputError naming its valid range."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise InvalidInputError(f'{name} must be an integer >= {low}, got {value!r}')
    return int(value)


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """
    How to solve: every knob of the IK loop, validated on construction.

    method: one of `ik_service.solvers.METHOD_NAMES`; default 'levenberg_marquardt'.
    damping: >= 0, the method's one knob (see the table in `ik_service.solvers`).
    max_iterations: >= 1, trial evaluations (kinematics passes) per attempt.
    position_tolerance: > 0 [m], largest position error norm of a tip at success.
    orientation_tolerance: > 0 [rad], largest rotation error norm of a tip at success.
    timeout: > 0 [s], wall-clock budget of the whole solve, restarts included.
    max_restarts: >= 0, attempts from random configurations after the seed's attempt.
    random_seed: >= 0, seed of the restart RNG (same inputs and seed, same answer, as long
        as the timeout does not cut the solve short).
    orientation_weight: >= 0, weight of the rotation error [rad] against the position
        error [m] for targets without their own weights; 0 = position only.
    solution_choice: 'first' (return the first verified solution) or 'closest' (run
        every attempt the budget allows, return the solution closest to the seed).
    rest_weight: >= 0, r of the pull 1/2 r |theta - rest_posture|^2 added to the energy;
        once an attempt stalls with it, the pull is dropped and the attempt polishes
        the pose alone, so the tolerances still hold.
    rest_posture: None (= the seed) or (m,) [rad | m], the posture the pull goes toward
        (stored as a tuple; its length is checked against the model at solve time).
    native: bool, whether levenberg_marquardt may run its compiled loop (the default);
        False forces the pure-Python loop (same algorithm; see
        `ik_service.solvers.levenberg_marquardt`). The other methods ignore it.
    """

    method: str = 'levenberg_marquardt'
    damping: float = 0.01
    max_iterations: int = 100
    position_tolerance: float = 1e-6
    orientation_tolerance: float = 1e-6
    timeout: float = 0.05
    max_restarts: int = 10
    random_seed: int = 42
    orientation_weight: float = 1.0
    solution_choice: str = 'first'
    rest_weight: float = 0.0
    rest_posture: object = None
    native: bool = True

    def __post_init__(self):
        """Validate and normalise every field; raise InvalidInputError/UnknownMethodError."""
        from ik_service.solvers.registry import method_class

        if not isinstance(self.method, str):
            raise InvalidInputError(f'method must be a string, got {self.method!r}')
        method_class(self.method)
        set_field = object.__setattr__
        set_field(self, 'damping', _number('damping', self.damping, high=1e12))
        set_field(self, 'max_iterations', _integer('max_iterations', self.max_iterations, 1))
        set_field(self, 'position_tolerance',
                  _number('position_tolerance', self.position_tolerance, low_open=True))
        set_field(self, 'orientation_tolerance',
                  _number('orientation_tolerance', self.orientation_tolerance, low_open=True))
        set_field(self, 'timeout', _number('timeout', self.timeout, low_open=True, high=1e6))
        set_field(self, 'max_restarts', _integer('max_restarts', self.max_restarts, 0))
        set_field(self, 'random_seed', _integer('random_seed', self.random_seed, 0))
        set_field(self, 'orientation_weight',
                  _number('orientation_weight', self.orientation_weight, high=1e12))
        if self.solution_choice not in SOLUTION_CHOICES:
            raise InvalidInputError(
                f'solution_choice must be one of {", ".join(SOLUTION_CHOICES)}, '
                f'got {self.solution_choice!r}')
        if not isinstance(self.native, bool):
            raise InvalidInputError(f'native must be True or False, got {self.native!r}')
        set_field(self, 'rest_weight', _number('rest_weight', self.rest_weight, high=1e12))
        if self.rest_posture is not None:
            try:
                posture = np.array(self.rest_posture, dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                raise InvalidInputError('rest_posture must be a sequence of numbers') from None
            if not np.all(np.isfinite(posture)):
                raise InvalidInputError('rest_posture must be finite')
            set_field(self, 'rest_posture', tuple(posture.tolist()))

    def replace(self, **changes):
        """Return a copy with `changes` applied, validated again."""
        return dataclasses.replace(self, **changes)
