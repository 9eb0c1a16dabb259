"""
Every parameter of the ik_service node, declared in one place.

Each `Spec` gives the default, the description, the valid range or choices and whether
the value can change live. `declare_all` declares them with descriptors; `check` gives the
reason a value is invalid (or None), and is what the node's on-set callback calls, so a
rejected `ros2 param set` keeps the old value and says why.
"""

from dataclasses import dataclass
import math

from ik_service.solvers import METHOD_NAMES, SolverOptions
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

# The solver parameters default to the core's own defaults.
_SOLVER = SolverOptions()


@dataclass(frozen=True)
class Spec:
    """One parameter: name, default (its type is the parameter's), text and constraints."""

    name: str
    default: object
    description: str
    low: float = None
    high: float = None
    low_open: bool = False
    choices: tuple = None
    read_only: bool = False

    def descriptor(self):
        """Return the rcl_interfaces/ParameterDescriptor of this parameter."""
        descriptor = ParameterDescriptor(description=self.description,
                                         read_only=self.read_only)
        if self.choices:
            descriptor.additional_constraints = 'one of: ' + ', '.join(self.choices)
        if self.low is not None and isinstance(self.default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        elif self.low is not None and isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.low), to_value=int(self.high), step=1)]
        return descriptor

    def check(self, value):
        """Return why `value` is invalid for this parameter, or None if it is valid."""
        kind = type(self.default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not kind:
            return f'{self.name} must be a {kind.__name__}, not {type(value).__name__}'
        if self.choices and value not in self.choices:
            return f"{self.name} '{value}' is not one of: {', '.join(self.choices)}"
        if self.low is not None:
            if kind is float and not math.isfinite(value):
                return f'{self.name} must be finite'
            below = value <= self.low if self.low_open else value < self.low
            if below or value > self.high:
                bracket = '(' if self.low_open else '['
                return f'{self.name} = {value} is outside {bracket}{self.low}, {self.high}]'
        return None


SPECS = (
    Spec('robot_description', '',
         'URDF XML of the robot; takes precedence over robot_description_file and the topic'),
    Spec('robot_description_file', '',
         'path or package:// URI of a URDF file, used when robot_description is empty'),
    Spec('robot_description_file_max_bytes', 8 * 1024 * 1024,
         'largest robot_description_file read [bytes]; only regular files are read',
         low=1, high=2 ** 31 - 1),
    Spec('robot_description_topic', '/robot_description',
         'std_msgs/String topic (transient local) read when neither parameter names a robot',
         read_only=True),
    Spec('base_frame', '', 'link the targets are expressed in; empty = the URDF root link'),
    Spec('tip_frame', '',
         'link the solver places on the target; empty = the end of the longest chain'),
    Spec('solver.method', _SOLVER.method, 'IK method', choices=tuple(METHOD_NAMES)),
    Spec('solver.damping', _SOLVER.damping,
         'damping of the method [-]: the lambda of damped_least_squares, the initial '
         'lambda of levenberg_marquardt, the least regularisation of newton, the initial '
         'step of jacobian_transpose, the singular-value cut-off of gauss_newton',
         low=0.0, high=1e6),
    Spec('solver.max_iterations', _SOLVER.max_iterations, 'iterations per attempt',
         low=1, high=100000),
    Spec('solver.position_tolerance', _SOLVER.position_tolerance,
         'position error at success [m]',
         low=0.0, high=1.0, low_open=True),
    Spec('solver.orientation_tolerance', _SOLVER.orientation_tolerance,
         'orientation error at success [rad]',
         low=0.0, high=math.pi, low_open=True),
    Spec('solver.timeout', _SOLVER.timeout,
         'wall-clock budget of one solve, restarts included [s]',
         low=0.0, high=60.0, low_open=True),
    Spec('solver.max_restarts', _SOLVER.max_restarts,
         'random restarts after the seeded attempt',
         low=0, high=100000),
    Spec('solver.random_seed', _SOLVER.random_seed,
         'seed of the restarts; the same inputs give the same answer',
         low=0, high=2 ** 31 - 1),
    Spec('solver.orientation_weight', _SOLVER.orientation_weight,
         'weight of the orientation error [m/rad]; 0 solves position only',
         low=0.0, high=1e3),
    Spec('solver.solution_choice', _SOLVER.solution_choice,
         'first: the first solution found; closest: the solution closest to the seed '
         'among those found within the timeout', choices=('first', 'closest')),
    Spec('following.max_joint_step', 0.0,
         'largest change of a joint per published update when following [rad or m]; '
         '0 = no limit', low=0.0, high=100.0),
    Spec('following.publish_best_effort', False,
         'on an unreachable target, publish the best-effort joints (true) or nothing'),
    Spec('following.joint_states_output_topic', 'joint_states',
         'sensor_msgs/JointState topic the solutions are published on (remappable too)',
         read_only=True),
    Spec('following.joint_states_input_topic', '',
         'sensor_msgs/JointState topic of the real robot to warm-start from; empty = warm '
         'start from the last solution', read_only=True),
)

BY_NAME = {spec.name: spec for spec in SPECS}

# Parameters whose change rebuilds the robot model.
MODEL_PARAMETERS = ('robot_description', 'robot_description_file', 'base_frame', 'tip_frame')


def declare_all(node):
    """Declare every parameter on `node` with its descriptor; return {name: value}."""
    for spec in SPECS:
        node.declare_parameter(spec.name, spec.default, spec.descriptor())
    return {spec.name: node.get_parameter(spec.name).value for spec in SPECS}


def check(name, value):
    """Return why (name, value) is invalid, or None; unknown names are invalid."""
    spec = BY_NAME.get(name)
    if spec is None:
        return f"unknown parameter '{name}'; parameters are: {', '.join(BY_NAME)}"
    return spec.check(value)
