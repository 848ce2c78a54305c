"""What one case of a study measured: one row of the results table.

From a run's distance to the path d(s) (m, from the plant's true configuration R: under
sensor noise the controller's own ``path_distance`` is that of its measurement) against
the travelled path length s (m) and its steering rates (rad/s), with the tolerance
``tol`` (m, 1 mm by default):

``initial_distance``, ``final_distance``, ``max_distance`` (m)
    d at the first and last recorded point, and its largest value.
``settle_length`` (m)
    The path length from which on d stays within ``tol`` to the end of the run: s at
    the first recorded point after the last one with d > tol; 0 if d never exceeds
    ``tol``; inf if the run ends with d > tol.
``path_length`` (m)
    s at the end.
``max_steering_rate`` (rad/s)
    max over the recorded points and the CVTs of |steering rate|.
``verdict``
    ``"converged"``: d <= tol over the last quarter of the travelled path length;
    ``"diverged"``: the run ends farther from its path than it started and than 10 tol
    (d_end > max(d_0, 10 tol)); ``"bounded"``: neither (still approaching, or held at a
    distance by a disturbance); ``"failed"``: the run raised, or produced a NaN or
    infinite value (the row's ``error`` says what and where); ``"timed out"``: it ran
    longer than its time limit (set by the runner, :mod:`.runner`).
"""

import math

import numpy as np

VERDICTS = ("converged", "bounded", "diverged", "failed", "timed out")
#: A run "diverged" when it ends farther than this many tolerances (and than it started).
DIVERGED_TOLERANCES = 10.0

#: The metric columns of a row, with their units.
METRIC_UNITS = {"verdict": "", "initial_distance": "m", "final_distance": "m", "max_distance": "m",
                "settle_length": "m", "path_length": "m", "max_steering_rate": "rad/s",
                "wall_time": "s", "error": ""}


class NonFiniteResult(ArithmeticError):
    """A run produced NaN or infinite values."""


def case_metrics(s, distance, steering_rates, tolerance, time=None):
    """The metric columns of one run (see the module docstring).

    Parameters
    ----------
    s : array_like, shape (m,)
        Travelled path length at the recorded points (m).
    distance : array_like, shape (m,)
        Distance to the path there (m).
    steering_rates : array_like, shape (m, p)
        Steering rates there (rad/s).
    tolerance : float
        m.
    time : array_like, optional
        Recorded times (s), to say where a non-finite value appeared.

    Raises
    ------
    NonFiniteResult
        If any of the inputs holds NaN or inf (the case is then "failed").
    """
    s = np.asarray(s, dtype=float)
    d = np.asarray(distance, dtype=float)
    rates = np.asarray(steering_rates, dtype=float).reshape(len(d), -1)
    for name, values in (("distance to the path", d), ("path length s", s), ("steering_rate", rates)):
        bad = ~np.isfinite(values)
        if bad.any():
            row = int(np.nonzero(bad.reshape(len(d), -1).any(axis=1))[0][0])
            when = f" at t = {float(time[row]):.6g} s" if time is not None else f" at sample {row}"
            raise NonFiniteResult(f"the run produced a non-finite {name} ({values.reshape(len(d), -1)[row]})"
                                  f"{when}")
    if d.size == 0:
        raise NonFiniteResult("the run recorded no points")
    above = np.nonzero(d > tolerance)[0]
    if above.size == 0:
        settle = 0.0
    elif above[-1] == d.size - 1:
        settle = math.inf
    else:
        settle = float(s[above[-1] + 1])
    return {"verdict": verdict(s, d, tolerance), "initial_distance": float(d[0]),
            "final_distance": float(d[-1]), "max_distance": float(d.max()), "settle_length": settle,
            "path_length": float(s[-1]),
            "max_steering_rate": float(np.abs(rates).max()) if rates.size else 0.0}


def verdict(s, distance, tolerance):
    """"converged", "diverged" or "bounded" for a finite run (see the module docstring)."""
    s = np.asarray(s, dtype=float)
    d = np.asarray(distance, dtype=float)
    last_quarter = s >= s[0] + 0.75 * (s[-1] - s[0])
    if d[last_quarter].max() <= tolerance:
        return "converged"
    if d[-1] > max(d[0], DIVERGED_TOLERANCES * tolerance):
        return "diverged"
    return "bounded"
