"""
The load-time cross-check: a loaded robot's kinematics against the reference.

`cross_check` evaluates a production backend (the `PinocchioBackend`, on urdfdom's reading
of the URDF) and the reference `NumpyBackend` (on this project's reader) on a few random
configurations of the model: the tip poses and Jacobians on each, the pose of every link
on the first. A URDF
feature that the two readers take differently shows as a disagreement, and the robot is
refused (`KinematicsMismatchError`) naming the joint the disagreement starts at.

Poses are compared entry by entry as (4, 4) `link_in_base` matrices (translation [m],
rotation [-]), Jacobians as (6, m) matrices in base axes.
"""

import time
import typing

from ik_service.core.errors import KinematicsMismatchError
from ik_service.reference.numpy_backend import NumpyBackend
import numpy as np

#: The largest difference accepted between the backends, on any pose or Jacobian entry.
TOLERANCE = 1e-9
#: Random configurations evaluated per check.
SAMPLES = 3


class Agreement(typing.NamedTuple):
    """
    How closely two backends agree on a model.

    fk_error: the largest difference of a link (or tip) pose entry [m or -];
    jacobian_error: the largest difference of a tip Jacobian entry [m/rad, -];
    worst_joint: the joint the largest difference points to ('' if none);
    links: the number of links compared; samples: configurations; seconds: the time taken.
    """

    fk_error: float
    jacobian_error: float
    worst_joint: str
    links: int
    samples: int
    seconds: float

    def describe(self):
        """Return the agreement as one line for a log."""
        return (f'FK {self.fk_error:.1e}, Jacobian {self.jacobian_error:.1e} '
                f'(worst joint {self.worst_joint or "-"}; {self.samples} configurations, '
                f'{self.links} links, {self.seconds * 1e3:.1f} ms)')


def cross_check(model, backend, tree, every_link=True, samples=SAMPLES, seed=0,
                tolerance=TOLERANCE):
    """
    Return the Agreement of `backend` with the reference on `model`, or raise.

    tree: the URDFModel of ``model.urdf_xml`` (the reference reuses it); every_link: compare
    the pose of every link of the URDF too (on the first configuration), not only the tips.
    Raises KinematicsMismatchError when a difference exceeds `tolerance`, naming the worst
    joint: the parent joint of the disagreeing link nearest the root, else the Jacobian
    column that differs most.
    """
    started = time.perf_counter()
    reference = NumpyBackend(model, tree)
    links = tree.links if every_link else ()
    rng = np.random.default_rng(seed)
    link_errors = np.zeros(len(links))
    tip_error, column_errors = 0.0, np.zeros(model.m)
    for sample in range(samples):
        theta = model.random_configuration(rng)
        poses, jacobians = backend.tip_kinematics(theta)
        reference_poses, reference_jacobians = reference.tip_kinematics(theta)
        tip_error = max(tip_error, float(np.max(np.abs(poses - reference_poses))))
        column_errors = np.maximum(
            column_errors, np.max(np.abs(jacobians - reference_jacobians), axis=(0, 1)))
        if links and sample == 0:  # every link once: a misread joint shows at any theta
            reference_links = reference.link_poses(theta, links)
            for i, link in enumerate(links):
                difference = np.abs(backend.frame_pose(theta, link) - reference_links[i])
                link_errors[i] = max(link_errors[i], float(np.max(difference)))
    fk_error = max(tip_error, float(link_errors.max(initial=0.0)))
    jacobian_error = float(column_errors.max(initial=0.0))
    joint = _worst_joint(model, tree, links, link_errors, column_errors, tolerance)
    agreement = Agreement(fk_error, jacobian_error, joint, len(links), samples,
                          time.perf_counter() - started)
    if fk_error > tolerance or jacobian_error > tolerance or not (
            np.isfinite(fk_error) and np.isfinite(jacobian_error)):
        raise KinematicsMismatchError(
            'Pinocchio and the reference kinematics disagree on this URDF beyond '
            f"{tolerance:g}, worst at joint '{joint}': {agreement.describe()}; the robot is "
            'refused', joint, fk_error, jacobian_error)
    return agreement


def _worst_joint(model, tree, links, link_errors, column_errors, tolerance):
    """Return the joint a disagreement starts at (see `cross_check`), or the worst column's."""
    wrong = [link for link, error in zip(links, link_errors)
             if not error <= tolerance and tree.parent_joint.get(link) is not None]
    if wrong:
        first = min(wrong, key=lambda link: len(tree.ancestors(link)))
        return tree.parent_joint[first].name
    if links and link_errors.max(initial=0.0) > column_errors.max(initial=0.0):
        worst = links[int(np.argmax(link_errors))]
        joint = tree.parent_joint.get(worst)
        return '' if joint is None else joint.name
    if model.m == 0:
        return ''
    return model.joint_names[int(np.argmax(column_errors))]
