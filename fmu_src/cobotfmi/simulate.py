"""Reference simulator: the whole closed loop of Fig. 7 as one ODE, solved by scipy.

State: configuration R (n), steering angles phi (p), the controller's s_p and s_p'
(dynamic extension), the travelled path length s, and with the integral outer loop
its state z (n, ``docs/integral.md``). With the operator speed s_dot(t):

    R_dot = T(R, phi) s_dot,   phi_dot = steering rates (controller),
    s_p_dot = s_p' s_dot,      s_p'_dot = s_p'' s_dot,      s_dot_travelled = |s_dot|,
    z_dot = |s_dot| dR (0 while the command is limited: conditional integration).

Solved with DOP853 at tight tolerances (rtol 1e-10 by default): the ground truth
for the co-simulation of the FMUs.

Under a plant perturbation (``Scenario.plant_perturbation``, docs/perturbations.md) the
plant moves along T_plant(R, phi + delta) s_dot, T_plant from the plant's own
architecture parameters (geometry error) and delta the sideslip, while the controller
evaluates its nominal model at the measured R_m = R + noise, phi_m = phi + noise. The
noise is the FMUs' (the same generator and step index), sampled at the communication
points t_k = k h and held over [t_k, t_k+1) (zero-order hold); the ODE is then solved
interval by interval, since its right-hand side jumps at every t_k.

Force-driven scenarios (``docs/force.md``) are one ODE on
(R, phi, w, W, D, s_p, s_p') with the operator force (the hand model too) evaluated
continuously; the mode switches of walls mode are solve_ivp events (terminal, the
integration restarts in the new mode): :func:`simulate_force_reference`.
:func:`simulate_components` runs the discrete co-simulation components in-process.
"""

import math
import time as _time

import numpy as np
from scipy.integrate import solve_ivp

from .core.errors import CobotValueError
from .core.force import free_body_turn_rate
from .core.walls import MODE_CONTACT, MODE_FREE, MODE_PATH, ModeDecision
from .results import FORCE_COLUMNS, SimulationResult, scenario_columns


def force_columns(n, p):
    """The columns of a force-driven result with n task and p steering coordinates
    (:data:`cobotfmi.results.FORCE_COLUMNS`, the one schema the FMU runs share)."""
    return scenario_columns(n, p, force_driven=True)


def _force_units():
    return {base: unit for base, _, unit, _ in FORCE_COLUMNS} | {"time": "s"}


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
    if getattr(scenario, "drive", "speed") == "force":
        return simulate_force_reference(scenario, rtol, atol, output_interval)
    built = scenario.build()
    if built.perturbation is not None and not built.perturbation.is_zero:
        return _simulate_perturbed(built, rtol, atol, output_interval, noise_step)
    kin, steering, operator = built.kinematics, built.steering, built.operator
    n, p = kin.task_dimension, kin.cvt_count
    orientation = {"T": built.T0}

    # The orientation of T is carried from one evaluation of rhs to the next, trial
    # points of rejected steps included: harmless while T turns by less than 90 degrees
    # between evaluations, which the tight tolerances guarantee.
    integral = steering.path_following.integral

    def rhs(t, y):
        R, phi = y[:n], y[n:n + p]
        s_dot = operator(t)
        out = steering.evaluate(R, phi, s_dot, y[n + p], y[n + p + 1], orientation["T"],
                                y[n + p + 3:] if integral else None)
        orientation["T"] = out.T
        dy = np.empty_like(y)
        dy[:n] = out.T * s_dot
        dy[n:n + p] = out.steering_rates
        dy[n + p] = out.s_p_rate
        dy[n + p + 1] = out.progress_ratio_rate
        dy[n + p + 2] = abs(s_dot)
        if integral:
            dy[n + p + 3:] = out.integral_rate
        return dy

    interval = output_interval or scenario.output_interval
    steps = int(round(scenario.duration / interval))
    grid = np.linspace(0.0, steps * interval, steps + 1)
    y0 = np.concatenate([built.R0, built.phi0, [built.s_p0, built.s_p_prime0, 0.0],
                         np.zeros(n if integral else 0)])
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

    integral = steering.path_following.integral

    def rhs(t, y):
        R, phi = y[:n], y[n:n + p]
        s_dot = operator(t)
        out = steering.evaluate(R + held["R"], phi + held["phi"], s_dot, y[n + p], y[n + p + 1],
                                orientation["T"], y[n + p + 3:] if integral else None)
        orientation["T"] = out.T
        T_plant = plant_kinematics.task_tangent(R, phi + sideslip, orientation["T_plant"]).T
        orientation["T_plant"] = T_plant
        dy = np.empty_like(y)
        dy[:n] = T_plant * s_dot
        dy[n:n + p] = out.steering_rates
        dy[n + p] = out.s_p_rate
        dy[n + p + 1] = out.progress_ratio_rate
        dy[n + p + 2] = abs(s_dot)
        if integral:
            dy[n + p + 3:] = out.integral_rate
        return dy

    interval = output_interval or scenario.output_interval
    steps = int(round(scenario.duration / interval))
    grid = np.linspace(0.0, steps * interval, steps + 1)
    y = np.concatenate([built.R0, built.phi0, [built.s_p0, built.s_p_prime0, 0.0],
                        np.zeros(n if integral else 0)])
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
    eps = 1e-9 * max(1.0, float(grid[-1]))  # grid points this close to a bound are on it
    for k in range(count):
        if noisy:
            held["R"], held["phi"] = disturbance.measure(np.zeros(n), np.zeros(p), k)
        low, high = bounds[k], bounds[k + 1]
        last = k == count - 1
        inside = grid[(grid >= low - eps) & ((grid <= high + eps) if last else (grid < high - eps))]
        if not high > low:
            continue
        at_low = np.abs(inside - low) <= eps
        at_high = np.abs(inside - high) <= eps
        dense = bool(np.any(~at_low & ~at_high))
        # first try the whole interval in one step (no initial-step search; the solver
        # shrinks the step if the tolerances ask for it). Not for the integral loop
        # without noise (one interval, the whole run): a first trial step of seconds
        # throws its trial points so far that T's carried orientation flips, and the
        # solver never recovers; it searches its first step instead.
        first = None if integral and not noisy else high - low
        solution = solve_ivp(rhs, (low, high), y, method="DOP853", rtol=rtol, atol=atol,
                             dense_output=dense, first_step=first)
        if not solution.success:
            raise CobotValueError(f"{scenario.name}: the reference integration failed at "
                                  f"t = {low:g} s: {solution.message}")
        end = solution.y[:, -1]
        for t, on_low, on_high in zip(inside, at_low, at_high):
            states.append(y if on_low else end if on_high else solution.sol(t))
        y = end
        evaluations += solution.nfev
    wall = _time.perf_counter() - started
    result = SimulationResult.from_states(built, grid, np.array(states), engine="reference")
    result.wall_time = wall
    result.evaluations = evaluations
    return result


def _never(t, y):
    """An event that never happens (keeps the event indices: 0 the release, 1 + j the
    contact with wall j)."""
    return 1.0


class _ForceDynamics:
    """The right-hand side of the force-driven loop in one mode (path, free, or contact
    with one wall), with T's orientation carried between evaluations."""

    def __init__(self, built):
        self.built = built
        kin = self.kinematics = built.kinematics
        self.n, self.p = kin.task_dimension, kin.cvt_count
        self.M, self.b = built.M, built.damping
        self.T = built.T0
        self.mode, self.wall = MODE_PATH if built.scenario.mode == "path" else MODE_FREE, -1

    def split(self, y):
        n, p = self.n, self.p
        return y[:n], y[n:n + p], y[n + p], y[n + p + 3], y[n + p + 4]

    def motion(self, t, y):
        """T, v and F at (t, y)."""
        R, phi, w, _, _ = self.split(y)
        T = self.kinematics.task_tangent(R, phi, self.T).T
        self.T = T
        v = w / math.sqrt(float(T @ (self.M * T)))
        return R, phi, T, v, self.built.operator(t, R, v * T)

    #: right-hand-side evaluations so far, and the most allowed
    evaluations, budget = 0, math.inf

    def __call__(self, t, y):
        self.evaluations += 1
        if self.evaluations > self.budget:
            raise _BudgetExceeded(t)
        built, n, p = self.built, self.n, self.p
        R, phi, T, v, F = self.motion(t, y)
        s = math.sqrt(float(T @ (self.M * T)))
        s_p, progress = y[n + p + 3], y[n + p + 4]
        dy = np.zeros_like(y)
        modes = built.wall_modes
        if modes is not None:
            dy[n:n + p] = self.wall_steering(R, phi, T, v, F).steering_rates
        elif self.mode == MODE_FREE:
            dy[n:n + p] = built.free_law.evaluate(R, phi, v, F, T).steering_rates
        else:
            out = built.steering.evaluate(R, phi, v, s_p, progress, T)
            dy[n:n + p] = out.steering_rates
            dy[n + p + 3] = out.s_p_rate
            dy[n + p + 4] = out.progress_ratio_rate
        TF = float(T @ F)
        dy[:n] = v * T
        dy[n + p] = (TF - self.b * v) / s
        dy[n + p + 1] = v * TF
        dy[n + p + 2] = self.b * v * v
        return dy

    def wall_steering(self, R, phi, T, v, F):
        """The walls-mode steering in the current mode (fixed between events)."""
        modes, law = self.built.wall_modes, self.built.free_law
        checks = [modes.check(j, R, T, phi, v, F, h_last=0.0) for j in range(len(modes.walls))]
        corner = (modes.corner_of(self.wall, R, T, phi, v, checks) if self.mode == MODE_CONTACT
                  else -1)
        decision = ModeDecision(self.mode, self.wall, 0.0, 0.0, False, False, 0, checks, corner)
        T_dot_free, _ = free_body_turn_rate(T, v, F, law.M, law.damping, law.caster_speed)
        disagreement = self.kinematics.task_tangent(R, phi, T).disagreement
        return modes.steering(decision, R, phi, v, T, T_dot_free, disagreement)

    def contact_event(self, j):
        """g(t, y) = max(d - d_trig, n_in.F - F_release/2), < 0 when wall j calls for
        contact (continuous: d_trig is taken at a_s clipped to >= 0, h_last = 0)."""
        modes = self.built.wall_modes

        def event(t, y):
            R, phi, T, v, F = self.motion(t, y)
            c = modes.check(j, R, T, phi, v, F, h_last=0.0)
            g = max(c.where.distance - c.trigger, c.inward_force - 0.5 * modes.release_force)
            if self.mode == MODE_CONTACT:  # a hand-over: more urgent than the wall in contact
                checks = [modes.check(k, R, T, phi, v, F, h_last=0.0)
                          for k in range(len(modes.walls))]
                now = checks[self.wall]
                g = max(g, (c.where.distance - c.trigger) - (now.where.distance - now.trigger))
                if modes.corner_of(self.wall, R, T, phi, v, checks) >= 0:
                    g = max(g, 1.0)  # a corner no turn can round: no hand-over
            return g
        event.terminal, event.direction = True, -1
        return event

    def release_event(self):
        """g(t, y) = F_release - n_in.F of the wall in contact (< 0: release)."""
        modes, j = self.built.wall_modes, self.wall

        def event(t, y):
            R, _, _, _, F = self.motion(t, y)
            return modes.release_force - float(modes.walls[j].locate(R).n_in @ F)
        event.terminal, event.direction = True, -1
        return event


class _BudgetExceeded(Exception):
    """The reference integration used up its evaluation budget at time t."""

    def __init__(self, t):
        super().__init__(t)
        self.t = t


def simulate_force_reference(scenario, rtol=1e-10, atol=1e-12, output_interval=None,
                             max_evaluations=400_000):
    """The reference simulator of a force-driven scenario.

    One ODE on (R, phi, w, W, D, s_p, s_p'), DOP853; in walls mode the mode switches
    of :class:`~cobotfmi.core.walls.WallModes` are terminal events (contact: wall j's
    max(d - d_trig, n_in.F - F_release/2) falls through 0; release: F_release - n_in.F
    falls through 0), and the integration restarts in the new mode, the wall law from
    the closest point with ds_p/ds_T = T.T_p. The mode is also decided once at t = 0.

    Under a steering-rate limit L the step is at most pi / (4 L): no trial stage turns a steering angle by more than 45 degrees, so the
    orientation of T carried between evaluations cannot flip in a rejected stage.
    A run that needs more than ``max_evaluations`` right-hand-side evaluations stops
    with a CobotValueError naming the time reached.

    Returns
    -------
    SimulationResult
        Columns :func:`force_columns`; attributes ``mode_switches`` (list of
        (time, mode_active, wall index)) and ``evaluations``.
    """
    built = scenario.build()
    if built.perturbation is not None and not built.perturbation.is_zero:
        raise CobotValueError(
            f"{scenario.name}: the reference engine does not apply plant perturbations to "
            f"force-driven scenarios; run it through the FMUs or the components "
            f"(docs/perturbations.md)")
    if built.steering is not None and built.steering.path_following.integral:
        raise CobotValueError(
            f"{scenario.name}: the reference engine runs the integral outer loop for "
            f"speed-driven scenarios only; run this force-driven one through the FMUs or the "
            f"components (docs/integral.md)")
    dyn = _ForceDynamics(built)
    dyn.budget = int(max_evaluations)
    kin, modes = built.kinematics, built.wall_modes
    n, p = dyn.n, dyn.p
    interval = output_interval or scenario.output_interval
    steps = int(round(scenario.duration / interval))
    grid = np.linspace(0.0, steps * interval, steps + 1)
    max_step = math.inf
    limit = scenario.steering_rate_limit
    if 0.0 < limit < math.inf:
        max_step = min(max_step, math.pi / (4.0 * limit))
    w0 = math.sqrt(float(built.T0 @ (built.M * built.T0))) * scenario.v_start
    s_p0 = built.s_p0 if built.s_p0 is not None else 0.0
    pr0 = built.s_p_prime0 if built.s_p_prime0 is not None else 0.0
    y = np.concatenate([built.R0, built.phi0, [w0, 0.0, 0.0, s_p0, pr0]])
    t, times, states, labels, switches, evaluations = 0.0, [], [], [], [], 0
    started = _time.perf_counter()
    if modes is not None:
        R, phi, T, v, F = dyn.motion(0.0, y)
        decision = modes.decide(R, T, phi, v, F)
        if decision.mode == MODE_CONTACT:
            modes.commit(decision)
            dyn.mode, dyn.wall = MODE_CONTACT, decision.wall
            y[n + p + 3], y[n + p + 4] = decision.s_p, decision.progress_ratio
            switches.append((0.0, MODE_CONTACT, decision.wall))
    while True:
        if modes is None:
            events = None
        elif dyn.mode == MODE_CONTACT:  # the release, and the hand-over to another wall
            events = [dyn.release_event()] + [dyn.contact_event(j) if j != dyn.wall else
                                              _never for j in range(len(modes.walls))]
        else:
            events = [_never] + [dyn.contact_event(j) for j in range(len(modes.walls))]
        remaining = grid[grid > t] if times else grid[grid >= t]
        try:
            solution = solve_ivp(dyn, (t, grid[-1]), y, method="DOP853", t_eval=remaining,
                                 rtol=rtol, atol=atol, events=events, max_step=max_step)
        except ValueError as error:  # an event scipy could not locate (a jump in g)
            raise CobotValueError(
                f"{scenario.name}: the reference integration stopped after t = {t:.9g} s: "
                f"locating a mode switch failed ({error})") from None
        except _BudgetExceeded as stop:
            raise CobotValueError(
                f"{scenario.name}: the reference integration stopped at t = {stop.t:.9g} s: "
                f"{dyn.evaluations} right-hand-side evaluations, the budget "
                f"max_evaluations = {max_evaluations} (a law it cannot integrate past there, "
                f"e.g. a switching steering rate)") from None
        if solution.status < 0:
            raise CobotValueError(f"{scenario.name}: the reference integration failed: "
                                  f"{solution.message}")
        evaluations += solution.nfev
        times.extend(solution.t.tolist())
        states.extend(solution.y.T)
        labels.extend([(dyn.mode, dyn.wall, modes.contact_count if modes else 0)] * solution.t.size)
        if solution.status == 0:
            break
        hit = next(k for k, te in enumerate(solution.t_events) if te.size)
        t, y = float(solution.t_events[hit][0]), solution.y_events[hit][0].copy()
        if hit == 0:
            modes.mode, modes.wall = MODE_FREE, -1
            dyn.mode, dyn.wall = MODE_FREE, -1
        else:
            modes.mode, modes.wall = MODE_CONTACT, hit - 1
            modes.contact_count += 1
            dyn.mode, dyn.wall = MODE_CONTACT, hit - 1
        switches.append((t, dyn.mode, dyn.wall))
        if t >= grid[-1]:
            break
    wall = _time.perf_counter() - started
    result = _force_result(built, dyn, np.array(times), np.array(states), labels, "reference")
    result.wall_time = wall
    result.evaluations = evaluations
    result.mode_switches = switches
    return result


def _force_result(built, dyn, time, states, labels, engine):
    """The :func:`force_columns` table from the ODE states and the mode of each sample."""
    kin, modes = built.kinematics, built.wall_modes
    n, p = dyn.n, dyn.p
    columns = force_columns(n, p)
    rows = np.empty((len(time), len(columns)))
    dyn.T = built.T0
    for k, (t, y, (mode, _, count)) in enumerate(zip(time, states, labels)):
        R, phi, T, v, F = dyn.motion(t, y)
        w, W, D = y[n + p], y[n + p + 1], y[n + p + 2]
        distance = (min(wall.locate(R).distance for wall in modes.walls) if modes is not None
                    else math.inf)
        rows[k] = np.concatenate([[t], R, phi, [v], v * T, [0.5 * w * w, W, D], F,
                                  [mode, distance, count], T])
    return SimulationResult(columns, rows, engine, built.scenario.name, _force_units())


def simulate_components(scenario, step=1e-3, output_interval=None):
    """A force-driven scenario through the discrete co-simulation components
    in-process (what the FMUs wrap), Gauss-Seidel in the order plant -> operator ->
    controller -> plant with communication step ``step`` (s).

    Returns
    -------
    SimulationResult
        Columns :func:`force_columns`, sampled every ``output_interval`` (default the
        scenario's); attribute ``mode_switches`` (list of (time, mode_active, wall)).
    """
    built = scenario.build()
    controller, plant, operator = built.components()
    kin = built.kinematics
    n, p = kin.task_dimension, kin.cvt_count
    steps = int(round(scenario.duration / step))
    every = max(1, int(round((output_interval or scenario.output_interval) / step)))
    rows, switches, mode = [], [], None
    columns = force_columns(n, p)
    for k in range(steps + 1):
        t = k * step
        operator.set_inputs(plant.R, plant.R_dot)
        F = operator.force
        controller.set_inputs(plant.R_measured, plant.phi_measured, plant.v, F)
        out = controller.output
        if out.mode_active != mode:
            if mode is not None:
                switches.append((t, out.mode_active, out.wall))
            mode = out.mode_active
        if k % every == 0:
            rows.append(np.concatenate([[t], plant.R, plant.phi, [plant.v], plant.R_dot,
                                        [plant.kinetic_energy, plant.work, plant.dissipation], F,
                                        [out.mode_active,
                                         out.wall_distance if math.isfinite(out.wall_distance) else 0.0,
                                         out.contact_count],   # the FMU's 0 without walls
                                        plant.T]))
        if k == steps:
            break
        plant.set_inputs(out.steering_rates, F)
        controller.advance(step)
        plant.advance(step)
        operator.advance(step)
    result = SimulationResult(columns, np.array(rows), "components", scenario.name, _force_units(),
                              step_size=step, n_steps=steps)
    result.mode_switches = switches
    return result
