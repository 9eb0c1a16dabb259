"""
Robots of the installed example-robot-data package, for tests and benchmarks.

The URDFs are found through the installed distribution, never by an absolute path.
example-robot-data is a test and benchmark dependency: the node itself never needs it.
"""

import importlib.metadata
import os

from ik_service.core.errors import UnknownRobotError, URDFError

# name -> (URDF path inside example-robot-data's robots/ folder, base frame, tip frames)
EXAMPLE_ROBOTS = {
    'ur5': ('ur_description/urdf/ur5_robot.urdf', 'base_link', ('ee_link',)),
    'panda': ('panda_description/urdf/panda.urdf', 'panda_link0', ('panda_hand_tcp',)),
    'xarm7': ('xarm_description/urdf/xarm7.urdf', 'link_base', ('link_eef',)),
    'kinova': ('kinova_description/robots/kinova.urdf', 'j2s6s200_link_base',
               ('j2s6s200_end_effector',)),
    'z1': ('z1_description/urdf/z1.urdf', 'link00', ('gripperStator',)),
    'ur10': ('ur_description/urdf/ur10_robot.urdf', 'base_link', ('ee_link',)),
    'allegro': ('allegro_hand_description/urdf/allegro_right_hand.urdf', 'palm_link',
                ('link_3.0_tip', 'link_7.0_tip', 'link_11.0_tip', 'link_15.0_tip')),
    'talos_arms': ('talos_data/robots/talos_reduced.urdf', 'base_link',
                   ('gripper_left_base_link', 'gripper_right_base_link')),
}


def example_robot_data_dir():
    """Return the robots/ folder of the installed example-robot-data distribution."""
    try:
        distribution = importlib.metadata.distribution('example-robot-data')
    except importlib.metadata.PackageNotFoundError:
        raise URDFError('example-robot-data is not installed '
                        '(it is a test dependency: pip install example-robot-data)') from None
    path = distribution.locate_file('cmeel.prefix/share/example-robot-data/robots')
    if not os.path.isdir(path):
        raise URDFError(f'example-robot-data has no robots folder at {path}')
    return str(path)


def example_robot(name):
    """Return (urdf_path, base_frame, tip_frames) of one of `EXAMPLE_ROBOTS`."""
    if name not in EXAMPLE_ROBOTS:
        raise UnknownRobotError(name, EXAMPLE_ROBOTS)
    relative, base_frame, tip_frames = EXAMPLE_ROBOTS[name]
    return os.path.join(example_robot_data_dir(), relative), base_frame, tip_frames


def load_example_robot(name, **kwargs):
    """Return the `RobotModel` of example robot `name` with its standard base and tips."""
    from ik_service.core.model import RobotModel

    path, base_frame, tip_frames = example_robot(name)
    return RobotModel.from_urdf_file(path, base_frame, tip_frames, **kwargs)
