"""Reference simulator: the whole closed loop of Fig. 7 as one ODE, solved by scipy.

State: configuration R (n), steering angles phi (p), the controller's s_p and s_p'
(dynamic extension), and the travelled path length s. With the operator speed
s_dot(t):

    R_dot = T(R, phi) s_dot,   phi_dot = steering rates (controller),
    s_p_dot = s_p' s_dot,      s_p'_dot = s_p'' s_dot,      s_dot_travelled = |s_dot|.

Solved with DOP853 at tight tolerances (rtol 1e-10 by default): the ground truth
for the co-simulation of the FMUs.
"""

import time as _time

import numpy as np
from scipy.integrate import solve_ivp

from .core.errors import CobotValueError
from .results import SimulationResult


def simulate_reference(scenario, rtol=1e-10, atol=1e-12, output_interval=None):
    """Simulate a scenario on the reference simulator.

    Parameters
    ----------
    scenario : Scenario
    rtol, atol : float
        Integration tolerances.
    output_interval : float, optional
        Sampling interval of the result (s); default the scenario's.

    Returns
    -------
    SimulationResult
    """
    built = scenario.build()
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
