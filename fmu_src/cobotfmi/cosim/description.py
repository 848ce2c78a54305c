"""System description: components, connections, timing and outputs, as data or TOML.

The TOML schema and the checks are described in ``docs/engine.md``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Union

__all__ = ["ComponentDescription", "Connection", "SystemDescription", "SystemDescriptionError",
           "load_system"]

#: Communication step used when a description gives none, in s.
DEFAULT_STEP_SIZE = 1e-3

#: Scalar values accepted for parameters and constant inputs.
ScalarValue = Union[float, int, bool, str]
#: Parameter or constant-input value; a list sets ``NAME[1]``, ``NAME[2]``, ...
ParameterValue = Union[ScalarValue, Sequence[ScalarValue]]


class SystemDescriptionError(ValueError):
    """The system description is malformed (schema, timing, names).

    Parameters
    ----------
    problems : list of str
        One message per problem found.
    source : str, optional
        Where the description came from (a file path), for the message.

    Attributes
    ----------
    problems : list of str
        The individual problems.
    """

    def __init__(self, problems: Sequence[str], source: str | None = None):
        self.problems = list(problems)
        origin = f" in {source}" if source else ""
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid system description{origin}:\n{lines}")



#: The FMI kinds a component may be instantiated as.
COMPONENT_KINDS = ("cs", "me")

_REQUIRED = object()
#: Timing keys of the [system] table and their defaults.
_SYSTEM_TIMING_DEFAULTS: dict[str, Any] = {
    "step_size": DEFAULT_STEP_SIZE,
    "start_time": 0.0,
    "stop_time": _REQUIRED,
    "output_interval": None,
}


@dataclasses.dataclass
class ComponentDescription:
    """One FMU instance of a system.

    Parameters
    ----------
    name : str
        Component (and FMU instance) name, unique in the system, without ".".
    fmu : str or pathlib.Path
        Path of the ``.fmu`` file; relative paths are resolved against the
        FMU search directories (see :meth:`System.from_description`).
    parameters : dict
        Parameter name -> value, set before initialization.  A list value
        sets the elements ``NAME[1]``, ``NAME[2]``, ...
    inputs : dict
        Input name -> constant value for inputs that are not connected.
    kind : {"cs", "me"}
        Which FMI kind of the FMU to instantiate: co-simulation (the default, stepped by
        the engine) or model exchange (integrated with the system's other model-exchange
        components by one solver, :mod:`.model_exchange`).
    """

    name: str
    fmu: str | Path
    parameters: dict[str, ParameterValue] = dataclasses.field(default_factory=dict)
    inputs: dict[str, ParameterValue] = dataclasses.field(default_factory=dict)
    kind: str = "cs"


@dataclasses.dataclass(frozen=True)
class Connection:
    """A connection from an output to an input, as ``"component.variable"``.

    Either side may use the vector shorthand ``"comp.phi"`` for the elements
    ``phi[1]``, ``phi[2]``, ... (both sides must have the same elements).
    """

    source: str
    target: str

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


@dataclasses.dataclass
class SystemDescription:
    """Data describing a system: components, connections, timing, outputs.

    Parameters
    ----------
    name : str
        Name of the system (used in messages and the progress line).
    stop_time : float
        End of the simulation in s.
    step_size : float, optional
        Communication step size in s (default 1 ms).
    start_time : float, optional
        Start of the simulation in s (default 0).
    output_interval : float or None, optional
        Recording interval in s, a multiple of `step_size`; None records
        every communication step.
    components : dict of str to ComponentDescription
        Components by name, in declaration order.
    connections : list of Connection
        Output -> input connections.
    output_variables : list of str or None
        ``"component.variable"`` names to record (vector shorthand allowed);
        None records all outputs of all components.
    fmu_search_dirs : list of pathlib.Path
        Directories searched, in order, for relative FMU paths.
    source : pathlib.Path or None
        The TOML file this description was read from, if any.

    Examples
    --------
    >>> system = SystemDescription(name="loop", stop_time=1.0)
    >>> integrator = system.add_component("integrator", "integrator.fmu", parameters={"x0": 1.0})
    >>> gain = system.add_component("gain", "gain.fmu", parameters={"k": -2.0})
    >>> system.connect("integrator.x", "gain.u")
    >>> system.connect("gain.y", "integrator.u")
    >>> sorted(system.components)
    ['gain', 'integrator']

    ``run_system(system, out_csv="results/loop.csv")`` then checks and runs
    it (relative FMU paths are looked up in the current directory unless
    ``models_dir`` is given).
    """

    name: str
    stop_time: float
    step_size: float = DEFAULT_STEP_SIZE
    start_time: float = 0.0
    output_interval: float | None = None
    components: dict[str, ComponentDescription] = dataclasses.field(default_factory=dict)
    connections: list[Connection] = dataclasses.field(default_factory=list)
    output_variables: list[str] | None = None
    fmu_search_dirs: list[Path] = dataclasses.field(default_factory=list)
    source: Path | None = None

    def add_component(
        self,
        name: str,
        fmu: str | Path,
        parameters: Mapping[str, ParameterValue] | None = None,
        inputs: Mapping[str, ParameterValue] | None = None,
    ) -> ComponentDescription:
        """Add a component (FMU instance) and return its description.

        Parameters
        ----------
        name : str
            Unique component name without ".".
        fmu : str or pathlib.Path
            Path of the FMU file.
        parameters, inputs : mapping, optional
            Parameter values and constant input values, see
            :class:`ComponentDescription`.

        Returns
        -------
        ComponentDescription
            The new component, which may still be modified.

        Raises
        ------
        SystemDescriptionError
            If the name is already used or is not a valid component name.
        """
        problem = component_name_problem(name)
        if problem is None and name in self.components:
            problem = f"component '{name}' is defined twice"
        if problem is not None:
            raise SystemDescriptionError([problem])
        component = ComponentDescription(
            name=name, fmu=fmu, parameters=dict(parameters or {}), inputs=dict(inputs or {})
        )
        self.components[name] = component
        return component

    def connect(self, source: str, target: str) -> None:
        """Connect the output `source` to the input `target` (``"comp.var"``)."""
        self.connections.append(Connection(source, target))

    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, Any],
        *,
        default_name: str = "system",
        fmu_search_dirs: Sequence[str | Path] = (),
        source: Path | None = None,
    ) -> "SystemDescription":
        """Build a description from the TOML structure (schema: docs/engine.md).

        Parameters
        ----------
        data : mapping
            The parsed TOML document.
        default_name : str, optional
            Name used if ``[system] name`` is missing.
        fmu_search_dirs : sequence of path-like, optional
            Directories for relative FMU paths.
        source : pathlib.Path, optional
            File the data came from (for messages).

        Returns
        -------
        SystemDescription

        Raises
        ------
        SystemDescriptionError
            Listing every schema problem found.
        """
        problems: list[str] = []
        _check_keys(data, {"system", "components", "connections", "output"}, "top level", problems)
        name, timing = _read_system_table(data, default_name, problems)
        description = cls(
            name=name,
            stop_time=timing["stop_time"],
            step_size=timing["step_size"],
            start_time=timing["start_time"],
            output_interval=timing["output_interval"],
            components=_read_components(data, problems),
            connections=_read_connections(data, problems),
            output_variables=_read_output_variables(data, problems),
            fmu_search_dirs=[Path(d) for d in fmu_search_dirs],
            source=source,
        )
        if problems:
            raise SystemDescriptionError(problems, str(source) if source else None)
        return description


def _read_system_table(data: Mapping, default_name: str, problems: list[str]):
    """Name and timing (s) of the ``[system]`` table; defaults where keys are missing."""
    system_table = _table(data.get("system", {}), "[system]", problems)
    _check_keys(system_table, {"name", *_SYSTEM_TIMING_DEFAULTS}, "[system]", problems)
    name = system_table.get("name", default_name)
    if not isinstance(name, str) or not name:
        problems.append(f"[system] name must be a non-empty string, got {name!r}")
        name = default_name
    timing: dict[str, float | None] = {}
    for key, default in _SYSTEM_TIMING_DEFAULTS.items():
        value = system_table.get(key, default)
        if value is _REQUIRED:
            problems.append(f"[system] {key} is required (time in s)")
            value = math.nan
        elif value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            problems.append(f"[system] {key} must be a number (s), got {value!r}")
            value = math.nan
        timing[key] = None if value is None else float(value)
    return name, timing


def _read_components(data: Mapping, problems: list[str]) -> dict[str, ComponentDescription]:
    """The ``[components.NAME]`` tables."""
    components = {}
    for comp_name, comp_table in _table(data.get("components", {}), "[components]", problems).items():
        where = f"[components.{comp_name}]"
        problem = component_name_problem(comp_name)
        if problem is not None:
            problems.append(problem)
            continue
        comp_table = _table(comp_table, where, problems)
        _check_keys(comp_table, {"fmu", "parameters", "inputs", "kind"}, where, problems)
        kind = comp_table.get("kind", "cs")
        if kind not in COMPONENT_KINDS:
            problems.append(f"{where} kind = {kind!r}; expected one of {list(COMPONENT_KINDS)} "
                            "(co-simulation or model exchange)")
            kind = "cs"
        fmu = comp_table.get("fmu")
        if not isinstance(fmu, str) or not fmu:
            problems.append(f"{where} fmu must be the path of an .fmu file, got {fmu!r}")
            fmu = ""
        values = {}
        for sub in ("parameters", "inputs"):
            values[sub] = _table(comp_table.get(sub, {}), f"{where[:-1]}.{sub}]", problems)
        components[comp_name] = ComponentDescription(
            name=comp_name, fmu=fmu, parameters=dict(values["parameters"]),
            inputs=dict(values["inputs"]), kind=kind,
        )
    return components


def _read_connections(data: Mapping, problems: list[str]) -> list[Connection]:
    """The ``[[connections]]`` tables."""
    connections = data.get("connections", [])
    if not isinstance(connections, list):
        problems.append("connections must be an array of tables ([[connections]])")
        return []
    result = []
    for number, entry in enumerate(connections, start=1):
        where = f"[[connections]] #{number}"
        if not isinstance(entry, Mapping):
            problems.append(f"{where} must be a table with 'from' and 'to'")
            continue
        _check_keys(entry, {"from", "to"}, where, problems)
        source_ref, target_ref = entry.get("from"), entry.get("to")
        if not isinstance(source_ref, str) or not isinstance(target_ref, str):
            problems.append(
                f"{where} needs from = \"comp.output\" and to = \"comp.input\", "
                f"got from={source_ref!r}, to={target_ref!r}"
            )
            continue
        result.append(Connection(source_ref, target_ref))
    return result


def _read_output_variables(data: Mapping, problems: list[str]) -> list[str] | None:
    """``[output] variables``, or None (record every output)."""
    output = _table(data.get("output", {}), "[output]", problems)
    _check_keys(output, {"variables"}, "[output]", problems)
    if "variables" not in output:
        return None
    variables = output["variables"]
    if not isinstance(variables, list) or not all(isinstance(v, str) for v in variables):
        problems.append("[output] variables must be a list of \"comp.variable\" strings")
        return None
    return list(variables)


def _check_keys(table: Mapping, allowed: set[str], where: str, problems: list[str]) -> None:
    if not isinstance(table, Mapping):
        return
    for key in table:
        if key not in allowed:
            hint = difflib.get_close_matches(key, sorted(allowed), n=1)
            suggestion = f" (did you mean '{hint[0]}'?)" if hint else ""
            problems.append(
                f"unknown key '{key}' in {where}{suggestion}; allowed: {', '.join(sorted(allowed))}"
            )


def _table(value: Any, where: str, problems: list[str]) -> Mapping:
    if isinstance(value, Mapping):
        return value
    problems.append(f"{where} must be a table, got {type(value).__name__}")
    return {}


def component_name_problem(name: Any) -> str | None:
    if not isinstance(name, str) or not name or "." in name or name != name.strip():
        return f"invalid component name {name!r}: expected a non-empty name without '.' or spaces at the ends"
    return None


def load_system(path: str | Path, models_dir: str | Path | None = None) -> SystemDescription:
    """Read a system description from a TOML file.

    Parameters
    ----------
    path : path-like
        The system's TOML file (schema: docs/engine.md).
    models_dir : path-like, optional
        Directory searched first for relative FMU paths; the TOML file's
        directory is searched next.

    Returns
    -------
    SystemDescription

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    SystemDescriptionError
        If the file is not valid TOML or does not follow the schema.
    """
    path = Path(path)
    with path.open("rb") as stream:
        try:
            data = tomllib.load(stream)
        except tomllib.TOMLDecodeError as error:
            raise SystemDescriptionError([f"not valid TOML: {error}"], str(path)) from error
    search_dirs = ([Path(models_dir)] if models_dir is not None else []) + [path.resolve().parent]
    return SystemDescription.from_dict(
        data, default_name=path.stem, fmu_search_dirs=search_dirs, source=path
    )
