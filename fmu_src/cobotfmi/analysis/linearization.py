"""The simulated error dR(s) against the linear closed loop that python-control designs.

:func:`check_linearization` compares a run (reference simulator or FMU
co-simulation) with python-control's response of the linear closed loop from the same
initial state, and for a co-simulation with the zero-order-hold prediction too.

Units: path length s and errors dR in m, Delta s in m, gains in 1/m^2 and 1/m.
"""

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.interpolate import CubicSpline

from ..core.errors import CobotValueError, ControllerDesignError
from ..design import design_outer_loop, zoh_transition
from .decay import NOISE_FLOOR, DecayFit, fit_error_decay

#: Grid spacing (m) of python-control's response on a non-uniform s grid; the result
#: is interpolated to the samples with a cubic spline (error ~ 1e-13 m for |dR| ~ 1 m).
RESPONSE_GRID = 1e-3

#: Relative tolerance of python-control's K against gains_from_poles.
GAIN_TOLERANCE = 1e-12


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
