"""Design and verification of the outer loop with integral action (docs/integral.md).

:func:`analyze_integral_loop` places the three poles with python-control
(:func:`cobotfmi.design.design_integral_loop`), predicts the sampled-data (ZOH)
stability limit on the path step Delta s (:func:`cobotfmi.design.predict_integral_stability_limit`)
and confirms it by bisection on the co-simulated loop (the near-path variant of the
scenario without its plant perturbation, :func:`~cobotfmi.analysis.step_stability.measure_step`).
It checks the pole placement on the simulated loop by fitting the slowest decay rate of
the error. Units: path length and Delta s in m, poles in 1/m.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import CobotValueError
from .step_stability import measure_step, near_path_scenario


@dataclass
class IntegralLoopAnalysis:
    """What :func:`analyze_integral_loop` found.

    Attributes
    ----------
    scenario : Scenario
    design : IntegralLoopDesign
    gain_error : float
        Largest |python-control gain - closed-form gain| (the FMUs' closed form).
    predicted_limit : float
        Delta s (m) at which the sampled loop's spectral radius reaches 1: the smaller of
        the integral outer loop's and (redundant cobots) the CVT agreement loop's 2 / g.
    outer_limit, agreement_limit : float
        The two (m); inf for no agreement loop.
    runs : list of StepMeasurement
        The co-simulations at factors of the prediction and of the bisection.
    measured_boundary : (float, float) or None
        The largest Delta s measured not to grow and the smallest measured to grow (m).
    fitted_rate, design_rate : float
        The slowest decay rate fitted on the simulated error at a small Delta s, and the
        designed one (1/m).
    """

    scenario: object
    design: object
    gain_error: float
    predicted_limit: float
    outer_limit: float = math.nan
    agreement_limit: float = math.inf
    runs: list = field(default_factory=list)
    measured_boundary: tuple | None = None
    fitted_rate: float = math.nan
    design_rate: float = math.nan

    def lines(self):
        """The report's lines (Markdown)."""
        d = self.design
        out = [f"### {self.scenario.name}: integral outer loop", "",
               f"- design: {d.describe()}; placed poles within {d.pole_error:.2g} (relative) of "
               f"the desired; python-control's gains equal the FMUs' closed form to "
               f"{self.gain_error:.2g}",
               f"- pole placement on the simulated loop: fitted slowest decay rate "
               f"{self.fitted_rate:.4g} 1/m against the designed {self.design_rate:.4g} 1/m",
               f"- sampled-data (ZOH) stability limit: predicted Delta s = "
               f"{self.predicted_limit:.4g} m (integral outer loop {self.outer_limit:.4g} m, "
               f"CVT agreement loop {self.agreement_limit:.4g} m)"]
        if self.measured_boundary is not None:
            lo, hi = self.measured_boundary
            out.append(f"- measured by bisection on the co-simulated loop: between {lo:.4g} and "
                       f"{hi:.4g} m ({lo / self.predicted_limit:.3f} to "
                       f"{hi / self.predicted_limit:.3f} of the prediction)")
        out += ["", "| Delta s (m) | / prediction | verdict | measured rate (1/m) |",
                "|---|---|---|---|"]
        for run in sorted(self.runs, key=lambda r: r.path_step):
            out.append(f"| {run.path_step:.4g} | {run.path_step / self.predicted_limit:.3f} | "
                       f"{run.verdict} | {run.growth_rate:.4g} |")
        return out


def analyze_integral_loop(scenario, models_dir, factors=(0.5, 0.9, 1.1, 1.5), bisections=6,
                          path_length=8.0, offset=0.01, say=lambda text: None):
    """Design, predict and measure the integral outer loop of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        With ``outer_loop = "integral"``; its plant perturbation is dropped for the
        measurements (the loop's own stability).
    models_dir : path-like
        FMUs to co-simulate.
    factors : sequence of float
        Delta s as fractions of the predicted limit to run first.
    bisections : int
        Bisection steps between the largest stable and the smallest growing run.

    Returns
    -------
    IntegralLoopAnalysis
    """
    from ..core.controller import integral_gains_from_poles
    from ..design import design_integral_loop, predict_integral_stability_limit
    if scenario.outer_loop != "integral":
        raise CobotValueError(f"{scenario.name}: outer_loop = {scenario.outer_loop!r}; the "
                              f"integral-loop analysis needs 'integral'")
    built = scenario.build()
    design = design_integral_loop(scenario.poles, built.kinematics.task_dimension)
    closed_form = np.array(integral_gains_from_poles(scenario.poles))
    gain_error = float(np.abs(design.axis_gain[0] - closed_form).max())
    outer = predict_integral_stability_limit(design)
    agreement = math.inf
    if built.kinematics.redundant and scenario.agreement_gain > 0.0:
        agreement = 2.0 / scenario.agreement_gain  # |1 - g Delta s| < 1 (design.agreement_pole)
    limit = min(outer, agreement)
    analysis = IntegralLoopAnalysis(scenario, design, gain_error, limit, outer, agreement,
                                    design_rate=design.decay_rate)
    nominal = dataclasses.replace(scenario, plant_perturbation=None)
    near = near_path_scenario(nominal, offset=offset, speed=1.0, built=nominal.build())
    say(f"{scenario.name}: decay fit at Delta s = 1 mm")
    analysis.fitted_rate = _fitted_slowest_rate(near, models_dir)
    for factor in factors:
        say(f"{scenario.name}: near-path co-simulation at Delta s = {factor * limit:.4g} m")
        analysis.runs.append(measure_step(near, models_dir, factor * limit, path_length))
    lower = max((r.path_step for r in analysis.runs if r.verdict != "grows"), default=None)
    upper = min((r.path_step for r in analysis.runs if r.verdict == "grows"), default=None)
    if lower is not None and upper is not None and lower < upper:
        for _ in range(bisections):
            middle = 0.5 * (lower + upper)
            say(f"{scenario.name}: bisecting at Delta s = {middle:.4g} m")
            run = measure_step(near, models_dir, middle, path_length)
            if run.verdict == "bounded":
                run = measure_step(near, models_dir, middle, 4.0 * path_length)
            analysis.runs.append(run)
            if run.verdict == "grows":
                upper = middle
            else:
                lower = middle
        analysis.measured_boundary = (lower, upper)
    return analysis


def _fitted_slowest_rate(near, models_dir, step_size=0.001, path_length=8.0):
    """The decay rate p (1/m) fitted to the simulated error with the modes of a triple
    pole, dR . u = e^{p s} (c0 + c1 s + c2 s^2) (u the direction of dR(0)): variable
    projection (c linear for each p, p by a bounded scalar search) on residuals relative
    to |dR|, over the samples from s = 0 until |dR| falls below 1e-6 of its start."""
    from scipy.optimize import minimize_scalar
    from ..cosim import simulate_fmi
    run = dataclasses.replace(near, duration=path_length / float(near.operator["speed"]))
    result = simulate_fmi(run, models_dir, step_size=step_size, output_interval=step_size)
    s, dR = np.asarray(result["s"]), np.asarray(result.vector("dR"))
    u = dR[0] / np.linalg.norm(dR[0])
    e = dR @ u
    below = np.nonzero(np.abs(dR).max(axis=1) < 1e-6 * np.linalg.norm(dR[0]))[0]
    end = int(below[0]) if below.size else len(s)
    s, e = s[:end], e[:end]
    weight = 1.0 / np.maximum(np.abs(e), 1e-3 * np.abs(e[0]))

    def residual(p):
        basis = np.exp(p * s)[:, None] * np.column_stack([np.ones_like(s), s, s * s])
        c, *_ = np.linalg.lstsq(basis * weight[:, None], e * weight, rcond=None)
        return float(np.sum(((basis @ c - e) * weight) ** 2))
    return float(minimize_scalar(residual, bounds=(-20.0, -0.05), method="bounded",
                                 options={"xatol": 1e-10}).x)
