"""Checking an SSP archive against the SSP 1.0 schemas and against its FMUs."""

from __future__ import annotations

import os
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import fmpy.ssp.ssd
from fmpy import read_model_description
from lxml import etree

from .archive import _SSD, _SSV, SSD_NAME

__all__ = ["validate_ssp"]

def _schema(name: str):

    return etree.XMLSchema(file=os.path.join(os.path.dirname(fmpy.ssp.ssd.__file__), "schema", name))


def _schema_problems(document: bytes, schema_name: str, where: str) -> list[str]:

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
                problems += _component_problems(component, archive, names, Path(tmp), connectors)
    return problems + _connection_problems(system, connectors)


def _component_problems(component, archive, names, tmp: Path, connectors) -> list[str]:
    """Problems of one ssd:Component: its FMU, connectors and parameter bindings.

    Adds its connectors to `connectors` ((component, connector) -> (kind, type, unit)).
    """
    name = component.get("name")
    source = component.get("source", "")
    where = f"{SSD_NAME}: component '{name}'"
    if source not in names:
        return [f"{where}: source {source!r} is not in the archive"]
    fmu_file = tmp / f"{name}.fmu"
    fmu_file.write_bytes(archive.read(source))
    try:
        model = read_model_description(str(fmu_file))
    except Exception as error:
        return [f"{where}: {source} is not a valid FMU: {error}"]
    problems = []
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
    return problems


def _connection_problems(system, connectors) -> list[str]:
    """Connections that do not join an output connector to an input connector of the same type once."""
    problems = []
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


