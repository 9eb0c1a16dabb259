"""
RViz markers of the node's solves: each target pose, the tip pose reached and the error.

`~/markers` (visualization_msgs/MarkerArray, reliable, transient local, depth 1) shows the
newest solve or followed target, redrawn at most `markers.max_rate` times a second: the
solving threads only hand their newest outcome over (`offer`, a tuple under a lock), and a
timer of the node at that rate draws it (`flush`: one FK, one array), so a 1 kHz stream
costs the solving threads nothing more and the last solve of a burst is always drawn
(0 = no markers). An array replaces the previous one (it starts with DELETEALL) and
holds, per tip t (id t), in the base frame:
- ns 'target': the target's axes (x red, y green, z blue), 0.1 m long;
- ns 'reached': the reached tip's axes, thinner and paler;
- ns 'error': a line from the reached tip to the target, green after a success, red after
  a failure (the best effort's error);
- ns 'label': the residuals as text above the target.
The target is rebuilt from the reached pose and the solve's error twist (reached minus
target), so it is exact for targets given in any frame.
"""

import threading

from geometry_msgs.msg import Point
from ik_service.ros.conversions import matrix_to_pose
import numpy as np
import pinocchio as pin
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

AXIS_LENGTH = 0.1  # [m]
AXIS_COLOURS = ((1.0, 0.0, 0.0), (0.0, 0.8, 0.0), (0.0, 0.3, 1.0))
SUCCESS_COLOUR, FAILURE_COLOUR = (0.1, 0.85, 0.1), (0.95, 0.1, 0.1)


def target_poses(reached, tip_errors):
    """
    Return the (k, 4, 4) targets in the base frame of the reached tip poses and their errors.

    reached: (k, 4, 4) tip_in_base; tip_errors: (k, 6) reached minus target [m, rad]
    (position difference, then log3(R_reached R_target^T)).
    """
    targets = np.array(reached, dtype=float)
    for target, error in zip(targets, tip_errors):
        target[:3, 3] -= error[:3]
        target[:3, :3] = pin.exp3(-np.asarray(error[3:])) @ target[:3, :3]
    return targets


def _colour(rgb, alpha=1.0):
    """Return a std_msgs/ColorRGBA."""
    return ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(alpha))


def _point(vector):
    """Return a geometry_msgs/Point of a (3,) vector [m]."""
    return Point(x=float(vector[0]), y=float(vector[1]), z=float(vector[2]))


def _marker(header, namespace, identifier, kind, width):
    """Return an ADD marker with its header, ns, id, type and line width [m]."""
    marker = Marker(header=header, ns=namespace, id=identifier, type=kind,
                    action=Marker.ADD)
    marker.pose.orientation.w = 1.0
    marker.scale.x = width
    return marker


def _axes(header, namespace, identifier, pose, width, alpha):
    """Return a LINE_LIST marker of the axes of a (4, 4) pose."""
    marker = _marker(header, namespace, identifier, Marker.LINE_LIST, width)
    origin = pose[:3, 3]
    for axis, rgb in enumerate(AXIS_COLOURS):
        marker.points += [_point(origin), _point(origin + AXIS_LENGTH * pose[:3, axis])]
        marker.colors += [_colour(rgb, alpha)] * 2
    return marker


def marker_array(header, reached, targets, success, labels):
    """
    Return the MarkerArray of one solve.

    header: std_msgs/Header (the base frame, the stamp); reached, targets: (k, 4, 4) in the
    base frame; success: bool; labels: k strings (the residuals of each tip).
    """
    array = MarkerArray()
    array.markers.append(Marker(header=header, action=Marker.DELETEALL))
    colour = _colour(SUCCESS_COLOUR if success else FAILURE_COLOUR)
    for tip, (reached_pose, target) in enumerate(zip(reached, targets)):
        array.markers.append(_axes(header, 'target', tip, target, 0.01, 1.0))
        array.markers.append(_axes(header, 'reached', tip, reached_pose, 0.004, 0.6))
        error = _marker(header, 'error', tip, Marker.LINE_LIST, 0.003)
        error.points = [_point(reached_pose[:3, 3]), _point(target[:3, 3])]
        error.color = colour
        array.markers.append(error)
        label = _marker(header, 'label', tip, Marker.TEXT_VIEW_FACING, 0.0)
        label.pose = matrix_to_pose(target)
        label.pose.position.z += 1.5 * AXIS_LENGTH
        label.scale.z = 0.03
        label.color = colour
        label.text = labels[tip]
        array.markers.append(label)
    return array


class MarkerPublisher:
    """`~/markers`: `offer` from any solving thread, `flush` from the node's marker timer."""

    def __init__(self, publisher, clock):
        """Keep the rclpy publisher and the node's clock (for stamps)."""
        self._publisher = publisher
        self._clock = clock
        self._lock = threading.Lock()
        self._pending = None

    def offer(self, session, tips, theta, tip_errors, success):
        """
        Hand over the newest outcome to draw, replacing one not drawn yet.

        session: RobotSession; tips: the tuple of tip frames solved; theta (m,) the joints
        returned; tip_errors: flat (6k,) or (k, 6) reached minus target [m, rad], one row
        per tip; success: bool.
        """
        with self._lock:
            self._pending = (session, tips, theta, tip_errors, success)

    def flush(self):
        """
        Publish the markers of the outcome offered last, if any.

        Published even when nobody listens (at most max_rate arrays a second, only after a
        new outcome): the publisher is transient local, so an RViz opened later gets it.
        """
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return
        session, tips, theta, tip_errors, success = pending
        tip_errors = np.asarray(tip_errors, dtype=float).reshape(-1, 6)
        model = session.model_for(tuple(tips))
        reached = session.solver_for(model).backend.tip_poses(np.asarray(theta, dtype=float))
        labels = [f'{np.linalg.norm(e[:3]):.2g} m, {np.linalg.norm(e[3:]):.2g} rad'
                  for e in tip_errors]
        header = Marker().header
        header.frame_id = session.base_frame
        header.stamp = self._clock.now().to_msg()
        targets = target_poses(reached, tip_errors)
        self._publisher.publish(marker_array(header, reached, targets, success, labels))


_SHAPE_MARKERS = {'box': Marker.CUBE, 'sphere': Marker.SPHERE, 'cylinder': Marker.CYLINDER,
                  'cone': Marker.TRIANGLE_LIST, 'mesh': Marker.TRIANGLE_LIST}
OBSTACLE_COLOUR = (0.6, 0.45, 0.2)
CONE_SIDES = 24  # the facets of a cone's marker


def _triangles(shape):
    """Return (T * 3, 3) the corners of a cone's or mesh's triangles, in the shape's frame."""
    if shape.kind == 'mesh':
        return shape.vertices[shape.triangles.reshape(-1)]
    height, radius = shape.dimensions  # apex at +height / 2, base at -height / 2 (coal's)
    angles = np.linspace(0.0, 2.0 * np.pi, CONE_SIDES + 1)
    rim = np.stack([radius * np.cos(angles), radius * np.sin(angles),
                    np.full(CONE_SIDES + 1, -height / 2)], axis=1)
    apex, centre = np.array([0.0, 0.0, height / 2]), np.array([0.0, 0.0, -height / 2])
    return np.array([corner for i in range(CONE_SIDES)
                     for corner in (apex, rim[i], rim[i + 1], centre, rim[i + 1], rim[i])])


def obstacle_markers(scene, stamp):
    """
    Return the MarkerArray of a Scene's obstacles (`~/obstacle_markers`), DELETEALL first.

    One marker per shape, ns 'obstacle:<id>', id its index in the obstacle, in the
    obstacle's frame (a link of the robot), translucent brown; stamp: the header's.
    """
    array = MarkerArray()
    array.markers.append(Marker(action=Marker.DELETEALL))
    for obstacle in scene.obstacles:
        for index, shape in enumerate(obstacle.shapes):
            marker = Marker(ns=f'obstacle:{obstacle.name}', id=index,
                            type=_SHAPE_MARKERS[shape.kind], action=Marker.ADD)
            marker.header.frame_id = obstacle.frame
            marker.header.stamp = stamp
            marker.pose = matrix_to_pose(obstacle.obstacle_in_frame @ shape.shape_in_obstacle)
            if shape.kind in ('cone', 'mesh'):
                marker.points = [_point(corner) for corner in _triangles(shape)]
                size = (1.0, 1.0, 1.0)
            elif shape.kind == 'box':
                size = shape.dimensions
            elif shape.kind == 'sphere':
                size = (2 * shape.dimensions[0],) * 3
            else:
                height, radius = shape.dimensions
                size = (2 * radius, 2 * radius, height)
            marker.scale.x, marker.scale.y, marker.scale.z = (float(v) for v in size)
            marker.color = _colour(OBSTACLE_COLOUR, 0.5)
            array.markers.append(marker)
    return array
