"""Co-simulations at large communication steps, near the path: does |dR| decay or grow?

:func:`measure_step` runs the FMUs at one communication step h and measures the
discrete poles (or the growth rate) of the sampled loop, to be set against the
sampled-data prediction of :mod:`cobotfmi.design`.

Units: path length s and errors dR in m, Delta s in m, rates in 1/m.
"""

import dataclasses
import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..core.errors import CobotValueError
from ..cosim import SimulationError, simulate_fmi
from ..design import match_poles

#: A near-path run is taken as linear while |dR| stays below this multiple of |dR(0)|.
LINEAR_CAP = 10.0

#: A near-path run whose |dR| exceeds this multiple of |dR(0)| counts as unstable.
GROWN = 10.0

#: A wheel disagreement growing faster than this factor per step counts as unstable.
AGREEMENT_GROWTH = 1.05

#: Fitted discrete poles are used only if they predict the samples to this RMS
#: relative error; otherwise the measured rate is the slope of log |dR|.
PRONY_RESIDUAL = 0.05


def near_path_scenario(scenario, offset=0.01, speed=1.0, built=None):
    """The scenario started close to its path at constant operator speed.

    A variant in the linear regime of the error dynamics, for measuring the sampled
    loop: R(0) = R_p(s_p0) + offset * u with u the unit vector from R_p(s_p0) towards
    the scenario's own R(0), made perpendicular to T_p; T(0) = T_p(s_p0), s_p'(0) = 1,
    so dR(0) = offset * u and dR'(0) = 0. The operator pushes at ``speed`` (m/s),
    so Delta s = speed * h.

    Parameters
    ----------
    offset : float
        |dR(0)| (m).
    speed : float
        Operator speed (m/s), > 0.
    """
    if not (offset > 0.0 and speed > 0.0):
        raise CobotValueError(f"offset and speed must be > 0, got {offset} m and {speed} m/s")
    built = built or scenario.build()
    reference = built.path.point(built.s_p0)
    T_p = reference.T
    u = np.asarray(built.R0, float) - reference.R
    u -= T_p * float(T_p @ u)
    if np.linalg.norm(u) < 1e-9:
        u = np.zeros_like(T_p)
        u[int(np.argmin(np.abs(T_p)))] = 1.0
        u -= T_p * float(T_p @ u)
    u /= np.linalg.norm(u)
    return dataclasses.replace(
        scenario, name=f"{scenario.name}-near-path",
        R0=[float(x) for x in reference.R + offset * u],
        phi0=None, T0=[float(x) for x in T_p], s_p0=float(built.s_p0), s_p_prime0=1.0,
        operator={"type": "constant", "speed": float(speed)})


def fit_discrete_poles(dR):
    """Discrete poles of a sampled error by linear prediction (Prony's method).

    Every axis of a sampled second-order loop obeys
    dR[k+2] = a1 dR[k+1] + a0 dR[k] with the characteristic polynomial
    z^2 - a1 z - a0; a1 and a0 are fitted by least squares over all axes, each equation
    divided by |dR[k+2]|.

    Parameters
    ----------
    dR : array_like, shape (m, n)
        Errors at consecutive communication points, equally spaced in s.

    Returns
    -------
    poles : ndarray of complex, shape (2,), or None
        None with fewer than 4 samples.
    residual : float
        RMS of the prediction error relative to |dR[k+2]| (1); nan without poles.
    """
    dR = np.asarray(dR, dtype=float)
    if dR.shape[0] < 4:
        return None, math.nan
    weight = 1.0 / np.maximum(np.linalg.norm(dR[2:], axis=1), 1e-300)
    X = np.stack([(dR[1:-1] * weight[:, None]).ravel(), (dR[:-2] * weight[:, None]).ravel()],
                 axis=1)
    Y = (dR[2:] * weight[:, None]).ravel()
    (a1, a0), *_ = np.linalg.lstsq(X, Y, rcond=None)
    residual = float(np.sqrt(np.sum((X @ [a1, a0] - Y) ** 2) / (dR.shape[0] - 2)))
    return np.roots([1.0, -a1, -a0]).astype(complex), residual


@dataclass
class StepMeasurement:
    """A co-simulation at one (large) communication step, near the path.

    Attributes
    ----------
    path_step : float
        Delta s = speed * h (m).
    step_size : float
        h (s).
    s : ndarray
        Path length at every communication point (m).
    error : ndarray
        |dR| at every communication point (m).
    verdict : str
        "decays" (|dR| over the last quarter of the run below a tenth of |dR(0)|),
        "grows" (|dR| above ten times |dR(0)|, the co-simulation failed, or the wheel
        disagreement of a redundant cobot grows by more than
        :data:`AGREEMENT_GROWTH` per step) or "bounded" (neither: typically the error
        settles at a level forced by the held command on a curved path, see
        :attr:`settled_error`; or |dR| decays while a still small wheel disagreement
        grows).
    failure : str or None
        Where the co-simulation failed (component and time), if it did.
    poles : ndarray of complex or None
        Discrete poles fitted to the linear stretch (:func:`fit_discrete_poles`).
    window : int
        Samples in that stretch.
    growth_rate : float
        Measured rate (1/m): log(max |z|) / Delta s from the fitted poles, or, without
        them, the least-squares slope of log |dR| against s over the stretch;
        negative when |dR| decays.
    wheel_disagreement : float
        Largest wheel disagreement over the run (1), 0 for non-redundant cobots.
    fit_residual : float
        RMS relative prediction error of the fitted poles (1); the poles are kept
        only below :data:`PRONY_RESIDUAL`.
    agreement_growth : float or None
        Redundant cobots: the measured per-step growth factor of the wheel
        disagreement (1), to compare with |1 - g Delta s|; None when the disagreement
        never exceeds 1e-3 (it is then only driven by the outer loop's transient).
    """

    path_step: float
    step_size: float
    s: np.ndarray
    error: np.ndarray
    verdict: str
    failure: str | None
    poles: np.ndarray | None
    window: int
    growth_rate: float
    wheel_disagreement: float
    fit_residual: float = math.nan
    agreement_growth: float | None = None

    @property
    def settled_error(self):
        """Median |dR| over the last tenth of the run (m)."""
        return float(np.median(self.error[-max(1, self.error.size // 10):]))

    @property
    def spectral_radius(self):
        """max |z| of the fitted poles (1), or exp(growth_rate Delta s) without them."""
        if self.poles is not None:
            return float(np.max(np.abs(self.poles)))
        return math.exp(self.growth_rate * self.path_step)

    def mapped_poles(self, design):
        """Fitted poles mapped to the s-plane, log(z) / Delta s (1/m), matched to the design."""

        if self.poles is None:
            return None
        return match_poles(np.log(self.poles) / self.path_step, design.poles)

    def pole_shift(self, design):
        """max_i |mapped_i - p_i| / |p_i| of the fitted poles (1), or None."""
        mapped = self.mapped_poles(design)
        if mapped is None:
            return None
        desired = np.array(design.poles, dtype=complex)
        return float(np.max(np.abs(mapped - desired) / np.abs(desired)))


def _linear_stretch(error):
    """The contiguous stretch from k = 0 in which |dR| stays between a floor (ten times
    the level it settles at, if it decays) and LINEAR_CAP times |dR(0)|."""
    x0 = error[0]
    tail = float(np.median(error[-max(3, error.size // 10):]))
    floor = max(10.0 * tail, 1e-12 * x0) if tail < 0.1 * x0 else 1e-12 * x0
    inside = (error >= floor) & (error <= LINEAR_CAP * x0)
    outside = np.nonzero(~inside)[0]
    return int(outside[0]) if outside.size else error.size


def measure_step(scenario, models_dir, step_size, path_length=8.0):
    """Co-simulate ``scenario`` (constant operator speed) at a communication step h.

    Parameters
    ----------
    scenario : Scenario
        With a constant-speed operator, e.g. from :func:`near_path_scenario`.
    models_dir : path-like
        Directory with the FMUs.
    step_size : float
        h (s).
    path_length : float
        Path length to travel (m); the run lasts ceil(path_length / Delta s) steps.

    Returns
    -------
    StepMeasurement
    """
    if scenario.operator.get("type") != "constant":
        raise CobotValueError(f"{scenario.name}: measure_step needs a constant-speed operator, "
                              f"got {scenario.operator}")
    speed = abs(float(scenario.operator.get("speed", 1.0)))
    path_step = speed * step_size
    steps = max(4, int(math.ceil(path_length / path_step - 1e-9)))
    run = dataclasses.replace(scenario, duration=steps * step_size)
    result, failure = _co_simulate(run, models_dir, step_size)
    s, dR = result["s"], result.vector("dR")
    disagreement = np.asarray(result["wheel_disagreement"])
    error = np.linalg.norm(dR, axis=1)
    finite = np.isfinite(error)
    s, dR, error = s[finite], dR[finite], error[finite]
    agreement = disagreement_growth(disagreement)
    verdict = _verdict(error, disagreement, agreement, failure)
    poles, residual, end, growth = _measured_rate(s, dR, error, path_step)
    return StepMeasurement(path_step, step_size, s, error, verdict, failure, poles, end, growth,
                           float(np.nanmax(disagreement)), residual, agreement)


def _co_simulate(run, models_dir, step_size):
    """The FMU run, recorded at every communication point, and where it failed (or None).

    A failed run returns what it recorded up to the failure; with nothing recorded the
    :class:`SimulationError` propagates.
    """
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return simulate_fmi(run, models_dir, step_size=step_size,
                                output_interval=step_size), None
        except SimulationError as error:
            where = f"component '{error.component}' " if error.component else ""
            partial = getattr(error, "results", None)
            if partial is None or len(partial) == 0:
                raise
            # the rows up to the failure, with the same columns as a complete run
            return partial, f"{where}failed at t = {error.time:.4g} s"


def _verdict(error, disagreement, agreement, failure):
    """"grows", "decays" or "bounded", as :class:`StepMeasurement` defines them."""
    x0 = error[0]
    quarter = error[-max(1, error.size // 4):]
    if failure is not None or error.max() > GROWN * x0 or (agreement or 0.0) > AGREEMENT_GROWTH:
        return "grows"
    if quarter.max() >= 0.1 * x0:
        return "bounded"
    trend = disagreement_growth(disagreement, low=1e-12, minimum=0.0)
    if trend is not None and trend > AGREEMENT_GROWTH:
        return "bounded"  # |dR| decays, but the wheels drift apart: not yet decided
    return "decays"


def _measured_rate(s, dR, error, path_step):
    """Fitted discrete poles (or None), their residual, the samples used, the rate (1/m)."""
    end = _linear_stretch(error)
    poles, residual = fit_discrete_poles(dR[:end])
    if poles is not None and residual < PRONY_RESIDUAL:
        growth = math.log(max(float(np.max(np.abs(poles))), 1e-300)) / path_step
    else:
        poles = None
        end = max(end, min(3, error.size))
        growth = float(np.polyfit(s[:end], np.log(error[:end]), 1)[0]) if end >= 2 else math.nan
    return poles, residual, end, growth


def disagreement_growth(disagreement, low=1e-7, high=1e-2, samples=10, minimum=1e-3):
    """Per-step growth factor of a growing wheel disagreement (1), or None.

    The slope of log(disagreement) against the step index over the last ``samples``
    samples between ``low`` and ``high`` before it first exceeds ``high``; None if it
    never exceeds ``minimum`` or fewer than 4 samples qualify.
    """
    d = np.asarray(disagreement, dtype=float)
    d = d[np.isfinite(d)]
    if d.size == 0 or d.max() < minimum:
        return None
    above = np.nonzero(d > high)[0]
    end = int(above[0]) if above.size else d.size
    k = end
    while k > 0 and low <= d[k - 1] <= high:
        k -= 1
    start = max(k, end - samples)
    if end - start < 4:
        return None
    slope = np.polyfit(np.arange(start, end), np.log(d[start:end]), 1)[0]
    return float(math.exp(slope))
