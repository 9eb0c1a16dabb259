"""
MoveIt's interfaces, served by the node itself under move_group's names: optional at run time.

Code written for move_group's services and topics works unchanged against the node
(pymoveit2's MoveIt2, `ros2 service call /compute_ik ...`):
- /compute_ik and /compute_fk (`kinematics`);
- /compute_cartesian_path (`cartesian_path`);
- /collision_object, /attached_collision_object, /apply_planning_scene and
  /get_planning_scene (`planning_scene`), on the node's one obstacle scene.
Each maps its message onto `ik_service.pipeline` and back, like the node's own interfaces.

moveit_msgs comes from the user's ROS installation (ros-jazzy-moveit-msgs); only the modules
of this package import it, and only once `serve` found it importable. Without it the node
logs one line and serves everything else, unless moveit.require is set (`check`: a clear
start-up error). moveit.enabled false turns the interfaces off, moveit.namespace moves
them ('' = move_group's absolute names).
"""

from ik_service.ros.boundary import StartupError

#: How a user gets moveit_msgs, for the messages of its absence.
INSTALL = ('install ros-jazzy-moveit-msgs from your ROS distribution (or source the '
           'workspace that has it)')


def import_problem():
    """Return why moveit_msgs cannot be used (a text), or None if it can."""
    try:
        from moveit_msgs.srv import GetPositionIK
        GetPositionIK.Request()
    except Exception as exc:  # noqa: B902 - any failure to import means "not available"
        return f'{type(exc).__name__}: {exc}'
    return None


def check(values):
    """
    Return whether the MoveIt interfaces are to be served, and why not (a text or None).

    values: the node's parameters. Raises StartupError if moveit.require is set and
    moveit_msgs cannot be imported.
    """
    if not values['moveit.enabled']:
        return False, 'moveit.enabled is false'
    problem = import_problem()
    if problem is None:
        return True, None
    if values['moveit.require']:
        raise StartupError(f'moveit.require is true but moveit_msgs cannot be imported '
                           f'({problem}): {INSTALL}')
    return False, f'moveit_msgs cannot be imported ({problem}); {INSTALL} to serve them'


def name_of(host, values, name, topic=False):
    """Return the resolved name of MoveIt's service (or topic) `name` (e.g. 'compute_ik')."""
    namespace = values['moveit.namespace'].rstrip('/')
    resolve = host.resolve_topic_name if topic else host.resolve_service_name
    return resolve(f'{namespace}/{name}' if namespace else f'/{name}')


def serve(host, values, companions, store, qos):
    """
    Create MoveIt's interfaces on the host IKServiceNode, or log the one line of why not.

    companions: (solver node, planner node, planner callback group, input callback group):
    /compute_ik and /compute_fk run on the solver's thread, /compute_cartesian_path on the
    planner's, the planning scene in the node's input group; store: the SceneStore; qos:
    the services' queue. Returns whether they are served.
    """
    served, why_not = check(values)
    logger = host.get_logger()
    if not served:
        logger.info(f"MoveIt's interfaces (/compute_ik, /compute_fk, "
                    f'/compute_cartesian_path, the planning scene) are off: {why_not}')
        return False
    from ik_service.ros.moveit.cartesian_path import CartesianPathService
    from ik_service.ros.moveit.kinematics import KinematicsServices
    from ik_service.ros.moveit.planning_scene import PlanningSceneInterfaces

    solver, planner, planning, inputs = companions

    def names(name, topic=False):
        return name_of(host, values, name, topic)

    KinematicsServices(host, solver, qos, names)
    CartesianPathService(host, planner, qos, planning, names)
    PlanningSceneInterfaces(host, store, inputs, names)
    logger.info(f"MoveIt's interfaces served: {names('compute_ik')}, {names('compute_fk')}, "
                f"{names('compute_cartesian_path')}, {names('apply_planning_scene')}, "
                f"{names('get_planning_scene')}, {names('collision_object', True)}, "
                f"{names('attached_collision_object', True)}")
    return True
