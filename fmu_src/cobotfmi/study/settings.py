"""Study settings: what a sweep may vary, addressed by name, and applying them to a scenario.

A *setting* is a name and a value. Names are of three kinds:

Scenario fields, with a path into their value
    Any field of :class:`~cobotfmi.scenario.Scenario` (found from the dataclass at run
    time, so fields added later, such as ``plant_perturbation``, are sweepable as soon as
    they exist) except ``name``, ``architecture``, ``description`` and ``figures``,
    followed by ``.key`` into a dict or a dataclass and ``[i]`` (0-based) into a list:
    ``poles``, ``duration``, ``operator.speed``, ``parameters.rho``, ``R0[0]``,
    ``phi0[2]``, ``plant_perturbation.rho``. Dataclass attributes are checked against the
    dataclass's fields; dict keys and list values are checked by building the scenario
    (:meth:`~cobotfmi.scenario.Scenario.build` refuses unknown path, operator and
    parameter keys).
Run settings (how the case is simulated, not what)
    ``step_size`` (communication step h, s), ``backend`` (``"pythonfmu"`` or
    ``"native"``), ``engine`` (``"fmi"``: the FMUs through the project's engine,
    ``"reference"``: the reference simulator), ``time_limit`` (s of wall time a case may
    run before it is recorded as ``timed out``; default :func:`default_time_limit`).
Derived settings (mapped onto scenario fields)
    ``damping`` and ``natural_rate`` (zeta, 1, and omega, 1/m; always together): the
    poles of lambda^2 + 2 zeta omega lambda + omega^2 (:func:`cobotfmi.design.poles_from_damping`);
    ``offset`` (m): the scenario started ``offset`` off its path at its reference point,
    heading along the path at constant operator speed
    (:func:`cobotfmi.analysis.step_stability.near_path_scenario`; applied before every
    other setting, so ``operator.speed`` then sets the speed); ``heading`` (rad): the
    initial direction of motion in the x-y plane: T(0) = (cos, sin) for a 2-D task
    space, every steering angle = heading otherwise (all wheels parallel).

Model error
    ``plant_offset.NAME`` (NAME an architecture parameter, in its unit): the plant's
    value of the parameter is the controller's plus this offset, i.e.
    ``plant_perturbation.parameters.NAME`` = nominal + offset (needs the scenario field
    ``plant_perturbation``; e.g. ``plant_offset.rho = 0.1`` is a 10 % rho error of the
    jib with rho = 1, ``plant_offset.l_11 = 0.02`` moves Scooter's first wheel 2 cm in
    x). Applied after the field settings. The other perturbations are field settings:
    ``plant_perturbation.sideslip`` (rad, every CVT; or ``[...]`` per CVT),
    ``plant_perturbation.sensor_noise.R`` (standard deviation, task units),
    ``plant_perturbation.sensor_noise.phi`` (rad), ``plant_perturbation.sensor_noise.seed``,
    ``plant_perturbation.creep_stiffness`` (N/rad, every CVT; or ``[...]`` per CVT;
    force-driven scenarios only: kinematic creep, ``docs/force.md``).

Poles are given as two numbers (real poles) or two ``[real, imag]`` pairs or strings
such as ``"-2+1j"``; a single number ``-a`` means the double pole (-a, -a).
"""

import dataclasses
import math
import os
import re

import numpy as np

from ..core.errors import CobotValueError

#: Scenario fields that are not settings (identity and presentation, not behaviour).
NOT_SETTINGS = ("name", "architecture", "description", "figures")
#: Run settings and their allowed values (None: a number, checked where it is used).
RUN_SETTINGS = {"step_size": None, "backend": ("pythonfmu", "native"), "engine": ("fmi", "reference"),
                "time_limit": None}
#: Settings mapped onto scenario fields.
DERIVED_SETTINGS = ("damping", "natural_rate", "offset", "heading")
#: The derived family of plant parameter offsets (model error).
PLANT_OFFSET = "plant_offset"
#: Environment variable that enables the fault-injection setting ``fault`` (tests only).
FAULTS_VARIABLE = "COBOTFMI_SWEEP_FAULTS"
#: Values of ``fault``: raise in the case, NaN in its result, kill its process, or
#: ``"sleep:SECONDS"``: sleep that long (wall time) inside the run, then run normally.
FAULTS = ("raise", "nan", "exit", "sleep:SECONDS")
#: Defaults of the run settings (``time_limit`` None: :func:`default_time_limit`).
RUN_DEFAULTS = {"step_size": 0.001, "backend": "pythonfmu", "engine": "fmi", "time_limit": None}
#: The default time limit of a case: this many s ...
TIME_LIMIT_BASE = 60.0
#: ... plus this many s of wall time per s of simulated time (a native jib-line case runs
#: 10 s in 0.2 s, a pythonfmu one in 3.4 s; a case refused by its FMU after 10^4
#: Runge-Kutta substeps per step in a few s).
TIME_LIMIT_PER_SIMULATED_SECOND = 30.0

_TOKEN = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")
_HEAD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class SettingError(CobotValueError):
    """A setting name or value that a study cannot use."""


def default_time_limit(duration):
    """The time limit (s of wall time) of a case that simulates ``duration`` s and sets no
    ``time_limit``: :data:`TIME_LIMIT_BASE` + :data:`TIME_LIMIT_PER_SIMULATED_SECOND` x duration."""
    return TIME_LIMIT_BASE + TIME_LIMIT_PER_SIMULATED_SECOND * float(duration)


def fault_sleep(fault):
    """The seconds of a ``"sleep:SECONDS"`` fault, or None for the other faults."""
    if isinstance(fault, str) and fault.startswith("sleep:"):
        try:
            seconds = float(fault.partition(":")[2])
        except ValueError:
            seconds = math.nan
        if not (math.isfinite(seconds) and seconds >= 0):
            raise SettingError(f"fault = {fault!r}: expected 'sleep:SECONDS' with SECONDS a number >= 0")
        return seconds
    return None


def faults_enabled():
    """Whether the test-only ``fault`` setting is accepted (env. ``COBOTFMI_SWEEP_FAULTS=1``)."""
    return os.environ.get(FAULTS_VARIABLE) == "1"


def parse_name(name):
    """``"operator.speed"`` -> ("operator", ["speed"]); ``"R0[1]"`` -> ("R0", [1]).

    Raises
    ------
    SettingError
        If the name does not follow ``field(.key | [index])*``.
    """
    if not isinstance(name, str):
        raise SettingError(f"setting name {name!r}: expected a string")
    head = _HEAD.match(name)
    if head is None:
        raise SettingError(f"setting {name!r}: expected a name such as 'poles', 'operator.speed' or 'R0[0]'")
    path, position = [], head.end()
    while position < len(name):
        token = _TOKEN.match(name, position)
        if token is None:
            raise SettingError(f"setting {name!r}: cannot read {name[position:]!r}; expected '.key' "
                               f"or '[index]' (0-based) after {name[:position]!r}")
        path.append(token.group(1) if token.group(1) is not None else int(token.group(2)))
        position = token.end()
    return head.group(0), path


def scenario_fields(scenario):
    """Name -> dataclasses.Field of the scenario's sweepable fields."""
    return {f.name: f for f in dataclasses.fields(scenario) if f.name not in NOT_SETTINGS}


def known_names(scenario):
    """Every top-level setting name a study of ``scenario`` accepts (for messages)."""
    names = list(scenario_fields(scenario)) + list(RUN_SETTINGS) + list(DERIVED_SETTINGS)
    if "plant_perturbation" in names:
        names.append(PLANT_OFFSET + ".NAME")
    return names + (["fault"] if faults_enabled() else [])


def check_name(name, scenario):
    """Refuse a setting name that ``scenario`` does not have, naming what it has instead.

    Raises
    ------
    SettingError
    """
    head, path = parse_name(name)
    if head in RUN_SETTINGS or head in DERIVED_SETTINGS or (head == "fault" and faults_enabled()):
        if path:
            raise SettingError(f"setting {name!r}: {head!r} is a single value; it has no {name[len(head):]!r}")
        return
    fields = scenario_fields(scenario)
    if head == PLANT_OFFSET:
        if "plant_perturbation" not in fields:
            raise SettingError(f"setting {name!r}: a scenario has no field 'plant_perturbation' (plant "
                               f"perturbations are not available in this version)")
        names = list(scenario.architecture.kinematics(scenario.parameters).parameter_names)
        if len(path) != 1 or path[0] not in names:
            raise SettingError(f"unknown setting {name!r}: expected plant_offset.NAME with NAME a parameter "
                               f"of {scenario.architecture.name}: {', '.join(names) or 'it has none'}")
        return
    if head not in fields:
        raise SettingError(f"unknown setting {name!r}: a scenario has no field {head!r}; expected one of "
                           f"{', '.join(known_names(scenario))}")
    value, where = getattr(scenario, head), head
    for key in path:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            names = [f.name for f in dataclasses.fields(value)]
            if key not in names:
                raise SettingError(f"unknown setting {name!r}: {where} has no field {key!r}; its fields "
                                   f"are {', '.join(names)}")
            value = getattr(value, key)
        elif isinstance(value, (list, tuple)):
            if not isinstance(key, int):
                raise SettingError(f"setting {name!r}: {where} is a list; expected [index], not .{key}")
            if key >= len(value):
                raise SettingError(f"setting {name!r}: {where} has {len(value)} elements (0-based index)")
            value = value[key]
        elif isinstance(value, dict) or value is None:
            value = value.get(key) if isinstance(value, dict) else None
        else:
            raise SettingError(f"setting {name!r}: {where} is a single value ({value!r}); it has no "
                               f"{key!r}")
        where += f".{key}" if isinstance(key, str) else f"[{key}]"


def check_combination(names, where):
    """Settings that only make sense together: damping with natural_rate, not with poles."""
    names = set(names)
    if ("damping" in names) != ("natural_rate" in names):
        missing = "natural_rate" if "damping" in names else "damping"
        raise SettingError(f"{where}: 'damping' and 'natural_rate' set the poles together; {missing!r} "
                           f"is missing")
    if "damping" in names and "poles" in names:
        raise SettingError(f"{where}: give either 'poles' or 'damping' and 'natural_rate', not both")


def pole_pair(value, name="poles"):
    """Two poles (complex) from a setting value (see the module docstring)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (complex(value), complex(value))
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise SettingError(f"{name} = {value!r}: expected two poles, e.g. [-2, -2], [[-1, 1], [-1, -1]] "
                           f"or ['-1+1j', '-1-1j']")
    poles = []
    for pole in value:
        try:
            if isinstance(pole, str):
                poles.append(complex(pole.replace(" ", "")))
            elif isinstance(pole, (list, tuple)) and len(pole) == 2:
                poles.append(complex(float(pole[0]), float(pole[1])))
            elif isinstance(pole, (int, float)) and not isinstance(pole, bool):
                poles.append(complex(pole))
            else:
                raise ValueError
        except (TypeError, ValueError):
            raise SettingError(f"{name} = {value!r}: cannot read the pole {pole!r}") from None
    return tuple(p.real if p.imag == 0.0 else p for p in poles)


def split(settings):
    """(run settings with defaults filled in, scenario settings) of one case's settings."""
    run = dict(RUN_DEFAULTS)
    scenario = {}
    for name, value in settings.items():
        (run if name in RUN_SETTINGS or name == "fault" else scenario)[name] = value
    for name, allowed in RUN_SETTINGS.items():
        if allowed is not None and run[name] not in allowed:
            raise SettingError(f"{name} = {run[name]!r}: expected one of {', '.join(allowed)}")
    if "fault" in run and run["fault"] not in FAULTS and fault_sleep(run["fault"]) is None:
        raise SettingError(f"fault = {run['fault']!r}: expected one of {', '.join(FAULTS)}")
    h = run["step_size"]
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not (math.isfinite(h) and h > 0):
        raise SettingError(f"step_size = {h!r}: expected a communication step in s, finite and > 0")
    run["step_size"] = float(h)
    limit = run["time_limit"]
    if limit is not None:
        if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not (math.isfinite(limit) and limit > 0):
            raise SettingError(f"time_limit = {limit!r}: expected a wall time in s, finite and > 0")
        run["time_limit"] = float(limit)
    return run, scenario


def apply(scenario, settings):
    """The scenario with the scenario settings applied (run settings are ignored here).

    Order: ``offset``; the field settings in the order given; the poles from
    ``damping`` and ``natural_rate``; ``heading``.
    """
    settings = {k: v for k, v in settings.items() if k not in RUN_SETTINGS and k != "fault"}
    if "offset" in settings:
        from ..analysis.step_stability import near_path_scenario  # host-side, heavy imports
        offset = _number(settings["offset"], "offset")
        scenario = near_path_scenario(scenario, offset=offset, speed=_constant_speed(scenario))
        scenario = dataclasses.replace(scenario, name=scenario.name.removesuffix("-near-path"))
    offsets = {}
    for name, value in settings.items():
        if name in DERIVED_SETTINGS:
            continue
        if name.startswith(PLANT_OFFSET + "."):
            offsets[parse_name(name)[1][0]] = _number(value, name)
            continue
        head, path = parse_name(name)
        if head == "poles" and not path:
            value = pole_pair(value)
        old = getattr(scenario, head)
        scenario = dataclasses.replace(scenario, **{head: _with(old, path, value, name,
                                                                scenario_fields(scenario)[head])})
    if offsets:
        kinematics = scenario.architecture.kinematics(scenario.parameters)
        nominal = dict(zip(kinematics.parameter_names, kinematics.parameters))
        perturbation = dict(scenario.plant_perturbation or {})
        parameters = dict(perturbation.get("parameters") or {})
        parameters.update({key: float(nominal[key]) + offset for key, offset in offsets.items()})
        perturbation["parameters"] = parameters
        scenario = dataclasses.replace(scenario, plant_perturbation=perturbation)
    if "damping" in settings:
        from ..design import poles_from_damping
        poles = poles_from_damping(_number(settings["damping"], "damping"),
                                   _number(settings["natural_rate"], "natural_rate"))
        scenario = dataclasses.replace(scenario, poles=tuple(p.real if p.imag == 0.0 else p for p in poles))
    if "heading" in settings:
        heading = _number(settings["heading"], "heading")
        n = len(scenario.R0)
        if n == 2:
            scenario = dataclasses.replace(scenario, T0=[math.cos(heading), math.sin(heading)], phi0=None)
        else:
            p = scenario.architecture.kinematics(scenario.parameters).cvt_count
            scenario = dataclasses.replace(scenario, phi0=[heading] * p)
    return scenario


def _number(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SettingError(f"{name} = {value!r}: expected a finite number")
    return float(value)


def _constant_speed(scenario):
    spec = scenario.operator
    return abs(float(spec.get("speed", 1.0))) if spec.get("type") == "constant" else 1.0


def _with(old, path, value, name, field=None):
    """A copy of ``old`` with the element at ``path`` replaced by ``value``."""
    if not path:
        _same_kind(old, value, name)
        return value
    key, rest = path[0], path[1:]
    if old is None and field is not None and field.default_factory is not dataclasses.MISSING:
        old = field.default_factory()
    if dataclasses.is_dataclass(old) and not isinstance(old, type):
        return dataclasses.replace(old, **{key: _with(getattr(old, key), rest, value, name)})
    if isinstance(old, (list, tuple, np.ndarray)):
        items = list(old)
        items[key] = _with(items[key], rest, value, name)
        return tuple(items) if isinstance(old, tuple) else items
    if old is None or isinstance(old, dict):
        items = dict(old or {})
        items[key] = _with(items.get(key), rest, value, name)
        return items
    raise SettingError(f"setting {name!r}: cannot set {key!r} in {old!r}")


def _kind(value):
    """The kind of a setting value: number, text, truth value, list, table or None."""
    if isinstance(value, bool):
        return "a truth value"
    if isinstance(value, (int, float, np.integer, np.floating)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "a list"
    if isinstance(value, dict) or (dataclasses.is_dataclass(value) and not isinstance(value, type)):
        return "a table"
    return None if value is None else type(value).__name__


def _same_kind(old, value, name):
    """Refuse a value of another kind than the scenario's own (``duration = "ten"``): a
    number for a number, a string for a string; a field the scenario leaves unset
    (None) takes any value, checked when the scenario is built."""
    expected = _kind(old)
    if expected is None or name == "poles":
        return
    got = _kind(value)
    if got != expected:
        raise SettingError(f"{name} = {value!r}: expected {expected}, like the scenario's {old!r}")
    if got == "a number" and not math.isfinite(float(value)):
        raise SettingError(f"{name} = {value!r}: expected a finite number")


#: Units of settings that have one unit whatever the scenario.
_UNITS = {"step_size": "s", "time_limit": "s", "duration": "s", "output_interval": "s", "offset": "m",
          "heading": "rad",
          "damping": "1", "natural_rate": "1/m", "poles": "1/m", "operator.speed": "m/s",
          "agreement_gain": "1/m", "steering_rate_limit": "rad/s", "singularity_threshold": "1",
          "s_p0": "m", "s_p_prime0": "1", "plant_perturbation.sideslip": "rad",
          "plant_perturbation.creep_stiffness": "N/rad",
          "plant_perturbation.sensor_noise.phi": "rad", "phi0": "rad"}


def setting_unit(name, scenario):
    """The unit of a setting's value (for axis labels), or "" when it has none or is unknown."""
    try:
        head, path = parse_name(name)
    except SettingError:
        return ""
    plain = head + "".join(f".{k}" for k in path if isinstance(k, str))
    if plain in _UNITS:
        return _UNITS[plain]
    if head in ("plant_offset", "parameters") or plain.startswith("plant_perturbation.parameters."):
        key = path[-1] if path else None
        units = {str(p.symbol): p.unit for p in scenario.architecture.parameters}
        return units.get(key, "")
    if head in ("R0", "T0") or plain == "plant_perturbation.sensor_noise.R":
        coordinates = scenario.architecture.kinematics(scenario.parameters).maps.TASK_COORDINATES
        units = [unit for _, unit, _ in coordinates]
        if path and isinstance(path[-1], int) and path[-1] < len(units):
            unit = units[path[-1]]
        else:
            unit = "/".join(dict.fromkeys(units))
        return unit if head != "T0" else "1"
    return ""
