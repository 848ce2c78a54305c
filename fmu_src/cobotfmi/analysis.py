"""Verify the outer-loop design on the simulated cobots, with python-control.

The paper's claim (section III-A): feedback linearisation turns the cobot into the
chain y'' = nu (derivatives with respect to the travelled path length s), so pole
placement on that linear model decides how the nonlinear cobot approaches its path.
This module makes the claim checkable for any scenario:

* :func:`check_linearization` compares the simulated error dR(s) of a run (reference
  simulator or FMU co-simulation) with python-control's response of the linear closed
  loop from the same initial state, and fits the decay rate of the simulated |dR(s)|
  (:func:`fit_error_decay`);
* :func:`measure_step` runs a co-simulation at a large communication step near the
  path and measures whether the error decays or grows and at what rate, to be set
  against the sampled-data prediction of :mod:`cobotfmi.design`;
* :func:`analyze_scenario` does all of it for one scenario, :func:`write_report` writes
  ``SCENARIO-analysis.md`` with its figures, and :func:`register_cli` adds the
  ``cobot-fmi analyze`` sub-command.

Units: path length s and errors dR in m (task units), Delta s in m, poles and decay
rates in 1/m.
"""

import dataclasses
import math
import sys
import time as _time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .core.errors import CobotValueError, ControllerDesignError

# python-control, scipy and cobotfmi.design (which imports python-control) are imported
# inside the functions that use them: the CLI imports this module for every command.

#: Grid spacing (m) of python-control's response on a non-uniform s grid; the result
#: is interpolated to the samples with a cubic spline (error ~ 1e-13 m for |dR| ~ 1 m).
RESPONSE_GRID = 1e-3

#: The decay fit uses the samples from s = 0 until |dR| first drops below this
#: fraction of its largest value (well above the integrators' errors, ~1e-9 m).
NOISE_FLOOR = 1e-6

#: Relative tolerance of python-control's K against gains_from_poles.
GAIN_TOLERANCE = 1e-12


# -- design and initial state --------------------------------------------------------


def design_for_scenario(scenario, built=None, method="acker"):
    """python-control's outer loop for a scenario's poles and task dimension.

    Also checks it against the gains the scenario's controller uses
    (:func:`~cobotfmi.core.controller.gains_from_poles`, the closed form that runs in
    the FMUs).

    Returns
    -------
    design : OuterLoopDesign
    gain_error : float
        max |K_python-control - [k_p I, k_d I]_closed-form| / max(1, |K|) (1).
    """
    from .design import design_outer_loop

    built = built or scenario.build()
    design = design_outer_loop(poles=scenario.poles, n=built.kinematics.task_dimension, method=method)
    controller = built.steering.path_following
    closed_form = np.kron(np.array([[controller.k_p, controller.k_d]]), np.eye(design.n))
    error = float(np.abs(design.K - closed_form).max() / max(1.0, np.abs(closed_form).max()))
    if error > GAIN_TOLERANCE:
        raise ControllerDesignError(
            f"{scenario.name}: python-control gives k_p = {design.k_p!r}, k_d = {design.k_d!r} "
            f"but the controller uses k_p = {controller.k_p!r}, k_d = {controller.k_d!r}")
    return design, error


def initial_error_state(built):
    """dR(0) = R(0) - R_p(s_p0) (m) and dR'(0) = T(0) - T_p(s_p0) s_p'(0) (1)."""
    reference = built.path.point(built.s_p0)
    return (np.asarray(built.R0, float) - reference.R,
            np.asarray(built.T0, float) - reference.T * built.s_p_prime0)


def linear_error_response(design, s, dR0, dR_prime0):
    """dR(s) of the linear closed loop from [dR0; dR'0], by ``control.initial_response``.

    Parameters
    ----------
    design : OuterLoopDesign
    s : array_like, shape (m,)
        Non-decreasing path lengths (m) starting at 0. python-control needs a uniform
        grid: if ``s`` is not uniform the response is computed on a uniform grid of
        spacing at most :data:`RESPONSE_GRID` and interpolated (cubic spline).
    dR0 : array_like, shape (n,)
        Initial error (m).
    dR_prime0 : array_like, shape (n,)
        Initial error derivative d dR / ds (1).

    Returns
    -------
    ndarray, shape (m, n)
        Predicted dR (m).
    """
    import control
    from scipy.interpolate import CubicSpline

    s = np.asarray(s, dtype=float)
    if s.ndim != 1 or s.size < 2 or abs(s[0]) > 1e-12 or np.any(np.diff(s) < 0.0):
        raise CobotValueError("s must be a non-decreasing 1-D grid of path lengths starting at 0 m")
    x0 = np.concatenate([np.asarray(dR0, float), np.asarray(dR_prime0, float)])
    if x0.shape != (2 * design.n,):
        raise CobotValueError(
            f"the initial state needs {design.n} + {design.n} entries, got {x0.size}")
    steps = np.diff(s)
    if np.allclose(steps, steps[0], rtol=1e-9, atol=0.0) and steps[0] > 0.0:
        response = control.initial_response(design.closed_loop, s, x0)
        return np.asarray(response.outputs).reshape(design.n, -1).T
    count = int(math.ceil(s[-1] / RESPONSE_GRID)) + 1
    grid = np.linspace(0.0, s[-1], max(count, 2))
    response = control.initial_response(design.closed_loop, grid, x0)
    outputs = np.asarray(response.outputs).reshape(design.n, -1).T
    return CubicSpline(grid, outputs, axis=0)(s)


def sampled_error_response(design, path_steps, dR0, dR_prime0):
    """dR at the communication points of the zero-order-hold loop with varying Delta s.

    x[k+1] = (Phi(Delta s_k) - Gamma(Delta s_k) K) x[k] per axis, Phi and Gamma of
    :func:`cobotfmi.design.zoh_transition` (equal to ``control.c2d(..., 'zoh')``).

    Parameters
    ----------
    path_steps : array_like, shape (N,)
        Delta s_k = |s_dot(t_k)| h (m) of every communication step.

    Returns
    -------
    s : ndarray, shape (N + 1,)
        Path length at the communication points (m).
    dR : ndarray, shape (N + 1, n)
        Predicted error (m).
    """
    from .design import zoh_transition

    path_steps = np.asarray(path_steps, dtype=float)
    state = np.array([dR0, dR_prime0], dtype=float)  # rows dR, dR'; one column per axis
    out = np.empty((path_steps.size + 1, design.n))
    out[0] = state[0]
    cache = {}
    for k, d in enumerate(path_steps):
        if d not in cache:
            Phi, Gamma = zoh_transition(d)
            cache[d] = Phi - Gamma @ design.axis_gain
        state = cache[d] @ state
        out[k + 1] = state[0]
    return np.concatenate([[0.0], np.cumsum(path_steps)]), out


def communication_path_steps(built, step_size, count):
    """Delta s_k = |s_dot(k h)| h (m) of the first ``count`` communication steps."""
    return np.array([abs(built.operator(k * step_size)) * step_size for k in range(count)])


# -- decay fit -------------------------------------------------------------------------


@dataclass
class DecayFit:
    """A fit of the simulated error to the modes of the designed loop.

    The model has the structure of the design, each axis with its own coefficients:
    e^{sigma s} (c0 + c1 s) for a double pole, c1 e^{sigma1 s} + c2 e^{sigma2 s}
    for two real poles, e^{sigma s} (c1 cos omega s + c2 sin omega s) for a complex
    pair. The rates are fitted by least squares on residuals relative to |dR|, so every
    decade of the decay counts alike.

    Attributes
    ----------
    poles : ndarray of complex, shape (2,)
        Fitted poles (1/m).
    decay_rate : float
        Largest real part of the fitted poles (1/m).
    design_decay_rate : float
        Largest real part of the designed poles (1/m).
    window : (float, float)
        Range of s used (m).
    samples : int
    relative_residual : float
        RMS of |dR - model| / |dR| over the window (1).
    """

    poles: np.ndarray
    decay_rate: float
    design_decay_rate: float
    window: tuple
    samples: int
    relative_residual: float

    @property
    def relative_error(self):
        """|decay_rate - design_decay_rate| / |design_decay_rate| (1)."""
        return abs(self.decay_rate - self.design_decay_rate) / abs(self.design_decay_rate)


def _mode_basis(structure, params, s):
    if structure == "double":
        e = np.exp(params[0] * s)
        return np.stack([e, s * e], axis=1)
    if structure == "real":
        return np.stack([np.exp(params[0] * s), np.exp(params[1] * s)], axis=1)
    e = np.exp(params[0] * s)
    return np.stack([e * np.cos(params[1] * s), e * np.sin(params[1] * s)], axis=1)


def _mode_poles(structure, params):
    if structure == "double":
        return np.array([params[0], params[0]], dtype=complex)
    if structure == "real":
        return np.array(sorted(params, reverse=True), dtype=complex)
    return np.array([complex(params[0], abs(params[1])), complex(params[0], -abs(params[1]))])


def fit_window(s, dR, noise_floor=NOISE_FLOOR):
    """Samples from s = 0 until |dR| first falls below noise_floor * max |dR|.

    Returns
    -------
    slice
    """
    magnitude = np.linalg.norm(np.asarray(dR, float), axis=1)
    floor = noise_floor * magnitude.max()
    below = np.nonzero(magnitude < floor)[0]
    end = int(below[0]) if below.size else magnitude.size
    return slice(0, end)


def fit_error_decay(s, dR, design, noise_floor=NOISE_FLOOR):
    """Fit the decay of a simulated error dR(s) with the modes of ``design``.

    Parameters
    ----------
    s : array_like, shape (m,)
        Travelled path length (m).
    dR : array_like, shape (m, n)
        Simulated configuration error (m).
    design : OuterLoopDesign
    noise_floor : float
        Relative level below which samples are left out (see :func:`fit_window`).

    Returns
    -------
    DecayFit
    """
    from scipy.optimize import least_squares

    s = np.asarray(s, dtype=float)
    dR = np.asarray(dR, dtype=float)
    window = fit_window(s, dR, noise_floor)
    s_w, y_w = s[window], dR[window]
    if s_w.size < 6:
        raise CobotValueError(
            f"only {s_w.size} samples lie above the noise floor; need at least 6 to fit a decay")
    weight = 1.0 / np.linalg.norm(y_w, axis=1)
    structure = design.structure
    p = design.poles
    if structure == "double":
        start = [p[0].real]
    elif structure == "real":
        start = [p[0].real, p[1].real]
    else:
        start = [p[0].real, abs(p[0].imag)]

    def residual(params):
        basis = _mode_basis(structure, params, s_w) * weight[:, None]
        target = y_w * weight[:, None]
        coefficients, *_ = np.linalg.lstsq(basis, target, rcond=None)
        return (basis @ coefficients - target).ravel()

    solution = least_squares(residual, start, x_scale=np.abs(start), xtol=1e-14, ftol=1e-14,
                             gtol=1e-14)
    poles = _mode_poles(structure, solution.x)
    per_sample = residual(solution.x).reshape(-1, dR.shape[1])
    rms = float(np.sqrt(np.mean(np.sum(per_sample ** 2, axis=1))))
    return DecayFit(poles, float(poles.real.max()), design.decay_rate,
                    (float(s_w[0]), float(s_w[-1])), int(s_w.size), rms)


# -- linearisation check -----------------------------------------------------------------


@dataclass
class LinearizationCheck:
    """Simulated error against the linear closed loop, for one run.

    Attributes
    ----------
    engine : str
        "reference" or "fmi".
    s : ndarray
        Travelled path length (m).
    dR : ndarray, shape (m, n)
        Simulated error (m).
    predicted : ndarray, shape (m, n)
        python-control's response of the linear closed loop (m).
    max_deviation : float
        max over samples of |dR - predicted| (Euclidean norm, m).
    s_at_max_deviation : float
        Where it occurs (m).
    initial_error : float
        |dR(0)| (m), for scale.
    fit : DecayFit
    sampled : ndarray or None, shape (m, n)
        For a co-simulation: the zero-order-hold prediction at the same samples (m).
    max_sampled_deviation : float or None
        max |dR - sampled| (m).
    path_steps : (float, float) or None
        Smallest and largest Delta s of the run (m).
    step_size : float or None
        Communication step h (s).
    """

    engine: str
    s: np.ndarray
    dR: np.ndarray
    predicted: np.ndarray
    max_deviation: float
    s_at_max_deviation: float
    initial_error: float
    fit: DecayFit
    sampled: np.ndarray | None = None
    max_sampled_deviation: float | None = None
    path_steps: tuple | None = None
    step_size: float | None = None


def check_linearization(built, design, result, step_size=None, noise_floor=NOISE_FLOOR):
    """Compare a run's dR(s) with the linear closed loop and fit its decay.

    Parameters
    ----------
    built : BuiltScenario
    design : OuterLoopDesign
    result : SimulationResult
        A run of ``built.scenario`` (reference or FMU co-simulation).
    step_size : float, optional
        Communication step h (s) of a co-simulation: then the zero-order-hold
        prediction is computed too, at the result's sample times (multiples of h).

    Returns
    -------
    LinearizationCheck
    """
    s = result["s"] - result["s"][0]
    dR = result.vector("dR")
    dR0 = dR[0]
    _, dR_prime0 = initial_error_state(built)
    predicted = linear_error_response(design, s, dR0, dR_prime0)
    deviation = np.linalg.norm(dR - predicted, axis=1)
    k = int(np.argmax(deviation))
    fit = fit_error_decay(s, dR, design, noise_floor)
    check = LinearizationCheck(result.engine, s, dR, predicted, float(deviation[k]), float(s[k]),
                               float(np.linalg.norm(dR0)), fit)
    if step_size is not None:
        index = np.rint(result.time / step_size).astype(int)
        steps = communication_path_steps(built, step_size, int(index.max()))
        _, sampled = sampled_error_response(design, steps, dR0, dR_prime0)
        check.sampled = sampled[index]
        check.max_sampled_deviation = float(np.linalg.norm(dR - check.sampled, axis=1).max())
        check.path_steps = (float(steps.min()), float(steps.max()))
        check.step_size = float(step_size)
    return check


# -- large steps -------------------------------------------------------------------------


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
        from .design import match_poles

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


#: A near-path run is taken as linear while |dR| stays below this multiple of |dR(0)|.
LINEAR_CAP = 10.0

#: A near-path run whose |dR| exceeds this multiple of |dR(0)| counts as unstable.
GROWN = 10.0

#: A wheel disagreement growing faster than this factor per step counts as unstable.
AGREEMENT_GROWTH = 1.05

#: Fitted discrete poles are used only if they predict the samples to this RMS
#: relative error; otherwise the measured rate is the slope of log |dR|.
PRONY_RESIDUAL = 0.05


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
    from .cosim import simulate_fmi
    from .master import SimulationError

    if scenario.operator.get("type") != "constant":
        raise CobotValueError(f"{scenario.name}: measure_step needs a constant-speed operator, "
                              f"got {scenario.operator}")
    speed = abs(float(scenario.operator.get("speed", 1.0)))
    path_step = speed * step_size
    steps = max(4, int(math.ceil(path_length / path_step - 1e-9)))
    run = dataclasses.replace(scenario, duration=steps * step_size)
    failure = None
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            result = simulate_fmi(run, models_dir, step_size=step_size, output_interval=step_size)
            s, dR = result["s"], result.vector("dR")
            disagreement = np.asarray(result["wheel_disagreement"])
        except SimulationError as error:
            where = f"component '{error.component}' " if error.component else ""
            failure = f"{where}failed at t = {error.time:.4g} s"
            partial = getattr(error, "results", None)
            if partial is None or len(partial) == 0:
                raise
            s = np.asarray(partial["plant.path_length"])
            dR = np.stack([np.asarray(partial[q]) for q in partial.variables.values()
                           if q.startswith("controller.dR[")], axis=1)
            disagreement = np.asarray(partial["plant.wheel_disagreement"])
    error = np.linalg.norm(dR, axis=1)
    finite = np.isfinite(error)
    s, dR, error = s[finite], dR[finite], error[finite]
    x0 = error[0]
    quarter = error[-max(1, error.size // 4):]
    agreement = disagreement_growth(disagreement)
    if failure is not None or error.max() > GROWN * x0 or (agreement or 0.0) > AGREEMENT_GROWTH:
        verdict = "grows"
    elif quarter.max() < 0.1 * x0:
        verdict = "decays"
    else:
        verdict = "bounded"
    if verdict == "decays":
        trend = disagreement_growth(disagreement, low=1e-12, minimum=0.0)
        if trend is not None and trend > AGREEMENT_GROWTH:
            verdict = "bounded"  # |dR| decays, but the wheels drift apart: not yet decided
    end = _linear_stretch(error)
    poles, residual = fit_discrete_poles(dR[:end])
    if poles is not None and residual < PRONY_RESIDUAL:
        growth = math.log(max(float(np.max(np.abs(poles))), 1e-300)) / path_step
    else:
        poles = None
        end = max(end, min(3, error.size))
        growth = float(np.polyfit(s[:end], np.log(error[:end]), 1)[0]) if end >= 2 else math.nan
    return StepMeasurement(path_step, step_size, s, error, verdict, failure, poles, end, growth,
                           float(np.nanmax(disagreement)), residual, agreement)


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


# -- whole-scenario analysis -------------------------------------------------------------


@dataclass
class ScenarioAnalysis:
    """Everything :func:`write_report` reports for one scenario."""

    scenario: object
    built: object
    design: object
    gain_error: float
    prediction: object
    checks: list
    step_size: float
    scenario_path_steps: tuple
    stability_runs: list = field(default_factory=list)
    shift_runs: list = field(default_factory=list)
    boundary_runs: list = field(default_factory=list)
    measured_boundary: tuple | None = None
    offset: float = 0.01
    path_length: float = 8.0
    wall_time: float = math.nan


def scenario_path_steps(built, step_size):
    """Smallest and largest Delta s = |s_dot| h of a scenario's run at step h (m)."""
    count = int(round(built.scenario.duration / step_size))
    steps = communication_path_steps(built, step_size, count)
    steps = steps[steps > 0.0]
    return float(steps.min()), float(steps.max())


def analyze_scenario(scenario, models_dir, step_size=0.001, stability_factors=(0.5, 0.7, 1.0, 1.4),
                     shift_factors=(0.7, 1.3), offset=0.01, path_length=8.0, bisections=4,
                     progress=None):
    """Design, linearisation check and sampled-data check of one scenario.

    Parameters
    ----------
    scenario : Scenario
    models_dir : path-like
        Directory with the FMUs.
    step_size : float
        Communication step h (s) of the co-simulation that is compared with the
        reference simulator.
    stability_factors : sequence of float
        Co-simulate near the path at these multiples of the predicted stability limit.
    shift_factors : sequence of float
        ... and at these multiples of the predicted 10 % pole-shift limit.
    offset : float
        |dR(0)| (m) of the near-path runs.
    path_length : float
        Path length (m) of each near-path run.
    bisections : int
        Co-simulations that bisect between the largest step at which the loop decayed
        and the smallest at which it grew, to bracket the measured stability limit.
    progress : callable, optional
        Called with a message before each stage.

    Returns
    -------
    ScenarioAnalysis
    """
    from .cosim import simulate_fmi
    from .design import predict_sampled_data
    from .simulate import simulate_reference

    say = progress or (lambda message: None)
    started = _time.perf_counter()
    built = scenario.build()
    design, gain_error = design_for_scenario(scenario, built)
    agreement = scenario.agreement_gain if built.kinematics.redundant else 0.0
    prediction = predict_sampled_data(design, agreement)
    say(f"{scenario.name}: reference simulation")
    reference = simulate_reference(scenario)
    say(f"{scenario.name}: FMU co-simulation at h = {step_size:g} s")
    fmi = simulate_fmi(scenario, models_dir, step_size=step_size)
    checks = [check_linearization(built, design, reference),
              check_linearization(built, design, fmi, step_size=step_size)]
    analysis = ScenarioAnalysis(scenario, built, design, gain_error, prediction, checks, step_size,
                                scenario_path_steps(built, step_size), offset=offset,
                                path_length=path_length)
    near = near_path_scenario(scenario, offset=offset, speed=1.0, built=built)
    for factor in stability_factors:
        h = factor * prediction.governing_limit
        say(f"{scenario.name}: near-path co-simulation at Delta s = {h:.4g} m")
        analysis.stability_runs.append((factor, measure_step(near, models_dir, h, path_length)))
    lower = max((r.path_step for _, r in analysis.stability_runs if r.verdict != "grows"),
                default=None)
    upper = min((r.path_step for _, r in analysis.stability_runs if r.verdict == "grows"),
                default=None)
    if lower is not None and upper is not None and lower < upper:
        for _ in range(bisections):
            middle = 0.5 * (lower + upper)
            say(f"{scenario.name}: bisecting the measured boundary at Delta s = {middle:.4g} m")
            run = measure_step(near, models_dir, middle, path_length)
            if run.verdict == "bounded":  # undecided: travel four times as far
                run = measure_step(near, models_dir, middle, 4.0 * path_length)
            analysis.boundary_runs.append(run)
            if run.verdict == "grows":
                upper = middle
            else:  # decays, or stays bounded: the loop itself is stable
                lower = middle
        analysis.measured_boundary = (lower, upper)
    for factor in shift_factors:
        h = factor * prediction.shift_limit
        say(f"{scenario.name}: near-path co-simulation at Delta s = {h:.4g} m")
        analysis.shift_runs.append((factor, measure_step(near, models_dir, h, path_length)))
    analysis.wall_time = _time.perf_counter() - started
    return analysis


# -- figures -------------------------------------------------------------------------------


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def pole_map_figure(analysis, path):
    """Design poles and the sampled poles mapped back, log(z) / Delta s (1/m)."""
    from .design import mapped_poles

    plt = _pyplot()
    design, prediction = analysis.design, analysis.prediction
    lo, hi = analysis.scenario_path_steps
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    sweep = np.geomspace(1e-4 * prediction.stability_limit, 0.995 * prediction.stability_limit, 300)
    locus = np.array([mapped_poles(design, d) for d in sweep])
    scenario_range = np.geomspace(lo, hi, 25) if hi > lo else np.array([lo])
    in_range = np.array([mapped_poles(design, d) for d in scenario_range])
    for ax, zoom in zip(axes, (False, True)):
        for i in range(2):
            ax.plot(locus[:, i].real, locus[:, i].imag, color="C0", lw=1.4, alpha=0.7, zorder=2,
                    label=(f"ZOH, $\\Delta s$ = {sweep[0]:.2g} to {sweep[-1]:.3g} m"
                           if i == 0 else None))
        if not zoom:
            for decade in 10.0 ** np.arange(-4, 1):
                if sweep[0] <= decade <= sweep[-1]:
                    marks = mapped_poles(design, decade)
                    ax.plot(marks.real, marks.imag, ".", color="C0", ms=7, zorder=3)
                    for m, p, up in zip(marks, design.poles, (1, -1)):
                        if abs(m - p) > 0.25 * abs(p):  # label only where they stand apart
                            ax.annotate(f"{decade:g} m", (m.real, m.imag), fontsize=7,
                                        textcoords="offset points", xytext=(2, 6 * up - 3),
                                        color="C0")
        points = ax.scatter(in_range.real.ravel(), in_range.imag.ravel(),
                            c=np.repeat(scenario_range, 2), cmap="viridis", s=18, zorder=3,
                            label=f"scenario at h = {analysis.step_size:g} s")
        for factor, run in analysis.shift_runs + analysis.stability_runs:
            mapped = run.mapped_poles(design)
            if mapped is not None and np.all(np.isfinite(mapped)) and run.verdict == "decays":
                ax.plot(mapped.real, mapped.imag, "s", mfc="none", color="C3", ms=6)
        ax.plot([], [], "s", mfc="none", color="C3", label="measured (co-simulation, fitted)")
        ax.plot(np.real(design.poles), np.imag(design.poles), "x", color="k", ms=10, mew=2,
                label="design", zorder=4)
        ax.axvline(0.0, color="0.3", lw=0.5, zorder=0)
        ax.axhline(0.0, color="0.3", lw=0.5, zorder=0)
        ax.set_xlabel("Re (1/m)")
        ax.set_ylabel("Im (1/m)")
        ax.grid(True, lw=0.3)
        if zoom:
            span = np.concatenate([in_range.ravel(), np.array(design.poles)])
            width = max(np.ptp(span.real), np.ptp(span.imag), 0.05 * abs(design.decay_rate))
            centre = complex(np.mean(span.real), np.mean(span.imag))
            ax.set_xlim(centre.real - 0.8 * width, centre.real + 0.8 * width)
            ax.set_ylim(centre.imag - 0.8 * width, centre.imag + 0.8 * width)
            ax.set_title(f"zoom: $\\Delta s$ = {_range_text(lo, hi)} m in this scenario",
                         fontsize=10)
            fig.colorbar(points, ax=ax, label="$\\Delta s$ (m)")
        else:
            limit = 4.0 * max(abs(p) for p in design.poles)
            ax.set_xlim(-limit, 0.3 * limit)
            ax.set_ylim(-limit, limit)
            ax.set_title("continuous design and sampled poles mapped back, log(z)/$\\Delta s$",
                         fontsize=10)
            ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{analysis.scenario.name}: outer-loop poles per unit path length", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def error_decay_figure(analysis, path):
    """|dR(s)| simulated and predicted, and their difference (m against m)."""
    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True)
    colours = {"reference": "C0", "fmi": "C1"}
    labels = {"reference": "reference simulator", "fmi": "FMU co-simulation"}
    for check in analysis.checks:
        c = colours.get(check.engine, "C2")
        name = labels.get(check.engine, check.engine)
        if check.step_size:
            name += f" (h = {check.step_size:g} s)"
        top.semilogy(check.s, np.linalg.norm(check.dR, axis=1), color=c, lw=1.6, label=name)
        fit = check.fit
        top.axvspan(*fit.window, color=c, alpha=0.04)
        bottom.semilogy(check.s, np.maximum(np.linalg.norm(check.dR - check.predicted, axis=1),
                                            1e-18), color=c, lw=1,
                        label=f"{name} - linear prediction")
        if check.sampled is not None:
            bottom.semilogy(check.s, np.maximum(np.linalg.norm(check.dR - check.sampled, axis=1),
                                                1e-18), color=c, lw=1, ls=":",
                            label=f"{name} - sampled (ZOH) prediction")
    first = analysis.checks[0]
    top.semilogy(first.s, np.linalg.norm(first.predicted, axis=1), "k--", lw=1,
                 label="python-control: linear closed loop, same initial state")
    top.set_ylabel("|$\\Delta$R| (m)")
    top.legend(fontsize=7)
    top.grid(True, lw=0.3, which="both")
    top.set_title(f"{analysis.scenario.name}: error against path length (shaded: fit windows)",
                  fontsize=10)
    bottom.set_xlabel("path length s (m)")
    bottom.set_ylabel("|$\\Delta$R$_{sim}$ - $\\Delta$R$_{pred}$| (m)")
    bottom.set_ylim(bottom=1e-14)
    bottom.legend(fontsize=7)
    bottom.grid(True, lw=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def step_stability_figure(analysis, path):
    """Predicted spectral radius and pole shift against Delta s, with measurements."""
    from .design import agreement_pole, pole_shift, spectral_radius

    plt = _pyplot()
    design, prediction = analysis.design, analysis.prediction
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.6))
    top = 2.0 * max(prediction.governing_limit, prediction.stability_limit)
    sweep = np.geomspace(1e-4 * prediction.stability_limit, top, 400)
    left.semilogx(sweep, [spectral_radius(design, d) for d in sweep], color="C0",
                  label="outer loop (ZOH prediction)")
    if prediction.agreement_gain > 0.0:
        left.semilogx(sweep, [abs(agreement_pole(prediction.agreement_gain, d)) for d in sweep],
                      color="C2",
                      label=f"CVT agreement loop, g = {prediction.agreement_gain:g} 1/m")
        left.axvline(prediction.agreement_limit, color="C2", ls=":", lw=1)
    left.axvline(prediction.stability_limit, color="C0", ls=":", lw=1)
    if analysis.measured_boundary is not None:
        left.axvspan(*analysis.measured_boundary, color="C3", alpha=0.25,
                     label="measured limit (bisection)")
    left.axhline(1.0, color="k", lw=0.6)
    markers = {"decays": ("o", "C1"), "grows": ("x", "C3"), "bounded": ("d", "C4")}
    shown = set()
    runs = [r for _, r in analysis.stability_runs + analysis.shift_runs] + analysis.boundary_runs
    for run in runs:
        marker, colour = markers[run.verdict]
        rho = run.spectral_radius
        if not np.isfinite(rho):
            continue
        left.semilogx(run.path_step, min(rho, 3.0), marker, color=colour, ms=8, mew=2,
                      label=(f"co-simulation: loop {run.verdict}"
                             if run.verdict not in shown else None))
        shown.add(run.verdict)
    first = True
    for _, run in analysis.stability_runs:
        if run.agreement_growth is not None:
            left.semilogx(run.path_step, min(run.agreement_growth, 3.0), "^", color="C2", ms=8,
                          mfc="none", mew=2,
                          label="measured growth of the wheel disagreement" if first else None)
            first = False
    left.set_ylim(0.0, 3.0)
    left.set_xlabel("path step $\\Delta s$ = $\\dot s$ h (m)")
    left.set_ylabel("spectral radius max|z| (1)")
    left.set_title("stability against step", fontsize=10)
    left.grid(True, lw=0.3, which="both")
    left.legend(fontsize=7, loc="upper left")
    shift_sweep = np.geomspace(1e-4, 0.999, 300) * prediction.stability_limit
    right.loglog(shift_sweep, [100.0 * pole_shift(design, d) for d in shift_sweep], color="C0",
                 label="predicted (ZOH)")
    right.axhline(100.0 * prediction.shift_threshold, color="k", lw=0.6)
    right.axvline(prediction.shift_limit, color="C0", ls=":", lw=1)
    lo, hi = analysis.scenario_path_steps
    right.axvspan(lo, max(hi, lo * 1.02), color="C1", alpha=0.2,
                  label=f"this scenario at h = {analysis.step_size:g} s")
    first = True
    for _, run in analysis.shift_runs + analysis.stability_runs:
        shift = run.pole_shift(design)
        if shift is not None and run.verdict == "decays" and np.isfinite(shift):
            right.loglog(run.path_step, 100.0 * shift, "s", mfc="none", color="C3", ms=7,
                         label="measured (poles fitted to co-simulation)" if first else None)
            first = False
    right.set_xlabel("path step $\\Delta s$ (m)")
    right.set_ylabel("pole shift max|log(z)/$\\Delta s$ - p|/|p| (%)")
    right.set_title("how far sampling moves the poles", fontsize=10)
    right.grid(True, lw=0.3, which="both")
    right.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{analysis.scenario.name}: sampled-data loop", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- report ------------------------------------------------------------------------------


def _pole_text(poles):
    parts = []
    for p in poles:
        p = complex(p)
        parts.append(f"{p.real:.4g}" if abs(p.imag) < 1e-12 else f"{p.real:.4g}{p.imag:+.4g}i")
    return ", ".join(parts)


def write_report(analysis, out_dir):
    """Write ``SCENARIO-analysis.md`` and its three figures into ``out_dir``.

    Returns
    -------
    pathlib.Path
        The report file.
    """
    from .design import agreement_pole, pole_shift, spectral_radius

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = analysis.scenario.name
    figures = {
        "poles": pole_map_figure(analysis, out / f"{name}-pole-map.png"),
        "decay": error_decay_figure(analysis, out / f"{name}-error-decay.png"),
        "steps": step_stability_figure(analysis, out / f"{name}-step-stability.png"),
    }
    design, prediction, built = analysis.design, analysis.prediction, analysis.built
    redundant = prediction.agreement_gain > 0.0
    controller = built.steering.path_following
    lo, hi = analysis.scenario_path_steps
    top_speed = hi / analysis.step_size
    lines = [
        f"# Outer-loop analysis: {name}",
        "",
        f"{analysis.scenario.description}  ",
        f"Cobot {built.kinematics.name} (task dimension n = {design.n}); operator speed "
        f"{built.operator.describe()} (m/s); {analysis.scenario.duration:g} s. "
        f"Generated by `cobot-fmi analyze` in {analysis.wall_time:.1f} s; every number below "
        "is computed or measured in that run.",
        "",
        "## 1. Design (python-control)",
        "",
        "Feedback linearisation leaves y'' = nu per axis, derivatives with respect to the "
        "travelled path length s; the outer loop is nu = -K [dR; dR'].",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| desired poles per axis (1/m) | {_pole_text(design.poles)} |",
        f"| placed poles of the {2 * design.n}-state chain (1/m) | "
        f"{_pole_text(design.closed_loop_poles)} |",
        f"| largest relative pole error | {design.pole_error:.2e} |",
        f"| K from control.{design.method} | k_p = {design.k_p:.12g} 1/m², "
        f"k_d = {design.k_d:.12g} 1/m (K = [k_p I, k_d I]) |",
        f"| gains_from_poles (runs in the FMUs) | k_p = {controller.k_p:.12g} 1/m², "
        f"k_d = {controller.k_d:.12g} 1/m |",
        f"| largest relative difference | {analysis.gain_error:.2e} |",
        "",
        "## 2. Does the nonlinear cobot follow the linear design?",
        "",
        "Simulated dR(s) against python-control's `initial_response` of the linear closed loop "
        "from the same initial state (dR(0) from the run, dR'(0) = T(0) - T_p(s_p0) s_p'(0) = "
        f"{_vector_text(initial_error_state(built)[1])}). The decay fit uses the design's modes "
        f"(structure '{design.structure}') over s from 0 to where |dR| falls below "
        f"{NOISE_FLOOR:g} of its peak.",
        "",
        "| engine | max \\|dR - linear\\| (m) | at s (m) | relative to \\|dR(0)\\| | "
        "fit window s (m) | fitted poles (1/m) | fitted decay rate (1/m) | designed (1/m) | "
        "rate error |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for check in analysis.checks:
        fit = check.fit
        engine = check.engine + (f", h = {check.step_size:g} s" if check.step_size else "")
        lines.append(
            f"| {engine} | {check.max_deviation:.3e} | {check.s_at_max_deviation:.3g} | "
            f"{check.max_deviation / check.initial_error:.2e} | "
            f"{fit.window[0]:.3g}-{fit.window[1]:.3g} | "
            f"{_pole_text(fit.poles)} | {fit.decay_rate:.5f} | {fit.design_decay_rate:.5f} | "
            f"{100 * fit.relative_error:.3f} % |")
    for check in analysis.checks:
        if check.sampled is not None:
            lines += ["", f"The co-simulation holds the controller's output for h = "
                      f"{check.step_size:g} s, i.e. Delta s = {_range_text(*check.path_steps)} m "
                      "of path. The zero-order-hold model of that "
                      f"(python-control's c2d, with the run's own Delta s at every step) predicts "
                      f"the co-simulated dR to {check.max_sampled_deviation:.3e} m, against "
                      f"{check.max_deviation:.3e} m for the continuous model."]
    lines += ["", f"![error decay]({figures['decay'].name})", "",
              "## 3. Sampled data: how large may Delta s = s_dot h be?", "",
              "`control.c2d(plant, Delta_s, 'zoh')` of the chain, closed with the same K; "
              "discrete poles z are eigenvalues of Phi - Gamma K, mapped back as "
              "log(z)/Delta s. 'Moved' means max_i |log(z_i)/Delta s - p_i| / |p_i| > "
              f"{prediction.shift_threshold:g} (poles matched to the design).", "",
              "| prediction | Delta s (m) |", "|---|---|",
              "| outer loop stable below (spectral radius < 1) | "
              f"{prediction.stability_limit:.4g} |",
              f"| poles move more than {100 * prediction.shift_threshold:g} % above | "
              f"{prediction.shift_limit:.4g} |"]
    if prediction.agreement_gain > 0.0:
        lines.append(f"| CVT agreement loop (g = {prediction.agreement_gain:g} 1/m, z = 1 - g "
                     f"Delta s) stable below | {prediction.agreement_limit:.4g} |")
    lines += [f"| governing stability limit ({prediction.governing_loop}) | "
              f"{prediction.governing_limit:.4g} |",
              f"| this scenario at h = {analysis.step_size:g} s | {_range_text(lo, hi)} |",
              f"| pole shift in this scenario (%) | "
              f"{_range_text(100 * pole_shift(design, lo), 100 * pole_shift(design, hi))} |",
              "", f"With operator speeds up to {top_speed:.3g} m/s the stability "
              "limit allows a communication step up to "
              f"{prediction.governing_limit / top_speed:.3g} s and the "
              f"{100 * prediction.shift_threshold:g} % limit one up to "
              f"{prediction.shift_limit / top_speed:.3g} s.", "",
              f"Measured with co-simulations of the scenario started {analysis.offset:g} m off the "
              "path (dR'(0) = 0) at a constant operator speed of 1 m/s, so Delta s = h: "
              "the discrete poles are fitted to the recorded dR by linear prediction (Prony) over "
              "the stretch where |dR| is neither at its floor nor beyond "
              f"{LINEAR_CAP:g} |dR(0)|; where that fit does not reproduce the samples (RMS "
              f"relative error above {PRONY_RESIDUAL:g}) the measured max|z| is the envelope "
              "exp(slope of log|dR| against s times Delta s), marked 'env.'.", "",
              "| Delta s (m) | x limit | outer loop max\\|z\\| predicted | measured (from dR) | "
              "outer-loop rate predicted (1/m) | measured (1/m) | pole shift predicted | "
              "measured | "
              + ("agreement \\|z\\| = \\|1 - g Delta s\\| | wheel disagreement: growth per step "
                 "measured (max) | " if redundant else "") + "loop measured |",
              "|---|---|---|---|---|---|---|---|---|" + ("---|---|" if redundant else "")]
    rows = ([(f, r, "stability") for f, r in analysis.stability_runs]
            + [(r.path_step / prediction.governing_limit, r, "bisection")
               for r in analysis.boundary_runs]
            + [(f, r, "shift") for f, r in analysis.shift_runs])
    for factor, run, kind in sorted(rows, key=lambda item: item[1].path_step):
        rho = spectral_radius(design, run.path_step)
        shift = run.pole_shift(design)
        limit = {"stability": "stability", "bisection": "stability (bisection)"}.get(
            kind, f"{100 * prediction.shift_threshold:g} % shift")
        verdict = run.verdict + (f" (co-simulation stopped: {run.failure})" if run.failure else "")
        if run.verdict == "bounded":
            verdict += f" (settles at {run.settled_error:.2g} m)"
        agreement = ""
        if redundant:
            growth = "-" if run.agreement_growth is None else f"{run.agreement_growth:.4f}"
            agreement = (f"{abs(agreement_pole(prediction.agreement_gain, run.path_step)):.4f} | "
                         f"{growth} ({run.wheel_disagreement:.2g}) | ")
        lines.append(
            f"| {run.path_step:.4g} | {factor:.3g} x {limit} | {rho:.4f} | "
            f"{run.spectral_radius:.4f}"
            f"{'' if run.poles is not None else ' (env.)'} | "
            f"{math.log(rho) / run.path_step:.4g} | {run.growth_rate:.4g} | "
            f"{100 * pole_shift(design, run.path_step):.1f} % | "
            f"{'-' if shift is None else f'{100 * shift:.1f} %'} | {agreement}{verdict} |")
    summary = []
    for verdict in ("decays", "bounded", "grows"):
        steps = sorted(r.path_step for _, r in analysis.stability_runs if r.verdict == verdict)
        if steps:
            summary.append(f"{verdict} at Delta s = " + ", ".join(f"{d:.4g}" for d in steps) + " m")
    if summary:
        lines.append("")
        lines.append("Measured near the path: the loop " + "; it ".join(summary) + ". Predicted "
                     f"stability limit {prediction.governing_limit:.4g} m "
                     f"({prediction.governing_loop}).")
    if analysis.measured_boundary is not None:
        lo_b, hi_b = analysis.measured_boundary
        lines += ["", f"Bisection with {len(analysis.boundary_runs)} more co-simulations puts the "
                  f"measured limit between Delta s = {lo_b:.4g} m (does not grow) and "
                  f"{hi_b:.4g} m (grows): {lo_b / prediction.governing_limit:.3g} to "
                  f"{hi_b / prediction.governing_limit:.3g} times the predicted "
                  f"{prediction.governing_limit:.4g} m."]
        for run in analysis.boundary_runs:
            if run.verdict == "bounded":
                lines.append(f"At {run.path_step:.4g} m |dR| stayed bounded without decaying "
                             f"below |dR(0)|/10 over {run.s[-1]:.3g} m of path; it settles "
                             f"at {run.settled_error:.2g} m.")
    lines += ["", "'Loop measured': 'decays' when |dR| over the last quarter of the run stays "
              f"below |dR(0)|/10; 'grows' when |dR| exceeds {GROWN:g} |dR(0)|, the co-simulation "
              "fails, or the wheel disagreement grows by more than a factor "
              f"{AGREEMENT_GROWTH:g} per step; 'bounded' otherwise. At large Delta s the fast "
              "discrete pole lies near z = 0, where log(z)/Delta s is very sensitive: the pole "
              "shifts there differ even where max|z| agrees.", "",
              f"![stability against step]({figures['steps'].name})", "",
              f"![pole map]({figures['poles'].name})", ""]
    report = out / f"{name}-analysis.md"
    report.write_text("\n".join(lines))
    return report


def _range_text(lo, hi):
    return f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g} to {hi:.3g}"


def _vector_text(v):
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


# -- command line ---------------------------------------------------------------------------


def _fmus_present(models_dir, architecture):
    from .cosim import fmu_names
    return all((Path(models_dir) / name).is_file()
               for name in ("Operator.fmu",) + fmu_names(architecture))


def command_analyze(args):
    """``cobot-fmi analyze``: write SCENARIO-analysis.md and figures for each scenario."""
    from .cli import resolve_scenarios
    from .master import SimulationError

    scenarios = resolve_scenarios(args.scenarios)
    models = Path(args.models)
    if not all(_fmus_present(models, s.architecture) for s in scenarios):
        from .fmi.build import build_all
        print(f"cobot-fmi analyze: FMUs missing in {models}; building them there", file=sys.stderr)
        build_all(models, progress=None)
    progress = (lambda message: print(message, file=sys.stderr)) if args.verbose else None
    for scenario in scenarios:
        try:
            analysis = analyze_scenario(scenario, models, step_size=args.step, progress=progress)
        except SimulationError as error:
            print(f"cobot-fmi: error: {scenario.name}: {error}", file=sys.stderr)
            return 1
        report = write_report(analysis, args.out)
        prediction = analysis.prediction
        fmi = analysis.checks[1]
        print(f"{scenario.name}: wrote {report}; FMI (h = {args.step:g} s) max |dR - linear| = "
              f"{fmi.max_deviation:.3g} m, decay rate {fmi.fit.decay_rate:.4g} vs "
              f"{fmi.fit.design_decay_rate:.4g} 1/m designed; stable for Delta s < "
              f"{prediction.governing_limit:.3g} m ({prediction.governing_loop})")
    return 0


def register_cli(subparsers):
    """Add ``analyze SCENARIO --out DIR [--models DIR] [--step H]`` to the CLI."""
    p = subparsers.add_parser(
        "analyze", help="check the outer-loop design against simulations (python-control)",
        description="Design the outer loop with python-control, compare the reference simulator "
                    "and the FMU co-simulation with the linear prediction, and predict and measure "
                    "the effect of the communication step. Writes DIR/SCENARIO-analysis.md and PNG "
                    "figures.")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                   help="a scenario name, 'all', or FILE.py:NAME")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--models", default="models",
                   help="directory with the FMUs; built there if missing (default: models)")
    p.add_argument("--step", type=float, default=0.001,
                   help="communication step h (s) of the co-simulation (default: 0.001)")
    p.add_argument("--verbose", action="store_true", help="report progress on stderr")
    p.set_defaults(func=command_analyze)
    return p
