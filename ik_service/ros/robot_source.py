"""
Where the node's robot comes from, and the one path that loads it.

The URDF: the robot_description parameter, else robot_description_file, else the last
URDF of the robot_description topic. The SRDF likewise, from robot_description_semantic,
its file or its topic. `RobotSource` keeps what the topics delivered and chooses by the
parameter values; `load_session` builds the RobotSession. Neither needs a running ROS graph
(no rclpy), so both are tested as plain functions.
"""

import os

from ik_service.core.errors import IKError, URDFError
from ik_service.core.urdf import read_urdf_file
from ik_service.ros.resources import package_dirs, resolve_path
from ik_service.session import RobotSession

URDF, SRDF = 'robot_description', 'robot_description_semantic'
TOPIC_SOURCE = 'the robot_description topic'


def named_by_parameters(values, name):
    """Return whether parameter `name` or `name`_file is set (its topic is then ignored)."""
    return bool(values[name] or values[name + '_file'])


def load_session(urdf_xml, values, source, srdf_xml=None):
    """
    Return the RobotSession of `urdf_xml` with the base and tip of `values`; the one load path.

    source: where the URDF came from (a file's path is where relative meshes are looked
    for); srdf_xml: the SRDF text or None; collision.package_dirs comes from `values`.

    Every failure is an IKError with its reason: the core's own, and anything unexpected
    from below it (Pinocchio, numpy) wrapped as a URDFError, so that no URDF can stop the node.
    """
    try:
        urdf_path = source if os.path.isfile(source) else None
        return RobotSession(urdf_xml, values['base_frame'], values['tip_frame'], source,
                            srdf_xml=srdf_xml,
                            package_dirs=package_dirs(values['collision.package_dirs']),
                            urdf_path=urdf_path)
    except IKError:
        raise
    except Exception as exc:  # noqa: B902 - a URDF must never take the node down
        raise URDFError(f'the robot from {source} cannot be loaded: {exc!r}') from None


class RobotSource:
    """The URDF and SRDF the topics delivered, and the choice among the three sources."""

    def __init__(self):
        """Start with nothing from the topics."""
        self.topic_urdf = None
        self.topic_srdf = None

    def choose(self, values):
        """
        Return (urdf, source, srdf or None) the parameter values name, or None for no robot.

        The URDF of the parameter, else its file, else the topic's last one. Files are read
        here (IKError if unreadable or larger than robot_description_file_max_bytes).
        """
        urdf, source = values[URDF], 'the robot_description parameter'
        if not urdf and values[URDF + '_file']:
            source = resolve_path(values[URDF + '_file'])
            urdf = read_urdf_file(source, values['robot_description_file_max_bytes'])
        elif not urdf and self.topic_urdf is not None:
            urdf, source = self.topic_urdf, TOPIC_SOURCE
        if not urdf:
            return None
        return urdf, source, self.srdf(values)

    def srdf(self, values):
        """Return the SRDF the parameter values name (parameter, file, topic), or None."""
        if values[SRDF]:
            return values[SRDF]
        if values[SRDF + '_file']:
            return read_urdf_file(resolve_path(values[SRDF + '_file']),
                                  values['robot_description_file_max_bytes'])
        return self.topic_srdf

    def load(self, values):
        """Return the RobotSession the parameter values name (see `choose`), or None."""
        chosen = self.choose(values)
        if chosen is None:
            return None
        urdf, source, srdf = chosen
        return load_session(urdf, values, source, srdf)

    def from_topic(self, values, urdf):
        """
        Return the RobotSession of a URDF text from the topic, and keep the text.

        Raises the load's IKError for a text that is not a robot (an empty one too); the
        text is then not kept, so the last good one stays the topic's.
        """
        session = load_session(urdf, values, TOPIC_SOURCE, self.srdf(values))
        self.topic_urdf = urdf
        return session
