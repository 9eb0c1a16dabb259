"""
The options of a request beyond the solver's: one table, and one "take the parameter" rule.

`PLANNING_OPTIONS` holds the path.*, batch.* and collision.* rows (the solver.* rows are
`ik_service.solvers.options.OPTIONS`); `ROWS` is every option a parameter or a request field
sets, by parameter name. The node declares its parameters from these rows
(`ik_service.ros.parameters`), so a parameter and a request field are held to one range.

`FIELDS` names the request fields that override a parameter, and the value each leaves
unset: a field at its unset value (its message default: '' for a method, -1 for a number
whose range includes 0, 0 for a step whose range does not) takes the parameter, and any
other value must be valid by the parameter's row (`take`).
"""

import dataclasses

from ik_service.core.errors import InvalidInputError, UnknownMethodError
from ik_service.solvers.options import Option, OPTIONS as SOLVER_OPTIONS

SOLVER_PREFIX = 'solver.'

#: The path.*, batch.* and collision.* options: (prefix, Option) rows.
PLANNING_OPTIONS = (
    ('path.', Option('max_step', float, 0.01, 'largest tip move between the points of a path',
                     low=1e-6, high=10.0, unit='m')),
    ('path.', Option('max_rotation_step', float, 0.05,
                     'largest tip turn between the points of a path', low=1e-6, high=3.14159,
                     unit='rad')),
    ('path.', Option('jump_threshold', float, 0.5,
                     'largest joint change between consecutive points of a path: beyond it '
                     'the path fails there (no branch flip)', low=1e-6, high=6.3,
                     unit='rad or m')),
    ('path.', Option('velocity_scaling', float, 1.0,
                     "times the joints' velocity limits, for a path's timing", low=1e-3,
                     high=1.0)),
    ('path.', Option('acceleration_scaling', float, 1.0,
                     "times the joints' acceleration limits, for a path's timing", low=1e-3,
                     high=1.0)),
    ('path.', Option('max_acceleration', float, 1.0,
                     "every joint's acceleration limit for a path's timing, where "
                     'path.joint_limits_file gives none (the URDF has none; 1 is '
                     "MoveIt's default)", low=1e-3, high=1e4, unit='rad/s^2 or m/s^2')),
    ('path.', Option('joint_limits_file', str, '',
                     "a MoveIt joint_limits.yaml: its joints' max_velocity and "
                     'max_acceleration win over the URDF and path.max_acceleration; "" = '
                     'none')),
    ('path.', Option('max_points', int, 100000, 'most points a path may be cut into', low=1,
                     high=10 ** 7)),
    ('path.', Option('max_waypoints', int, 10000, 'most waypoints of one path request',
                     low=1, high=10 ** 6)),
    ('batch.', Option('max_targets', int, 100000, 'most targets of one solve_batch request',
                      low=1, high=10 ** 7)),
    ('collision.', Option('avoid', bool, False,
                          "answer only configurations free of collisions (the robot's own "
                          'links and the obstacles); a request may override it')),
    ('collision.', Option('padding', float, 0.0,
                          'clearance every pair must keep when avoiding collisions', low=0.0,
                          high=1.0, unit='m')),
    ('collision.', Option('package_dirs', str, '',
                          'folders holding the packages of package:// collision meshes, '
                          "separated by ':' (like ROS_PACKAGE_PATH); the ament index and the "
                          'folders above the URDF file are searched too')),
)

#: Every option a parameter holds, {parameter name: Option}: solver.* then the table above.
ROWS = dict([(SOLVER_PREFIX + option.name, option) for option in SOLVER_OPTIONS
             if option.parameter] + [(prefix + option.name, option)
                                     for prefix, option in PLANNING_OPTIONS])


#: The rows request fields are validated by, {parameter name: Option}: ROWS without their
#: markers. A row's marker is not a field's value: the field's unset value stands in its
#: place (it takes the parameter, which may hold the marker).
FIELD_ROWS = {name: dataclasses.replace(row, marker=None) for name, row in ROWS.items()}


@dataclasses.dataclass(frozen=True)
class Field:
    """A request field that overrides parameter `parameter` unless it is `unset`."""

    name: str
    parameter: str
    unset: object

    def validate(self, value):
        """
        Return a set `value` of this field, valid by the parameter's row.

        InvalidInputError names the range and the unset value (an unknown method raises
        UnknownMethodError, which lists the methods). The row is its `FIELD_ROWS` copy.
        """
        try:
            return FIELD_ROWS[self.parameter].validate(value)
        except UnknownMethodError:
            raise
        except InvalidInputError as exc:
            raise InvalidInputError(f'{exc}, or {self.unset:g} to take the '
                                    'parameter') from None


#: The request fields that take a parameter when unset, by field name.
FIELDS = {field.name: field for field in (
    Field('method', 'solver.method', ''),
    Field('damping', 'solver.damping', -1.0),
    Field('timeout', 'solver.timeout', -1.0),
    Field('orientation_weight', 'solver.orientation_weight', -1.0),
    Field('max_step', 'path.max_step', 0.0),
    Field('max_rotation_step', 'path.max_rotation_step', 0.0),
    Field('jump_threshold', 'path.jump_threshold', 0.0),
    Field('velocity_scaling', 'path.velocity_scaling', 0.0),
    Field('acceleration_scaling', 'path.acceleration_scaling', 0.0),
)}
#: The fields of the solver's options, and of a path's steps.
SOLVER_FIELDS = ('method', 'damping', 'timeout', 'orientation_weight')
PATH_FIELDS = ('max_step', 'max_rotation_step', 'jump_threshold', 'velocity_scaling',
               'acceleration_scaling')


def overrides(names, settings):
    """
    Return {field: value} of the fields of `names` a request sets: the one rule.

    settings: a request's field values {field: value} (any subset of FIELDS). A field that
    is absent or at its unset value takes the parameter, so it is left out; a set one is
    validated by the parameter's row (`Field.validate`).
    """
    return {name: FIELDS[name].validate(settings[name]) for name in names
            if name in settings and settings[name] != FIELDS[name].unset}


def with_parameters(names, settings, values):
    """Return {field: value} of every field of `names`: the request's, else the parameter's."""
    taken = {name: values[FIELDS[name].parameter] for name in names}
    taken.update(overrides(names, settings))
    return taken
