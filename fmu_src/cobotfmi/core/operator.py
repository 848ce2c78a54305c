"""Models of the human operator: the path speed s_dot(t) along the allowed direction.

The operator is the one degree of freedom the cobot leaves free (eq. 2,
R_dot = T s_dot); here it is an exogenous signal in length units per second.
"""

import bisect
import math

import numpy as np

from .errors import CobotValueError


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
        times, speeds = self.times, self.speeds
        if t <= times[0]:
            return speeds[0]
        if t >= times[-1]:
            return speeds[-1]
        k = bisect.bisect_right(times, t) - 1
        w = (t - times[k]) / (times[k + 1] - times[k])
        return speeds[k] + w * (speeds[k + 1] - speeds[k])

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
