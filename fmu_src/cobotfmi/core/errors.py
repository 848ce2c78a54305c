"""Exception types of cobotfmi.

All of them subclass a built-in exception so that callers may catch either the
precise type or the built-in one, and all messages say what was wrong and what was
expected.
"""


class CobotValueError(ValueError):
    """An argument has the wrong shape, is not finite, or is outside its domain."""


class InvalidTangentError(CobotValueError):
    """A tangent vector is not finite or not of unit length."""


class SingularConfigurationError(CobotValueError):
    """A configuration at which the cobot's kinematic maps are not defined
    (for example the jib cobot at r = 0, where theta = atan2(y, x) is undefined)."""


class PathDefinitionError(CobotValueError):
    """A path is ill defined (too few or repeated waypoints, zero radius, ...)."""


class ControllerDesignError(CobotValueError):
    """Controller parameters that cannot give a stable loop (poles not in the
    open left half-plane, complex poles without their conjugate, ...)."""


class ArchitectureError(CobotValueError):
    """A cobot architecture declaration is inconsistent (wrong dimensions,
    coincident wheels, unknown parameter, ...)."""
