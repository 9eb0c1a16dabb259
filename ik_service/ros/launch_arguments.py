"""
What launch/ik_service.launch.py starts, from its arguments: the precedence in one function.

launch is not on PyPI, so the launch file stays thin: it declares `ARGUMENTS`, and an
OpaqueFunction hands their values to `plan_launch`, which this package's tests call too.

Precedence, lowest first:
1. the node's own defaults (parameters.py: full 6-D, restarts until the timeout);
2. the params file: `params_file:=`, else the bundled arm's config/ik_service.yaml when no
   `urdf:=` is given either (a robot given by `urdf:=` alone gets the node's defaults, not
   the 2-link arm's position-only set-up);
3. the launch arguments `urdf:=` (robot_description_file, and robot_description cleared so
   that the file is the one read), `base_frame:=`, `tip_frame:=` and `use_sim_time:=true`
   (for every node started: the clock of a simulator on /clock), each only when given.
`managed:=true` starts the lifecycle variant (`ik_service.ros.managed`) instead.
"""

import collections
import os

from ik_service.ros.resources import resolve_path

Argument = collections.namedtuple('Argument', 'name default description')

ARGUMENTS = (
    Argument('urdf', '',
             'URDF file of the robot (path, file:// or package:// URI); "" = the robot of '
             'the params file, else the bundled 2-link arm'),
    Argument('params_file', '',
             'YAML parameter file of the node; "" = config/ik_service.yaml (the bundled '
             "arm) when urdf is empty too, else none (the node's 6-D defaults)"),
    Argument('base_frame', '', 'link the targets are expressed in; "" = the params file\'s, '
             'else the URDF root link'),
    Argument('tip_frame', '', 'link placed on the target; "" = the params file\'s, else '
             'the end of the longest chain that is not a gripper finger'),
    Argument('namespace', '', 'namespace of the node (and of robot_state_publisher)'),
    Argument('rviz', 'false',
             'true: also start robot_state_publisher and RViz with config/ik_service.rviz'),
    Argument('use_sim_time', 'false',
             "true: every node started takes the simulator's clock on /clock"),
    Argument('managed', 'false',
             'true: start the lifecycle node (ik_lifecycle_node), unconfigured: drive it '
             'with ros2 lifecycle set; false: the plain node, serving from the start'),
)

LaunchPlan = collections.namedtuple(
    'LaunchPlan',
    'parameters namespace robot_file emulate_tty environment rviz rviz_config use_sim_time '
    'executable')
LaunchPlan.__doc__ = """\
What to start.

parameters: the node's `parameters` list: the params file's path (if any), then a dict of
    the launch arguments' overrides; namespace: str;
robot_file: the URDF path the node will read, or '' if it waits for robot_description;
emulate_tty, environment: launch_ros Node options (colours only on a terminal);
rviz: bool, start robot_state_publisher (robot_file) and RViz (rviz_config) too;
use_sim_time: bool, the use_sim_time parameter of every node started;
executable: the node's entry point, ik_node or (managed) ik_lifecycle_node.
"""


class LaunchArgumentError(ValueError):
    """A launch argument the plan cannot use: the message says which and why."""


def _file_parameters(path):
    """Return the ros__parameters of the ik_service node in a params file (flat names)."""
    import yaml

    with open(path, encoding='utf-8') as stream:
        document = yaml.safe_load(stream) or {}
    found = {}
    for key, entry in document.items():
        if str(key).rstrip('/').split('/')[-1] not in ('ik_service', '*', '**'):
            continue
        if isinstance(entry, dict) and isinstance(entry.get('ros__parameters'), dict):
            found.update(entry['ros__parameters'])
    return found


def _flag(name, text):
    """Return a launch argument's boolean value ('true' or 'false', any case)."""
    if text.strip().lower() in ('true', '1', 'yes'):
        return True
    if text.strip().lower() in ('false', '0', 'no', ''):
        return False
    raise LaunchArgumentError(f"launch argument {name}:='{text}' must be true or false")


def plan_launch(arguments, share, terminal):
    """
    Return the LaunchPlan of the launch arguments, with the precedence of the module doc.

    arguments: {name: text} for names of ARGUMENTS (missing or '' = not given); share: the
    ik_service share directory (config/ inside); terminal: whether the launch output is a
    terminal. Raises LaunchArgumentError for an unknown argument or a missing params file.
    """
    known = {argument.name: argument.default for argument in ARGUMENTS}
    unknown = sorted(set(arguments) - set(known))
    if unknown:
        raise LaunchArgumentError(f'unknown launch arguments {unknown}; they are: '
                                  f"{', '.join(known)}")
    given = {name: (arguments.get(name) or default).strip()
             for name, default in known.items()}
    params_file = given['params_file']
    if not params_file and not given['urdf']:
        params_file = os.path.join(share, 'config', 'ik_service.yaml')
    parameters = []
    from_file = {}
    if params_file:
        params_file = resolve_path(params_file)
        if not os.path.isfile(params_file):
            raise LaunchArgumentError(f"params_file '{params_file}' is not a file")
        parameters.append(params_file)
        from_file = _file_parameters(params_file)
    overrides = {}
    if given['urdf']:
        overrides.update(robot_description_file=given['urdf'], robot_description='')
    for name in ('base_frame', 'tip_frame'):
        if given[name]:
            overrides[name] = given[name]
    use_sim_time = _flag('use_sim_time', given['use_sim_time'])
    if use_sim_time:
        overrides['use_sim_time'] = True
    if overrides:
        parameters.append(overrides)
    robot = overrides.get('robot_description_file')
    if robot is None and not from_file.get('robot_description'):
        robot = from_file.get('robot_description_file', '')
    rviz = _flag('rviz', given['rviz'])
    if rviz and not robot:
        raise LaunchArgumentError('rviz:=true starts robot_state_publisher, which needs a '
                                  'URDF file: give urdf:= or a params file that names one')
    return LaunchPlan(
        parameters=parameters, namespace=given['namespace'],
        robot_file=resolve_path(robot) if robot else '',
        emulate_tty=bool(terminal),
        environment={'PYTHONUNBUFFERED': '1'} if terminal else {
            'PYTHONUNBUFFERED': '1', 'RCUTILS_COLORIZED_OUTPUT': '0'},
        rviz=rviz,
        rviz_config=os.path.join(share, 'config', 'ik_service.rviz'),
        use_sim_time=use_sim_time,
        executable='ik_lifecycle_node' if _flag('managed', given['managed']) else 'ik_node')
