"""Writing a system description as an SSP 1.0 archive (SSD, parameter sets, FMUs)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from fmpy import read_model_description

from .. import __version__
from ..cosim import Engine, System, scenario_system
from ..backends import ensure_fmus
from ..fmi.slavebase import format_real
from ..scenarios import get_scenario
from .archive import _OSP, _SSC, _SSD, _SSV, OSP_ANNOTATION, SSD_NAME, SspError

__all__ = ["CONNECTOR_CHOICES", "export_ssp", "initial_input_values", "system_ssd", "write_ssp"]

_BASE_UNIT_ATTRIBUTES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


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
    """Values of the connected inputs at the start time, after the engine's initialization.

    The FMUs are instantiated and initialised with the engine (its exchange
    between enter- and exitInitializationMode and after it); every connected
    input then holds the value its source has at t_0.

    Returns
    -------
    dict
        ``(component, input name) -> value``.
    """
    with Engine(description, models_dir=models_dir, quiet=True, fmu_logging=False) as engine:
        engine.initialize()
        return engine.connected_input_values()


def system_ssd(description, models_dir=None, connectors="all", input_start_values=True,
               generation_tool: str | None = None):
    """The SSD and parameter sets of a :class:`~cobotfmi.cosim.SystemDescription`.

    Parameters
    ----------
    description : SystemDescription
        The system; it is checked with :meth:`cobotfmi.cosim.System.from_description`.
    models_dir : path-like, optional
        Where relative FMU paths of the description are looked up.
    connectors : {"all", "connected"}
        ``"all"``: a connector for every output and connected input of every FMU
        (unconnected inputs take their bound constants); ``"connected"``: only
        those used by connections
        (fmpy's SSP simulator reads every output connector after every step,
        so this is much faster there).
    input_start_values : bool
        Also bind the start value of every connected input to the value its
        source has at the start time (see :func:`initial_input_values`).
        SSP allows parameter sets to give start values of inputs.  A master
        that exchanges values during initialization (the project's engine,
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
    if connectors not in CONNECTOR_CHOICES:
        raise ValueError(f"connectors must be one of {CONNECTOR_CHOICES}, got {connectors!r}")
    system = System.from_description(description, models_dir=models_dir)
    fmu_paths = system.fmu_paths
    models = {name: read_model_description(str(path)) for name, path in fmu_paths.items()}
    links = [_parse_connection(text) for text in system.connections]
    used = {(a, x) for a, x, _, _ in links} | {(b, y) for _, _, b, y in links}
    starts = initial_input_values(description, models_dir) if input_start_values else {}
    resources, fmu_members = _fmu_members(fmu_paths)
    root = ET.Element(_SSD + "SystemStructureDescription", {
        "version": "1.0", "name": description.name,
        "generationTool": generation_tool or f"cobotfmi {__version__}"})
    system_el = ET.SubElement(root, _SSD + "System", {"name": description.name})
    elements = ET.SubElement(system_el, _SSD + "Elements")
    used_units = []
    for name in description.components:
        model = models[name]
        attributes = {"name": name, "type": "application/x-fmu-sharedlibrary",
                      "source": fmu_members[fmu_paths[name]]}
        if description.components[name].kind == "me":   # SSP 1.0: which FMI kind to use
            if model.modelExchange is None:
                raise ValueError(f"component '{name}' is kind = \"me\", but "
                                 f"{fmu_paths[name].name} declares no ModelExchange (build the "
                                 "native FMUs: cobot-fmi build --backend native)")
            attributes["implementation"] = "ModelExchange"
        component = ET.SubElement(elements, _SSD + "Component", attributes)
        used_units += _connectors(component, name, model, None if connectors == "all" else used,
                                  used)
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
    _default_experiment(root, description)
    return _xml_bytes(root), resources


def _fmu_members(fmu_paths):
    """Archive members ``resources/NAME.fmu`` of the FMU files, once per file."""
    resources: dict[str, Path | bytes] = {}
    fmu_members: dict[Path, str] = {}
    for name, path in fmu_paths.items():
        if path not in fmu_members:
            member = f"resources/{path.name}"
            if member in resources:
                member = f"resources/{name}_{path.name}"
            fmu_members[path] = member
            resources[member] = path
    return resources, fmu_members


def _connectors(component, name, model, used, connected):
    """Add a component's ``ssd:Connectors`` (all outputs and connected inputs, or those
    in `used`). An unconnected input (e.g. a force-driven cobot's ``operator_speed``, or
    the force inputs of a speed-driven system) gets no connector: its constant is bound
    by the component's parameter set (fmpy's SSP simulator fails on an input connector
    without a connection).

    Returns the units of its Real connectors.
    """
    units = []
    connectors_el = ET.SubElement(component, _SSD + "Connectors")
    for variable in model.modelVariables:
        if variable.causality not in ("input", "output"):
            continue
        if used is not None and (name, variable.name) not in used:
            continue
        if variable.causality == "input" and (name, variable.name) not in connected:
            continue  # an unconnected input: its constant is bound by the parameter set
        connector = ET.SubElement(connectors_el, _SSD + "Connector",
                                  {"name": variable.name, "kind": variable.causality})
        if variable.type == "Real":
            attrib = {"unit": variable.unit} if variable.unit else {}
            ET.SubElement(connector, _SSC + "Real", attrib)
            units.append(variable.unit)
        elif variable.type in ("Integer", "Boolean", "String"):
            ET.SubElement(connector, _SSC + variable.type)
        else:
            raise SspError(f"{name}.{variable.name}: type {variable.type} is not supported in the SSP export")
    if not len(connectors_el):
        component.remove(connectors_el)
    return units


def _default_experiment(root, description):
    """``ssd:DefaultExperiment`` with the OSP fixed-step algorithm annotation libcosim reads."""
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
               name=None, kind="cs") -> Path:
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
    kind : {"cs", "me"} or dict
        FMI kind of the components (:func:`~cobotfmi.cosim.scenario_system`); a
        model-exchange one is marked ``implementation="ModelExchange"`` in the SSD.

    Returns
    -------
    pathlib.Path
        The archive.
    """

    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    target = Path(out_dir) / f"{name or scenario.name}.ssp"
    with contextlib.ExitStack() as stack:
        if models_dir is None:
            models_dir = stack.enter_context(tempfile.TemporaryDirectory(prefix="cobotfmi-ssp-"))
        ensure_fmus([scenario.architecture], models_dir)
        description = scenario_system(scenario, step_size, None, models_dir, kind=kind)
        return write_ssp(description, target, models_dir, connectors, input_start_values)
