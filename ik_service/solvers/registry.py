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


METHOD_NAMES = ('jacobian_transpose', 'gauss_newton', 'damped_least_squares',
                'levenberg_marquardt', 'newton')
DEFAULT_METHOD = 'levenberg_marquardt'
_REGISTRY = {}


def method_class(name):
    """Return the Step subclass of method `name`; UnknownMethodError lists the valid names."""
    if not _REGISTRY:
        _REGISTRY.update(_methods())
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownMethodError(name, METHOD_NAMES) from None
