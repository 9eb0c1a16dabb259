"""Resolve package:// and file:// URIs of URDF files, as robot_description users write them."""

import os
import sys

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError


def _share_directory(package):
    """
    Return the share directory of `package`.

    Installed packages (colcon, ros2 run) are found through the ament index. A develop-mode
    install of this package (pip install -e) has no share directory: its source tree holds
    config/ and launch/ beside the Python package, and that is used instead. Packages that
    come as pip wheels of cmeel (example-robot-data, the robots of config/panda.yaml) are
    found in the `cmeel.prefix/share` of the Python path.
    """
    try:
        return get_package_share_directory(package)
    except (PackageNotFoundError, LookupError, OSError, ValueError):
        source_tree = os.path.dirname(os.path.dirname(os.path.dirname(
            os.path.abspath(__file__))))
        if package == 'ik_service' and os.path.isfile(os.path.join(source_tree,
                                                                   'package.xml')):
            return source_tree
        for entry in sys.path:
            share = os.path.join(entry, 'cmeel.prefix', 'share', package)
            if entry and os.path.isfile(os.path.join(share, 'package.xml')):
                return share
        raise


def resolve_path(uri):
    """Return the file path of `uri`: package://pkg/rel, file:///abs, or a plain path."""
    if uri.startswith('file://'):
        return uri[len('file://'):]
    if uri.startswith('package://'):
        package, _, relative = uri[len('package://'):].partition('/')
        try:
            return os.path.join(_share_directory(package), relative)
        except (PackageNotFoundError, LookupError, OSError, ValueError):
            return uri
    return os.path.expanduser(uri)


def package_dirs(parameter):
    """
    Return the folders holding packages, for package:// meshes: collision.package_dirs first.

    parameter: the collision.package_dirs value (folders separated by ':'). The folders
    of pip-installed cmeel packages (`cmeel.prefix/share` on the Python path, where
    example-robot-data keeps its meshes) follow; the core adds the ament index and the
    folders above the URDF file.
    """
    folders = [os.path.expanduser(folder) for folder in parameter.split(':') if folder]
    for entry in sys.path:
        share = os.path.join(entry, 'cmeel.prefix', 'share')
        if entry and os.path.isdir(share) and share not in folders:
            folders.append(share)
    return folders
