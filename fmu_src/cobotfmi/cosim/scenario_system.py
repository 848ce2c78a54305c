"""A scenario as a system of FMUs: Operator -> Cobot <-> Controller.

The system (Fig. 7 of the paper, split at its natural interfaces)::

    Operator.operator_speed ──► Cobot.operator_speed, Controller.operator_speed
    Cobot.R, Cobot.phi      ──► Controller.R, Controller.phi
    Controller.steering_rate ──► Cobot.steering_rate

A force-driven scenario (``drive = "force"``)::

    Operator.operator_force[k] ──► Cobot.operator_force[k], Controller.operator_force[k]
    Cobot.R[k], Cobot.R_dot[k] ──► Operator.R[k], Operator.R_dot[k]   (the hand)
    Cobot.v                    ──► Controller.operator_speed
    Cobot.R, Cobot.phi         ──► Controller.R, Controller.phi
    Controller.steering_rate   ──► Cobot.steering_rate

The Cobot's outputs depend on its state only, the Operator's force directly on R and
R_dot, the Controller's steering rates directly on all its inputs: the evaluation
order is Cobot -> Operator -> Controller, without an algebraic loop.

:func:`scenario_system` turns a :class:`~cobotfmi.scenario.Scenario` into a
:class:`~cobotfmi.cosim.description.SystemDescription` (the data the TOML files
in ``scenarios/`` hold), :func:`system_toml` writes it as TOML, and
:func:`simulate_fmi` runs it with the engine, with the reference simulator's
column names.  :func:`controller_parameters` and :func:`operator_parameters`
map a scenario to FMU parameter values.
"""

import math
import re
from pathlib import Path

from ..core import parameters as fmu_parameters
from ..fmi.build import fmu_names
from ..results import recorded_variables, renamed_columns
from .description import SystemDescription
from .engine import run_system

#: ``component.variable`` names a scenario's system records, in column order.
RECORDED = recorded_variables()


def fmus_present(models_dir, architecture):
    """Whether ``models_dir`` holds the Operator FMU and an architecture's Cobot and Controller FMUs."""
    return all((Path(models_dir) / name).is_file() for name in ("Operator.fmu",) + fmu_names(architecture))


def controller_settings(scenario):
    """The :class:`~cobotfmi.core.parameters.ControllerSettings` of a scenario (see
    :meth:`cobotfmi.scenario.Scenario.controller_settings`)."""
    return scenario.controller_settings()


def controller_parameters(scenario, built):
    """The Controller FMU's parameter values for a scenario."""
    return fmu_parameters.controller_parameters(
        fmu_parameters.architecture_parameters(built.kinematics), controller_settings(scenario),
        (built.s_p0, built.s_p_prime0))


def operator_parameters(spec):
    """The Operator FMU's parameter values for an operator specification."""
    return fmu_parameters.operator_parameters(spec)


def is_force_driven(scenario):
    """Whether the operator drives the scenario's cobot by a force."""
    return getattr(scenario, "drive", "speed") == "force"


def drive_settings(scenario):
    """The plant's :class:`~cobotfmi.core.parameters.DriveSettings` of a scenario."""
    default = fmu_parameters.DriveSettings()
    return fmu_parameters.DriveSettings(
        **{name: getattr(scenario, name, getattr(default, name))
           for name in fmu_parameters.DRIVE_PARAMETERS})


def plant_parameters(scenario, built):
    """The Cobot FMU's parameter values for a scenario."""
    return fmu_parameters.plant_parameters(
        fmu_parameters.architecture_parameters(built.kinematics), built.R0, built.phi0,
        drive_settings(scenario), getattr(built, "perturbation", None))


def recorded(scenario, n):
    """``component.variable`` names a scenario's system records, in column order."""
    return recorded_variables(n, force_driven=True) if is_force_driven(scenario) else list(RECORDED)


def unused_inputs(scenario, n):
    """Component -> the constant 0 values of the inputs the scenario's system does not
    connect (every input of a system is connected or given a constant): in a
    speed-driven system the force inputs and the hand's R, R_dot; in a force-driven one
    the plant's operator_speed and the hand's inputs beyond the task dimension n."""
    size = fmu_parameters.OPERATOR_FORCE_SIZE
    if not is_force_driven(scenario):
        return {"operator": {"R": [0.0] * size, "R_dot": [0.0] * size},
                "plant": {"operator_force": [0.0] * n},
                "controller": {"operator_force": [0.0] * n}}
    return {"operator": {f"{base}[{k}]": 0.0 for base in ("R", "R_dot")
                         for k in range(n + 1, size + 1)},
            "plant": {"operator_speed": 0.0}, "controller": {}}


def scenario_system(scenario, step_size=0.001, output_interval=None, models_dir=None, kind="cs"):
    """The :class:`~cobotfmi.cosim.description.SystemDescription` for a scenario.

    Parameters
    ----------
    scenario : Scenario
    step_size : float
        Communication step h (s).
    output_interval : float, optional
        Recording interval (s); default the scenario's (rounded to a multiple of h).
    models_dir : path-like, optional
        Where the FMUs are; relative FMU file names are resolved there.
    kind : {"cs", "me"} or dict
        FMI kind of every component, or component name -> kind ("me": the native FMUs'
        model exchange, integrated together by one solver).
    """
    built = scenario.build()
    plant_fmu, controller_fmu = fmu_names(scenario.architecture)
    n = built.kinematics.task_dimension
    interval = output_interval or scenario.output_interval
    interval = max(1, round(interval / step_size)) * step_size
    steps = round(scenario.duration / step_size)
    system = SystemDescription(name=scenario.name, stop_time=steps * step_size, step_size=step_size,
                               output_interval=interval, output_variables=recorded(scenario, n),
                               fmu_search_dirs=[Path(models_dir)] if models_dir else [])
    unused = unused_inputs(scenario, n)
    system.add_component("operator", "Operator.fmu", operator_parameters(scenario.operator),
                         unused["operator"])
    system.add_component("plant", plant_fmu, plant_parameters(scenario, built), unused["plant"])
    system.add_component("controller", controller_fmu, controller_parameters(scenario, built),
                         unused["controller"])
    for name, component in system.components.items():
        component.kind = kind.get(name, "cs") if isinstance(kind, dict) else kind
    if is_force_driven(scenario):
        for k in range(1, n + 1):
            system.connect(f"operator.operator_force[{k}]", f"plant.operator_force[{k}]")
            system.connect(f"operator.operator_force[{k}]", f"controller.operator_force[{k}]")
            system.connect(f"plant.R[{k}]", f"operator.R[{k}]")
            system.connect(f"plant.R_dot[{k}]", f"operator.R_dot[{k}]")
        system.connect("plant.v", "controller.operator_speed")
    else:
        system.connect("operator.operator_speed", "plant.operator_speed")
        system.connect("operator.operator_speed", "controller.operator_speed")
    # with sensor noise the controller sees the measured outputs (docs/perturbations.md)
    noisy = built.perturbation is not None and built.perturbation.sensor_noise is not None
    measured = "_measured" if noisy else ""
    system.connect(f"plant.R{measured}", "controller.R")
    system.connect(f"plant.phi{measured}", "controller.phi")
    system.connect("controller.steering_rate", "plant.steering_rate")
    return system


def _toml_key(key):
    """A TOML key: bare if it can be, else quoted (``"R[3]"``)."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _toml_value(key)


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


def system_toml(scenario, step_size=0.001, output_interval=None, kind="cs"):
    """The scenario's system description as TOML text (the files in ``scenarios/``)."""
    system = scenario_system(scenario, step_size, output_interval, kind=kind)
    lines = [f"# {scenario.name}: {scenario.description}",
             "# Generated by `cobot-fmi export-system`; run with `cobot-fmi run-system FILE`.",
             "", "[system]", f"name = {_toml_value(system.name)}",
             f"step_size = {_toml_value(system.step_size)}",
             f"stop_time = {_toml_value(system.stop_time)}",
             f"output_interval = {_toml_value(system.output_interval)}", ""]
    for name, component in system.components.items():
        lines += [f"[components.{name}]", f"fmu = {_toml_value(str(component.fmu))}"]
        if component.kind != "cs":
            lines.append(f"kind = {_toml_value(component.kind)}")
        lines += ["", f"[components.{name}.parameters]"]
        lines += [f"{_toml_key(key)} = {_toml_value(value)}"
                  for key, value in component.parameters.items()]
        lines.append("")
        if component.inputs:
            lines.append(f"[components.{name}.inputs]")
            lines += [f"{_toml_key(key)} = {_toml_value(value)}"
                      for key, value in component.inputs.items()]
            lines.append("")
    for connection in system.connections:
        lines += ["[[connections]]", f"from = {_toml_value(connection.source)}",
                  f"to = {_toml_value(connection.target)}", ""]
    lines += ["[output]", f"variables = {_toml_value(list(system.output_variables))}", ""]
    return "\n".join(lines)


def simulate_fmi(scenario, models_dir="models", step_size=0.001, output_interval=None,
                 out_csv=None, quiet=True, kind="cs", tolerance=1e-10):
    """Run a scenario through the FMUs in ``models_dir`` with the engine.

    The CSV file ``out_csv`` (if given) is written while the engine steps.

    Returns
    -------
    SimulationResult
        Columns as the reference simulator's (``s`` is the plant's ``path_length``),
        then the FMU-only variables of :data:`~cobotfmi.results.FMU_ONLY_VARIABLES`.
    """
    system = scenario_system(scenario, step_size, output_interval, models_dir, kind=kind)
    return run_system(system, out_csv=out_csv, quiet=quiet, models_dir=models_dir,
                      column_names=renamed_columns(), tolerance=tolerance)
