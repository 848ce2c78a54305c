"""Check the outer-loop design on the simulated cobots, with python-control.

The paper's claim (section III-A) that pole placement on the linearised chain
y'' = nu decides how the nonlinear cobot approaches its path, made checkable for any
scenario (design notes: ``docs/analysis.md``):

* :mod:`.linearization`: the simulated dR(s) against the linear closed loop
  (:func:`check_linearization`);
* :mod:`.decay`: the decay rate fitted to a simulated |dR(s)| (:func:`fit_error_decay`);
* :mod:`.step_stability`: co-simulations at large steps near the path
  (:func:`measure_step`);
* :mod:`.scenario_analysis`: all of it for one scenario (:func:`analyze_scenario`);
* :mod:`.report` and :mod:`.figures`: ``SCENARIO-analysis.md`` and its figures
  (:func:`write_report`).

Units: path length s and errors dR in m, Delta s in m, poles and rates in 1/m.
"""

from .decay import NOISE_FLOOR, DecayFit, fit_error_decay, fit_window
from .figures import error_decay_figure, pole_map_figure, step_stability_figure
from .linearization import (GAIN_TOLERANCE, RESPONSE_GRID, LinearizationCheck,
                            check_linearization, communication_path_steps, design_for_scenario,
                            initial_error_state, linear_error_response, sampled_error_response)
from .report import write_report
from .scenario_analysis import ScenarioAnalysis, analyze_scenario, scenario_path_steps
from .step_stability import (AGREEMENT_GROWTH, GROWN, LINEAR_CAP, PRONY_RESIDUAL,
                             StepMeasurement, disagreement_growth, fit_discrete_poles,
                             measure_step, near_path_scenario)

__all__ = [
    "AGREEMENT_GROWTH", "GAIN_TOLERANCE", "GROWN", "LINEAR_CAP", "NOISE_FLOOR", "PRONY_RESIDUAL",
    "RESPONSE_GRID", "DecayFit", "LinearizationCheck", "ScenarioAnalysis", "StepMeasurement",
    "analyze_scenario", "check_linearization", "communication_path_steps", "design_for_scenario",
    "disagreement_growth", "error_decay_figure", "fit_discrete_poles", "fit_error_decay",
    "fit_window", "initial_error_state", "linear_error_response", "measure_step",
    "near_path_scenario", "pole_map_figure", "sampled_error_response", "scenario_path_steps",
    "step_stability_figure", "write_report",
]
