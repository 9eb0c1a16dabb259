"""
Every IK solution in closed form, for 6R chains whose geometry allows it (ROS-free).

The families (see `ik_service.analytic.families`): three parallel inner axes (UR3/5/10,
Unitree Z1), a spherical wrist (most industrial 6R arms, Kinova Jaco2 j2s6s), and both of
these seen from the tip (a spherical shoulder, as Franka Panda's with joint 7 locked);
a 7-DOF arm by locking one named joint at a given value. Any other chain raises
`NoClosedFormError`, whose message says what each family needs.

Usage::

    from ik_service.analytic import closed_form_for
    from ik_service.core import RobotModel

    model = RobotModel.from_urdf_file('ur5.urdf', 'base_link', 'ee_link')
    ik = closed_form_for(model)               # NoClosedFormError if no family fits
    ik.family                                 # 'three_parallel'
    ik.solve_all(target_in_base)              # every in-limit Solution, by branch
    ik.solve_all(target_in_base, seed=theta)  # ... sorted by distance to the seed
    ik.closest(target_in_base, seed=theta)    # the nearest in-limit Solution, or None
    panda = closed_form_for(panda_model, locked={'panda_joint7': 0.3})

target_in_base is the (4, 4) pose of the model's tip frame in its base frame [m]; theta
and Solution.theta are (m,) joint vectors [rad] in `model.joint_names` order. Every
Solution is checked by a fresh FK of the whole chain (within 1e-10 m and 1e-10 rad),
after up to two Newton steps when the closed form left it above the floating-point floor.
"""

from ik_service.analytic.closed_form import (
    Branch,
    BRANCHES,
    closed_form_for,
    ClosedForm,
    Solution,
    Solutions,
)
from ik_service.core.errors import NoClosedFormError

__all__ = ['Branch', 'BRANCHES', 'ClosedForm', 'closed_form_for', 'NoClosedFormError', 'Solution',
           'Solutions']
