"""Models of the human operator: the path speed s_dot(t) along the allowed direction.

The operator is the one degree of freedom the cobot leaves free (eq. 2,
R_dot = T s_dot); here it is an exogenous signal in length units per second.
"""

import bisect
import math

import numpy as np

from .errors import CobotValueError


def interpolate_table(times, values, t):
    """values(t) interpolated linearly between strictly increasing ``times`` (s), held
    constant beyond the ends (the speed and force tables; values may be vectors)."""
    if t <= times[0]:
        return values[0]
    if t >= times[-1]:
        return values[-1]
    k = bisect.bisect_right(times, t) - 1
    w = (t - times[k]) / (times[k + 1] - times[k])
    return values[k] + w * (values[k + 1] - values[k])


class ConstantSpeed:
    """s_dot(t) = speed."""

    def __init__(self, speed=1.0):
        if not math.isfinite(speed):
            raise CobotValueError(f"operator speed must be finite, got {speed}")
        self.speed = float(speed)

    def __call__(self, t):
        return self.speed

    def describe(self):
        return f"constant {self.speed:g}"


class PiecewiseLinearSpeed:
    """s_dot(t) interpolated linearly in a table, held constant beyond its ends.

    Parameters
    ----------
    times : sequence of float
        Strictly increasing times (s).
    speeds : sequence of float
        Path speeds (length unit/s) at those times.
    """

    def __init__(self, times, speeds):
        t = np.asarray(times, dtype=float)
        v = np.asarray(speeds, dtype=float)
        if t.ndim != 1 or t.shape != v.shape or t.size < 1:
            raise CobotValueError(
                f"speed table needs equally long 1-D times and speeds, got shapes {t.shape} "
                f"and {v.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise CobotValueError("speed table entries must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise CobotValueError(f"speed table times must be strictly increasing, got {t.tolist()}")
        self.times = t.tolist()
        self.speeds = v.tolist()

    def __call__(self, t):
        return interpolate_table(self.times, self.speeds, t)

    def describe(self):
        return "table " + ", ".join(f"({a:g} s, {b:g})" for a, b in zip(self.times, self.speeds))


class PaperRamp(PiecewiseLinearSpeed):
    """The speed profile of the paper's Fig. 8: 0.5 at t = 0, ramping linearly up to
    2.5 at t = 4 s and back down to 0.5 at t = 8 s, then constant."""

    def __init__(self, low=0.5, high=2.5, peak_time=4.0, end_time=8.0):
        super().__init__([0.0, peak_time, end_time], [low, high, low])


def make_operator(spec):
    """Build an operator model from a dictionary:
    ``{"type": "constant", "speed": v}``, ``{"type": "ramp"}`` (the paper's) or
    ``{"type": "table", "times": [...], "speeds": [...]}``."""
    spec = dict(spec)
    kind = spec.pop("type", None)
    try:
        if kind == "constant":
            return ConstantSpeed(**spec)
        if kind == "ramp":
            return PaperRamp(**spec)
        if kind == "table":
            return PiecewiseLinearSpeed(**spec)
    except TypeError as error:
        raise CobotValueError(f"{kind} operator: {error}") from None
    raise CobotValueError(f"unknown operator type {kind!r}; expected 'constant', 'ramp' or 'table'")


# -- operator forces (force-driven cobots) --------------------------------------------

def _finite_force(values, what):
    """A 1-D float array of finite force components (N, or N m for an angle)."""
    array = np.asarray(values, dtype=float)
    if array.ndim != 1 or array.size < 1:
        raise CobotValueError(f"{what} must be a vector of force components (N or N m), "
                              f"got shape {array.shape}")
    if not all(map(math.isfinite, array.tolist())):
        raise CobotValueError(f"{what} must be finite (N or N m), got {array.tolist()}")
    return array


class ConstantForce:
    """F(t) = force: a constant generalised task-space force (N, or N m per angle).

    ``dimension`` is the number of components; ``needs_motion`` is False (F does not
    read R or R_dot).
    """

    needs_motion = False

    def __init__(self, force):
        self.force = _finite_force(force, "constant operator force")
        self.dimension = self.force.size

    def __call__(self, t, R=None, R_dot=None):
        return self.force.copy()

    def describe(self):
        return "force (" + ", ".join(f"{x:g}" for x in self.force) + ")"


class ForceTable:
    """F(t) interpolated linearly in a table of force vectors, held beyond its ends.

    Parameters
    ----------
    times : sequence of float
        Strictly increasing times (s), at least one.
    forces : sequence of sequences of float
        One force vector (N or N m) per time, all of the same length.
    """

    needs_motion = False

    def __init__(self, times, forces):
        t = np.asarray(times, dtype=float)
        F = np.asarray(forces, dtype=float)
        if t.ndim != 1 or t.size < 1 or F.ndim != 2 or F.shape[0] != t.size:
            raise CobotValueError(
                f"force table needs k times and k force vectors, got times of shape {t.shape} "
                f"and forces of shape {F.shape}; expected shapes (k,) and (k, n)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(F))):
            raise CobotValueError("force table times (s) and forces (N or N m) must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise CobotValueError(f"force table times must be strictly increasing, got {t.tolist()}")
        self.times = t.tolist()
        self.forces = F
        self.dimension = F.shape[1]

    def __call__(self, t, R=None, R_dot=None):
        return np.array(interpolate_table(self.times, self.forces, t), dtype=float)

    def describe(self):
        return f"force table of {len(self.times)} points"


def minimum_jerk(tau):
    """The minimum-jerk blend 10 tau^3 - 15 tau^4 + 6 tau^5 and its derivative
    30 tau^2 - 60 tau^3 + 30 tau^4 (d/d tau), for tau in [0, 1]."""
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau), t2 * (30.0 - 60.0 * tau + 30.0 * t2)


class HandModel:
    """The operator's hand: an impedance pulling the payload towards a moving target.

    F = K_h (x_h - R) + B_h (x_h' - R_dot), saturated: if |F| > F_max, F is scaled to
    |F| = F_max. The target x_h(t) moves through timed waypoints with minimum-jerk
    timing: between waypoints k and k+1, tau = (t - t_k)/(t_{k+1} - t_k),
    x_h = x_k + (x_{k+1} - x_k)(10 tau^3 - 15 tau^4 + 6 tau^5) and
    x_h' = (x_{k+1} - x_k)(30 tau^2 - 60 tau^3 + 30 tau^4)/(t_{k+1} - t_k); before the
    first time the first waypoint is held, after the last the last.

    Parameters
    ----------
    times : sequence of float
        Strictly increasing waypoint times (s), at least two.
    waypoints : sequence of sequences of float
        One target per time (task units), all of the task-space dimension.
    stiffness : float
        K_h (N/m, or N m/rad per angle coordinate), >= 0.
    damping : float
        B_h (N s/m), >= 0.
    force_limit : float
        F_max (N), > 0; inf for none.
    """

    needs_motion = True

    def __init__(self, times, waypoints, stiffness=300.0, damping=30.0, force_limit=math.inf):
        t = np.asarray(times, dtype=float)
        X = np.asarray(waypoints, dtype=float)
        if X.ndim != 2 or X.shape[0] < 2:
            raise CobotValueError(
                f"hand model needs at least 2 waypoints (task units) with their times, got "
                f"waypoints of shape {X.shape}; expected shape (k, n) with k >= 2")
        if t.ndim != 1 or t.size != X.shape[0]:
            raise CobotValueError(
                f"hand model needs one time per waypoint: {X.shape[0]} waypoints but times of "
                f"shape {t.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(X))):
            raise CobotValueError("hand model times (s) and waypoints (task units) must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise CobotValueError(f"hand model times must be strictly increasing, got {t.tolist()}")
        for name, value in (("stiffness K_h", stiffness), ("damping B_h", damping)):
            if not (math.isfinite(value) and value >= 0.0):
                raise CobotValueError(f"hand model {name} must be finite and >= 0, got {value}")
        if not force_limit > 0.0:
            raise CobotValueError(f"hand model force_limit F_max must be > 0 N (inf for none), "
                                  f"got {force_limit}")
        self.times = t.tolist()
        self.waypoints = X
        self.dimension = X.shape[1]
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.force_limit = float(force_limit)

    def target(self, t):
        """The hand target x_h(t) (task units) and its rate x_h'(t) (task units/s)."""
        times, X = self.times, self.waypoints
        if t <= times[0]:
            return X[0].copy(), np.zeros(self.dimension)
        if t >= times[-1]:
            return X[-1].copy(), np.zeros(self.dimension)
        k = bisect.bisect_right(times, t) - 1
        span = times[k + 1] - times[k]
        blend, rate = minimum_jerk((t - times[k]) / span)
        delta = X[k + 1] - X[k]
        return X[k] + delta * blend, delta * (rate / span)

    def __call__(self, t, R, R_dot):
        x_h, x_h_dot = self.target(t)
        F = self.stiffness * (x_h - R) + self.damping * (x_h_dot - R_dot)
        magnitude = math.sqrt(float(F @ F))
        if magnitude > self.force_limit:
            F = F * (self.force_limit / magnitude)
        return F

    def describe(self):
        return (f"hand K_h = {self.stiffness:g}, B_h = {self.damping:g}, F_max = "
                f"{self.force_limit:g}, {len(self.times)} waypoints")


def make_force_profile(spec, dimension=None):
    """Build an operator force profile from a dictionary:
    ``{"type": "force", "force": [...]}``,
    ``{"type": "force_table", "times": [...], "forces": [[...], ...]}`` or
    ``{"type": "hand", "times": [...], "waypoints": [[...], ...], "stiffness": K_h,
    "damping": B_h, "force_limit": F_max}``.

    Raises
    ------
    CobotValueError
        On an unknown type, missing or unexpected keys, bad values, or a force of a
        dimension other than ``dimension``.
    """
    spec = dict(spec)
    kind = spec.pop("type", None)
    builders = {"force": ConstantForce, "force_table": ForceTable, "hand": HandModel}
    if kind not in builders:
        raise CobotValueError(f"unknown operator force profile {kind!r}; expected one of "
                              f"{list(builders)}")
    if kind == "hand" and "waypoints" not in spec:
        raise CobotValueError("hand operator: no waypoints; expected 'times' and 'waypoints' "
                              "(at least 2 timed targets, task units)")
    try:
        profile = builders[kind](**spec)
    except TypeError as error:
        raise CobotValueError(f"{kind} operator: {error}") from None
    if dimension is not None and profile.dimension != dimension:
        raise CobotValueError(
            f"{kind} operator has {profile.dimension} force components; the cobot's task space "
            f"has dimension {dimension}")
    return profile


FORCE_PROFILES = ("force", "force_table", "hand")
