"""All checks of one scenario: design, linearisation, and the sampled loop at large steps."""

import math
import time
from dataclasses import dataclass, field

from ..cosim import simulate_fmi
from ..design import predict_sampled_data
from ..simulate import simulate_reference
from .linearization import check_linearization, communication_path_steps, design_for_scenario
from .step_stability import measure_step, near_path_scenario


@dataclass
class ScenarioAnalysis:
    """Everything :func:`~cobotfmi.analysis.report.write_report` reports for one scenario.

    Attributes
    ----------
    scenario, built : Scenario, BuiltScenario
    design : OuterLoopDesign
    gain_error : float
        python-control's K against ``gains_from_poles`` (relative, 1).
    prediction : SampledDataPrediction
    checks : list of LinearizationCheck
        The reference run's, then the FMU co-simulation's.
    step_size : float
        h (s) of that co-simulation.
    scenario_path_steps : (float, float)
        Smallest and largest Delta s of the scenario at h (m).
    stability_runs, shift_runs : list of (float, StepMeasurement)
        Near-path runs at multiples of the stability and of the pole-shift limit.
    boundary_runs : list of StepMeasurement
        The bisection's runs; ``measured_boundary`` (m) the bracket they leave.
    offset, path_length : float
        |dR(0)| and path length of the near-path runs (m).
    wall_time : float
        Time taken by :func:`analyze_scenario` (s).
    """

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
    say = progress or (lambda message: None)
    started = time.perf_counter()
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
    _bisect_boundary(analysis, near, models_dir, bisections, say)
    for factor in shift_factors:
        h = factor * prediction.shift_limit
        say(f"{scenario.name}: near-path co-simulation at Delta s = {h:.4g} m")
        analysis.shift_runs.append((factor, measure_step(near, models_dir, h, path_length)))
    analysis.wall_time = time.perf_counter() - started
    return analysis


def _bisect_boundary(analysis, near, models_dir, bisections, say):
    """Bisect between the largest Delta s at which the stability runs did not grow and
    the smallest at which they grew; sets ``boundary_runs`` and ``measured_boundary``."""
    lower = max((r.path_step for _, r in analysis.stability_runs if r.verdict != "grows"),
                default=None)
    upper = min((r.path_step for _, r in analysis.stability_runs if r.verdict == "grows"),
                default=None)
    if lower is None or upper is None or lower >= upper:
        return
    name, path_length = analysis.scenario.name, analysis.path_length
    for _ in range(bisections):
        middle = 0.5 * (lower + upper)
        say(f"{name}: bisecting the measured boundary at Delta s = {middle:.4g} m")
        run = measure_step(near, models_dir, middle, path_length)
        if run.verdict == "bounded":  # undecided: travel four times as far
            run = measure_step(near, models_dir, middle, 4.0 * path_length)
        analysis.boundary_runs.append(run)
        if run.verdict == "grows":
            upper = middle
        else:  # decays, or stays bounded: the loop itself is stable
            lower = middle
    analysis.measured_boundary = (lower, upper)
