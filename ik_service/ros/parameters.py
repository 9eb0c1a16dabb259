"""
Every parameter of the ik_service node, declared in one place.

The ``solver.*``, ``path.*``, ``batch.*`` and ``collision.*`` parameters are the rows of the
option tables (`ik_service.pipeline.options.ROWS`: the solver's `OPTIONS` and the planning
table): their defaults, ranges, choices and descriptions come from there, so the descriptor
`ros2 param describe` shows, the on-set check, `SolverOptions` and a request's fields
agree. The node's own parameters are rows of the same `Option` type, below. `declare_all`
declares them with descriptors; `check` gives the reason a value is invalid (or None), and is
what the node's on-set callback calls, so a rejected `ros2 param set` keeps the old value and
says why. An integer is accepted for a float
parameter (`ros2 param set /ik_service solver.damping 1`) and stored as a float.
"""

import dataclasses

from ik_service.core.errors import IKError
from ik_service.pipeline.options import ROWS, SOLVER_PREFIX
from ik_service.solvers.options import Option
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.parameter import Parameter

# The node's defaults where they differ from the option table's: the node restarts until the
# timeout (TRAC-IK's default; 100000 restarts outlast the default 0.05 s), so that a request
# without a seed, which starts from the last solution, is solved too.
RESTARTS_UNTIL_TIMEOUT = 100000
NODE_DEFAULTS = {SOLVER_PREFIX + 'max_restarts': RESTARTS_UNTIL_TIMEOUT}


@dataclasses.dataclass(frozen=True)
class Spec:
    """One parameter: its name, its row of the option table, and whether it is read-only."""

    name: str
    option: Option
    read_only: bool = False

    @property
    def default(self):
        """Return the default value (its type is the parameter's)."""
        return self.option.default

    def descriptor(self):
        """Return the rcl_interfaces/ParameterDescriptor of this parameter."""
        option = self.option
        unit = f' [{option.unit}]' if option.unit else ''
        descriptor = ParameterDescriptor(description=option.description + unit,
                                         read_only=self.read_only)
        if option.choices:
            descriptor.additional_constraints = 'one of: ' + ', '.join(option.choices)
        if option.kind is float:
            # dynamic typing lets an integer through rclpy's type check; `to_stored` turns it
            # into a float before it is stored, and `check` refuses every other type
            descriptor.dynamic_typing = True
            if option.low is not None:
                low = option.low if option.marker is None else min(option.low, option.marker)
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(option.high), step=0.0)]
        elif option.kind is int and option.low is not None:
            descriptor.integer_range = [IntegerRange(
                from_value=int(option.low), to_value=int(option.high), step=1)]
        return descriptor

    def check(self, value):
        """Return why `value` is invalid for this parameter, or None if it is valid."""
        kind = self.option.kind
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not kind:
            return f'{self.name} must be a {kind.__name__}, not {type(value).__name__}'
        try:
            self.option.validate(value)
        except IKError as exc:
            return f'{self.name}: {exc}'
        return None


def _node(name, default, description, read_only=False, **constraints):
    """Return the Spec of one of the node's own parameters."""
    option = Option(name, type(default), default, description, **constraints)
    return Spec(name, option, read_only)


SPECS = (
    _node('robot_description', '',
          'URDF XML of the robot; takes precedence over robot_description_file and the topic'),
    _node('robot_description_file', '',
          'path or package:// URI of a URDF file, used when robot_description is empty'),
    _node('robot_description_file_max_bytes', 8 * 1024 * 1024,
          'largest robot_description_file (and robot_description_semantic_file) read; only '
          'regular files are read',
          low=1, high=2 ** 31 - 1, unit='bytes'),
    _node('robot_description_topic', 'robot_description',
          'std_msgs/String topic (transient local) read when neither parameter names a '
          "robot; relative: in the node's namespace, as robot_state_publisher publishes it",
          read_only=True),
    _node('robot_description_semantic', '',
          'SRDF XML of the robot: its disable_collisions pairs are not checked; takes '
          'precedence over robot_description_semantic_file and the topic'),
    _node('robot_description_semantic_file', '',
          'path or package:// URI of an SRDF file, used when robot_description_semantic is '
          'empty'),
    _node('robot_description_semantic_topic', 'robot_description_semantic',
          'std_msgs/String topic (transient local) of the SRDF, read when neither parameter '
          "names one; relative: in the node's namespace, like robot_description",
          read_only=True),
    _node('base_frame', '', 'link the targets are expressed in; empty = the URDF root link'),
    _node('tip_frame', '',
          'link the solver places on the target; empty = the end of the longest chain that '
          'is not a gripper finger'),
) + tuple(Spec(name, dataclasses.replace(
    option, default=NODE_DEFAULTS.get(name, option.default)))
    for name, option in ROWS.items()) + (
    _node('following.max_joint_step', 0.0,
          'largest change of a joint per published update when following; 0 = no limit',
          low=0.0, high=100.0, unit='rad or m'),
    _node('following.publish_best_effort', False,
          'on an unreachable target, publish the best-effort joints (true) or nothing'),
    _node('following.joint_states_output_topic', 'joint_states',
          'sensor_msgs/JointState topic the solutions are published on (remappable too)',
          read_only=True),
    _node('following.joint_states_input_topic', '',
          'sensor_msgs/JointState topic of the real robot to warm-start from; empty = warm '
          'start from the last solution', read_only=True),
    _node('markers.max_rate', 10.0,
          'most visualization_msgs/MarkerArray updates a second on ~/markers (target, '
          'reached pose, error); 0 = no markers', low=0.0, high=1000.0, unit='Hz'),
)

BY_NAME = {spec.name: spec for spec in SPECS}

# Parameters whose change rebuilds the robot model.
MODEL_PARAMETERS = ('robot_description', 'robot_description_file', 'base_frame', 'tip_frame',
                    'robot_description_semantic', 'robot_description_semantic_file',
                    'collision.package_dirs')


def to_stored(parameters):
    """
    Return the parameters of a set request with integers for float parameters made floats.

    Registered as the node's pre-set callback: it runs before rclpy's type and range checks.
    """
    converted = []
    for parameter in parameters:
        spec = BY_NAME.get(parameter.name)
        if (spec is not None and spec.option.kind is float
                and parameter.type_ == Parameter.Type.INTEGER):
            parameter = Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
        converted.append(parameter)
    return converted


def declare_all(node):
    """
    Declare every parameter on `node` with its descriptor; return {name: value}.

    An integer given for a float parameter (a params file's `solver.damping: 1`) is set again
    as a float.
    """
    node.add_pre_set_parameters_callback(to_stored)
    values = {}
    for spec in SPECS:
        value = node.declare_parameter(spec.name, spec.default, spec.descriptor()).value
        if spec.option.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
            node.set_parameters([Parameter(spec.name, Parameter.Type.DOUBLE, value)])
        values[spec.name] = value
    return values


def check(name, value):
    """Return why (name, value) is invalid, or None; unknown names are invalid."""
    spec = BY_NAME.get(name)
    if spec is None:
        return f"unknown parameter '{name}'; parameters are: {', '.join(BY_NAME)}"
    return spec.check(value)


def solver_values(values):
    """Return {option name: value} of the solver.* entries of {parameter name: value}."""
    return {spec.option.name: values[spec.name] for spec in SPECS
            if spec.name.startswith(SOLVER_PREFIX)}
