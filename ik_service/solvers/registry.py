"""The registry of methods, by their stable names (the ROS parameter takes the same names)."""

from ik_service.core.errors import UnknownMethodError


def _methods():
    """Return {name: class} of every method, imported on first use."""
    from ik_service.solvers.damped_least_squares import DampedLeastSquares
    from ik_service.solvers.gauss_newton import GaussNewton
    from ik_service.solvers.jacobian_transpose import JacobianTranspose
    from ik_service.solvers.levenberg_marquardt import LevenbergMarquardt
    from ik_service.solvers.newton import Newton

    return {cls.name: cls for cls in (JacobianTranspose, GaussNewton, DampedLeastSquares,
                                      LevenbergMarquardt, Newton)}


# The iterative methods, each a Step of the search.
STEP_METHODS = ('jacobian_transpose', 'gauss_newton', 'damped_least_squares',
                'levenberg_marquardt', 'newton')
# The closed-form method (ik_service.solvers.closed_form), for chains that admit one.
ANALYTIC = 'analytic'
METHOD_NAMES = STEP_METHODS + (ANALYTIC,)
DEFAULT_METHOD = 'levenberg_marquardt'
_REGISTRY = {}


def method_class(name):
    """Return the Step subclass of iterative method `name`; UnknownMethodError lists them."""
    if not _REGISTRY:
        _REGISTRY.update(_methods())
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownMethodError(name, STEP_METHODS) from None
