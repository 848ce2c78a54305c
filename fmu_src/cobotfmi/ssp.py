"""The scenario systems as SSP 1.0 files, and runners for other FMI masters.

:func:`export_ssp` writes a scenario's system (the one
:func:`cobotfmi.cosim.scenario_system` describes: components ``operator``,
``plant`` and ``controller``, their parameter values and the five
connections) as an SSP 1.0 archive ``SCENARIO.ssp``::

    SystemStructure.ssd        components, connectors (type and unit), the
                               scalar connections, units, default experiment
    resources/Operator.fmu     the FMUs, referenced by the components
    resources/JibCobot.fmu
    resources/JibController.fmu
    resources/operator.ssv     one SSP parameter set per component, bound
    resources/plant.ssv        with ssd:ParameterBinding source="...": the
    resources/controller.ssv   parameter values, and the start values of the
                               connected inputs (see :func:`system_ssd`)

Both readers used here accept exactly this form: fmpy's
(:func:`fmpy.ssp.ssd.read_ssd`, which validates the SSD and every
referenced .ssv against the SSP 1.0 schemas that fmpy ships) and libcosim's
(``ssp_parser.cpp``: component ParameterBindings with ``source`` relative to
the SSD or inline ``ssd:ParameterValues``; connector types from ``ssc:Real``
etc.).  Parameter names in the .ssv files are the FMU variable names
(vectors element by element, ``R_start[1]``); Real values are written with
``repr`` (exact round trip).  The communication step is stated in the
``com.opensimulationplatform`` annotation of ``ssd:DefaultExperiment``
(``osp:FixedStepAlgorithm baseStepSize="0.001" numWorkerThreads="0"``), which
libcosim reads and other tools ignore; zero worker threads make libcosim step
the FMUs on the calling thread (Python FMUs take turns on the GIL anyway, and
libcosim's idle workers spin, which made runs 3x slower on 2 cores).  :func:`validate_ssp` checks an archive against the schemas and
against the FMUs it contains.

Runners
-------
:func:`run_ssp_fmpy`
    fmpy's SSP simulator (:mod:`fmpy.ssp.simulation`): its reader, its
    ``instantiate_fmu``, ``do_step`` and ``free_fmu`` and its loop, with the
    corrections it needs to run these systems at all (see below).
:func:`run_ssp_libcosim`
    DNV's libcosim through libcosimpy (``pip install libcosimpy``): the SSP
    file as is, fixed-step algorithm.
:class:`SteppedSystem` / :func:`run_stepped`
    A small master of our own on :class:`fmpy.fmi2.FMU2Slave` that steps one
    communication step at a time, in the project master's scheme
    (``"gauss-seidel"``) or in the parallel scheme of the two engines above
    (``"jacobi"``).  It also exposes FMU state, reset and several systems
    side by side in one process (used by the tests).

Stepping schemes (read from the sources and checked by the tests)
------------------------------------------------------------------
The project's master (:mod:`cobotfmi.master`), at every t_k: in dependency
order (operator, plant, controller) set each component's inputs from the
outputs just read and read its outputs, then ``doStep(t_k, h)`` on all.  The
plant's steering_rate at t_k is therefore the controller's output for the
inputs R(t_k), phi(t_k), s_dot(t_k).

fmpy 0.3.32 ``simulate_ssp`` (``fmpy/ssp/simulation.py``): connectors start
at 0.0; at every t_k each component in turn sets its inputs from the input
connectors, does ``doStep(t_k, h)`` and reads its outputs into its output
connectors; only after all components have stepped are the connections
applied (end.value = start.value).  This is a *Jacobi* (parallel) scheme:
the steering_rate the plant holds over [t_k, t_k + h] is the controller's
output read right after the controller's previous step, i.e. computed from
the controller's state at t_k but from the inputs R(t_(k-1)), phi(t_(k-1)),
s_dot(t_(k-1)) it had during that step.  Outputs are never read before the
first step.

libcosim 0.11.2 ``fixed_step_algorithm`` (``fixed_step_algorithm.cpp``,
``slave_simulator.cpp``): set parameter values; setupExperiment and
enterInitializationMode; N = 3 (number of simulators) iterations of "set
inputs, read outputs" each followed by the transfer of all connections;
exitInitializationMode with inputs set before and outputs read after, then
a transfer.  Every step: each simulator (on a worker thread pool, or in turn
on the calling thread with numWorkerThreads="0") sets its buffered inputs,
does ``doStep(t_k, h)`` and reads its exposed outputs; when all are done,
every connection is transferred.  Also *Jacobi*, with the
same one-step-old steering_rate as fmpy, but with consistent values at t_0
(the initialization iterations and the read after exitInitializationMode).
libcosim offers no Gauss-Seidel variant (its other algorithm, ecco, is an
adaptive-step Jacobi scheme with energy-based error control).

Hence neither engine can agree with the project's master to 1e-9; both agree
to 1e-9 with :class:`SteppedSystem` in scheme ``"jacobi"`` (initial exchange
as the master's, then: doStep all, read all outputs, set all inputs).

What :func:`run_ssp_fmpy` changes in fmpy's simulator, and why
    1. ``simulate_ssp`` ignores the SSD's ParameterBindings; the bindings
       are read with fmpy's reader and passed as its ``parameter_set``
       argument (names prefixed with the component name, as its
       ``set_parameters`` expects).
    2. fmpy's ``set_value`` raises "Unsupported type: String" for String
       variables (path_type, profile, ...) and sets a Boolean parameter read
       from an .ssv (the string "false") to true (``value != 0.0``); a
       corrected ``set_value`` is used while the FMUs are instantiated.
    3. With all connectors at 0.0, the controller's first step sees R = 0,
       a singular configuration of the jib (the step is discarded and fmpy
       raises).  Before the first step, the outputs are read and the
       connections applied, then N = number of components times the inputs
       are set from the connectors, the outputs read and the connections
       applied, as libcosim does during initialization, so that every input
       holds its consistent value at t_0.
    4. Times are t_k = t_0 + k h and the run ends after exactly
       (stop - start) / h steps (fmpy accumulates ``time += step_size`` while
       ``time < stop_time``: 10001 steps for 10 s at 1 ms, the last one from
       t = 9.999999999999897), and each recorded row carries the time its values
       belong to (fmpy labels the outputs after the step from t_k with t_k).
    5. (In the SSP, not the runner.)  fmpy's ``instantiate_fmu`` enters and
       leaves initialization mode without setting any input, so a
       controller that takes its initial state from its inputs (scooter-helix:
       s_p'(0) = T(0) . T_p from phi and R) would start from the FMU's default
       inputs; the .ssv files therefore give every connected input the start
       value its source has at t_0.

libcosimpy 0.0.6 trims the arrays of ``time_series_real_samples`` by counting
step numbers equal to 0, so a request starting at step 0 loses its last
sample; :func:`run_ssp_libcosim` asks for step 0 separately.

Measured at h = 1 ms (max over the run of |R - R_reference|, sampled every
10 ms, against :func:`cobotfmi.simulate.simulate_reference`; the project's
correctness bound is 1e-3):

=================  ==============  ===============================  ==============
scenario           project master  libcosim = fmpy SSP = Jacobi      Jacobi vs.
                   (Gauss-Seidel)  loop (agree to 1.3e-12)           master
=================  ==============  ===============================  ==============
jib-line           7.2e-4          7.5e-4                           9.5e-5
jib-circle         9.0e-4          9.1e-4                           5.3e-5
scooter-helix      2.4e-4          2.4e-4                           0 (bit-identical)
=================  ==============  ===============================  ==============

In a Jacobi master the plant integrates, over [t_k, t_k+1], the steering rates
the controller gave after its previous step, while the controller's inputs are
still those of t_k-1. The controller FMU compensates: when a master reads its
outputs after a step without setting new inputs first, it answers for the
cobot's state at the new time, predicted with the plant's own integrator from the
rates it delivered (:meth:`cobotfmi.core.components.SteeringComponent.predict_inputs`).
The prediction holds the operator speed of the step before, which is the whole
remaining difference from the master (zero at constant speed, as for
scooter-helix). Without it the Jacobi engines missed the bound by 10x on
jib-circle (9.98e-3) and 1.8x on scooter-helix (1.78e-3). ``tests/test_ssp.py``
pins these values.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import os
import shutil
import sys
import tempfile
import time as _time
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np

from .fmi.slavebase import format_real

__all__ = [
    "SSP_NAMESPACES",
    "FmuCallError",
    "SspError",
    "SspExperiment",
    "SteppedSystem",
    "export_ssp",
    "initial_input_values",
    "libcosim_version",
    "register_cli",
    "run_ssp_fmpy",
    "run_ssp_libcosim",
    "run_stepped",
    "ssp_experiment",
    "ssp_system",
    "system_ssd",
    "validate_ssp",
    "write_ssp",
]

#: XML namespaces of SSP 1.0 (and the OSP annotation read by libcosim).
SSP_NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in SSP_NAMESPACES.items():
    ET.register_namespace(_prefix, _uri)

SSD_NAME = "SystemStructure.ssd"
OSP_ANNOTATION = "com.opensimulationplatform"
SCHEMES = ("gauss-seidel", "jacobi")

_SSD, _SSC, _SSV, _OSP = (f"{{{SSP_NAMESPACES[k]}}}" for k in ("ssd", "ssc", "ssv", "osp"))
_BASE_UNIT_ATTRIBUTES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class SspError(ValueError):
    """An SSP file that cannot be written, read or run; the message says what is wrong."""


# ---------------------------------------------------------------------------
# Export
# ---------------------------------------------------------------------------


def _scalar_parameters(component, model) -> list[tuple[Any, Any]]:
    """(model variable, value) for every scalar parameter value of a component description."""
    by_name = {v.name: v for v in model.modelVariables}
    items = []
    for name, value in component.parameters.items():
        values = value if isinstance(value, (list, tuple)) else None
        if values is None:
            pairs = [(name, value)]
        else:
            pairs = [(f"{name}[{i}]", v) for i, v in enumerate(values, start=1)]
        for scalar, item in pairs:
            variable = by_name.get(scalar)
            if variable is None:
                raise SspError(f"component '{component.name}': {model.modelName} has no variable {scalar!r}")
            items.append((variable, item))
    return items


def _value_element(parent: ET.Element, namespace: str, variable, value) -> ET.Element:
    kind = variable.type
    if kind == "Real":
        attrib = {"value": format_real(value)}
        if getattr(variable, "unit", None):
            attrib["unit"] = variable.unit
        return ET.SubElement(parent, namespace + "Real", attrib)
    if kind in ("Integer", "Enumeration"):
        return ET.SubElement(parent, namespace + "Integer", {"value": str(int(value))})
    if kind == "Boolean":
        return ET.SubElement(parent, namespace + "Boolean", {"value": "true" if value else "false"})
    if kind == "String":
        return ET.SubElement(parent, namespace + "String", {"value": str(value)})
    raise SspError(f"variable {variable.name!r} has type {kind}, which cannot be written to an SSP")


def _units_element(namespace: str, names: Sequence[str], models: Sequence[Any]) -> ET.Element | None:
    definitions = {}
    for model in models:
        for unit in model.unitDefinitions:
            definitions.setdefault(unit.name, unit)
    names = sorted({n for n in names if n})
    if not names:
        return None
    units = ET.Element(namespace + "Units")
    for name in names:
        unit = ET.SubElement(units, _SSC + "Unit", {"name": name})
        base = getattr(definitions.get(name), "baseUnit", None)
        attrib = {}
        if base is not None:
            attrib = {a: str(getattr(base, a)) for a in _BASE_UNIT_ATTRIBUTES if getattr(base, a)}
            if base.factor != 1.0:
                attrib["factor"] = format_real(base.factor)
            if base.offset != 0.0:
                attrib["offset"] = format_real(base.offset)
        ET.SubElement(unit, _SSC + "BaseUnit", attrib)
    return units


def _xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _parameter_set_xml(name: str, items, models) -> bytes:
    root = ET.Element(_SSV + "ParameterSet", {"version": "1.0", "name": name})
    parameters = ET.SubElement(root, _SSV + "Parameters")
    for variable, value in items:
        parameter = ET.SubElement(parameters, _SSV + "Parameter", {"name": variable.name})
        _value_element(parameter, _SSV, variable, value)
    units = _units_element(_SSV, [v.unit for v, _ in items if v.type == "Real"], models)
    if units is not None:
        root.append(units)
    return _xml_bytes(root)


def _parse_connection(text: str) -> tuple[str, str, str, str]:
    source, _, target = text.partition(" -> ")
    source_component, _, source_variable = source.partition(".")
    target_component, _, target_variable = target.partition(".")
    return source_component, source_variable, target_component, target_variable


CONNECTOR_CHOICES = ("all", "connected")


def initial_input_values(description, models_dir=None) -> dict[tuple[str, str], float]:
    """Values of the connected inputs at the start time, after the master's initialization.

    The FMUs are instantiated and initialised with :class:`SteppedSystem`
    (the project master's exchange between enter- and
    exitInitializationMode and after it); every connected input then holds
    the value its source has at t_0.

    Returns
    -------
    dict
        ``(component, input name) -> value``.
    """
    stepped = SteppedSystem(description, models_dir=models_dir, logging=False)
    try:
        stepped.start_run()
        return {(b, y): stepped.values[(a, x)] for a, x, b, y in stepped._links}
    finally:
        stepped.close()


def system_ssd(description, models_dir=None, connectors="all", input_start_values=True,
               generation_tool: str | None = None):
    """The SSD and parameter sets of a :class:`~cobotfmi.master.SystemDescription`.

    Parameters
    ----------
    description : SystemDescription
        The system; it is checked with :meth:`cobotfmi.master.System.from_description`.
    models_dir : path-like, optional
        Where relative FMU paths of the description are looked up.
    connectors : {"all", "connected"}
        ``"all"``: a connector for every input and output of every FMU (its
        whole interface); ``"connected"``: only those used by connections
        (fmpy's SSP simulator reads every output connector after every step,
        so this is much faster there).
    input_start_values : bool
        Also bind the start value of every connected input to the value its
        source has at the start time (see :func:`initial_input_values`).
        SSP allows parameter sets to give start values of inputs.  A master
        that exchanges values during initialization (the project's master,
        libcosim) overwrites them with the same values; one that does not
        (fmpy's SSP simulator enters and leaves initialization mode without
        setting any input) would otherwise initialise the controller from the
        FMUs' default inputs: the scooter-helix controller takes
        s_p'(0) = T(0) . T_p from its initial phi and R.
    generation_tool : str, optional
        Value of the SSD's ``generationTool`` attribute.

    Returns
    -------
    ssd : bytes
        ``SystemStructure.ssd``.
    resources : dict of str to pathlib.Path or bytes
        Archive member name (``resources/...``) -> FMU file or .ssv content.
    """
    from fmpy import read_model_description

    from . import __version__
    from .master import System

    if connectors not in CONNECTOR_CHOICES:
        raise ValueError(f"connectors must be one of {CONNECTOR_CHOICES}, got {connectors!r}")
    system = System.from_description(description, models_dir=models_dir)
    fmu_paths = system.fmu_paths
    models = {name: read_model_description(str(path)) for name, path in fmu_paths.items()}
    links = [_parse_connection(text) for text in system.connections]
    used = {(a, x) for a, x, _, _ in links} | {(b, y) for _, _, b, y in links}
    starts = initial_input_values(description, models_dir) if input_start_values else {}
    resources: dict[str, Path | bytes] = {}
    fmu_members: dict[Path, str] = {}
    for name, path in fmu_paths.items():
        if path not in fmu_members:
            member = f"resources/{path.name}"
            if member in resources:
                member = f"resources/{name}_{path.name}"
            fmu_members[path] = member
            resources[member] = path

    root = ET.Element(_SSD + "SystemStructureDescription", {
        "version": "1.0", "name": description.name,
        "generationTool": generation_tool or f"cobotfmi {__version__}"})
    system_el = ET.SubElement(root, _SSD + "System", {"name": description.name})
    elements = ET.SubElement(system_el, _SSD + "Elements")
    used_units = []
    for name in description.components:
        model = models[name]
        component = ET.SubElement(elements, _SSD + "Component", {
            "name": name, "type": "application/x-fmu-sharedlibrary",
            "source": fmu_members[fmu_paths[name]]})
        connectors_el = ET.SubElement(component, _SSD + "Connectors")
        for variable in model.modelVariables:
            if variable.causality not in ("input", "output"):
                continue
            if connectors == "connected" and (name, variable.name) not in used:
                continue
            connector = ET.SubElement(connectors_el, _SSD + "Connector",
                                      {"name": variable.name, "kind": variable.causality})
            if variable.type == "Real":
                attrib = {"unit": variable.unit} if variable.unit else {}
                ET.SubElement(connector, _SSC + "Real", attrib)
                used_units.append(variable.unit)
            elif variable.type in ("Integer", "Boolean", "String"):
                ET.SubElement(connector, _SSC + variable.type)
            else:
                raise SspError(f"{name}.{variable.name}: type {variable.type} is not supported in the SSP export")
        if not len(connectors_el):
            component.remove(connectors_el)
        spec = description.components[name]
        items = _scalar_parameters(spec, model)
        items += _scalar_parameters(dataclasses.replace(spec, parameters=spec.inputs), model)
        variables = {v.name: v for v in model.modelVariables}
        items += [(variables[y], value) for (b, y), value in starts.items() if b == name]
        if items:
            member = f"resources/{name}.ssv"
            resources[member] = _parameter_set_xml(name, items, list(models.values()))
            bindings = ET.SubElement(component, _SSD + "ParameterBindings")
            ET.SubElement(bindings, _SSD + "ParameterBinding", {
                "type": "application/x-ssp-parameter-set", "source": member})
    connections = ET.SubElement(system_el, _SSD + "Connections")
    for a, x, b, y in links:
        ET.SubElement(connections, _SSD + "Connection", {
            "startElement": a, "startConnector": x, "endElement": b, "endConnector": y})
    units = _units_element(_SSD, used_units, list(models.values()))
    if units is not None:
        root.append(units)
    experiment = ET.SubElement(root, _SSD + "DefaultExperiment", {
        "startTime": format_real(description.start_time),
        "stopTime": format_real(description.stop_time)})
    annotations = ET.SubElement(experiment, _SSD + "Annotations")
    annotation = ET.SubElement(annotations, _SSC + "Annotation", {"type": OSP_ANNOTATION})
    algorithm = ET.SubElement(annotation, _OSP + "Algorithm")
    # numWorkerThreads="0": libcosim steps the FMUs on the calling thread.  Python FMUs take
    # turns on the GIL anyway, and libcosim's idle workers spin (std::this_thread::yield),
    # which made a run 3x slower on 2 cores (measured: jib-line 4.0 s -> 1.4 s).
    ET.SubElement(algorithm, _OSP + "FixedStepAlgorithm",
                  {"baseStepSize": format_real(description.step_size), "numWorkerThreads": "0"})
    return _xml_bytes(root), resources


def write_ssp(description, path, models_dir=None, connectors="all", input_start_values=True) -> Path:
    """Write a system description as an SSP archive.

    Parameters
    ----------
    description : SystemDescription
    path : path-like
        The ``.ssp`` file to write (parent directories are created).
    models_dir : path-like, optional
        Where relative FMU paths are looked up.
    connectors, input_start_values
        See :func:`system_ssd`.

    Returns
    -------
    pathlib.Path
    """
    ssd, resources = system_ssd(description, models_dir, connectors, input_start_values)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_NAME, ssd)
        for member, content in resources.items():
            if isinstance(content, Path):
                archive.write(content, member)
            else:
                archive.writestr(member, content)
    os.replace(partial, path)
    return path


def export_ssp(scenario, out_dir, models_dir=None, step_size=0.001, connectors="all", input_start_values=True,
               name=None) -> Path:
    """Write ``OUT_DIR/SCENARIO.ssp`` for a scenario.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario or the name of a built-in one.
    out_dir : path-like
        Directory of the archive (created if needed).
    models_dir : path-like, optional
        Directory with the scenario's FMUs (``Operator.fmu``,
        ``<Name>Cobot.fmu``, ``<Name>Controller.fmu``); missing or stale ones
        are built there.  Default: build them into a temporary directory.
    step_size : float
        Communication step written to the default experiment (s).
    connectors, input_start_values
        See :func:`system_ssd`.
    name : str, optional
        File name without ``.ssp``; default the scenario name.

    Returns
    -------
    pathlib.Path
        The archive.
    """
    from .cli import ensure_fmus
    from .cosim import scenario_system
    from .scenarios import get_scenario

    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    target = Path(out_dir) / f"{name or scenario.name}.ssp"
    with contextlib.ExitStack() as stack:
        if models_dir is None:
            models_dir = stack.enter_context(tempfile.TemporaryDirectory(prefix="cobotfmi-ssp-"))
        ensure_fmus([scenario], models_dir)
        description = scenario_system(scenario, step_size, None, models_dir)
        return write_ssp(description, target, models_dir, connectors, input_start_values)


# ---------------------------------------------------------------------------
# Reading and validation
# ---------------------------------------------------------------------------


def _schema(name: str):
    from lxml import etree
    import fmpy.ssp.ssd

    return etree.XMLSchema(file=os.path.join(os.path.dirname(fmpy.ssp.ssd.__file__), "schema", name))


def _schema_problems(document: bytes, schema_name: str, where: str) -> list[str]:
    from lxml import etree

    try:
        tree = etree.fromstring(document)
    except etree.XMLSyntaxError as error:
        return [f"{where}: not well-formed XML: {error}"]
    schema = _schema(schema_name)
    if schema.validate(tree):
        return []
    return [f"{where}:{e.line}:{e.column}: {e.message}" for e in schema.error_log]


def validate_ssp(path) -> list[str]:
    """Check an SSP archive against the SSP 1.0 schemas and against its FMUs.

    The schemas are the ones fmpy ships (``fmpy/ssp/schema``).  Beyond the
    schemas, every component's source must be an FMU in the archive, every
    connector must name an input or output of that FMU with the same type
    (and the same unit, for Reals), every connection must join an output
    connector to an input connector of the same type, no input may be
    connected twice, and every bound parameter must be a parameter (or
    input) of its component with a value of its type.

    Parameters
    ----------
    path : path-like
        The ``.ssp`` file.

    Returns
    -------
    list of str
        One message per problem, each naming the file, element and value
        concerned; empty when the archive is valid.
    """
    from fmpy import read_model_description

    problems: list[str] = []
    path = Path(path)
    try:
        archive = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as error:
        return [f"{path}: not a readable zip archive: {error}"]
    with archive:
        names = set(archive.namelist())
        if SSD_NAME not in names:
            return [f"{path}: no {SSD_NAME} at the top level of the archive"]
        ssd_bytes = archive.read(SSD_NAME)
        problems += _schema_problems(ssd_bytes, "SystemStructureDescription.xsd", SSD_NAME)
        try:
            root = ET.fromstring(ssd_bytes)
        except ET.ParseError:
            return problems
        system = root.find(_SSD + "System")
        if system is None:
            return problems + [f"{SSD_NAME}: no ssd:System element"]
        connectors: dict[tuple[str, str], tuple[str, str, str | None]] = {}
        with tempfile.TemporaryDirectory(prefix="cobotfmi-ssp-check-") as tmp:
            for component in system.iterfind(f"{_SSD}Elements/{_SSD}Component"):
                name = component.get("name")
                source = component.get("source", "")
                where = f"{SSD_NAME}: component '{name}'"
                if source not in names:
                    problems.append(f"{where}: source {source!r} is not in the archive")
                    continue
                fmu_file = Path(tmp) / f"{name}.fmu"
                fmu_file.write_bytes(archive.read(source))
                try:
                    model = read_model_description(str(fmu_file))
                except Exception as error:
                    problems.append(f"{where}: {source} is not a valid FMU: {error}")
                    continue
                variables = {v.name: v for v in model.modelVariables}
                for connector in component.iterfind(f"{_SSD}Connectors/{_SSD}Connector"):
                    cname, kind = connector.get("name"), connector.get("kind")
                    typed = next(iter(connector), None)
                    ctype = None if typed is None else typed.tag.rpartition("}")[2]
                    unit = None if typed is None else typed.get("unit")
                    variable = variables.get(cname)
                    if variable is None:
                        problems.append(f"{where}: connector {cname!r} is not a variable of {source}")
                        continue
                    if variable.causality != kind:
                        problems.append(f"{where}: connector {cname!r} has kind {kind!r} but the FMU "
                                        f"variable has causality {variable.causality!r}")
                    if ctype is not None and ctype != variable.type:
                        problems.append(f"{where}: connector {cname!r} has type {ctype} but the FMU "
                                        f"variable is a {variable.type}")
                    if ctype == "Real" and unit != (variable.unit or None):
                        problems.append(f"{where}: connector {cname!r} has unit {unit!r} but the FMU "
                                        f"variable has unit {variable.unit!r}")
                    connectors[(name, cname)] = (kind, ctype or variable.type, unit)
                for binding in component.iterfind(f"{_SSD}ParameterBindings/{_SSD}ParameterBinding"):
                    ssv_source = binding.get("source")
                    if ssv_source is None:
                        continue
                    if ssv_source not in names:
                        problems.append(f"{where}: parameter binding source {ssv_source!r} is not in the archive")
                        continue
                    ssv_bytes = archive.read(ssv_source)
                    problems += _schema_problems(ssv_bytes, "SystemStructureParameterValues.xsd", ssv_source)
                    problems += _parameter_problems(ssv_bytes, ssv_source, variables)
        targets = set()
        for connection in system.iterfind(f"{_SSD}Connections/{_SSD}Connection"):
            start = (connection.get("startElement"), connection.get("startConnector"))
            end = (connection.get("endElement"), connection.get("endConnector"))
            text = f"{SSD_NAME}: connection {'.'.join(map(str, start))} -> {'.'.join(map(str, end))}"
            if start not in connectors or end not in connectors:
                missing = [".".join(map(str, c)) for c in (start, end) if c not in connectors]
                problems.append(f"{text}: no connector {', '.join(missing)}")
                continue
            if connectors[start][0] != "output" or connectors[end][0] != "input":
                problems.append(f"{text}: must go from an output to an input (kinds "
                                f"{connectors[start][0]} -> {connectors[end][0]})")
            if connectors[start][1] != connectors[end][1]:
                problems.append(f"{text}: type {connectors[start][1]} -> {connectors[end][1]}")
            if end in targets:
                problems.append(f"{text}: input {'.'.join(end)} is connected more than once")
            targets.add(end)
    return problems


def _parameter_problems(ssv_bytes: bytes, where: str, variables: Mapping[str, Any]) -> list[str]:
    problems = []
    try:
        root = ET.fromstring(ssv_bytes)
    except ET.ParseError:
        return problems
    for parameter in root.iterfind(f"{_SSV}Parameters/{_SSV}Parameter"):
        name = parameter.get("name")
        typed = next(iter(parameter), None)
        kind = None if typed is None else typed.tag.rpartition("}")[2]
        variable = variables.get(name)
        if variable is None:
            problems.append(f"{where}: parameter {name!r} is not a variable of the FMU")
        elif variable.causality not in ("parameter", "input"):
            problems.append(f"{where}: {name!r} has causality {variable.causality}, not parameter or input")
        elif kind != variable.type:
            problems.append(f"{where}: {name!r} is given as {kind} but the FMU variable is a {variable.type}")
    return problems


@dataclasses.dataclass(frozen=True)
class SspExperiment:
    """The default experiment of an SSP: start and stop time, communication step (s)."""

    start_time: float
    stop_time: float | None
    step_size: float | None


def ssp_experiment(path) -> SspExperiment:
    """Read ``ssd:DefaultExperiment`` (and the OSP step size annotation) of an SSP archive."""
    with zipfile.ZipFile(path) as archive:
        root = ET.fromstring(archive.read(SSD_NAME))
    experiment = root.find(_SSD + "DefaultExperiment")
    if experiment is None:
        return SspExperiment(0.0, None, None)
    step = None
    for algorithm in experiment.iterfind(f"{_SSD}Annotations/{_SSC}Annotation/{_OSP}Algorithm/"
                                         f"{_OSP}FixedStepAlgorithm"):
        step = float(algorithm.get("baseStepSize"))
    stop = experiment.get("stopTime")
    return SspExperiment(float(experiment.get("startTime", 0.0)), None if stop is None else float(stop), step)


def _timing(path, step_size, stop_time) -> tuple[float, float, float, int]:
    experiment = ssp_experiment(path)
    h = step_size if step_size is not None else experiment.step_size
    stop = stop_time if stop_time is not None else experiment.stop_time
    if h is None or stop is None:
        raise SspError(f"{path}: no step size or stop time in the SSP's default experiment; pass "
                       "step_size= and stop_time=")
    start = experiment.start_time
    n_steps = round((stop - start) / h)
    if n_steps < 1 or abs((stop - start) / h - n_steps) > 1e-9 * max(1.0, n_steps):
        raise SspError(f"stop_time - start_time = {stop - start!r} s is not a whole number of steps of {h!r} s")
    return start, stop, h, n_steps


def _typed_value(kind: str, text: str):
    if kind == "Real":
        return float(text)
    if kind in ("Integer", "Enumeration"):
        return int(text)
    if kind == "Boolean":
        if text.strip().lower() in ("true", "1"):
            return True
        if text.strip().lower() in ("false", "0"):
            return False
        raise SspError(f"{text!r} is not an xs:boolean")
    return text


def _component_parameter_sets(ssd) -> dict[str, list]:
    """Component name -> list of fmpy Parameter objects from its ParameterBindings."""
    result = {}
    for element in ssd.system.elements:
        parameters = []
        for binding in getattr(element, "parameterBindings", []):
            prefix = binding.prefix or ""
            for parameter_set in binding.parameterValues:
                for parameter in parameter_set.parameters:
                    parameter.name = prefix + parameter.name
                    parameters.append(parameter)
        result[element.name] = parameters
    return result


def ssp_system(path, directory, output_variables=None, step_size=None, stop_time=None):
    """Read an SSP archive into a :class:`~cobotfmi.master.SystemDescription`.

    The archive is read with fmpy's SSP reader (which validates it against
    the SSP 1.0 schemas) and its FMUs are extracted into ``directory``, so
    the system can be run by the project's master, :class:`SteppedSystem`
    or the C host from the same file that libcosim and fmpy's SSP simulator
    run.

    Bound values of parameters become the components' parameters, those of
    unconnected inputs their constant inputs; bound start values of
    connected inputs are dropped (the connection supersedes them).

    Parameters
    ----------
    path : path-like
        The ``.ssp`` file.
    directory : path-like
        Where the FMUs are extracted (created if needed).
    output_variables : list of str, optional
        Recorded variables (``"component.variable"``, vector shorthand
        allowed); default all outputs.
    step_size, stop_time : float, optional
        Override the default experiment.

    Returns
    -------
    SystemDescription
    """
    from fmpy import read_model_description
    from fmpy.ssp.ssd import Component, read_ssd

    from .master import SystemDescription

    path = Path(path)
    start, stop, h, _ = _timing(path, step_size, stop_time)
    ssd = read_ssd(str(path))
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    parameter_sets = _component_parameter_sets(ssd)
    description = SystemDescription(name=ssd.name or path.stem, stop_time=stop, step_size=h, start_time=start,
                                    output_variables=None if output_variables is None else list(output_variables))
    connected = {(c.endElement, c.endConnector) for c in ssd.system.connections}
    with zipfile.ZipFile(path) as archive:
        for element in ssd.system.elements:
            if not isinstance(element, Component):
                raise SspError(f"{path}: element {element.name!r} is not a component (sub-systems are not supported)")
            target = directory / Path(element.source).name
            if not target.exists():
                target.write_bytes(archive.read(element.source))
            causality = {v.name: v.causality for v in read_model_description(str(target)).modelVariables}
            parameters, inputs = {}, {}
            for parameter in parameter_sets[element.name]:
                value = _typed_value(parameter.type, parameter.value)
                if causality.get(parameter.name) != "input":
                    parameters[parameter.name] = value
                elif (element.name, parameter.name) not in connected:
                    inputs[parameter.name] = value
                # else: the start value of a connected input, superseded by the connection
            description.add_component(element.name, target, parameters, inputs)
    for connection in ssd.system.connections:
        description.connect(f"{connection.startElement}.{connection.startConnector}",
                            f"{connection.endElement}.{connection.endConnector}")
    return description


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------


def _result(columns, data, engine, name, wall_time):
    """A :class:`~cobotfmi.results.SimulationResult` with the reference simulator's column names."""
    from .cosim import results_from_master

    raw = SimpleNamespace(columns=list(columns), data=np.asarray(data, dtype=float), wall_time=wall_time)
    result = results_from_master(raw, name)
    result.engine = engine
    return result


def _recorded(path, directory, record, step_size=None, stop_time=None):
    """The master's column names and ``component.variable`` names for the recorded variables."""
    from .master import System

    description = ssp_system(path, directory, output_variables=record, step_size=step_size, stop_time=stop_time)
    system = System.from_description(description)
    return description, system, [(c, system.variables[c]) for c in system.columns[1:]]


def _record_rows(n_steps: int, every: int) -> list[int]:
    """Step counts recorded: 0, every, 2 every, ..., and the last step."""
    rows = list(range(0, n_steps + 1, every))
    if rows[-1] != n_steps:
        rows.append(n_steps)
    return rows


def _record_every(h: float, output_interval) -> int:
    if output_interval is None:
        return 1
    every = round(output_interval / h)
    if every < 1 or abs(output_interval / h - every) > 1e-9 * max(1.0, every):
        raise SspError(f"output_interval = {output_interval!r} s is not a whole multiple of the step {h!r} s")
    return every


@contextlib.contextmanager
def _restore_sys_path():
    """pythonfmu puts every instance's resources directory on sys.path; take them off again."""
    before = list(sys.path)
    try:
        yield
    finally:
        sys.path[:] = before


# ---------------------------------------------------------------------------
# fmpy's SSP simulator
# ---------------------------------------------------------------------------


def _fmpy_set_value(original):
    """fmpy.ssp.simulation.set_value with String support and xs:boolean parsing (see module doc)."""
    from fmpy.ssp import simulation

    def set_value(component, name, value):
        variable = component.variables[name]
        if isinstance(value, str):
            value = _typed_value(variable.type, value)
        if variable.type == "String":
            component.fmu.setString([variable.valueReference], [value])
        elif variable.type == "Boolean":
            component.fmu.setBoolean([variable.valueReference], [bool(value)])
        else:
            original(component, name, value)

    set_value.__doc__ = simulation.set_value.__doc__
    return set_value


@contextlib.contextmanager
def _fixed_fmpy_set_value():
    from fmpy.ssp import simulation

    original = simulation.set_value
    simulation.set_value = _fmpy_set_value(original)
    try:
        yield
    finally:
        simulation.set_value = original


def run_ssp_fmpy(path, step_size=None, stop_time=None, output_interval=None, record=None):
    """Run an SSP archive with fmpy's SSP simulator (:mod:`fmpy.ssp.simulation`).

    fmpy's reader, ``instantiate_fmu``, ``do_step``, ``free_fmu`` and its
    Jacobi loop are used as they are, with the four corrections listed in the
    module docstring (parameter bindings, String/Boolean parameters, an
    initial exchange, exact time grid and labels).

    Parameters
    ----------
    path : path-like
        The ``.ssp`` file.
    step_size, stop_time : float, optional
        Default: the SSP's default experiment.
    output_interval : float, optional
        Recording interval, a multiple of the step; default every step.
    record : list of str, optional
        ``component.variable`` names of output connectors to record (vector
        shorthand allowed); default all outputs.

    Returns
    -------
    SimulationResult
        Engine ``"fmpy-ssp"``; columns as :func:`cobotfmi.cosim.simulate_fmi`'s.

    Raises
    ------
    fmpy.fmi1.FMICallException
        If an FMU call fails (e.g. a discarded step).
    """
    import fmpy
    from fmpy.ssp import simulation as fsim
    from fmpy.ssp.ssd import ParameterSet, read_ssd

    started = _time.perf_counter()
    path = Path(path)
    start, stop, h, n_steps = _timing(path, step_size, stop_time)
    every = _record_every(h, output_interval)
    with tempfile.TemporaryDirectory(prefix="cobotfmi-fmpy-ssp-") as tmp, _restore_sys_path():
        description, _, recorded = _recorded(path, tmp, record, h, stop)
        ssd = read_ssd(str(path))
        fsim.add_path(ssd.system)
        components = fsim.find_components(ssd.system)
        connectors = fsim.find_connectors(ssd.system)
        connections = fsim.get_connections(ssd.system)
        # (1) the SSD's parameter bindings, with the hierarchical names fmpy's set_parameters expects
        parameter_set = ParameterSet(name="bindings")
        for name, parameters in _component_parameter_sets(ssd).items():
            for parameter in parameters:
                parameter.name = f"{name}.{parameter.name}"
                parameter_set.parameters.append(parameter)
        output_connectors = {}
        for component in components:
            for connector in component.connectors:
                if connector.kind == "output":
                    output_connectors[f"{component.name}.{connector.name}"] = connector
        missing = [qualified for _, qualified in recorded if qualified not in output_connectors]
        if missing:
            raise SspError(f"{path}: fmpy's SSP simulator records only output connectors; "
                           f"{missing} are not output connectors in the SSD")
        sources = [output_connectors[qualified] for _, qualified in recorded]
        unzipdir = fmpy.extract(str(path))
        instantiated = []
        rows = _record_rows(n_steps, every)
        data = np.empty((len(rows), len(recorded) + 1))
        row = 0
        try:
            for connector in connectors:
                connector.value = 0.0
            with _fixed_fmpy_set_value():  # (2)
                for component in components:
                    fsim.instantiate_fmu(component, unzipdir, start, stop, parameter_set)
                    instantiated.append(component)
            # (3) initial exchange: read the outputs after initialization; then, as libcosim
            # does, N = len(components) times: set the inputs from the input connectors, read the
            # outputs, apply the connections (the values at t_0 are then consistent along every
            # feedthrough chain).  The first pass only reads: an input still at 0.0 (R = 0) would
            # make the controller report a singular configuration.
            for iteration in range(len(components) + 1):
                for component in components:
                    for connector in component.connectors:
                        if connector.kind == "input" and iteration > 0:
                            fsim.set_value(component, connector.name, connector.value)
                    for connector in component.connectors:
                        if connector.kind == "output":
                            connector.value = fsim.get_value(component, connector.name)
                for start_connector, end_connector in connections:
                    end_connector.value = start_connector.value
            data[row] = [start] + [float(c.value) for c in sources]
            row += 1
            for k in range(n_steps):
                t = start + k * h  # (4)
                for component in components:
                    fsim.do_step(component, t, h)
                for start_connector, end_connector in connections:
                    end_connector.value = start_connector.value
                if k + 1 == rows[row]:
                    data[row] = [start + (k + 1) * h] + [float(c.value) for c in sources]
                    row += 1
        finally:
            for component in instantiated:
                with contextlib.suppress(Exception):
                    fsim.free_fmu(component)
            shutil.rmtree(unzipdir, ignore_errors=True)
    columns = ["time"] + [column for column, _ in recorded]
    return _result(columns, data[:row], "fmpy-ssp", description.name, _time.perf_counter() - started)


# ---------------------------------------------------------------------------
# libcosim
# ---------------------------------------------------------------------------


def _libcosim_error() -> str:
    from libcosimpy._internal import get_last_error_message

    try:
        return get_last_error_message()
    except Exception:  # pragma: no cover - the message itself failed
        return "(no message from libcosim)"


def libcosim_version() -> str:
    """Version of the libcosim library inside libcosimpy, e.g. ``"0.11.2"``."""
    from libcosimpy._internal import libcosimc

    class _Version(ctypes.Structure):
        _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int), ("patch", ctypes.c_int)]

    function = libcosimc().cosim_libcosim_version
    function.restype = _Version
    version = function()
    return f"{version.major}.{version.minor}.{version.patch}"


def run_ssp_libcosim(path, step_size=None, stop_time=None, output_interval=None, record=None):
    """Run an SSP archive with libcosim (libcosimpy), fixed-step algorithm.

    Parameters
    ----------
    path : path-like
        The ``.ssp`` file; libcosim extracts it and reads its
        ``SystemStructure.ssd`` and .ssv files itself.
    step_size, stop_time : float, optional
        Default: the SSP's default experiment.
    output_interval : float, optional
        Recording interval, a multiple of the step; default every step.
    record : list of str, optional
        ``component.variable`` Real or Integer variables to record (vector
        shorthand allowed); default all outputs.

    Returns
    -------
    SimulationResult
        Engine ``"libcosim"``.

    Raises
    ------
    ImportError
        If libcosimpy is not installed.
    SspError
        If libcosim cannot load the SSP or the simulation fails (with
        libcosim's last error message).
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)  # its default is to print every FMI call on stderr
    started = _time.perf_counter()
    path = Path(path).resolve()
    start, stop, h, n_steps = _timing(path, step_size, stop_time)
    every = _record_every(h, output_interval)
    to_ns = lambda seconds: int(round(seconds * 1e9))  # noqa: E731
    if to_ns(h) * n_steps != to_ns(stop) - to_ns(start):
        raise SspError(f"step {h!r} s does not divide the interval into whole nanoseconds")
    with tempfile.TemporaryDirectory(prefix="cobotfmi-libcosim-") as tmp, _restore_sys_path():
        description, system, recorded = _recorded(path, tmp, record, h, stop)
        try:
            if to_ns(h) == to_ns(ssp_experiment(path).step_size or 0.0):
                # the algorithm of the SSD's OSP annotation (step and numWorkerThreads)
                execution = CosimExecution.from_ssp_file(str(path))
            else:
                execution = CosimExecution.from_ssp_file(str(path), step_size=to_ns(h))
        except AssertionError:
            raise SspError(f"libcosim could not load {path}: {_libcosim_error()}") from None
        try:
            indices = {info.name.decode(): info.index for info in execution.slave_infos()}
            variables = {}
            for name, index in indices.items():
                for v in execution.slave_variables(index):
                    variables[(name, v.name.decode())] = (v.reference, CosimVariableType(v.type))
            observer = CosimObserver.create_time_series(buffer_size=n_steps + 2)
            execution.add_observer(observer)
            plan = []
            for column, qualified in recorded:
                component, _, variable = qualified.partition(".")
                reference, kind = variables[(component, variable)]
                if kind not in (CosimVariableType.REAL, CosimVariableType.INTEGER):
                    raise SspError(f"{qualified} is a {kind.name.lower()} variable; libcosim's time series "
                                   "observer records only Real and Integer variables")
                if not observer.start_time_series(indices[component], reference, kind):
                    raise SspError(f"libcosim cannot observe {qualified}: {_libcosim_error()}")
                plan.append((indices[component], reference, kind))
            if not execution.simulate_until(to_ns(stop)):
                raise SspError(f"libcosim simulation of {path.name} failed at t = "
                               f"{execution.status().current_time * 1e-9:.6g} s: {_libcosim_error()}")
            steps = _record_rows(n_steps, every)
            data = np.empty((len(steps), len(plan) + 1))
            data[:, 0] = [start + k * h for k in steps]
            for j, (index, reference, kind) in enumerate(plan, start=1):
                getter = (observer.time_series_real_samples if kind == CosimVariableType.REAL
                          else observer.time_series_integer_samples)
                # libcosimpy 0.0.6 trims its sample arrays by counting step numbers equal to 0, so
                # a request starting at step 0 loses its last sample: ask for step 0 separately.
                _, numbers0, values0 = getter(index, reference, from_step=0, sample_count=2)
                _, numbers, values = getter(index, reference, from_step=1, sample_count=n_steps)
                by_step = dict(zip(list(numbers0[:1]) + list(numbers), list(values0[:1]) + list(values)))
                try:
                    data[:, j] = [by_step[k] for k in steps]
                except KeyError as error:
                    raise SspError(f"libcosim returned no sample for step {error} of {recorded[j - 1][1]} "
                                   f"(got steps {min(numbers)}..{max(numbers)})") from None
        finally:
            del execution
    columns = ["time"] + [column for column, _ in recorded]
    return _result(columns, data, "libcosim", description.name, _time.perf_counter() - started)


# ---------------------------------------------------------------------------
# A step-by-step master on fmpy.FMU2Slave
# ---------------------------------------------------------------------------


class FmuCallError(RuntimeError):
    """An FMI call of :class:`SteppedSystem` returned a status above fmi2Warning.

    Attributes
    ----------
    component, function : str
    status : int
        The FMI status (2 discard, 3 error, 4 fatal).
    time : float
        Communication point of the call.
    log : list of str
        The component's log messages so far.
    """

    def __init__(self, component, function, status, time, log):
        labels = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
        label = labels[status] if 0 <= status < len(labels) else str(status)
        detail = "; last log messages: " + " | ".join(log[-3:]) if log else ""
        super().__init__(f"component '{component}': {function} at t = {time:.6g} s returned fmi2{label}{detail}")
        self.component, self.function, self.status, self.time, self.log = component, function, status, time, log


class _Instance:
    """One FMU instance of a :class:`SteppedSystem`."""

    def __init__(self, name, fmu, model):
        self.name = name
        self.fmu = fmu
        self.model = model
        self.variables = {v.name: v for v in model.modelVariables}
        self.log: list[str] = []
        self.statuses: list[int] = []
        self.instantiated = False
        self.initialized = False


_GET = {"Real": "fmi2GetReal", "Integer": "fmi2GetInteger", "Enumeration": "fmi2GetInteger",
        "Boolean": "fmi2GetBoolean"}
_SET = {"Real": "fmi2SetReal", "Integer": "fmi2SetInteger", "Enumeration": "fmi2SetInteger",
        "Boolean": "fmi2SetBoolean"}


class SteppedSystem:
    """A fixed-step master on :class:`fmpy.fmi2.FMU2Slave`, driven one step at a time.

    It runs a :class:`~cobotfmi.master.SystemDescription` (checked and
    ordered by :meth:`cobotfmi.master.System.from_description`) in one of
    two schemes:

    ``"gauss-seidel"``
        The project master's: at t_k, in dependency order, set each
        component's inputs from the outputs already read and read its
        outputs, set the remaining (backward) inputs, then doStep all.  Gives
        the project master's results (to round-off).
    ``"jacobi"``
        libcosim's and fmpy's SSP simulator's: the same exchange at t_0
        (consistent initial values); then every step doStep all, read all
        outputs (connected and recorded) of every component, set all inputs
        from them.  An input thus holds over [t_k, t_k + h] the output its
        source produced at the end of its previous step, computed with the
        source's inputs of t_(k-1).

    Parameters
    ----------
    description : SystemDescription
    models_dir : path-like, optional
        Where relative FMU paths are looked up.
    scheme : {"gauss-seidel", "jacobi"}
    instance_prefix : str
        Prefix of the FMI instance names (to tell several systems apart).
    logging : bool
        Instantiate with ``loggingOn`` and keep each instance's messages in
        :attr:`logs`.

    Attributes
    ----------
    k : int
        Communication steps done; the current time is ``start + k h``.
    rows : list of list of float
        Recorded rows (time first), columns :attr:`columns`.
    """

    def __init__(self, description, models_dir=None, scheme="gauss-seidel", instance_prefix="", logging=True):
        from .master import System

        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        self.description = description
        self.system = System.from_description(description, models_dir=models_dir)
        self.scheme = scheme
        self.instance_prefix = instance_prefix
        self.logging = logging
        self.start = float(description.start_time)
        self.stop = float(description.stop_time)
        self.h = float(description.step_size)
        self.n_steps = self.system.n_steps
        self.record_every = self.system.record_every
        self.columns = list(self.system.columns)
        self._recorded = [tuple(self.system.variables[c].split(".", 1)) for c in self.columns[1:]]
        self._links = [_parse_connection(text) for text in self.system.connections]
        self.order = list(self.system.order)
        self.k = 0
        self.rows: list[list[float]] = []
        self.values: dict[tuple[str, str], float] = {}
        self.instances: dict[str, _Instance] = {}
        self._tmp = None
        self._callbacks = None
        self._plan_built = False

    # -- life cycle -----------------------------------------------------------

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def time(self) -> float:
        """Current communication point (s)."""
        return self.start + self.k * self.h

    @property
    def logs(self) -> dict[str, list[str]]:
        """Log messages per component (``"status category: message"``)."""
        return {name: inst.log for name, inst in self.instances.items()}

    def instantiate(self):
        """Load and instantiate the FMUs, setupExperiment, set the parameter values."""
        import fmpy
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE

        self._tmp = tempfile.mkdtemp(prefix="cobotfmi-stepped-")
        self._sys_path = list(sys.path)
        unzipped = {}
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self._callbacks = callbacks
        for name in self.order:
            path = self.system.fmu_paths[name]
            if path not in unzipped:
                unzipped[path] = fmpy.extract(str(path), os.path.join(self._tmp, f"{len(unzipped)}_{path.stem}"))
            model = read_model_description(str(path))
            fmu = FMU2Slave(guid=model.guid, unzipDirectory=unzipped[path],
                            modelIdentifier=model.coSimulation.modelIdentifier,
                            instanceName=self.instance_prefix + name)
            inst = _Instance(name, fmu, model)
            self.instances[name] = inst
            fmu.instantiate(visible=False, callbacks=callbacks, loggingOn=self.logging)
            inst.instantiated = True
        self._build_plan()
        self._setup()
        return self

    def _log(self, environment, instance_name, status, category, message):
        name = instance_name.decode(errors="replace") if instance_name else ""
        if name.startswith(self.instance_prefix):
            name = name[len(self.instance_prefix):]
        inst = self.instances.get(name)
        text = (message or b"").decode(errors="replace").replace("%%", "%")
        if inst is not None:
            inst.log.append(f"{status} {(category or b'').decode(errors='replace')}: {text}")
            inst.statuses.append(status)

    def _setup(self):
        for name in self.order:
            inst = self.instances[name]
            inst.fmu.setupExperiment(tolerance=None, startTime=self.start, stopTime=self.stop)
            spec = self.description.components[name]
            for variable, value in _scalar_parameters(spec, inst.model) + _scalar_parameters(
                    dataclasses.replace(spec, parameters=spec.inputs), inst.model):
                _set_fmpy_value(inst.fmu, variable, value)

    def _call(self, inst, function, *args):
        try:
            return function(*args)
        except Exception as error:
            status = getattr(error, "status", None)
            if status is None:
                raise
            raise FmuCallError(inst.name, getattr(error, "function", function.__name__), status,
                               self.time, list(inst.log)) from error

    def initialize(self):
        """enter/exitInitializationMode with the master's exchanges; records the first row."""
        self._build_plan()
        for name in self.order:
            inst = self.instances[name]
            self._call(inst, inst.fmu.enterInitializationMode)
        self._exchange_gauss_seidel(record=False)
        for name in self.order:
            inst = self.instances[name]
            self._call(inst, inst.fmu.exitInitializationMode)
            inst.initialized = True
        self.k = 0
        self.rows = []
        self._exchange_gauss_seidel(record=True)
        self._record()
        return self

    def start_run(self):
        """:meth:`instantiate` and :meth:`initialize`."""
        return self.instantiate().initialize()

    def _build_plan(self):
        if self._plan_built:
            return
        position = {name: i for i, name in enumerate(self.order)}
        self._connected = {name: [] for name in self.order}
        self._record_only = {name: [] for name in self.order}
        for a, x, b, y in self._links:
            variable = self.instances[a].variables[x]
            if variable not in self._connected[a]:
                self._connected[a].append(variable)
        for component, name in self._recorded:
            variable = self.instances[component].variables[name]
            if variable not in self._connected[component] and variable not in self._record_only[component]:
                self._record_only[component].append(variable)
        self._forward = {name: [] for name in self.order}
        self._backward = []
        for a, x, b, y in self._links:
            entry = (b, self.instances[b].variables[y], (a, x))
            if position[a] < position[b]:
                self._forward[b].append(entry)
            else:
                self._backward.append(entry)
        self._backward.sort(key=lambda e: position[e[0]])
        self._plan_built = True

    def _read(self, name, variables):
        inst = self.instances[name]
        for kind in ("Real", "Integer", "Enumeration", "Boolean"):
            group = [v for v in variables if v.type == kind]
            if not group:
                continue
            vrs = [v.valueReference for v in group]
            getter = {"Real": inst.fmu.getReal, "Integer": inst.fmu.getInteger,
                      "Enumeration": inst.fmu.getInteger, "Boolean": inst.fmu.getBoolean}[kind]
            values = self._call(inst, getter, vrs)
            for variable, value in zip(group, values):
                self.values[(name, variable.name)] = float(value)

    def _write(self, entries):
        by_target: dict[tuple[str, str], list] = {}
        for target, variable, source in entries:
            by_target.setdefault((target, variable.type), []).append((variable, self.values[source]))
        for (target, kind), pairs in by_target.items():
            inst = self.instances[target]
            vrs = [v.valueReference for v, _ in pairs]
            if kind == "Real":
                self._call(inst, inst.fmu.setReal, vrs, [value for _, value in pairs])
            elif kind in ("Integer", "Enumeration"):
                self._call(inst, inst.fmu.setInteger, vrs, [int(value) for _, value in pairs])
            elif kind == "Boolean":
                self._call(inst, inst.fmu.setBoolean, vrs, [bool(value) for _, value in pairs])

    def _exchange_gauss_seidel(self, record):
        for name in self.order:
            self._write(self._forward[name])
            self._read(name, self._connected[name])
        self._write(self._backward)
        if record:
            for name in self.order:
                self._read(name, self._record_only[name])

    def _recording_now(self) -> bool:
        return self.k % self.record_every == 0 or self.k == self.n_steps

    def _record(self):
        self.rows.append([self.time] + [self.values[key] for key in self._recorded])

    def step(self, count=1):
        """Do ``count`` communication steps (default one); record on the output grid.

        Raises
        ------
        FmuCallError
            If an FMU call returns fmi2Discard or worse.
        """
        for _ in range(count):
            if self.k >= self.n_steps:
                raise RuntimeError(f"the run is complete: {self.n_steps} steps to t = {self.stop} s")
            t = self.time
            for name in self.order:
                inst = self.instances[name]
                self._call(inst, inst.fmu.doStep, t, self.h)
            self.k += 1
            if self.scheme == "gauss-seidel":
                self._exchange_gauss_seidel(self._recording_now())
            else:
                for name in self.order:
                    self._read(name, self._connected[name] + self._record_only[name])
                for name in self.order:
                    self._write(self._forward[name])
                self._write(self._backward)
            if self._recording_now():
                self._record()
        return self

    def run_to_end(self):
        """Step to the stop time."""
        return self.step(self.n_steps - self.k)

    def result(self, engine=None):
        """The rows recorded so far as a :class:`~cobotfmi.results.SimulationResult`."""
        return _result(self.columns, np.array(self.rows, dtype=float).reshape(-1, len(self.columns)),
                       engine or f"stepped-{self.scheme}", self.description.name, float("nan"))

    # -- FMU state and reset -------------------------------------------------

    def get_state(self):
        """Save every FMU's state (fmi2GetFMUstate) and the master's own state."""
        states = {name: self._call(inst, inst.fmu.getFMUstate) for name, inst in self.instances.items()}
        return {"fmus": states, "k": self.k, "values": dict(self.values), "rows": len(self.rows)}

    def set_state(self, state, truncate_rows=True):
        """Restore a state from :meth:`get_state` (or :meth:`deserialize_state`)."""
        for name, fmu_state in state["fmus"].items():
            inst = self.instances[name]
            self._call(inst, inst.fmu.setFMUstate, fmu_state)
        self.k = state["k"]
        self.values = dict(state["values"])
        if truncate_rows:
            del self.rows[state["rows"]:]

    def free_state(self, state):
        """fmi2FreeFMUstate for every FMU state in ``state``."""
        for name, fmu_state in state["fmus"].items():
            inst = self.instances[name]
            self._call(inst, inst.fmu.freeFMUstate, fmu_state)

    def serialize_state(self, state):
        """fmi2SerializeFMUstate of every FMU state: a picklable dict of bytes and numbers."""
        blobs = {name: self._call(self.instances[name], self.instances[name].fmu.serializeFMUstate, s)
                 for name, s in state["fmus"].items()}
        return {"fmus": blobs, "k": state["k"], "values": dict(state["values"]), "rows": state["rows"]}

    def deserialize_state(self, serialized):
        """fmi2DeSerializeFMUstate into this system's instances (inverse of :meth:`serialize_state`)."""
        states = {name: self._call(self.instances[name], self.instances[name].fmu.deSerializeFMUstate, blob)
                  for name, blob in serialized["fmus"].items()}
        return {"fmus": states, "k": serialized["k"], "values": dict(serialized["values"]),
                "rows": serialized["rows"]}

    def reset(self):
        """fmi2Reset every instance, set the parameters again and re-initialise (first row recorded)."""
        for name in self.order:
            inst = self.instances[name]
            self._call(inst, inst.fmu.reset)
            inst.initialized = False
        self.values = {}
        self._setup()
        return self.initialize()

    def terminate(self):
        """fmi2Terminate every initialised instance."""
        for name in self.order:
            inst = self.instances[name]
            if inst.initialized:
                self._call(inst, inst.fmu.terminate)
                inst.initialized = False

    def close(self):
        """Terminate (if needed) and free every instance, in reverse order; remove the extracted FMUs."""
        for name in reversed(self.order):
            inst = self.instances.get(name)
            if inst is None or not inst.instantiated:
                continue
            if inst.initialized:
                with contextlib.suppress(Exception):
                    inst.fmu.terminate()
                inst.initialized = False
            with contextlib.suppress(Exception):
                inst.fmu.freeInstance()
            inst.instantiated = False
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            sys.path[:] = [p for p in sys.path if not str(p).startswith(self._tmp)]
            self._tmp = None

    def run(self):
        """Instantiate, initialise, step to the stop time, close; return the result."""
        try:
            self.start_run()
            self.run_to_end()
            self.terminate()
            return self.result()
        finally:
            self.close()


def _set_fmpy_value(fmu, variable, value):
    vr = [variable.valueReference]
    if variable.type == "Real":
        fmu.setReal(vr, [float(value)])
    elif variable.type in ("Integer", "Enumeration"):
        fmu.setInteger(vr, [int(value)])
    elif variable.type == "Boolean":
        fmu.setBoolean(vr, [bool(value)])
    elif variable.type == "String":
        fmu.setString(vr, [str(value)])
    else:
        raise TypeError(f"cannot set {variable.name} of type {variable.type}")


def run_stepped(description, scheme="gauss-seidel", models_dir=None):
    """Run a system with :class:`SteppedSystem` in the given scheme; return its result."""
    return SteppedSystem(description, models_dir=models_dir, scheme=scheme).run()


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------


def _command_export_ssp(args):
    from .cli import resolve_scenarios

    out = Path(args.out)
    for scenario in resolve_scenarios(args.scenarios):
        path = export_ssp(scenario, out, models_dir=args.models, step_size=args.step)
        problems = validate_ssp(path)
        if problems:
            raise SspError(f"{path} is not valid:\n" + "\n".join(problems))
        print(f"wrote {path}")
    return 0


def _command_run_ssp(args):
    from .cosim import RECORDED

    runner = {"fmpy": run_ssp_fmpy, "libcosim": run_ssp_libcosim}[args.engine]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = runner(args.ssp, step_size=args.step, stop_time=args.stop, output_interval=args.output_interval,
                    record=RECORDED)
    csv = result.write_csv(out / f"{Path(args.ssp).stem}-{args.engine}.csv")
    print(f"{Path(args.ssp).name}: {args.engine}, {result.time[-1]:g} s simulated in "
          f"{result.wall_time:.2f} s; wrote {csv}")
    return 0


def register_cli(subparsers):
    """Add the ``export-ssp`` and ``run-ssp`` sub-commands to the ``cobot-fmi`` parser."""
    p = subparsers.add_parser("export-ssp", help="write scenarios as SSP 1.0 archives (SCENARIO.ssp)")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="a scenario name, 'all', or FILE.py:NAME")
    p.add_argument("--out", default="ssp", help="output directory (default: ssp)")
    p.add_argument("--models", default="models",
                   help="directory of the FMUs; missing or stale ones are built (default: models)")
    p.add_argument("--step", type=float, default=0.001, help="communication step in s (default: 0.001)")
    p.set_defaults(func=_command_export_ssp)
    p = subparsers.add_parser("run-ssp", help="run an SSP archive with fmpy's SSP simulator or libcosim")
    p.add_argument("ssp", metavar="FILE.ssp")
    p.add_argument("--engine", choices=("fmpy", "libcosim"), default="libcosim",
                   help="libcosim (libcosimpy, default) or fmpy's SSP simulator; both step all "
                        "FMUs in parallel (Jacobi), see cobotfmi.ssp")
    p.add_argument("--step", type=float, default=None, help="communication step in s (default: the SSP's)")
    p.add_argument("--stop", type=float, default=None, help="stop time in s (default: the SSP's)")
    p.add_argument("--output-interval", type=float, default=0.01, help="recording interval in s (default 0.01)")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.set_defaults(func=_command_run_ssp)
