"""
A robot's collision geometry, from its URDF's `<collision>` elements, with the pairs to check.

Meshes are resolved before Pinocchio reads them, so a mesh that cannot be found is a
`CollisionGeometryError` naming the link and the path, never "no geometry":
- ``package://<package>/<path>``: ``<dir>/<package>/<path>`` for the first `dir` that has it,
  among the `package_dirs` given, the ament index (``share/`` of every AMENT_PREFIX_PATH
  entry) and the folders above the URDF file (example-robot-data's meshes resolve so);
- ``file://<path>`` and absolute paths as they are; relative paths beside the URDF file.
coal (hpp-fcl, inside the pin wheel) loads STL/DAE/OBJ meshes through assimp.

The pairs: every two geometries on different bodies, less those an SRDF disables
(``<disable_collisions link1 link2>``, read by Pinocchio), or without an SRDF less the
pairs of adjacent bodies (a joint's parent and child). `for_model` then keeps, for one
`RobotModel`, the pairs whose relative placement the solved joints can change.
"""

import copy
import os
import xml.etree.ElementTree as ElementTree

from ik_service.core.errors import CollisionGeometryError, SemanticDescriptionError
import pinocchio as pin

SRDF = 'srdf'
ADJACENT = 'adjacent'


def _package_roots(package_dirs, urdf_path):
    """Return the folders a package:// name is looked for in, in order (see the module)."""
    roots = [os.path.abspath(os.path.expanduser(d)) for d in package_dirs if d]
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            roots.append(os.path.join(prefix, 'share'))
    if urdf_path:
        folder = os.path.dirname(os.path.abspath(urdf_path))
        while True:
            roots.append(folder)
            parent = os.path.dirname(folder)
            if parent == folder:
                break
            folder = parent
    return roots


def resolve_mesh(filename, roots, urdf_path):
    """Return the absolute path of a URDF mesh `filename`, or None if no file is there."""
    if filename.startswith('package://'):
        relative = filename[len('package://'):].lstrip('/')  # Talos writes package:///
        candidates = [os.path.join(root, relative) for root in roots]
    elif filename.startswith('file://'):
        candidates = [filename[len('file://'):]]
    elif os.path.isabs(filename):
        candidates = [filename]
    else:
        base = os.path.dirname(os.path.abspath(urdf_path)) if urdf_path else os.getcwd()
        candidates = [os.path.join(base, filename)]
    for candidate in candidates:
        if os.path.isfile(candidate):
            return os.path.abspath(candidate)
    return None


def _resolved_urdf(tree, package_dirs, urdf_path):
    """
    Return (URDF text with every collision mesh's absolute path, count of collision elements).

    tree: the URDFModel of the project's reader (its document is copied, not changed).
    Raises CollisionGeometryError naming the first link whose mesh cannot be found.
    """
    document = copy.deepcopy(tree.document)
    roots = _package_roots(package_dirs, urdf_path)
    count = 0
    for link in document.findall('link'):
        for collision in link.findall('collision'):
            count += 1
            for mesh in collision.iter('mesh'):
                filename = mesh.get('filename', '')
                path = resolve_mesh(filename, roots, urdf_path)
                if path is None:
                    looked = ', '.join(roots[:6]) + (f', ... ({len(roots) - 6} more)'
                                                     if len(roots) > 6 else '')
                    raise CollisionGeometryError(
                        f"link '{link.get('name')}': collision mesh '{filename}' not found "
                        f'(looked in: {looked or "no folder"}); set '
                        'collision.package_dirs to the folder that holds its package')
                mesh.set('filename', path)
    return ElementTree.tostring(document, encoding='unicode'), count


def _srdf_links(srdf_xml):
    """Return the set of link names an SRDF's disable_collisions name; raise if not an SRDF."""
    try:
        document = ElementTree.fromstring(srdf_xml)
    except ElementTree.ParseError as exc:
        raise SemanticDescriptionError(f'the SRDF is not XML: {exc}') from None
    if document.tag != 'robot':
        raise SemanticDescriptionError(
            f"the SRDF's root element is <{document.tag}>, not <robot>")
    links = set()
    for element in document.findall('disable_collisions'):
        links.update((element.get('link1', ''), element.get('link2', '')))
    return links


class RobotGeometry:
    """
    The collision geometry of a whole robot (all its joints), and the pairs to check.

    Attributes: geometry_model (pinocchio.GeometryModel on the full model, its collision
    pairs set), links (names of the links that have geometry), pair_rule ('srdf' or
    'adjacent'), unknown_srdf_links (names the SRDF gives that the URDF lacks), summary
    (one line for the log).
    """

    def __init__(self, tree, full_model, urdf_path=None, package_dirs=(), srdf_xml=None):
        """
        Load the URDF's collision geometry on `full_model` (Pinocchio's whole-URDF model).

        tree: the URDF as the project's reader parsed it (`ik_service.core.urdf.parse_urdf`).

        urdf_path: the URDF's file (for relative meshes and the folders above it), or None;
        package_dirs: folders holding packages, for package:// meshes; srdf_xml: the SRDF
        text or None/'' (then adjacent bodies are not checked against each other).
        Raises CollisionGeometryError (a mesh not found or not loadable) or
        SemanticDescriptionError (an SRDF that is not one).
        """
        resolved, count = _resolved_urdf(tree, package_dirs, urdf_path)
        self._full = full_model
        if count == 0:
            self.geometry_model = pin.GeometryModel()
        else:
            try:
                self.geometry_model = pin.buildGeomFromUrdfString(full_model, resolved,
                                                                  pin.COLLISION)
            except (RuntimeError, ValueError) as exc:
                raise CollisionGeometryError(
                    f'the collision geometry cannot be loaded: {exc}') from None
        geometry = self.geometry_model
        self.links = tuple(sorted({full_model.frames[g.parentFrame].name
                                   for g in geometry.geometryObjects}))
        geometry.addAllCollisionPairs()
        self.unknown_srdf_links = ()
        if srdf_xml:
            names = {f.name for f in full_model.frames}
            self.unknown_srdf_links = tuple(sorted(_srdf_links(srdf_xml) - names))
            pin.removeCollisionPairsFromXML(full_model, geometry, srdf_xml, False)
            self.pair_rule = SRDF
        else:
            self._remove_adjacent_pairs()
            self.pair_rule = ADJACENT
        self.summary = (
            f'{geometry.ngeoms} collision geometries on {len(self.links)} links, '
            f'{len(geometry.collisionPairs)} pairs to check ('
            + ('the SRDF disables the others' if self.pair_rule == SRDF else
               'no SRDF: every pair but adjacent links; set robot_description_semantic to '
               'disable more')
            + ')')

    @property
    def has_geometry(self):
        """Return whether any link has collision geometry."""
        return self.geometry_model.ngeoms > 0

    def _remove_adjacent_pairs(self):
        """Remove the pairs of geometries on a joint's parent and child bodies."""
        geometry, parents = self.geometry_model, self._full.parents
        objects = geometry.geometryObjects
        # plain indices first: the vector's elements move as pairs are removed
        for first, second in [(p.first, p.second) for p in geometry.collisionPairs]:
            a, b = objects[first].parentJoint, objects[second].parentJoint
            if parents[a] == b or parents[b] == a:
                geometry.removeCollisionPair(pin.CollisionPair(first, second))

    def for_model(self, model):
        """
        Return the geometry (pinocchio.GeometryModel) of `model`, a RobotModel of this robot.

        The geometry follows the model's reduction (locked joints at their values), and
        keeps only the pairs the model's joints can move relative to each other: a pair on
        one rigid body of the reduced model never changes, so no solve can free it.
        """
        reduced = model.reduce_geometry(self.geometry_model)
        objects = reduced.geometryObjects
        for first, second in [(p.first, p.second) for p in reduced.collisionPairs]:
            if objects[first].parentJoint == objects[second].parentJoint:
                reduced.removeCollisionPair(pin.CollisionPair(first, second))
        return reduced
