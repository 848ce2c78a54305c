"""The native FMUs' interface, taken from the pythonfmu slaves' own declarations.

The variables of a native FMU (names, value references, types, units, causalities,
variabilities, initial, start, min/max, descriptions), its UnitDefinitions,
LogCategories, ModelStructure and DefaultExperiment are those of the pythonfmu FMU of
the same role and architecture: :func:`pythonfmu_description` instantiates the slave
class of :mod:`cobotfmi.fmi` (plant_slave, controller_slave, operator_slave) in this process, exactly as the generated slave
script of :mod:`cobotfmi.fmi.build` declares it, and takes its ``to_xml()``.
:func:`native_description` changes only what must differ (GUID, generation tool and
date, ``needsExecutionTool="false"``, ``canBeInstantiatedOnlyOncePerProcess="false"``,
``SourceFiles``). :func:`config_header` and :func:`variables_header` print the same
variable set as C for the generic FMI layer (runtime/fmi2_functions.c) and the role
models (the ``config.h`` of docs/native.md).

Build time only (imports pythonfmu through the slaves).
"""

from __future__ import annotations

import datetime
import re
from dataclasses import dataclass
from typing import Optional
from xml.etree import ElementTree as ET

from ..core.force import ANGLE_UNITS
from ..fmi.controller_slave import ControllerSlave
from ..fmi.operator_slave import OperatorSlave
from ..fmi.plant_slave import CobotPlantSlave
from .c_literals import c_double, c_string

__all__ = ["ROLES", "Variable", "slave_class", "pythonfmu_description", "variables_of",
           "native_description", "config_header", "variables_header", "c_name"]

#: role -> (pythonfmu slave class, model identifier suffix, title)
ROLES = {
    "cobot": (CobotPlantSlave, "Cobot", "cobot plant"),
    "controller": (ControllerSlave, "Controller", "path-following controller"),
    "operator": (OperatorSlave, "", "human operator model"),
}

GENERATION_TOOL = "cobotfmi native (C99, libc and libm only)"

#: FMI 2.0 default ``initial`` per (causality, variability), section 2.2.7.
_DEFAULT_INITIAL = {
    ("parameter", "fixed"): "exact", ("parameter", "tunable"): "exact",
    ("calculatedParameter", "fixed"): "calculated", ("calculatedParameter", "tunable"): "calculated",
    ("output", "constant"): "exact", ("output", "discrete"): "calculated",
    ("output", "continuous"): "calculated", ("local", "constant"): "exact",
    ("local", "fixed"): "calculated", ("local", "tunable"): "calculated",
    ("local", "discrete"): "calculated", ("local", "continuous"): "calculated",
}


@dataclass(frozen=True)
class Variable:
    """One ScalarVariable of the FMU, as the C layer needs it."""

    name: str
    value_reference: int
    type: str                     # Real, Integer, Boolean, String
    causality: str
    variability: str
    initial: Optional[str]        # exact, approx, calculated or None (inputs)
    start: object                 # float, int, bool, str or None
    min: Optional[float]
    max: Optional[float]
    unit: str
    index: int                    # dense index within its type


def model_identifier(role, architecture=None):
    """``Operator``, ``<Name>Cobot`` or ``<Name>Controller``."""
    if role == "operator":
        return "Operator"
    return f"{architecture.name}{ROLES[role][1]}"


def slave_class(role, architecture=None):
    """The pythonfmu slave class of a role, bound to the architecture's maps.

    The same class :mod:`cobotfmi.fmi.build` writes into its slave script: its name is
    the model identifier and its docstring gives the modelDescription's description.
    """
    from ..fmi.build import DEFAULT_STEP_SIZE, default_stop_time
    from ..fmi.slavebase import DefaultExperiment
    base, _, title = ROLES[role]
    name = model_identifier(role, architecture)
    experiment = DefaultExperiment(start_time=0.0, stop_time=default_stop_time(architecture),
                                   step_size=DEFAULT_STEP_SIZE)
    if role == "operator":
        return type(name, (base,), {"__doc__": "Human operator: the path speed s_dot(t).",
                                    "__module__": __name__, "default_experiment": experiment})
    doc = f"{architecture.name} {title}: " + base.__doc__.strip().splitlines()[0]
    return type(name, (base,), {"__doc__": doc, "MAPS": architecture.maps(), "__module__": __name__,
                                "default_experiment": experiment})


def pythonfmu_description(role, architecture=None):
    """The ``fmiModelDescription`` element the pythonfmu FMU of this role carries."""
    cls = slave_class(role, architecture)
    instance = cls(instance_name="cobotfmi-native-build", resources=None)
    return instance.to_xml()


def _number(text):
    return None if text is None else float(text)


def variables_of(root):
    """The ScalarVariables of a model description as :class:`Variable`, in vr order.

    Raises
    ------
    ValueError
        If the value references are not 0, 1, ..., n-1 in document order (the C
        layer indexes its variable table by value reference).
    """
    variables, counts = [], {"Real": 0, "Integer": 0, "Boolean": 0, "String": 0}
    for position, sv in enumerate(root.find("ModelVariables")):
        typed = next(iter(sv))
        vr = int(sv.get("valueReference"))
        if vr != position:
            raise ValueError(f"variable {sv.get('name')!r} has value reference {vr}, expected "
                             f"{position}: the native layer needs dense value references")
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "continuous")
        initial = sv.get("initial") or _DEFAULT_INITIAL.get((causality, variability))
        kind = typed.tag
        raw = typed.get("start")
        if raw is None:
            start = None
        elif kind == "Real":
            start = float(raw)
        elif kind == "Integer":
            start = int(raw)
        elif kind == "Boolean":
            start = raw in ("true", "1")
        else:
            start = raw
        variables.append(Variable(sv.get("name"), vr, kind, causality, variability, initial, start,
                                  _number(typed.get("min")), _number(typed.get("max")),
                                  typed.get("unit", ""), counts[kind]))
        counts[kind] += 1
    return variables


def native_description(root, guid, source_files, date=None):
    """A copy of the pythonfmu description ``root`` for the native FMU.

    Changes: ``guid``, ``generationTool``, ``generationDateAndTime``; on
    ``CoSimulation``: ``needsExecutionTool="false"``,
    ``canBeInstantiatedOnlyOncePerProcess="false"`` and a ``SourceFiles`` element
    listing ``source_files`` (the .c files in ``sources/``).
    """
    root = ET.fromstring(ET.tostring(root))
    root.set("guid", guid)
    root.set("generationTool", GENERATION_TOOL)
    stamp = date or datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    root.set("generationDateAndTime", stamp)
    cosim = root.find("CoSimulation")
    cosim.set("needsExecutionTool", "false")
    cosim.set("canBeInstantiatedOnlyOncePerProcess", "false")
    for old in cosim.findall("SourceFiles"):
        cosim.remove(old)
    files = ET.Element("SourceFiles")
    for name in source_files:
        ET.SubElement(files, "File", {"name": name})
    cosim.insert(0, files)
    me = root.find("ModelExchange")
    if me is not None:
        for old in me.findall("SourceFiles"):
            me.remove(old)
        me.insert(0, ET.fromstring(ET.tostring(files)))
        for key in ("needsExecutionTool", "canBeInstantiatedOnlyOncePerProcess"):
            me.set(key, cosim.get(key))
    return root


#: The roles whose FMUs also declare ModelExchange (runtime/fmi2_model_exchange.h).
MODEL_EXCHANGE_ROLES = ("cobot", "controller", "operator")


def model_exchange_states(role, architecture, variables):
    """The continuous states of a role's model-exchange FMU as (state, derivative, unit).

    The cobot: R[k] with its R_dot[k], phi[i] with der(phi[i]) and path_length with
    der(path_length) (runtime/model_plant.c). The controller: the dynamic extension's
    s_p and s_p' with der(s_p), der(s_p_prime) (runtime/model_controller.c). Empty for
    a role without model exchange.
    """
    if role not in MODEL_EXCHANGE_ROLES or role == "operator":
        return []   # the Operator: outputs of time alone, time events at its breakpoints
    names = {v.name for v in variables}
    if role == "controller":
        length = next(v.unit for v in variables if v.name == "s_p")
        return [("s_p", "der(s_p)", f"{length}/s"), ("s_p_prime", "der(s_p_prime)", "1/s")]
    maps = architecture.maps()
    n, p = maps.TASK_DIMENSION, len(maps.CVTS)
    states = [(f"R[{k}]", f"R_dot[{k}]", None) for k in range(1, n + 1)]
    states += [(f"phi[{i}]", f"der(phi[{i}])", "rad/s") for i in range(1, p + 1)]
    speed_unit = next(v.unit for v in variables if v.name == "R_dot[1]")
    states += [("path_length", "der(path_length)", speed_unit)]
    missing = [s for s, _, _ in states if s not in names]
    if missing:
        raise ValueError(f"the {role} FMU lacks the state variables {missing}")
    return states


def event_indicator_count(role, architecture):
    """numberOfEventIndicators: per domain margin of the cobot (at least one) the margin
    and its rate near the edge (runtime/model_plant.c, model_me_event_indicators)."""
    if role not in MODEL_EXCHANGE_ROLES or role in ("controller", "operator"):
        return 0   # the controller's path mode has no state events, the Operator time events only
    return 2 * max(len(architecture.domain), 1)


#: SI base-unit exponents of the units the model-exchange derivatives may add
_BASE_UNITS = {"1/s": {"s": "-1"}, "m/s": {"m": "1", "s": "-1"}, "rad/s": {"rad": "1", "s": "-1"}}


def _define_units(root, units):
    """Add a UnitDefinitions entry for each of ``units`` the description lacks."""
    definitions = root.find("UnitDefinitions")
    if definitions is None:
        definitions = ET.Element("UnitDefinitions")
        root.insert(list(root).index(root.find("LogCategories")) if root.find("LogCategories")
                    is not None else 1, definitions)
    known = {u.get("name") for u in definitions}
    for unit in units:
        if unit not in known and unit in _BASE_UNITS:
            element = ET.SubElement(definitions, "Unit", {"name": unit})
            ET.SubElement(element, "BaseUnit", _BASE_UNITS[unit])
            known.add(unit)


#: The plant's outputs that, as model exchange, follow operator_speed directly (v = s_dot,
#: R_dot = s_dot T, u = t^T J T s_dot); in co-simulation they are those held over the step.
_SPEED_FEEDTHROUGH = re.compile(r"^(v|R_dot\[\d+\]|u\[\d+\])$")


def _model_exchange_dependencies(root, role, states, index):
    """``ModelStructure/Outputs`` dependencies true in both kinds: the knowns of a
    model-exchange output are the inputs and the continuous states (FMI 2.0, 2.2.8), so
    each output that had none (``dependencies=""``: no direct feedthrough in
    co-simulation) lists the states, and the plant's v, R_dot, u also operator_speed.
    The inputs listed are unchanged for co-simulation except those three, whose input is
    not connected in any scenario that reads them (the engine's order stays)."""
    outputs = root.find("ModelStructure/Outputs")
    if outputs is None or not states:
        return
    names = {position: name for name, position in index.items()}
    state_indices = [index[state] for state, _, _ in states]
    for unknown in outputs:
        name = names.get(int(unknown.get("index")))
        declared = unknown.get("dependencies")
        if declared is None:
            continue
        known = [int(i) for i in declared.split()] + state_indices
        if role == "cobot" and _SPEED_FEEDTHROUGH.match(name or ""):
            known.append(index["operator_speed"])
        unknown.set("dependencies", " ".join(str(i) for i in sorted(set(known))))


def with_model_exchange(root, role, architecture=None):
    """A copy of the description ``root`` that also declares model exchange.

    Adds ``<ModelExchange>`` (the CoSimulation element's capabilities, no
    co-simulation-only ones), ``numberOfEventIndicators``, a local Real
    ``der(x)`` for every state x whose derivative is not already a variable (appended
    after every existing variable: the value references stay), the ``derivative``
    attributes, and ``ModelStructure/Derivatives`` and the new InitialUnknowns. The
    root of a role without model exchange is returned unchanged (copied).
    """
    root = ET.fromstring(ET.tostring(root))
    if role not in MODEL_EXCHANGE_ROLES:
        return root
    model_variables = root.find("ModelVariables")
    variables = variables_of(root)
    states = model_exchange_states(role, architecture, variables)
    elements = list(model_variables)
    index = {sv.get("name"): position + 1 for position, sv in enumerate(elements)}
    added = []
    for state, derivative, unit in states:
        if derivative not in index:
            vr = len(elements)
            sv = ET.SubElement(model_variables, "ScalarVariable", {
                "name": derivative, "valueReference": str(vr),
                "description": f"time derivative of {state} (model exchange; in co-simulation "
                               "its value over the last step)",
                "causality": "local", "variability": "continuous", "initial": "calculated"})
            ET.SubElement(sv, "Real", {"unit": unit})
            elements.append(sv)
            index[derivative] = len(elements)
            added.append(index[derivative])
        typed = next(iter(elements[index[derivative] - 1]))
        typed.set("derivative", str(index[state]))
    _define_units(root, [unit for _, _, unit in states if unit])
    _model_exchange_dependencies(root, role, states, index)
    cosim = root.find("CoSimulation")
    me = ET.Element("ModelExchange", {
        key: cosim.get(key) for key in ("modelIdentifier", "needsExecutionTool",
                                        "canBeInstantiatedOnlyOncePerProcess",
                                        "canNotUseMemoryManagementFunctions",
                                        "canGetAndSetFMUstate", "canSerializeFMUstate")
        if cosim.get(key) is not None})
    root.insert(list(root).index(cosim), me)
    root.set("numberOfEventIndicators", str(event_indicator_count(role, architecture)))
    structure = root.find("ModelStructure")
    if states:
        derivatives = ET.Element("Derivatives")
        for _, derivative, _ in states:
            ET.SubElement(derivatives, "Unknown", {"index": str(index[derivative])})
        outputs = structure.find("Outputs")
        structure.insert(list(structure).index(outputs) + 1 if outputs is not None else 0, derivatives)
    initial = structure.find("InitialUnknowns")
    if initial is None:
        initial = ET.SubElement(structure, "InitialUnknowns")
    unknowns = list(initial) + [ET.Element("Unknown", {"index": str(i)}) for i in added]
    for child in list(initial):
        initial.remove(child)
    for child in sorted(unknowns, key=lambda u: int(u.get("index"))):
        initial.append(child)
    return root


def c_name(name):
    """The C identifier of a variable: ``R[1]`` -> ``R_1``, ``der(phi[1])`` -> ``der_phi_1``."""
    ident = re.sub(r"\[(\d+)\]", r"_\1", re.sub(r"^der\((.+)\)$", r"der_\1", name))
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", ident):
        raise ValueError(f"variable {name!r} gives no C identifier ({ident!r}); use letters, "
                         "digits, '_' and [k] subscripts")
    return ident


def _vectors(variables):
    """Vector base name -> its element variables in subscript order."""
    vectors = {}
    for v in variables:
        match = re.fullmatch(r"(.+)\[(\d+)\]", v.name)
        if match:
            vectors.setdefault(match.group(1), []).append((int(match.group(2)), v))
    return {base: [v for _, v in sorted(items)] for base, items in vectors.items()}


def config_header(variables, identifier, guid, role, architecture=None):
    """``config.h`` of one FMU, as docs/native.md describes it."""
    counts = {kind: sum(v.type == kind for v in variables) for kind in ("Real", "Integer", "Boolean", "String")}
    lines = ["/* config.h - generated by cobotfmi.native.model_description; do not edit. */",
             "#ifndef COBOT_CONFIG_H", "#define COBOT_CONFIG_H", "",
             f"#define MODEL_IDENTIFIER {identifier}",
             f"#define INSTANTIATION_TOKEN {c_string(guid)}",
             f"#define COBOT_ROLE_{'PLANT' if role == 'cobot' else role.upper()} 1"]
    if architecture is not None:
        maps = architecture.maps()
        lines += [f"#define COBOT_TASK_DIMENSION {maps.TASK_DIMENSION}",
                  f"#define COBOT_JOINT_DIMENSION {maps.JOINT_DIMENSION}",
                  f"#define COBOT_CVT_COUNT {len(maps.CVTS)}",
                  f"#define COBOT_PARAMETER_COUNT {len(maps.PARAMETERS)}"]
    lines += [f"#define NUMBER_OF_REALS {counts['Real']}",
              f"#define NUMBER_OF_INTEGERS {counts['Integer']}",
              f"#define NUMBER_OF_BOOLEANS {counts['Boolean']}",
              f"#define NUMBER_OF_STRINGS {counts['String']}", ""]
    seen = {}
    for v in variables:
        ident = c_name(v.name)
        if ident in seen:
            raise ValueError(f"variables {seen[ident]!r} and {v.name!r} both map to VI_{ident}")
        seen[ident] = v.name
        lines.append(f"#define VI_{ident} {v.index}  /* {v.type} {v.name}, vr {v.value_reference} */")
    lines.append("")
    for base, elements in _vectors(variables).items():
        items = ", ".join(f"VI_{c_name(v.name)}" for v in elements)
        lines.append(f"static const int VI_{c_name(base)}[{len(elements)} + 1] = {{{items}, -1}};")
    if architecture is not None:
        names = [p[0] for p in architecture.maps().PARAMETERS]
        items = "".join(f"VI_{c_name(n)}, " for n in names)
        lines.append(f"static const int VI_ARCH_PARAMETERS[COBOT_PARAMETER_COUNT + 1] = {{{items}-1}};")
        # force drive and free mode: which task coordinates are angles (their
        # M_k is the rotational inertia J, force.task_inertia)
        angles = "".join(f"{int(unit in ANGLE_UNITS)}, " for _, unit, _ in architecture.maps().TASK_COORDINATES)
        lines.append("static const int COBOT_TASK_IS_ANGLE[COBOT_TASK_DIMENSION + 1] = "
                     f"{{{angles}-1}};")
    states = model_exchange_states(role, architecture, variables)
    if role in MODEL_EXCHANGE_ROLES:
        lacking = [d for _, d, _ in states if c_name(d) not in seen]
        if lacking:
            raise ValueError(f"the {role} FMU's variables lack the model-exchange derivatives "
                             f"{lacking}: take them from with_model_exchange(description)")
        derivatives = "".join(f"VI_{c_name(d)}, " for _, d, _ in states)
        lines += ["", "/* model exchange (fmi2_model_exchange.h): the continuous states' derivatives */",
                  "#define COBOT_MODEL_EXCHANGE 1",
                  f"#define COBOT_NUMBER_OF_STATES {len(states)}",
                  f"#define COBOT_NUMBER_OF_EVENT_INDICATORS {event_indicator_count(role, architecture)}",
                  f"static const int COBOT_ME_DERIVATIVES[COBOT_NUMBER_OF_STATES + 1] = {{{derivatives}-1}};"]
    lines += ["", "#endif", ""]
    return "\n".join(lines)


_CAUSALITY = {"parameter": "CV_PARAMETER", "calculatedParameter": "CV_CALCULATED_PARAMETER",
              "input": "CV_INPUT", "output": "CV_OUTPUT", "local": "CV_LOCAL",
              "independent": "CV_INDEPENDENT"}
_VARIABILITY = {"constant": "CV_CONSTANT", "fixed": "CV_FIXED", "tunable": "CV_TUNABLE",
                "discrete": "CV_DISCRETE", "continuous": "CV_CONTINUOUS"}
_INITIAL = {"exact": "CV_EXACT", "approx": "CV_APPROX", "calculated": "CV_CALCULATED", None: "CV_NO_INITIAL"}
_TYPE = {"Real": "CV_REAL", "Integer": "CV_INTEGER", "Boolean": "CV_BOOLEAN", "String": "CV_STRING"}


def variables_header(variables):
    """``model_variables.h``: the variable table (by value reference) and start values."""
    rows = []
    for v in variables:
        has_min, low = (0, "0.0") if v.min is None else (1, c_double(v.min))
        has_max, high = (0, "0.0") if v.max is None else (1, c_double(v.max))
        rows.append(f"    {{{c_string(v.name)}, {_TYPE[v.type]}, {v.index}, {_CAUSALITY[v.causality]}, "
                    f"{_VARIABILITY[v.variability]}, {_INITIAL[v.initial]}, {has_min}, {has_max}, "
                    f"{low}, {high}, {c_string(v.unit)}}},")

    def starts(kind, fmt, default):
        values = [fmt(v.start) if v.start is not None else default for v in variables if v.type == kind]
        return ", ".join(values + [default])

    lines = ["/* model_variables.h - generated by cobotfmi.native.model_description; do not edit.",
             " * Included once, by fmi2_functions.c. */", "",
             f"#define NUMBER_OF_VARIABLES {len(variables)}", "",
             "static const CobotVariable COBOT_VARIABLES[NUMBER_OF_VARIABLES] = {", *rows, "};", "",
             f"static const double REAL_START[NUMBER_OF_REALS + 1] = {{{starts('Real', c_double, '0.0')}}};",
             f"static const int INTEGER_START[NUMBER_OF_INTEGERS + 1] = {{{starts('Integer', str, '0')}}};",
             f"static const int BOOLEAN_START[NUMBER_OF_BOOLEANS + 1] = "
             f"{{{starts('Boolean', lambda b: '1' if b else '0', '0')}}};",
             f"static const char *const STRING_START[NUMBER_OF_STRINGS + 1] = "
             f"{{{starts('String', c_string, chr(34) * 2)}}};", ""]
    return "\n".join(lines)
