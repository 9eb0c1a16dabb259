"""
Options of a solve, from one declarative table: `OPTIONS`.

Each row (`Option`) gives an option's name, type, default, valid range or choices, unit,
description and whether the node exposes it as the live ROS parameter ``solver.<name>``.
Everything else is derived from the rows: the fields, defaults and validation of
`SolverOptions`, the node's parameter declarations and descriptors
(`ik_service.ros.parameters`) and the checks of a request's overrides
(`ik_service.ros.service`). A new option is one row. Ranges are closed intervals, so that a
ROS descriptor (whose ranges are inclusive) shows exactly what is accepted.

A bad value raises InvalidInputError whose message gives the valid range or choices; an
unknown method raises UnknownMethodError.
"""

import dataclasses
import math
import numbers

from ik_service.core.errors import InvalidInputError, UnknownMethodError
from ik_service.solvers.registry import METHOD_NAMES
import numpy as np

SOLUTION_CHOICES = ('first', 'closest')


@dataclasses.dataclass(frozen=True)
class Option:
    """
    One option of a solve.

    kind: float, int, str or bool (tuple: an optional joint vector, None or m numbers).
    low, high: the closed range [low, high] of a number (None: no range).
    choices: the valid strings of a str option.
    unit: the unit of a number, for texts ('' when it has none).
    parameter: the node declares it as the live parameter ``solver.<name>``.
    marker: a number outside [low, high] that is valid too and means `marker_means`
    (damping's -1: the method's own default), or None.
    """

    name: str
    kind: type
    default: object
    description: str
    low: float = None
    high: float = None
    choices: tuple = None
    unit: str = ''
    parameter: bool = True
    marker: float = None
    marker_means: str = ''

    @property
    def valid(self):
        """Return the text of the valid values, e.g. 'a finite number in [0, 1e+06]'."""
        if self.choices is not None:
            return 'one of: ' + ', '.join(self.choices)
        if self.kind is str:
            return 'a string'
        if self.kind is bool:
            return 'True or False'
        if self.kind is tuple:
            return 'None or a sequence of finite numbers'
        noun = 'an integer' if self.kind is int else 'a finite number'
        marker = '' if self.marker is None else f', or {self.marker:g} ({self.marker_means})'
        return f'{noun} in [{self.low:g}, {self.high:g}]{marker}'

    def validate(self, value):
        """Return value normalised to the option's type; InvalidInputError if it is invalid."""
        if self.name == 'method':
            if not isinstance(value, str) or value not in self.choices:
                raise UnknownMethodError(value, self.choices)
            return value
        if self.kind is tuple:
            return _joint_vector(self.name, value)
        if self.kind is bool:
            if not isinstance(value, bool):
                raise self.invalid(value)
            return value
        if self.kind is str:
            if not isinstance(value, str) or (self.choices is not None
                                              and value not in self.choices):
                raise self.invalid(value)
            return value
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.invalid(value)
        if self.kind is int:
            if not isinstance(value, numbers.Integral):
                raise self.invalid(value)
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise self.invalid(value)
        if not (self.low <= value <= self.high or value == self.marker):
            raise self.invalid(value)
        return value

    def invalid(self, value):
        """Return the InvalidInputError of a bad value: the option, its valid values, the value."""
        unit = f' [{self.unit}]' if self.unit else ''
        return InvalidInputError(f'{self.name} must be {self.valid}{unit}, got {value!r}')


def _joint_vector(name, value):
    """Return None or the finite values of `value` as a tuple of floats."""
    if value is None:
        return None
    try:
        posture = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} must be a sequence of numbers') from None
    if not np.all(np.isfinite(posture)):
        raise InvalidInputError(f'{name} must be finite')
    return tuple(posture.tolist())


OPTIONS = (
    Option('method', str, 'levenberg_marquardt',
           'IK method (see ik_service.solvers for what each one does)', choices=METHOD_NAMES),
    Option('damping', float, -1.0,
           "the method's one knob: the fixed lambda of damped_least_squares [m/rad], the "
           'initial lambda of levenberg_marquardt over 1 + max diag J^T J (dimensionless), '
           'the initial shift r of newton (units of J^T J, m^2/rad^2), mu of the first '
           'step length 1 / (|J g|^2 / |g|^2 + mu) of jacobian_transpose (later steps are '
           'Barzilai-Borwein); gauss_newton does not use it. -1 (the default) = the '
           "method's own default: 0.003 for damped_least_squares and newton, 0.01 for "
           'levenberg_marquardt and jacobian_transpose (`default_damping` of its step)',
           low=0.0, high=1e6, marker=-1.0, marker_means="the method's default"),
    Option('max_iterations', int, 100,
           'trial evaluations (kinematics passes) per attempt; jacobian_transpose, whose '
           'gradient steps converge linearly, gets 50 times as many', low=1, high=100000),
    Option('position_tolerance', float, 1e-6,
           'largest position error norm of a tip at success', low=1e-12, high=1.0, unit='m'),
    Option('orientation_tolerance', float, 1e-6,
           'largest rotation error norm of a tip at success', low=1e-12, high=math.pi,
           unit='rad'),
    Option('timeout', float, 0.05,
           'wall-clock budget of one solve, restarts included', low=1e-6, high=3600.0,
           unit='s'),
    Option('max_restarts', int, 10,
           'attempts from random configurations after the seeded attempt, within the timeout',
           low=0, high=10 ** 9),
    Option('random_seed', int, 42,
           'seed of the restarts: the same inputs give the same answer (unless the timeout '
           'cuts the solve short)', low=0, high=2 ** 31 - 1),
    Option('orientation_weight', float, 1.0,
           'weight of the rotation error [rad] against the position error [m] for targets '
           'without weights of their own; 0 solves position only', low=0.0, high=1e3,
           unit='m/rad'),
    Option('solution_choice', str, 'first',
           'first: the first verified solution; closest: the verified solution closest to '
           'the seed among those found within the timeout', choices=SOLUTION_CHOICES),
    Option('rest_weight', float, 0.0,
           'r of the pull 1/2 r |theta - rest_posture|^2 added to the energy; once an '
           'attempt stalls with it, the pull is dropped and the attempt polishes the pose '
           'alone, so the tolerances still hold', low=0.0, high=1e6, parameter=False),
    Option('rest_posture', tuple, None,
           'the posture the rest pull goes toward, (m,) [rad | m]; None = the seed (its '
           'length is checked against the model at solve time)', parameter=False),
    Option('compiled', bool, True,
           'whether an iterative method runs the compiled search (the default); False '
           'forces the Python reference search (the same algorithm)',
           parameter=False),
)

BY_NAME = {option.name: option for option in OPTIONS}


def _validate(self):
    """Validate and normalise every field from its row (raise InvalidInputError); hash once."""
    for option in OPTIONS:
        object.__setattr__(self, option.name, option.validate(getattr(self, option.name)))
    # the solver's cache keys on the options at every solve: hash the fields once, here
    object.__setattr__(self, '_hash', hash(tuple(getattr(self, option.name)
                                                 for option in OPTIONS)))


def _hash(self):
    """Return the hash of the fields, computed on construction (the options are frozen)."""
    return self._hash


def _replace(self, **changes):
    """Return a copy with `changes` applied, validated again."""
    return dataclasses.replace(self, **changes)


def _docstring():
    """Return SolverOptions' docstring, one line per row of the table."""
    lines = ['How to solve: every knob of a solve, validated on construction (see OPTIONS).', '']
    for option in OPTIONS:
        unit = f' [{option.unit}]' if option.unit else ''
        lines.append(f'{option.name}{unit}: {option.description}; {option.valid}; '
                     f'default {option.default!r}.')
    return '\n'.join(lines)


SolverOptions = dataclasses.make_dataclass(
    'SolverOptions',
    [(option.name, object, dataclasses.field(default=option.default)) for option in OPTIONS],
    namespace={'__post_init__': _validate, '__hash__': _hash, 'replace': _replace,
               '__doc__': _docstring(),
               '__module__': __name__},
    frozen=True)
