"""Fixed-step co-simulation master for FMI 2.0 Co-Simulation FMUs (on fmpy).

A *system* is a set of FMU instances ("components"), the connections
between their variables, parameter values, a communication grid and a list
of variables to record.  It is described as data, one TOML file per
scenario (read with :mod:`tomllib`), or built directly in Python as a
:class:`SystemDescription`.  :meth:`System.from_description` checks the
description against the FMUs' ``modelDescription.xml`` files and orders the
components; :meth:`System.run` (or :func:`run_system`) simulates it and
returns :class:`Results`, writing a CSV file while it runs.

System description (TOML schema)
--------------------------------
.. code-block:: toml

    [system]
    name = "scenario"        # optional, default: the TOML file's stem
    step_size = 0.001        # communication step h in s, optional, default 0.001
    start_time = 0.0         # s, optional, default 0
    stop_time = 2.0          # s, required; (stop - start) must be a multiple of h
    output_interval = 0.01   # s, optional, a multiple of h; default: every step

    [components.plant]       # one table per component; NAME must not contain "."
    fmu = "plant.fmu"        # absolute path, or relative to the models directory
                             # (argument of load_system), falling back to the
                             # directory of the TOML file

    [components.plant.parameters]   # optional; causality="parameter" variables,
    mass = 2.5                      # variability fixed or tunable.  Values: float,
    n_links = 3                     # int, bool or string matching the variable's
    use_friction = true             # type (an int is accepted for a Real).
    q0 = [0.1, 0.2, 0.3]            # a list sets the elements q0[1], q0[2], q0[3]
    "q_max[2]" = 1.5                # single elements are quoted keys

    [components.controller]
    fmu = "controller.fmu"

    [components.controller.inputs]  # optional; inputs held at a constant value
    v_ref = 0.1                     # instead of being connected

    [[connections]]                 # one table per connection: output -> input
    from = "plant.R"
    to = "controller.R"

    [[connections]]                 # vector shorthand: connects phi[1] -> phi[1],
    from = "plant.phi"              # phi[2] -> phi[2], ... when neither side has a
    to = "controller.phi"           # scalar named "phi" and both have the same
                                    # elements
    [output]
    variables = ["plant.R", "controller.s_p", "plant.phi"]   # optional; any
        # variable (vector shorthand allowed); default: all outputs of all
        # components in declaration order

Unknown keys anywhere are reported as errors (typos do not pass silently).
:func:`load_system` reads such a file; the same structure as a Python
``dict`` goes through :meth:`SystemDescription.from_dict`.

Checks before running
---------------------
:meth:`System.from_description` reports every problem at once in one
:class:`WiringError` (a :class:`ValueError`), each naming the offending
``component.variable``: unknown FMU file or component, unknown variable,
connection from a non-output or to a non-input, type mismatch, an input
connected twice, an input neither connected nor given a constant in
``[components.NAME.inputs]``, parameters that do not exist or are not
settable parameters, values of the wrong type, unrecordable output
variables.  Errors in the description itself (missing ``stop_time``, a stop
time that is not on the communication grid, ...) raise
:class:`SystemDescriptionError`.  A loop of direct-feedthrough links raises
:class:`AlgebraicLoopError` (a :class:`WiringError`).

Stepping scheme
---------------
Direct feedthrough is read from ``ModelStructure/Outputs``: an output whose
``dependencies`` list is empty depends on no input; a listed dependency on an
input is direct feedthrough; an output without a ``dependencies`` attribute
(or not listed at all, as written by pythonfmu 0.7.0) is taken to depend on
all inputs.  A connection ``A.y -> B.u`` into an input that some output of
``B`` depends on directly requires ``A`` to be evaluated before ``B``; the
components are topologically sorted by these constraints (ties keep the
declaration order).  A cycle of such links through variables is an
algebraic loop and is rejected; so is a cycle between components that only
a per-variable ordering could resolve.

With ``t_k = start_time + k * h`` (integer step count, no accumulated
round-off) the master does, at every communication point ``t_k``:

1. *exchange*, in component order: set the component's inputs whose source
   comes earlier in the order from the outputs just read (so outputs with
   direct feedthrough see inputs of the same time ``t_k``), then read its
   outputs; afterwards set the remaining inputs, whose source comes later
   in the order (or is the component itself), from the now current
   outputs;
2. record the point if it is on the output grid;
3. ``doStep(t_k, h)`` on every component; all FMUs advance over the same
   interval with their inputs held constant.

This is Gauss-Seidel for the algebraic part (the outputs at ``t_k`` are
consistent along every feedthrough chain, no one-step delays) and a
parallel (Jacobi) step for the dynamic part: inputs are held constant over
each step (zero-order hold), which makes the coupling first-order accurate
in ``h`` (e.g. ``x' = -a x`` through an integrator and a gain gives exactly
explicit Euler).  Initialization: instantiate each FMU (instance name =
component name), ``fmi2SetupExperiment(tolerance undefined, start, stop)``,
set parameters and constant inputs, ``fmi2EnterInitializationMode`` for
all, one exchange, ``fmi2ExitInitializationMode`` for all, an exchange at
``start_time``, which is recorded as the first row.  Afterwards, also after
any error, every instance is terminated (if initialized and not failed)
and freed, except one that returned ``fmi2Fatal``: FMI 2.0 allows no
further call to it (see :meth:`_Run._release`).

Values are moved between FMUs without per-variable Python work: each
component's value references are resolved once into ctypes arrays, outputs
are read with one ``fmi2GetReal`` (``fmi2GetInteger``, ``fmi2GetBoolean``)
call per component and type per step directly into a shared numpy buffer,
and each input vector is gathered from that buffer with one
``ndarray.take`` into a preallocated array passed to one ``fmi2SetReal``
(...) call.  The FMI functions are called through unprototyped ctypes
pointers with ready-made ctypes arguments, which halves the cost per call
compared with fmpy's wrappers; the master itself adds well under a
microsecond per step for a few components.  Variables that are recorded
but not connected are read only at recorded points when ``output_interval``
is larger than the step.

Results
-------
Rows are recorded at ``start_time``, every ``output_interval`` and at the
stop time.  Columns are ``time`` followed by the recorded variables, named
as in the modelDescription; names recorded from more than one component get
the prefix ``component.`` (:attr:`Results.variables` maps each column to
its ``component.variable``).  The CSV file (if requested) is written while
running and flushed about once a second; after an FMU failure it keeps the
rows up to the failure and :class:`SimulationError` tells where it is.
Values are written with ``repr`` (shortest exact form), which costs about
0.5 us per value and row, so use ``output_interval`` for many variables at
small steps.  The rows are kept in memory (rows x columns x 8 bytes).
String variables are not supported for connections or recording.
"""

from __future__ import annotations

import collections
import ctypes
import csv
import dataclasses
import difflib
import itertools
import math
import os
import re
import shutil
import sys
import tempfile
import time as _time
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO, Union

import numpy as np
import fmpy
from fmpy.fmi1 import FMICallException, printLogMessage
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2True,
)
from fmpy.model_description import ModelDescription, ModelVariable

__all__ = [
    "AlgebraicLoopError",
    "ComponentDescription",
    "Connection",
    "Results",
    "SimulationError",
    "System",
    "SystemDescription",
    "SystemDescriptionError",
    "WiringError",
    "load_system",
    "run_system",
]

#: Scalar values accepted for parameters and constant inputs.
ScalarValue = Union[float, int, bool, str]
#: Parameter or constant-input value; a list sets ``NAME[1]``, ``NAME[2]``, ...
ParameterValue = Union[ScalarValue, Sequence[ScalarValue]]

DEFAULT_STEP_SIZE = 1e-3
"""Default communication step size in seconds."""

_STATUS_LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")
_FMI2_WARNING = 1
_FMI2_ERROR = 3
_FMI2_FATAL = 4
_EXCHANGED_TYPES = ("Real", "Integer", "Enumeration", "Boolean")
_MAX_LOG_MESSAGES = 1000
_PROGRESS_INTERVAL_S = 0.25
_FLUSH_INTERVAL_S = 1.0
_STEPS_BETWEEN_CLOCK_CHECKS = 64


# --------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------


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


class WiringError(ValueError):
    """The system's components, connections or parameters do not fit the FMUs.

    All problems found are reported together, each naming the offending
    ``component.variable`` and what was expected.

    Parameters
    ----------
    system_name : str
        Name of the system that was checked.
    problems : list of str
        One message per problem.

    Attributes
    ----------
    problems : list of str
        The individual problems.
    """

    def __init__(self, system_name: str, problems: Sequence[str]):
        self.system_name = system_name
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        count = len(self.problems)
        super().__init__(
            f"system '{system_name}' has {count} wiring problem{'s' if count != 1 else ''}:\n{lines}"
        )


class AlgebraicLoopError(WiringError):
    """Direct-feedthrough links form a cycle, which this non-iterative master cannot solve.

    Attributes
    ----------
    cycle : list of str
        The ``component.variable`` names along the loop, first repeated at
        the end (for a loop between components: the component names).
    """

    def __init__(self, system_name: str, problem: str, cycle: Sequence[str]):
        self.cycle = list(cycle)
        super().__init__(system_name, [problem])


class SimulationError(RuntimeError):
    """An FMU call failed during a simulation run.

    Attributes
    ----------
    component : str or None
        Name of the component whose call failed (None if the failure was in
        the master itself, e.g. writing the CSV file).
    time : float
        Communication point at which the failure happened.
    function : str or None
        FMI function that failed (e.g. ``"fmi2DoStep"``), if known.
    status : int or None
        FMI status returned by that function, if known.
    csv_path : pathlib.Path or None
        The CSV file holding the rows recorded before the failure.
    log_messages : list of str
        The failing component's log messages (fmpy logger callback).
    results : Results
        The rows recorded before the failure.
    """

    def __init__(
        self,
        message: str,
        *,
        component: str | None,
        time: float,
        function: str | None,
        status: int | None,
        csv_path: Path | None,
        log_messages: Sequence[str],
        results: "Results",
    ):
        super().__init__(message)
        self.component = component
        self.time = time
        self.function = function
        self.status = status
        self.csv_path = csv_path
        self.log_messages = list(log_messages)
        self.results = results


# --------------------------------------------------------------------------
# System description
# --------------------------------------------------------------------------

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
    """

    name: str
    fmu: str | Path
    parameters: dict[str, ParameterValue] = dataclasses.field(default_factory=dict)
    inputs: dict[str, ParameterValue] = dataclasses.field(default_factory=dict)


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
        problem = _component_name_problem(name)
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
        """Build a description from the TOML structure (see module docstring).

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

        description = cls(
            name=name,
            stop_time=timing["stop_time"],
            step_size=timing["step_size"],
            start_time=timing["start_time"],
            output_interval=timing["output_interval"],
            fmu_search_dirs=[Path(d) for d in fmu_search_dirs],
            source=source,
        )

        components = _table(data.get("components", {}), "[components]", problems)
        for comp_name, comp_table in components.items():
            where = f"[components.{comp_name}]"
            problem = _component_name_problem(comp_name)
            if problem is not None:
                problems.append(problem)
                continue
            comp_table = _table(comp_table, where, problems)
            _check_keys(comp_table, {"fmu", "parameters", "inputs"}, where, problems)
            fmu = comp_table.get("fmu")
            if not isinstance(fmu, str) or not fmu:
                problems.append(f"{where} fmu must be the path of an .fmu file, got {fmu!r}")
                fmu = ""
            values = {}
            for sub in ("parameters", "inputs"):
                values[sub] = _table(comp_table.get(sub, {}), f"{where[:-1]}.{sub}]", problems)
            description.components[comp_name] = ComponentDescription(
                name=comp_name, fmu=fmu, parameters=dict(values["parameters"]),
                inputs=dict(values["inputs"]),
            )

        connections = data.get("connections", [])
        if not isinstance(connections, list):
            problems.append("connections must be an array of tables ([[connections]])")
            connections = []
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
            description.connections.append(Connection(source_ref, target_ref))

        output = _table(data.get("output", {}), "[output]", problems)
        _check_keys(output, {"variables"}, "[output]", problems)
        if "variables" in output:
            variables = output["variables"]
            if not isinstance(variables, list) or not all(isinstance(v, str) for v in variables):
                problems.append("[output] variables must be a list of \"comp.variable\" strings")
            else:
                description.output_variables = list(variables)

        if problems:
            raise SystemDescriptionError(problems, str(source) if source else None)
        return description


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


def _component_name_problem(name: Any) -> str | None:
    if not isinstance(name, str) or not name or "." in name or name != name.strip():
        return f"invalid component name {name!r}: expected a non-empty name without '.' or spaces at the ends"
    return None


def load_system(path: str | Path, models_dir: str | Path | None = None) -> SystemDescription:
    """Read a system description from a TOML file.

    Parameters
    ----------
    path : path-like
        The scenario's TOML file (schema in the module docstring).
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


# --------------------------------------------------------------------------
# Checked system
# --------------------------------------------------------------------------


@dataclasses.dataclass
class _Component:
    """A component whose FMU was found and whose model description was read."""

    name: str
    fmu_path: Path
    model: ModelDescription
    variables: dict[str, ModelVariable]
    #: output name -> names of inputs it depends on directly
    feedthrough: dict[str, frozenset[str]]
    parameter_values: list[tuple[ModelVariable, ScalarValue]] = dataclasses.field(default_factory=list)
    constant_inputs: list[tuple[ModelVariable, ScalarValue]] = dataclasses.field(default_factory=list)

    @property
    def inputs_with_feedthrough(self) -> frozenset[str]:
        return frozenset().union(*self.feedthrough.values()) if self.feedthrough else frozenset()


@dataclasses.dataclass(frozen=True)
class _Link:
    """A scalar connection between two resolved variables."""

    source_component: str
    source: ModelVariable
    target_component: str
    target: ModelVariable

    def __str__(self) -> str:
        return f"{self.source_component}.{self.source.name} -> {self.target_component}.{self.target.name}"


@dataclasses.dataclass(frozen=True)
class _Recorded:
    column: str
    component: str
    variable: ModelVariable


class System:
    """A checked, ordered system, ready to run.

    Build it with :meth:`from_description`; construction reads the model
    descriptions, checks the wiring and orders the components but does not
    load any FMU binary.

    Attributes
    ----------
    description : SystemDescription
        The description this system was built from.
    order : list of str
        Component names in evaluation order.
    columns : list of str
        Result column names, ``"time"`` first.
    variables : dict of str to str
        Result column name -> ``"component.variable"``.
    n_steps : int
        Number of communication steps from start to stop time.
    record_every : int
        Number of communication steps between recorded rows.
    """

    def __init__(self, *args, **kwargs):
        raise TypeError("use System.from_description(description) to build a System")

    @classmethod
    def from_description(
        cls, description: SystemDescription, models_dir: str | Path | None = None
    ) -> "System":
        """Check a description against its FMUs and order the components.

        Parameters
        ----------
        description : SystemDescription
            The system to check.
        models_dir : path-like, optional
            Directory searched first for relative FMU paths, before
            ``description.fmu_search_dirs``; if neither is given, relative
            paths are taken relative to the current directory.

        Returns
        -------
        System

        Raises
        ------
        SystemDescriptionError
            For invalid timing or names.
        WiringError
            Listing every wiring problem (see module docstring).
        AlgebraicLoopError
            If direct-feedthrough links form a loop.
        """
        self = object.__new__(cls)
        self.description = description
        self.n_steps, self.record_every = _communication_grid(description)
        search_dirs = ([Path(models_dir)] if models_dir is not None else []) + list(
            description.fmu_search_dirs
        )
        if not search_dirs:
            search_dirs = [Path.cwd()]

        problems: list[str] = []
        if not description.components:
            problems.append("the system has no components")
        self._components = _load_components(description, search_dirs, problems)
        unavailable = set(description.components) - set(self._components)
        for component in self._components.values():
            spec = description.components[component.name]
            component.parameter_values = _settings(
                component, spec.parameters, "parameter", problems
            )
            component.constant_inputs = _settings(component, spec.inputs, "input", problems)
        self._links = _resolve_links(description, self._components, unavailable, problems)
        _check_inputs(self._components, self._links, problems)
        self._recorded = _resolve_outputs(description, self._components, unavailable, problems)
        if problems:
            raise WiringError(description.name, problems)

        self.order = _evaluation_order(description, self._components, self._links)
        self.columns = ["time"] + [r.column for r in self._recorded]
        self.variables = {r.column: f"{r.component}.{r.variable.name}" for r in self._recorded}
        return self

    @property
    def connections(self) -> list[str]:
        """Scalar connections after vector expansion, as ``"a.y -> b.u"``."""
        return [str(link) for link in self._links]

    @property
    def fmu_paths(self) -> dict[str, Path]:
        """Resolved FMU file of each component."""
        return {name: c.fmu_path for name, c in self._components.items()}

    def direct_feedthrough(self, component: str) -> dict[str, frozenset[str]]:
        """Output name -> inputs it depends on directly, for one component."""
        return dict(self._components[component].feedthrough)

    def run(
        self,
        out_csv: str | Path | None = None,
        quiet: bool = False,
        progress: bool | TextIO | None = None,
        fmu_logging: bool = True,
    ) -> "Results":
        """Simulate the system from start to stop time.

        Parameters
        ----------
        out_csv : path-like, optional
            CSV file written while running (parent directories are created).
            None keeps the results in memory only.
        quiet : bool, optional
            Suppress the progress line and the echo of FMU warnings/errors.
        progress : bool or text stream, optional
            None (default): show a progress line on stderr if it is a
            terminal and `quiet` is False.  True: always show it on stderr;
            a stream: show it there; False: never.
        fmu_logging : bool, optional
            Instantiate the FMUs with ``loggingOn`` so that their log messages
            are captured (pythonfmu only forwards messages then).

        Returns
        -------
        Results

        Raises
        ------
        SimulationError
            If an FMU call fails; the partial results stay in the CSV file.
        """
        return _Run(self, out_csv, quiet, progress, fmu_logging).execute()

    def __repr__(self) -> str:
        return (
            f"System({self.description.name!r}, order={self.order}, "
            f"{len(self._links)} scalar connections, {self.n_steps} steps)"
        )


def _communication_grid(description: SystemDescription) -> tuple[int, int]:
    """Number of steps and recording stride; raise SystemDescriptionError if off-grid."""
    problems = []
    h, start, stop = description.step_size, description.start_time, description.stop_time
    values = {"step_size": h, "start_time": start, "stop_time": stop}
    for key, value in values.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            problems.append(f"{key} must be a finite number (s), got {value!r}")
    if problems:
        raise SystemDescriptionError(problems)
    if h <= 0:
        problems.append(f"step_size must be positive, got {h!r} s")
    if stop <= start:
        problems.append(f"stop_time ({stop!r} s) must be greater than start_time ({start!r} s)")
    if problems:
        raise SystemDescriptionError(problems)
    steps = (stop - start) / h
    n_steps = round(steps)
    if abs(steps - n_steps) > 1e-9 * max(1.0, steps):
        problems.append(
            f"stop_time - start_time = {stop - start!r} s is not a whole number of "
            f"communication steps of {h!r} s ({steps:.6g} steps)"
        )
    record_every = 1
    interval = description.output_interval
    if interval is not None:
        if isinstance(interval, bool) or not isinstance(interval, (int, float)) or not interval > 0:
            problems.append(f"output_interval must be a positive number (s), got {interval!r}")
        else:
            ratio = interval / h
            record_every = round(ratio)
            if record_every < 1 or abs(ratio - record_every) > 1e-9 * max(1.0, ratio):
                problems.append(
                    f"output_interval = {interval!r} s is not a whole multiple of "
                    f"step_size = {h!r} s"
                )
    if problems:
        raise SystemDescriptionError(problems)
    return n_steps, record_every


def _resolve_fmu_path(fmu: str | Path, search_dirs: Sequence[Path]) -> tuple[Path | None, list[Path]]:
    path = Path(fmu).expanduser()
    candidates = [path] if path.is_absolute() else [d / path for d in search_dirs]
    for candidate in candidates:
        if candidate.is_file() or candidate.is_dir() and (candidate / "modelDescription.xml").is_file():
            return candidate.resolve(), candidates
    return None, candidates


def _load_components(
    description: SystemDescription, search_dirs: Sequence[Path], problems: list[str]
) -> dict[str, _Component]:
    components: dict[str, _Component] = {}
    models: dict[Path, ModelDescription | str] = {}
    users: dict[Path, list[str]] = collections.defaultdict(list)
    for name, spec in description.components.items():
        problem = _component_name_problem(name)
        if problem is not None:
            problems.append(problem)
            continue
        if spec.name != name:
            problems.append(f"component '{name}' is stored under a different name ({spec.name!r})")
            continue
        path, candidates = _resolve_fmu_path(spec.fmu, search_dirs)
        if path is None:
            tried = ", ".join(str(c) for c in candidates)
            problems.append(f"component '{name}': FMU file '{spec.fmu}' not found (tried: {tried})")
            continue
        if path not in models:
            try:
                model = fmpy.read_model_description(str(path), validate=False)
            except Exception as error:  # bad zip, bad XML, ...
                model = f"cannot read the model description of {path}: {error}"
            else:
                if model.fmiVersion != "2.0":
                    model = f"{path} is an FMI {model.fmiVersion} FMU; expected FMI 2.0"
                elif model.coSimulation is None:
                    model = f"{path} does not support Co-Simulation"
            models[path] = model
        model = models[path]
        if isinstance(model, str):
            problems.append(f"component '{name}': {model}")
            continue
        users[path].append(name)
        components[name] = _Component(
            name=name,
            fmu_path=path,
            model=model,
            variables={v.name: v for v in model.modelVariables},
            feedthrough=_direct_feedthrough(model),
        )
    for path, names in users.items():
        model = models[path]
        if len(names) > 1 and model.coSimulation.canBeInstantiatedOnlyOncePerProcess:
            problems.append(
                f"components {', '.join(names)} use {path.name}, which can be instantiated "
                "only once per process"
            )
    return components


def _direct_feedthrough(model: ModelDescription) -> dict[str, frozenset[str]]:
    """Output name -> names of the inputs it depends on directly.

    An output listed without ``dependencies`` or not listed in
    ``ModelStructure/Outputs`` may depend on every input.
    """
    inputs = frozenset(v.name for v in model.modelVariables if v.causality == "input")
    declared = {}
    for unknown in model.outputs:
        if unknown.dependencies is None:
            declared[unknown.variable.name] = inputs
        else:
            declared[unknown.variable.name] = frozenset(
                d.name for d in unknown.dependencies if d.causality == "input"
            )
    return {
        v.name: declared.get(v.name, inputs)
        for v in model.modelVariables
        if v.causality == "output"
    }


_ELEMENT_PATTERN = re.compile(r"^(?P<base>.+)\[(?P<index>\s*\d+\s*(?:,\s*\d+\s*)*)\]$")


def _elements(component: _Component, base: str) -> dict[tuple[int, ...], ModelVariable]:
    """Array elements ``base[i]`` (or ``base[i,j]``) of a component, by index tuple."""
    found = {}
    for name, variable in component.variables.items():
        match = _ELEMENT_PATTERN.match(name)
        if match and match.group("base") == base:
            found[tuple(int(i) for i in match.group("index").split(","))] = variable
    return dict(sorted(found.items()))


def _unknown_variable(component: _Component, name: str) -> str:
    names = list(component.variables) + sorted(
        {m.group("base") for m in map(_ELEMENT_PATTERN.match, component.variables) if m}
    )
    hint = difflib.get_close_matches(name, names, n=3)
    suggestion = f"; did you mean {', '.join(repr(h) for h in hint)}?" if hint else ""
    return f"component '{component.name}' has no variable '{name}'{suggestion}"


def _lookup(
    reference: str,
    components: Mapping[str, _Component],
    unavailable: set[str],
    role: str,
    problems: list[str],
) -> list[tuple[tuple[int, ...] | None, _Component, ModelVariable]] | None:
    """Resolve ``comp.var`` (or vector shorthand) to ``(index, component, variable)`` items.

    Returns None (after recording a problem, unless the component's FMU is
    already reported as unavailable) if the reference cannot be resolved.
    """
    component_name, dot, variable_name = reference.partition(".")
    if not dot or not component_name or not variable_name:
        problems.append(f"{role} '{reference}': expected 'component.variable'")
        return None
    if component_name in unavailable:
        return None
    component = components.get(component_name)
    if component is None:
        known = ", ".join(components) or "none"
        problems.append(f"{role} '{reference}': unknown component '{component_name}' (components: {known})")
        return None
    variable = component.variables.get(variable_name)
    if variable is not None:
        return [(None, component, variable)]
    elements = _elements(component, variable_name)
    if elements:
        return [(index, component, v) for index, v in elements.items()]
    problems.append(f"{role} '{reference}': {_unknown_variable(component, variable_name)}")
    return None


def _coerce(variable: ModelVariable, value: Any) -> tuple[ScalarValue | None, str | None]:
    """Convert a value for `variable`; return (value, None) or (None, expected type)."""
    kind = variable.type
    if kind == "Real":
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value), None
        return None, "a number (Real)"
    if kind in ("Integer", "Enumeration"):
        if isinstance(value, int) and not isinstance(value, bool):
            if -(2**31) <= value < 2**31:
                return value, None
            return None, f"an {kind} within 32 bits"
        return None, f"an integer ({kind})"
    if kind == "Boolean":
        if isinstance(value, bool):
            return value, None
        return None, "true or false (Boolean)"
    if kind == "String":
        if isinstance(value, str):
            return value, None
        return None, "a string (String)"
    return None, f"a value of supported type (variable type {kind} cannot be set)"


def _settings(
    component: _Component,
    values: Mapping[str, ParameterValue],
    kind: str,
    problems: list[str],
) -> list[tuple[ModelVariable, ScalarValue]]:
    """Resolve parameter (kind='parameter') or constant input (kind='input') values."""
    where = "[components.%s.%s]" % (component.name, "parameters" if kind == "parameter" else "inputs")
    resolved: list[tuple[ModelVariable, ScalarValue]] = []
    for name, value in values.items():
        qualified = f"{component.name}.{name}"
        if isinstance(value, (list, tuple)):
            if name in component.variables:
                problems.append(f"{kind} '{qualified}' is a scalar but got a list {list(value)!r} in {where}")
                continue
            elements = _elements(component, name)
            if not elements:
                problems.append(f"{kind} '{qualified}' in {where}: {_unknown_variable(component, name)}")
                continue
            expected = [(i,) for i in range(1, len(elements) + 1)]
            if list(elements) != expected:
                problems.append(
                    f"{kind} '{qualified}': a list sets {name}[1], {name}[2], ... but the FMU has "
                    f"elements {', '.join(v.name for v in elements.values())}"
                )
                continue
            if len(value) != len(elements):
                problems.append(
                    f"{kind} '{qualified}': got {len(value)} values for the {len(elements)} "
                    f"elements {name}[1..{len(elements)}]"
                )
                continue
            pairs = list(zip(elements.values(), value))
        else:
            variable = component.variables.get(name)
            if variable is None:
                if _elements(component, name):
                    problems.append(
                        f"{kind} '{qualified}' is an array ({name}[1], ...); give a list value"
                    )
                else:
                    problems.append(f"{kind} '{qualified}' in {where}: {_unknown_variable(component, name)}")
                continue
            pairs = [(variable, value)]
        for variable, item in pairs:
            label = f"{component.name}.{variable.name}"
            if kind == "parameter":
                if variable.causality != "parameter" or variable.variability not in ("fixed", "tunable"):
                    problems.append(
                        f"'{label}' is not a parameter (causality '{variable.causality}', "
                        f"variability '{variable.variability}'); [parameters] sets variables with "
                        "causality 'parameter' and variability 'fixed' or 'tunable'"
                    )
                    continue
            elif variable.causality != "input":
                problems.append(
                    f"'{label}' is not an input (causality '{variable.causality}'); "
                    f"{where} gives constant values to inputs"
                )
                continue
            converted, expected = _coerce(variable, item)
            if expected is not None:
                problems.append(f"{kind} '{label}' = {item!r}: expected {expected}")
                continue
            resolved.append((variable, converted))
    return resolved


def _resolve_links(
    description: SystemDescription,
    components: Mapping[str, _Component],
    unavailable: set[str],
    problems: list[str],
) -> list[_Link]:
    links: list[_Link] = []
    for connection in description.connections:
        role = f"connection {connection}:"
        sources = _lookup(connection.source, components, unavailable, f"{role} source", problems)
        targets = _lookup(connection.target, components, unavailable, f"{role} target", problems)
        if sources is None or targets is None:
            continue
        source_index = [index for index, _, _ in sources]
        target_index = [index for index, _, _ in targets]
        if source_index != target_index:
            problems.append(
                f"{role} the sides do not match element by element: "
                f"{_describe_items(sources)} vs {_describe_items(targets)}"
            )
            continue
        for (_, source_comp, source), (_, target_comp, target) in zip(sources, targets):
            source_label = f"{source_comp.name}.{source.name}"
            target_label = f"{target_comp.name}.{target.name}"
            ok = True
            if source.causality != "output":
                problems.append(
                    f"{role} '{source_label}' is not an output (causality '{source.causality}'); "
                    "connections start at outputs"
                )
                ok = False
            if target.causality != "input":
                problems.append(
                    f"{role} '{target_label}' is not an input (causality '{target.causality}'); "
                    "connections end at inputs"
                )
                ok = False
            if source.type != target.type:
                problems.append(
                    f"{role} type mismatch: '{source_label}' is {source.type} but "
                    f"'{target_label}' is {target.type}"
                )
                ok = False
            elif source.type not in _EXCHANGED_TYPES:
                problems.append(
                    f"{role} '{source_label}' is of type {source.type}; only "
                    f"{', '.join(_EXCHANGED_TYPES)} variables can be connected"
                )
                ok = False
            if ok:
                links.append(_Link(source_comp.name, source, target_comp.name, target))
    return links


def _describe_items(items) -> str:
    (_, component, _) = items[0]
    names = [v.name for _, _, v in items]
    shown = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
    return f"{component.name}: {len(names)} variable{'s' if len(names) != 1 else ''} ({shown})"


def _check_inputs(
    components: Mapping[str, _Component], links: Sequence[_Link], problems: list[str]
) -> None:
    sources: dict[tuple[str, str], list[str]] = collections.defaultdict(list)
    for link in links:
        sources[(link.target_component, link.target.name)].append(
            f"{link.source_component}.{link.source.name}"
        )
    for (component, name), origins in sources.items():
        if len(origins) > 1:
            problems.append(
                f"input '{component}.{name}' is connected {len(origins)} times "
                f"(from {', '.join(origins)}); an input takes exactly one connection"
            )
    for component in components.values():
        constants = {v.name for v, _ in component.constant_inputs}
        for variable in component.model.modelVariables:
            if variable.causality != "input":
                continue
            key = (component.name, variable.name)
            if key in sources and variable.name in constants:
                problems.append(
                    f"input '{component.name}.{variable.name}' is connected (from "
                    f"{', '.join(sources[key])}) and also given a constant in "
                    f"[components.{component.name}.inputs]"
                )
            elif key not in sources and variable.name not in constants:
                problems.append(
                    f"input '{component.name}.{variable.name}' is not connected; connect it or "
                    f"give it a constant value in [components.{component.name}.inputs]"
                )


def _resolve_outputs(
    description: SystemDescription,
    components: Mapping[str, _Component],
    unavailable: set[str],
    problems: list[str],
) -> list[_Recorded]:
    selected: list[tuple[str, ModelVariable]] = []
    if description.output_variables is None:
        for component in components.values():
            for variable in component.model.modelVariables:
                if variable.causality == "output" and variable.type in _EXCHANGED_TYPES:
                    selected.append((component.name, variable))
    else:
        for reference in description.output_variables:
            items = _lookup(reference, components, unavailable, "output variable", problems)
            for _, component, variable in items or ():
                if variable.type not in _EXCHANGED_TYPES:
                    problems.append(
                        f"output variable '{component.name}.{variable.name}' is of type "
                        f"{variable.type}; only {', '.join(_EXCHANGED_TYPES)} can be recorded"
                    )
                    continue
                selected.append((component.name, variable))
    unique = list(dict.fromkeys((c, v.name) for c, v in selected))
    by_key = {(c, v.name): v for c, v in selected}
    owners = collections.Counter(name for _, name in unique)
    recorded = []
    for component, name in unique:
        shared = owners[name] > 1 or name == "time"
        column = f"{component}.{name}" if shared else name
        recorded.append(_Recorded(column, component, by_key[(component, name)]))
    return recorded


def _evaluation_order(
    description: SystemDescription,
    components: Mapping[str, _Component],
    links: Sequence[_Link],
) -> list[str]:
    """Topological order of the components along direct-feedthrough links."""
    # Variable-level graph: output -> input (connection), input -> output
    # (direct feedthrough inside a component).  A cycle is an algebraic loop.
    graph: dict[str, list[str]] = collections.defaultdict(list)
    for link in links:
        source = f"{link.source_component}.{link.source.name}"
        target = f"{link.target_component}.{link.target.name}"
        graph[source].append(target)
        feedthrough = components[link.target_component].feedthrough
        for output, inputs in feedthrough.items():
            if link.target.name in inputs:
                graph[target].append(f"{link.target_component}.{output}")
    cycle = _find_cycle(graph)
    if cycle is not None:
        raise AlgebraicLoopError(
            description.name,
            "algebraic loop: " + " -> ".join(cycle) + " (every output in this cycle depends "
            "directly on the input before it); break it with a component without direct "
            "feedthrough (e.g. a delay or filter)",
            cycle,
        )

    names = [n for n in description.components if n in components]
    successors: dict[str, set[str]] = {n: set() for n in names}
    for link in links:
        target = components[link.target_component]
        if link.target.name in target.inputs_with_feedthrough:
            successors[link.source_component].add(link.target_component)
    component_cycle = _find_cycle({n: sorted(s) for n, s in successors.items()})
    if component_cycle is not None:
        raise AlgebraicLoopError(
            description.name,
            "components " + " -> ".join(component_cycle) + " each need the previous one's "
            "outputs before their own outputs can be read (direct feedthrough), so they "
            "cannot be ordered; this master evaluates whole components, split the FMUs or "
            "break the chain with a component without direct feedthrough",
            component_cycle,
        )
    predecessors = collections.Counter()
    for source, targets in successors.items():
        for target in targets:
            predecessors[target] += 1
    order: list[str] = []
    remaining = list(names)
    while remaining:
        ready = next(n for n in remaining if predecessors[n] == 0)
        remaining.remove(ready)
        order.append(ready)
        for target in successors[ready]:
            predecessors[target] -= 1
    return order


def _find_cycle(graph: Mapping[str, Sequence[str]]) -> list[str] | None:
    """Return one cycle ``[a, b, ..., a]`` of a directed graph, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    for root in list(graph):
        if state.get(root):
            continue
        path = [root]
        iterators = [iter(graph.get(root, ()))]
        state[root] = 1
        while iterators:
            node = next(iterators[-1], None)
            if node is None:
                state[path.pop()] = 2
                iterators.pop()
                continue
            if state.get(node) == 1:
                return path[path.index(node):] + [node]
            if not state.get(node):
                state[node] = 1
                path.append(node)
                iterators.append(iter(graph.get(node, ())))
    return None


# --------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------


class Results:
    """Recorded trajectories of a run.

    Attributes
    ----------
    columns : list of str
        ``"time"`` followed by the recorded column names (as in the CSV).
    data : numpy.ndarray
        2-D array, one row per recorded point, one column per `columns`.
    variables : dict of str to str
        Column name -> ``"component.variable"`` (``"time"`` excluded).
    csv_path : pathlib.Path or None
        The CSV file written, if any.
    n_steps : int
        Communication steps completed.
    wall_time : float
        Wall-clock seconds for the whole run (loading, initialization,
        stepping, clean-up).
    stepping_wall_time : float
        Wall-clock seconds spent in the stepping loop.
    log_messages : dict of str to list of str
        Captured FMU log messages per component.
    system_name : str
        Name of the simulated system.
    """

    def __init__(
        self,
        *,
        columns: Sequence[str],
        data: np.ndarray,
        variables: Mapping[str, str],
        csv_path: Path | None,
        n_steps: int,
        wall_time: float,
        stepping_wall_time: float,
        step_size: float,
        log_messages: Mapping[str, Sequence[str]],
        system_name: str,
    ):
        self.columns = list(columns)
        self.data = data
        self.variables = dict(variables)
        self.csv_path = csv_path
        self.n_steps = n_steps
        self.wall_time = wall_time
        self.stepping_wall_time = stepping_wall_time
        self.step_size = step_size
        self.log_messages = {k: list(v) for k, v in log_messages.items()}
        self.system_name = system_name
        self._index = {name: i for i, name in enumerate(self.columns)}
        for column, qualified in self.variables.items():
            self._index.setdefault(qualified, self._index[column])

    @property
    def time(self) -> np.ndarray:
        """Recorded communication points in s."""
        return self.data[:, 0]

    @property
    def simulated_time(self) -> float:
        """Simulated duration in s (steps completed times step size)."""
        return self.n_steps * self.step_size

    @property
    def real_time_factor(self) -> float:
        """Simulated time over stepping wall time (> 1: faster than real time)."""
        return self.simulated_time / self.stepping_wall_time if self.stepping_wall_time > 0 else math.inf

    @property
    def microseconds_per_step(self) -> float:
        """Average wall time of one communication step, all components, in µs."""
        return 1e6 * self.stepping_wall_time / self.n_steps if self.n_steps else math.nan

    def __getitem__(self, name: str) -> np.ndarray:
        """Column by name, or by ``"component.variable"``."""
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(
                f"no recorded variable {name!r}; columns: {', '.join(self.columns)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __len__(self) -> int:
        return self.data.shape[0]

    def as_dict(self) -> dict[str, np.ndarray]:
        """Columns as a dict of 1-D arrays (views into :attr:`data`)."""
        return {name: self.data[:, i] for i, name in enumerate(self.columns)}

    def as_structured_array(self) -> np.ndarray:
        """A copy of the data as a numpy structured array with one field per column."""
        array = np.empty(len(self), dtype=[(name, np.float64) for name in self.columns])
        for i, name in enumerate(self.columns):
            array[name] = self.data[:, i]
        return array

    def __repr__(self) -> str:
        return (
            f"Results({self.system_name!r}, {len(self)} rows x {len(self.columns)} columns, "
            f"{self.n_steps} steps in {self.stepping_wall_time:.3g} s)"
        )


# --------------------------------------------------------------------------
# FMU log capture
# --------------------------------------------------------------------------


class _InstanceLog:
    """Log messages of one FMU instance, received through the logger callback."""

    def __init__(self, component: str, echo: TextIO | None, echo_prefix: str = ""):
        self.component = component
        self.echo = echo
        self.echo_prefix = echo_prefix  # "\n" to end a progress line first
        self.messages: collections.deque[str] = collections.deque(maxlen=_MAX_LOG_MESSAGES)

    def add(self, status: int, category: bytes | None, message: bytes | None) -> None:
        label = _STATUS_LABELS[status] if 0 <= status < len(_STATUS_LABELS) else str(status)
        text = (message or b"").decode("utf-8", errors="replace").rstrip()
        cat = (category or b"").decode("utf-8", errors="replace")
        line = f"[{label}] {cat + ': ' if cat else ''}{text}"
        self.messages.append(line)
        if self.echo is not None and status >= _FMI2_WARNING:
            self.echo.write(f"{self.echo_prefix}{self.component}: {line}\n")


_LOG_SINKS: dict[int, _InstanceLog] = {}
_log_tokens = itertools.count(1)


def _dispatch_fmu_log(environment, instance_name, status, category, message):
    """Logger callback shared by all instances; routes by componentEnvironment."""
    try:
        sink = _LOG_SINKS.get(environment or 0)
        if sink is not None:
            sink.add(status, category, message)
        else:  # an FMU not run by this master (fmpy's default behaviour)
            printLogMessage(environment, instance_name, status, category, message)
    except Exception:  # never let an exception cross the C boundary
        pass


# Module-level so that they are never garbage collected: fmpy's logger proxy
# keeps a process-wide pointer to the last logger it was given.
_LOGGER_CALLBACK = fmi2CallbackLoggerTYPE(_dispatch_fmu_log)
_ALLOCATE_CALLBACK = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
_FREE_CALLBACK = fmi2CallbackFreeMemoryTYPE(fmpy.free)


def _callbacks(token: int) -> fmi2CallbackFunctions:
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER_CALLBACK
    callbacks.allocateMemory = _ALLOCATE_CALLBACK
    callbacks.freeMemory = _FREE_CALLBACK
    callbacks.componentEnvironment = token
    try:  # formats printf-style messages natively before calling the logger
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(callbacks))
    except Exception:
        pass
    return callbacks


# --------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------


class _Instance:
    """Runtime state of one component during a run."""

    def __init__(self, index: int, component: _Component):
        self.index = index
        self.component = component
        self.name = component.name
        self.fmu: FMU2Slave | None = None
        self.handle = None
        self.log: _InstanceLog | None = None
        self.token: int | None = None
        self.initialized = False
        self.failed_status: int | None = None


class _Transfer:
    """Input values of one component and one FMI type, gathered by index."""

    def __init__(self, source_indices: list[int], dtype, ctype):
        self.indices = np.asarray(source_indices, dtype=np.intp)
        self.buffer = np.zeros(len(source_indices), dtype=dtype)
        self.pointer = self.buffer.ctypes.data_as(ctypes.POINTER(ctype))


def _vr_array(variables: Sequence[ModelVariable]):
    return (ctypes.c_uint * len(variables))(*(v.valueReference for v in variables))


def _fmi_function(fmu: FMU2Slave, name: str):
    """A ctypes function pointer to the FMI function `name`, returning fmi2Status.

    A new, unprototyped pointer from the FMU library fmpy loaded (fmpy's own
    function objects keep their argument types): the master calls it with
    ready-made ctypes arguments, which skips per-call argument conversion
    (about 0.3 us instead of 0.6-0.7 us per call).  Falls back to the
    function object fmpy prepared, which accepts the same arguments.
    """
    try:
        function = fmu.dll[name]
    except (AttributeError, TypeError):
        return fmu._functions[name]
    function.restype = ctypes.c_int
    function.argtypes = None
    return function


_SET_FUNCTIONS = {"Real": "fmi2SetReal", "Integer": "fmi2SetInteger",
                  "Enumeration": "fmi2SetInteger", "Boolean": "fmi2SetBoolean"}
_GET_FUNCTIONS = {"Real": "fmi2GetReal", "Integer": "fmi2GetInteger",
                  "Enumeration": "fmi2GetInteger", "Boolean": "fmi2GetBoolean"}
# FMI types whose values share a buffer (fmi2Boolean and fmi2Integer are both C int)
_BUFFER_KIND = {"Real": "real", "Integer": "int", "Enumeration": "int", "Boolean": "int"}


class _Run:
    """One simulation run of a :class:`System` (instantiate, step, record, clean up)."""

    def __init__(self, system: System, out_csv, quiet: bool, progress, fmu_logging: bool):
        self.system = system
        self.description = system.description
        self.csv_path = Path(out_csv) if out_csv is not None else None
        self.quiet = quiet
        self.fmu_logging = fmu_logging
        if progress is None:
            progress = (not quiet) and sys.stderr.isatty()
        if progress is True:
            progress = sys.stderr
        self.progress_stream: TextIO | None = progress or None
        self.echo_stream: TextIO | None = None if quiet else sys.stderr
        components = system._components
        self.instances = [_Instance(i, components[name]) for i, name in enumerate(system.order)]
        self.by_name = {inst.name: inst for inst in self.instances}
        self.start = self.description.start_time
        self.h = self.description.step_size
        self.n_steps = system.n_steps
        self.every = system.record_every
        n_rows = self.n_steps // self.every + 1 + (1 if self.n_steps % self.every else 0)
        self.data = np.empty((n_rows, len(system.columns)))
        self.rows = 0
        self.rows_written = 0
        self.steps_done = 0
        self.time = self.start
        self.csv_file: TextIO | None = None
        self.stepping_wall_time = 0.0
        self.unzip_root: str | None = None

    # -- top level -------------------------------------------------------

    def execute(self) -> Results:
        started = _time.perf_counter()
        instance = None
        phase = "loading"
        try:
            self._open_csv()
            self.unzip_root = tempfile.mkdtemp(prefix="cobotfmi_master_")
            unzipped: dict[Path, str] = {}
            for instance in self.instances:
                self._instantiate(instance, unzipped)
            instance = None
            self._build_plan()
            phase = "initialization"
            self._initialize()
            instance = None
            self._record()
            phase = "stepping"
            self._step_all()
            instance = None
            phase = "writing results"
            self._write_pending_rows()
        except BaseException as error:
            failed = self._failing_instance(error, instance)
            self._fail(error, failed, phase, started)  # raises
        finally:
            self._release(started)
        return self._results(started)

    def _failing_instance(self, error: BaseException, instance: _Instance | None) -> _Instance | None:
        failed = getattr(error, "_cobotfmi_instance", None) or instance
        if failed is not None and isinstance(error, FMICallException):
            failed.failed_status = error.status
        return failed

    # -- setup -----------------------------------------------------------

    def _open_csv(self) -> None:
        if self.csv_path is None:
            return
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        self.csv_file = self.csv_path.open("w", newline="", encoding="utf-8")
        csv.writer(self.csv_file, lineterminator="\n").writerow(self.system.columns)
        self.csv_file.flush()

    def _instantiate(self, instance: _Instance, unzipped: dict[Path, str]) -> None:
        component = instance.component
        model = component.model
        if component.fmu_path not in unzipped:
            if component.fmu_path.is_dir():
                unzipped[component.fmu_path] = str(component.fmu_path)
            else:
                target = os.path.join(self.unzip_root, f"{len(unzipped)}_{component.fmu_path.stem}")
                unzipped[component.fmu_path] = str(fmpy.extract(str(component.fmu_path), target))
        instance.token = next(_log_tokens)
        instance.log = _InstanceLog(
            instance.name, self.echo_stream,
            "\n" if self.progress_stream is self.echo_stream else "",
        )
        _LOG_SINKS[instance.token] = instance.log
        fmu = FMU2Slave(
            guid=model.guid,
            unzipDirectory=unzipped[component.fmu_path],
            modelIdentifier=model.coSimulation.modelIdentifier,
            instanceName=instance.name,
        )
        instance.fmu = fmu  # library loaded: freed in _release from here on
        fmu.instantiate(visible=False, callbacks=_callbacks(instance.token),
                        loggingOn=self.fmu_logging)
        instance.handle = fmu.component
        fmu.setupExperiment(tolerance=None, startTime=self.start, stopTime=self.description.stop_time)
        for variable, value in component.parameter_values + component.constant_inputs:
            _set_value(fmu, variable, value)

    def _build_plan(self) -> None:
        """Resolve value references, buffers and FMI calls for exchange and recording.

        Every variable read from an FMU gets a slot in one of two shared
        buffers (``real_values``: float64; ``int_values``: C int, for
        Integer, Enumeration and Boolean), contiguous per component and
        type so that one get call fills it.  Each input vector (per target
        component, type, and forward/backward direction) is gathered from
        those buffers with one ``ndarray.take`` into a preallocated array
        and passed to one set call.
        """
        system = self.system
        position = {inst.name: inst.index for inst in self.instances}
        recorded = system._recorded
        # Variables read every step (connected outputs) and only when
        # recording (other recorded variables; read every step anyway if
        # every step is recorded, which saves a call).
        exchanged: dict[str, dict[str, ModelVariable]] = {inst.name: {} for inst in self.instances}
        record_only: dict[str, dict[str, ModelVariable]] = {inst.name: {} for inst in self.instances}
        for link in system._links:
            exchanged[link.source_component][link.source.name] = link.source
        for item in recorded:
            if item.variable.name not in exchanged[item.component]:
                record_only[item.component][item.variable.name] = item.variable
        merge_record_reads = self.every == 1

        slots: dict[tuple[str, str], tuple[str, int]] = {}
        counts = {"real": 0, "int": 0}
        reads: list[tuple[_Instance, str, list[ModelVariable], int, bool]] = []
        for inst in self.instances:
            for fmi_type in ("Real", "Integer", "Enumeration", "Boolean"):
                kind = _BUFFER_KIND[fmi_type]
                every_step = [v for v in exchanged[inst.name].values() if v.type == fmi_type]
                when_recording = [v for v in record_only[inst.name].values() if v.type == fmi_type]
                groups = ([(every_step + when_recording, True)] if merge_record_reads
                          else [(every_step, True), (when_recording, False)])
                for variables, is_exchange in groups:
                    if not variables:
                        continue
                    reads.append((inst, fmi_type, variables, counts[kind], is_exchange))
                    for offset, variable in enumerate(variables):
                        slots[(inst.name, variable.name)] = (kind, counts[kind] + offset)
                    counts[kind] += len(variables)
        self.real_values = np.zeros(max(counts["real"], 1), dtype=np.float64)
        self.int_values = np.zeros(max(counts["int"], 1), dtype=np.int32)
        buffers = {"real": (self.real_values, ctypes.c_double), "int": (self.int_values, ctypes.c_int)}
        self._keep_alive: list[Any] = []

        handles = {inst.name: ctypes.c_void_p(inst.handle) for inst in self.instances}
        gets: dict[str, list[tuple]] = {inst.name: [] for inst in self.instances}
        self.record_reads: list[tuple] = []
        for inst, fmi_type, variables, first, is_exchange in reads:
            values, ctype = buffers[_BUFFER_KIND[fmi_type]]
            vrs = _vr_array(variables)
            pointer = ctypes.cast(values.ctypes.data + first * values.itemsize, ctypes.POINTER(ctype))
            self._keep_alive += [vrs, pointer]
            function = _fmi_function(inst.fmu, _GET_FUNCTIONS[fmi_type])
            arguments = (handles[inst.name], vrs, ctypes.c_size_t(len(variables)), pointer)
            operation = (None, None, function, arguments, inst)
            (gets[inst.name] if is_exchange else self.record_reads).append(operation)

        forward: dict[str, list[tuple]] = {inst.name: [] for inst in self.instances}
        backward: list[tuple] = []
        grouped: dict[tuple[str, str, bool], list[_Link]] = collections.defaultdict(list)
        for link in system._links:
            is_back = position[link.source_component] >= position[link.target_component]
            grouped[(link.target_component, link.target.type, is_back)].append(link)
        for (target, fmi_type, is_back), links in grouped.items():
            inst = self.by_name[target]
            values, ctype = buffers[_BUFFER_KIND[fmi_type]]
            transfer = _Transfer(
                [slots[(link.source_component, link.source.name)][1] for link in links],
                values.dtype, ctype,
            )
            vrs = _vr_array([link.target for link in links])
            self._keep_alive += [transfer, vrs]
            function = _fmi_function(inst.fmu, _SET_FUNCTIONS[fmi_type])
            operation = (
                values.take, (transfer.indices, None, transfer.buffer, "clip"),
                function, (handles[inst.name], vrs, ctypes.c_size_t(len(links)), transfer.pointer),
                inst,
            )
            (backward if is_back else forward[target]).append(operation)

        # Exchange: per component in order, forward inputs then reads; then
        # the inputs fed from later components (or the component itself).
        self.exchange: list[tuple] = []
        for inst in self.instances:
            self.exchange += forward[inst.name] + gets[inst.name]
        self.exchange += sorted(backward, key=lambda op: op[4].index)
        # doStep(handle, t, h, noSetFMUStatePriorToCurrentPoint): all share
        # one c_double holding the current communication point
        self.communication_point = ctypes.c_double(self.start)
        step_size = ctypes.c_double(self.h)
        no_set_prior = ctypes.c_int(fmi2True)
        self.steppers = [
            (_fmi_function(inst.fmu, "fmi2DoStep"),
             (handles[inst.name], self.communication_point, step_size, no_set_prior), inst)
            for inst in self.instances
        ]

        # Recording: data columns 1.. come from the real / int buffers.
        real_columns, real_sources, int_columns, int_sources = [], [], [], []
        for column, item in enumerate(recorded, start=1):
            kind, index = slots[(item.component, item.variable.name)]
            (real_columns if kind == "real" else int_columns).append(column)
            (real_sources if kind == "real" else int_sources).append(index)
        self.record_real = (np.array(real_columns, dtype=np.intp), np.array(real_sources, dtype=np.intp))
        self.record_int = (np.array(int_columns, dtype=np.intp), np.array(int_sources, dtype=np.intp))

    # -- initialization and stepping ---------------------------------------

    def _initialize(self) -> None:
        for inst in self.instances:
            self._call(inst, inst.fmu.enterInitializationMode)
        self._exchange()
        for inst in self.instances:
            self._call(inst, inst.fmu.exitInitializationMode)
            inst.initialized = True
        self._exchange()

    @staticmethod
    def _call(inst: _Instance, function, *args):
        try:
            return function(*args)
        except BaseException as error:
            error._cobotfmi_instance = inst
            raise

    @staticmethod
    def _execute(operations: Sequence[tuple]) -> None:
        """Run exchange-style operations outside the hot loop (initialization)."""
        inst = None
        try:
            for take, take_args, function, args, inst in operations:
                if take is not None:
                    take(*take_args)
                status = function(*args)
                if status > _FMI2_WARNING:
                    raise FMICallException(function.__name__, status)
        except BaseException as error:
            error._cobotfmi_instance = inst
            raise

    def _exchange(self) -> None:
        self._execute(self.exchange)

    def _record(self) -> None:
        """Record the current point (outside the hot loop: the first row)."""
        self._execute(self.record_reads)
        row = self.data[self.rows]
        row[0] = self.time
        columns, sources = self.record_real
        if columns.size:
            row[columns] = self.real_values[sources]
        columns, sources = self.record_int
        if columns.size:
            row[columns] = self.int_values[sources]
        self.rows += 1

    def _step_all(self) -> None:
        """The communication loop (hot path: keep it free of per-variable work)."""
        start, h, n_steps, every = self.start, self.h, self.n_steps, self.every
        exchange, steppers, record_reads = self.exchange, self.steppers, self.record_reads
        data = self.data
        real_values, int_values = self.real_values, self.int_values
        real_columns, real_sources = self.record_real
        int_columns, int_sources = self.record_int
        record_real, record_int = real_columns.size > 0, int_columns.size > 0
        communication_point = self.communication_point
        warning = _FMI2_WARNING
        clock = _time.perf_counter
        report = self.progress_stream is not None
        began = clock()
        next_report = began + _PROGRESS_INTERVAL_S
        last_flush = began
        rows = self.rows
        inst = None
        k = 0
        next_record = min(every, n_steps)  # the stop time is always recorded
        t = start
        try:
            while k < n_steps:
                chunk_end = min(n_steps, k + _STEPS_BETWEEN_CLOCK_CHECKS)
                while k < chunk_end:
                    t = start + k * h
                    communication_point.value = t
                    for do_step, args, inst in steppers:
                        status = do_step(*args)
                        if status > warning:
                            raise FMICallException("fmi2DoStep", status)
                    k += 1
                    t = start + k * h
                    for take, take_args, function, args, inst in exchange:
                        if take is not None:
                            take(*take_args)
                        status = function(*args)
                        if status > warning:
                            raise FMICallException(function.__name__, status)
                    if k == next_record:
                        for _, _, function, args, inst in record_reads:
                            status = function(*args)
                            if status > warning:
                                raise FMICallException(function.__name__, status)
                        row = data[rows]
                        row[0] = t
                        if record_real:
                            row[real_columns] = real_values[real_sources]
                        if record_int:
                            row[int_columns] = int_values[int_sources]
                        rows += 1
                        next_record = min(next_record + every, n_steps)
                inst = None
                now = clock()
                if now >= next_report:
                    self.rows, self.steps_done, self.time = rows, k, t
                    if report:
                        self._report_progress(now - began)
                    next_report = now + _PROGRESS_INTERVAL_S
                    if now - last_flush >= _FLUSH_INTERVAL_S:
                        self._write_pending_rows()
                        last_flush = now
        except BaseException as error:
            error._cobotfmi_instance = inst
            raise
        finally:
            self.rows, self.steps_done, self.time = rows, k, t
            self.stepping_wall_time = clock() - began
        if report:
            self._report_progress(self.stepping_wall_time, final=True)

    # -- output ------------------------------------------------------------

    def _report_progress(self, elapsed: float, final: bool = False) -> None:
        simulated = self.steps_done * self.h
        percent = 100.0 * self.steps_done / self.n_steps
        speed = f"{simulated / elapsed:.1f}x real time" if elapsed > 0 else ""
        line = (
            f"\r{self.description.name}: t = {self.time:.3f} / {self.description.stop_time:g} s "
            f"({percent:5.1f} %), {speed}   "
        )
        try:
            self.progress_stream.write(line + ("\n" if final else ""))
            self.progress_stream.flush()
        except Exception:
            pass

    def _write_pending_rows(self) -> None:
        if self.csv_file is None or self.rows_written >= self.rows:
            return
        row_format = ",".join(["%r"] * self.data.shape[1]) + "\n"  # repr: shortest exact
        block = self.data[self.rows_written:self.rows].tolist()
        self.csv_file.write("".join([row_format % tuple(row) for row in block]))
        self.csv_file.flush()
        self.rows_written = self.rows

    # -- failure and clean-up ---------------------------------------------

    def _fail(self, error: BaseException, failed: _Instance | None, phase: str, started: float):
        if not isinstance(error, Exception):  # KeyboardInterrupt etc.: keep rows, re-raise
            self._save_partial_rows()
            raise error
        self._save_partial_rows()
        function = getattr(error, "function", None)
        status = getattr(error, "status", None)
        where = f"component '{failed.name}'" if failed is not None else "the master"
        detail = f"{function} returned status {status} ({_status_label(status)})" if function else (
            f"{type(error).__name__}: {error}"
        )
        log = list(failed.log.messages) if failed is not None and failed.log is not None else []
        lines = [
            f"simulation of system '{self.description.name}' failed during {phase}: {where} at "
            f"t = {self.time:.6g} s: {detail}"
        ]
        if log:
            lines.append("FMU log of '%s' (last %d messages):" % (failed.name, min(len(log), 20)))
            lines += ["  " + m.replace("\n", "\n    ") for m in log[-20:]]
        if failed is not None and status is not None and status >= _FMI2_FATAL:
            lines.append(
                f"'{failed.name}' is not terminated or freed: FMI 2.0 allows no call after fmi2Fatal"
            )
        if self.csv_path is not None:
            lines.append(
                f"partial results ({self.rows} rows up to t = {self._last_recorded_time():.6g} s) "
                f"kept in {self.csv_path}"
            )
        raise SimulationError(
            "\n".join(lines),
            component=failed.name if failed is not None else None,
            time=self.time,
            function=function,
            status=status,
            csv_path=self.csv_path,
            log_messages=log,
            results=self._results(started),
        ) from error

    def _last_recorded_time(self) -> float:
        return float(self.data[self.rows - 1, 0]) if self.rows else math.nan

    def _save_partial_rows(self) -> None:
        try:
            self._write_pending_rows()
        except Exception as write_error:
            warnings.warn(f"could not write partial results to {self.csv_path}: {write_error}",
                          RuntimeWarning, stacklevel=3)

    def _release(self, started: float) -> None:
        """Terminate and free the instances, close the CSV file, remove extracted FMUs.

        An instance that returned fmi2Fatal is left alone: FMI 2.0 allows no
        further call to it, and pythonfmu 0.7.0 releases the slave's Python
        objects when it reports the exception, so fmi2FreeInstance would free
        them a second time and crash the interpreter.  Its library stays
        loaded.  An instance that returned fmi2Error is freed but not
        terminated; all other instances are terminated (if initialized) and
        freed.
        """
        for inst in reversed(self.instances):
            fmu = inst.fmu
            if fmu is None:
                continue
            if inst.failed_status is not None and inst.failed_status >= _FMI2_FATAL:
                inst.fmu = None
                continue
            if inst.initialized and (inst.failed_status is None or inst.failed_status < _FMI2_ERROR):
                try:
                    fmu.terminate()
                except Exception as error:
                    warnings.warn(f"fmi2Terminate of component '{inst.name}' failed: {error}",
                                  RuntimeWarning, stacklevel=3)
            if inst.handle is not None:
                try:
                    fmu.fmi2FreeInstance(inst.handle)
                except Exception as error:
                    warnings.warn(f"fmi2FreeInstance of component '{inst.name}' failed: {error}",
                                  RuntimeWarning, stacklevel=3)
                inst.handle = None
            try:
                fmu.freeLibrary()
            except Exception:
                pass
            inst.fmu = None
        for inst in self.instances:
            if inst.token is not None:
                _LOG_SINKS.pop(inst.token, None)
        if self.csv_file is not None:
            try:
                self.csv_file.close()
            except Exception:
                pass
        if self.unzip_root is not None:
            shutil.rmtree(self.unzip_root, ignore_errors=True)
            # pythonfmu FMUs put their resources directory on sys.path
            sys.path[:] = [p for p in sys.path if not str(p).startswith(self.unzip_root)]
        self.wall_time = _time.perf_counter() - started

    def _results(self, started: float) -> Results:
        return Results(
            columns=self.system.columns,
            data=self.data[: self.rows].copy(),
            variables=self.system.variables,
            csv_path=self.csv_path,
            n_steps=self.steps_done,
            wall_time=getattr(self, "wall_time", _time.perf_counter() - started),
            stepping_wall_time=self.stepping_wall_time,
            step_size=self.h,
            log_messages={i.name: list(i.log.messages) for i in self.instances if i.log is not None},
            system_name=self.description.name,
        )


def _status_label(status: int | None) -> str:
    if status is None:
        return "unknown"
    return _STATUS_LABELS[status].lower() if 0 <= status < len(_STATUS_LABELS) else "illegal"


def _set_value(fmu: FMU2Slave, variable: ModelVariable, value: ScalarValue) -> None:
    vr = [variable.valueReference]
    if variable.type == "Real":
        fmu.setReal(vr, [value])
    elif variable.type in ("Integer", "Enumeration"):
        fmu.setInteger(vr, [value])
    elif variable.type == "Boolean":
        fmu.setBoolean(vr, [fmi2True if value else 0])
    elif variable.type == "String":
        fmu.setString(vr, [value])
    else:  # rejected by the wiring check
        raise TypeError(f"cannot set variable {variable.name} of type {variable.type}")


def run_system(
    description: SystemDescription | System | str | Path,
    out_csv: str | Path | None = None,
    quiet: bool = False,
    progress: bool | TextIO | None = None,
    models_dir: str | Path | None = None,
    fmu_logging: bool = True,
) -> Results:
    """Check and simulate a system.

    Parameters
    ----------
    description : SystemDescription, System, or path-like
        The system: a description, an already checked :class:`System`, or
        the path of a TOML scenario file.
    out_csv : path-like, optional
        CSV file written incrementally; None keeps the results in memory.
    quiet : bool, optional
        No progress line and no echo of FMU warnings.
    progress : bool or text stream, optional
        See :meth:`System.run`.
    models_dir : path-like, optional
        Directory searched first for relative FMU paths.
    fmu_logging : bool, optional
        See :meth:`System.run`.

    Returns
    -------
    Results

    Raises
    ------
    SystemDescriptionError, WiringError, AlgebraicLoopError
        If the description is invalid (before any FMU is loaded).
    SimulationError
        If an FMU fails during the run.
    """
    if isinstance(description, (str, os.PathLike)):
        description = load_system(description, models_dir=models_dir)
        models_dir = None
    system = description if isinstance(description, System) else System.from_description(
        description, models_dir=models_dir
    )
    return system.run(out_csv=out_csv, quiet=quiet, progress=progress, fmu_logging=fmu_logging)
