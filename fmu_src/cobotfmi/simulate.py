"""Reference simulator: the whole closed loop of Fig. 7 as one ODE, solved by scipy.

State: configuration R (n), steering angles phi (p), the controller's s_p and s_p'
(dynamic extension), and the travelled path length s. With the operator speed
s_dot(t):

    R_dot = T(R, phi) s_dot,   phi_dot = steering rates (controller),
    s_p_dot = s_p' s_dot,      s_p'_dot = s_p'' s_dot,      s_dot_travelled = |s_dot|.

Solved with DOP853 at tight tolerances (rtol 1e-10 by default): the ground truth
for the co-simulation of the FMUs.

Under a plant perturbation (``Scenario.plant_perturbation``, docs/perturbations.md) the
plant moves along T_plant(R, phi + delta) s_dot, T_plant from the plant's own
architecture parameters (geometry error) and delta the sideslip, while the controller
evaluates its nominal model at the measured R_m = R + noise, phi_m = phi + noise. The
noise is the FMUs' (the same generator and step index), sampled at the communication
points t_k = k h and held over [t_k, t_k+1) (zero-order hold); the ODE is then solved
interval by interval, since its right-hand side jumps at every t_k.
"""

import math
import time as _time

import numpy as np
from scipy.integrate import solve_ivp

from .core.errors import CobotValueError
from .results import SimulationResult


def simulate_reference(scenario, rtol=1e-10, atol=1e-12, output_interval=None,
                       noise_step=0.001):
    """Simulate a scenario on the reference simulator.

    Parameters
    ----------
    scenario : Scenario
    rtol, atol : float
        Integration tolerances.
    output_interval : float, optional
        Sampling interval of the result (s); default the scenario's.
    noise_step : float
        Under sensor noise: the communication step h (s) at whose points the noise is
        sampled and held (the FMUs draw one sample per communication step).

    Returns
    -------
    SimulationResult
        Its R and phi are the plant's true ones; its T is the controller's nominal
        T(R, phi).
    """
    built = scenario.build()
    if built.perturbation is not None and not built.perturbation.is_zero:
        return _simulate_perturbed(built, rtol, atol, output_interval, noise_step)
    kin, steering, operator = built.kinematics, built.steering, built.operator
    n, p = kin.task_dimension, kin.cvt_count
    orientation = {"T": built.T0}

    # The orientation of T is carried from one evaluation of rhs to the next, trial
    # points of rejected steps included: harmless while T turns by less than 90 degrees
    # between evaluations, which the tight tolerances guarantee.
    def rhs(t, y):
        R, phi = y[:n], y[n:n + p]
        s_dot = operator(t)
        out = steering.evaluate(R, phi, s_dot, y[n + p], y[n + p + 1], orientation["T"])
        orientation["T"] = out.T
        dy = np.empty_like(y)
        dy[:n] = out.T * s_dot
        dy[n:n + p] = out.steering_rates
        dy[n + p] = out.s_p_rate
        dy[n + p + 1] = out.progress_ratio_rate
        dy[n + p + 2] = abs(s_dot)
        return dy

    interval = output_interval or scenario.output_interval
    steps = int(round(scenario.duration / interval))
    grid = np.linspace(0.0, steps * interval, steps + 1)
    y0 = np.concatenate([built.R0, built.phi0, [built.s_p0, built.s_p_prime0, 0.0]])
    started = _time.perf_counter()
    solution = solve_ivp(rhs, (0.0, grid[-1]), y0, method="DOP853", t_eval=grid, rtol=rtol,
                         atol=atol)
    if not solution.success:
        raise CobotValueError(f"{scenario.name}: the reference integration failed: "
                              f"{solution.message}")
    states = solution.y.T
    evaluations = solution.nfev
    wall = _time.perf_counter() - started
    result = SimulationResult.from_states(built, grid, states, engine="reference")
    result.wall_time = wall
    result.evaluations = evaluations
    return result


def _simulate_perturbed(built, rtol, atol, output_interval, noise_step):
    """simulate_reference under a plant perturbation (see the module docstring)."""
    scenario = built.scenario
    kin, steering, operator = built.kinematics, built.steering, built.operator
    plant_kinematics = built.plant_kinematics or kin
    disturbance = built.perturbation.disturbance()
    n, p = kin.task_dimension, kin.cvt_count
    sideslip = np.zeros(p) if disturbance is None or disturbance.sideslip is None \
        else disturbance.sideslip
    orientation = {"T": built.T0, "T_plant": plant_kinematics.task_tangent(
        built.R0, built.phi0 + sideslip).T}
    held = {"R": np.zeros(n), "phi": np.zeros(p)}  # the noise of the current interval

    def rhs(t, y):
        R, phi = y[:n], y[n:n + p]
        s_dot = operator(t)
        out = steering.evaluate(R + held["R"], phi + held["phi"], s_dot, y[n + p], y[n + p + 1],
                                orientation["T"])
        orientation["T"] = out.T
        T_plant = plant_kinematics.task_tangent(R, phi + sideslip, orientation["T_plant"]).T
        orientation["T_plant"] = T_plant
        dy = np.empty_like(y)
        dy[:n] = T_plant * s_dot
        dy[n:n + p] = out.steering_rates
        dy[n + p] = out.s_p_rate
        dy[n + p + 1] = out.progress_ratio_rate
        dy[n + p + 2] = abs(s_dot)
        return dy

    interval = output_interval or scenario.output_interval
    steps = int(round(scenario.duration / interval))
    grid = np.linspace(0.0, steps * interval, steps + 1)
    y = np.concatenate([built.R0, built.phi0, [built.s_p0, built.s_p_prime0, 0.0]])
    noisy = disturbance is not None and disturbance.sensor_noise is not None
    if noisy:
        if not (noise_step > 0.0 and math.isfinite(noise_step)):
            raise CobotValueError(f"noise_step must be a positive time in s, got {noise_step}")
        count = max(1, int(math.ceil(grid[-1] / noise_step - 1e-9)))
        bounds = np.minimum(np.arange(count + 1) * noise_step, grid[-1])
    else:
        count, bounds = 1, np.array([0.0, grid[-1]])
    started = _time.perf_counter()
    states, evaluations = [], 0
    for k in range(count):
        if noisy:
            held["R"], held["phi"] = disturbance.measure(np.zeros(n), np.zeros(p), k)
        low, high = bounds[k], bounds[k + 1]
        last = k == count - 1
        inside = grid[(grid >= low) & ((grid <= high) if last else (grid < high))]
        if high <= low:
            continue
        solution = solve_ivp(rhs, (low, high), y, method="DOP853", rtol=rtol, atol=atol,
                             dense_output=True)
        if not solution.success:
            raise CobotValueError(f"{scenario.name}: the reference integration failed at "
                                  f"t = {low:g} s: {solution.message}")
        if inside.size:
            states.extend(solution.sol(inside).T)
        y = solution.y[:, -1]
        evaluations += solution.nfev
    wall = _time.perf_counter() - started
    result = SimulationResult.from_states(built, grid, np.array(states), engine="reference")
    result.wall_time = wall
    result.evaluations = evaluations
    return result

