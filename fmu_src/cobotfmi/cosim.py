"""Run a scenario as a co-simulation of FMUs: Operator -> Cobot <-> Controller.

The system (Fig. 7 of the paper, split at its natural interfaces)::

    Operator.operator_speed ──► Cobot.operator_speed, Controller.operator_speed
    Cobot.R, Cobot.phi      ──► Controller.R, Controller.phi
    Controller.steering_rate ──► Cobot.steering_rate

:func:`scenario_system` turns a :class:`~cobotfmi.scenario.Scenario` into the
master's system description (the same data the TOML files in ``scenarios/`` hold),
:func:`system_toml` writes it as TOML, and :func:`simulate_fmi` runs it with the
project's master and returns the same columns as the reference simulator.
"""

import math
from pathlib import Path

import numpy as np

from .fmi.slaves import format_numbers, format_points
from .master import SystemDescription, run_system
from .results import SimulationResult

RECORDED = ["plant.R", "plant.phi", "controller.s_p", "controller.path_distance",
            "controller.s_p_prime", "plant.path_length", "operator.operator_speed",
            "controller.R_p", "controller.dR", "plant.T", "plant.wheel_disagreement",
            "controller.singularity_margin", "controller.steering_rate", "plant.u", "plant.q"]

#: master column -> SimulationResult column, for names that differ
RENAMED = {"path_length": "s"}


def fmu_names(architecture):
    """File names of an architecture's plant and controller FMUs."""
    return f"{architecture.name}Cobot.fmu", f"{architecture.name}Controller.fmu"


def controller_parameters(scenario, built):
    """The Controller FMU's parameter values for a scenario."""
    kin = built.kinematics
    n = kin.task_dimension
    params = dict(zip(kin.parameter_names, kin.parameters))
    path = dict(scenario.path)
    kind = path["type"]
    params["path_type"] = kind
    if kind == "line":
        params["path_point"] = [float(x) for x in path["point"]]
        params["path_direction"] = [float(x) for x in path["direction"]]
    elif kind in ("circle", "helix"):
        params["path_center"] = [float(x) for x in path["center"]]
        params["path_radius"] = float(path["radius"])
        if kind == "helix":
            params["path_rise_per_radian"] = float(path["rise_per_radian"])
        for k in (1, 2, 3):
            if f"axis{k}" in path:
                params[f"path_axis{k}"] = [float(x) for x in path[f"axis{k}"]]
    elif kind == "spline":
        params["path_waypoints"] = format_points(path["waypoints"])
        params["path_closed"] = bool(path.get("closed", False))
    poles = [complex(p) for p in scenario.poles]
    for i, pole in enumerate(poles, start=1):
        params[f"pole_{i}_real"] = pole.real
        params[f"pole_{i}_imag"] = pole.imag
    params["s_p_start_closest"] = scenario.s_p0 is None
    params["s_p_start"] = float(built.s_p0)
    params["s_p_prime_start_from_tangent"] = scenario.s_p_prime0 is None
    params["s_p_prime_start"] = float(built.s_p_prime0)
    params["agreement_gain"] = float(scenario.agreement_gain)
    params["steering_rate_limit"] = (0.0 if math.isinf(scenario.steering_rate_limit)
                                     else float(scenario.steering_rate_limit))
    params["singularity_threshold"] = float(scenario.singularity_threshold)
    assert n == len(params.get("path_point", params.get("path_center", [0] * n)))
    return params


def operator_parameters(spec):
    """The Operator FMU's parameter values for an operator specification."""
    spec = dict(spec)
    kind = spec.pop("type")
    if kind == "constant":
        return {"profile": "constant", "speed": float(spec.get("speed", 1.0))}
    if kind == "ramp":
        names = {"low": "ramp_low", "high": "ramp_high", "peak_time": "ramp_peak_time",
                 "end_time": "ramp_end_time"}
        return {"profile": "ramp", **{names[k]: float(v) for k, v in spec.items()}}
    if kind == "table":
        return {"profile": "table", "table_times": format_numbers(spec["times"]),
                "table_speeds": format_numbers(spec["speeds"])}
    raise ValueError(f"unknown operator type {kind!r}")


def scenario_system(scenario, step_size=0.001, output_interval=None, models_dir=None):
    """The master's :class:`~cobotfmi.master.SystemDescription` for a scenario.

    Parameters
    ----------
    scenario : Scenario
    step_size : float
        Communication step h (s).
    output_interval : float, optional
        Recording interval (s); default the scenario's (rounded to a multiple of h).
    models_dir : path-like, optional
        Where the FMUs are; relative FMU file names are resolved there.
    """
    built = scenario.build()
    plant_fmu, controller_fmu = fmu_names(scenario.architecture)
    interval = output_interval or scenario.output_interval
    interval = max(1, round(interval / step_size)) * step_size
    steps = round(scenario.duration / step_size)
    system = SystemDescription(name=scenario.name, stop_time=steps * step_size, step_size=step_size,
                               output_interval=interval, output_variables=list(RECORDED),
                               fmu_search_dirs=[Path(models_dir)] if models_dir else [])
    system.add_component("operator", "Operator.fmu", operator_parameters(scenario.operator))
    kin = built.kinematics
    plant = dict(zip(kin.parameter_names, kin.parameters))
    plant["R_start"] = [float(x) for x in built.R0]
    plant["phi_start"] = [float(x) for x in built.phi0]
    system.add_component("plant", plant_fmu, plant)
    system.add_component("controller", controller_fmu, controller_parameters(scenario, built))
    system.connect("operator.operator_speed", "plant.operator_speed")
    system.connect("operator.operator_speed", "controller.operator_speed")
    system.connect("plant.R", "controller.R")
    system.connect("plant.phi", "controller.phi")
    system.connect("controller.steering_rate", "plant.steering_rate")
    return system


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    return repr(value)


def system_toml(scenario, step_size=0.001, output_interval=None):
    """The scenario's system description as TOML text (the files in ``scenarios/``)."""
    system = scenario_system(scenario, step_size, output_interval)
    lines = [f"# {scenario.name}: {scenario.description}",
             "# Generated by `cobot-fmi export-system`; run with `cobot-fmi run-system FILE`.",
             "", "[system]", f"name = {_toml_value(system.name)}",
             f"step_size = {_toml_value(system.step_size)}",
             f"stop_time = {_toml_value(system.stop_time)}",
             f"output_interval = {_toml_value(system.output_interval)}", ""]
    for name, component in system.components.items():
        lines += [f"[components.{name}]", f"fmu = {_toml_value(str(component.fmu))}", "",
                  f"[components.{name}.parameters]"]
        lines += [f"{key} = {_toml_value(value)}" for key, value in component.parameters.items()]
        lines.append("")
    for connection in system.connections:
        lines += ["[[connections]]", f"from = {_toml_value(connection.source)}",
                  f"to = {_toml_value(connection.target)}", ""]
    lines += ["[output]", f"variables = {_toml_value(list(system.output_variables))}", ""]
    return "\n".join(lines)


def results_from_master(master_results, scenario_name):
    """Convert the master's results to a :class:`SimulationResult` with the reference
    simulator's column names (``path_length`` becomes ``s``)."""
    columns = [RENAMED.get(c, c) for c in master_results.columns]
    order = ["time", "R[", "phi[", "s_p", "path_distance", "s_p_prime", "s", "operator_speed",
             "R_p[", "dR[", "T[", "wheel_disagreement", "singularity_margin"]

    def rank(name):
        for i, key in enumerate(order):
            if name == key or (key.endswith("[") and name.startswith(key)):
                return i
        return len(order)

    permutation = sorted(range(len(columns)), key=lambda i: (rank(columns[i]), i))
    data = np.asarray(master_results.data)[:, permutation]
    result = SimulationResult([columns[i] for i in permutation], data, "fmi", scenario_name)
    result.wall_time = master_results.wall_time
    result.master = master_results
    return result


def simulate_fmi(scenario, models_dir="models", step_size=0.001, output_interval=None,
                 out_csv=None, quiet=True):
    """Run a scenario through the FMUs in ``models_dir`` with the project's master.

    Returns
    -------
    SimulationResult
        Columns as the reference simulator's (``s`` is the plant's ``path_length``).
    """
    system = scenario_system(scenario, step_size, output_interval, models_dir)
    master_results = run_system(system, out_csv=None, quiet=quiet, models_dir=models_dir)
    result = results_from_master(master_results, scenario.name)
    if out_csv is not None:
        result.write_csv(out_csv)
    return result
