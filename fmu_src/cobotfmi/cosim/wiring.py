"""Checking a system description against its FMUs: variables, types, wiring, evaluation order.

:meth:`System.from_description` reads the model descriptions (no FMU binary is
loaded), resolves every connection to scalar links, checks parameters, inputs and
recorded variables, and orders the components so that every direct-feedthrough
link is evaluated source first; a cycle of such links is an algebraic loop.
"""

from __future__ import annotations

import collections
import dataclasses
import difflib
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import fmpy
from fmpy.model_description import ModelDescription, ModelVariable

from .description import (ParameterValue, ScalarValue, SystemDescription, SystemDescriptionError,
                          component_name_problem)

__all__ = ["AlgebraicLoopError", "Component", "Link", "RecordedVariable", "System", "WiringError"]

#: FMI types that can be connected and recorded.
EXCHANGED_TYPES = ("Real", "Integer", "Enumeration", "Boolean")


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



@dataclasses.dataclass
class Component:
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
class Link:
    """A scalar connection between two resolved variables."""

    source_component: str
    source: ModelVariable
    target_component: str
    target: ModelVariable

    def __str__(self) -> str:
        return f"{self.source_component}.{self.source.name} -> {self.target_component}.{self.target.name}"


@dataclasses.dataclass(frozen=True)
class RecordedVariable:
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
            Listing every wiring problem (see docs/engine.md).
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
        self.components = _load_components(description, search_dirs, problems)
        unavailable = set(description.components) - set(self.components)
        for component in self.components.values():
            spec = description.components[component.name]
            component.parameter_values = _settings(
                component, spec.parameters, "parameter", problems
            )
            component.constant_inputs = _settings(component, spec.inputs, "input", problems)
        self.links = _resolve_links(description, self.components, unavailable, problems)
        _check_inputs(self.components, self.links, problems)
        self.recorded = _resolve_outputs(description, self.components, unavailable, problems)
        if problems:
            raise WiringError(description.name, problems)

        self.order = _evaluation_order(description, self.components, self.links)
        self.columns = ["time"] + [r.column for r in self.recorded]
        self.variables = {r.column: f"{r.component}.{r.variable.name}" for r in self.recorded}
        return self

    @property
    def connections(self) -> list[str]:
        """Scalar connections after vector expansion, as ``"a.y -> b.u"``."""
        return [str(link) for link in self.links]

    @property
    def fmu_paths(self) -> dict[str, Path]:
        """Resolved FMU file of each component."""
        return {name: c.fmu_path for name, c in self.components.items()}

    def direct_feedthrough(self, component: str) -> dict[str, frozenset[str]]:
        """Output name -> inputs it depends on directly, for one component."""
        return dict(self.components[component].feedthrough)

    def __repr__(self) -> str:
        return (
            f"System({self.description.name!r}, order={self.order}, "
            f"{len(self.links)} scalar connections, {self.n_steps} steps)"
        )


#: The most communication steps a system may have (10 s at 10 ns; about a day of wall time).
MAX_STEPS = 10**9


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
    if n_steps > MAX_STEPS:
        problems.append(
            f"(stop_time - start_time) / step_size = {steps:.3g} communication steps is more than "
            f"the {MAX_STEPS:.0e} the engine accepts (at about 1e-4 s of wall time per step for the "
            f"scenario FMUs that would take {steps * 1e-4 / 86400:.3g} days); use a larger step_size")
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


def _climbing_path_problem(name: str, fmu: str | Path) -> str | None:
    """A relative FMU path with a ``..`` that leaves its base directory is refused.

    Relative paths name files inside the models directory (or beside the system
    file); one that climbs out (``../../..``) would load whatever lies there.
    An absolute path says openly where the FMU is and is accepted.
    """
    path = Path(fmu).expanduser()
    if path.is_absolute():
        return None
    depth = 0
    for part in path.parts:
        depth += -1 if part == ".." else (0 if part == "." else 1)
        if depth < 0:
            return (f"component '{name}': FMU path '{fmu}' climbs out of the models directory "
                    f"(a '..' above it); give a path inside the models directory or an absolute path")
    return None


def _resolve_fmu_path(fmu: str | Path, search_dirs: Sequence[Path]) -> tuple[Path | None, list[Path]]:
    path = Path(fmu).expanduser()
    candidates = [path] if path.is_absolute() else [d / path for d in search_dirs]
    for candidate in candidates:
        if candidate.is_file() or candidate.is_dir() and (candidate / "modelDescription.xml").is_file():
            return candidate.resolve(), candidates
    return None, candidates


def _load_components(
    description: SystemDescription, search_dirs: Sequence[Path], problems: list[str]
) -> dict[str, Component]:
    components: dict[str, Component] = {}
    models: dict[Path, ModelDescription | str] = {}
    users: dict[Path, list[str]] = collections.defaultdict(list)
    for name, spec in description.components.items():
        problem = component_name_problem(name)
        if problem is not None:
            problems.append(problem)
            continue
        if spec.name != name:
            problems.append(f"component '{name}' is stored under a different name ({spec.name!r})")
            continue
        climb = _climbing_path_problem(name, spec.fmu)
        if climb is not None:
            problems.append(climb)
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
        components[name] = Component(
            name=name,
            fmu_path=path,
            model=model,
            variables={v.name: v for v in model.modelVariables},
            feedthrough=direct_feedthrough(model),
        )
    for path, names in users.items():
        model = models[path]
        if len(names) > 1 and model.coSimulation.canBeInstantiatedOnlyOncePerProcess:
            problems.append(
                f"components {', '.join(names)} use {path.name}, which can be instantiated "
                "only once per process"
            )
    return components


def direct_feedthrough(model: ModelDescription) -> dict[str, frozenset[str]]:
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


def _elements(component: Component, base: str) -> dict[tuple[int, ...], ModelVariable]:
    """Array elements ``base[i]`` (or ``base[i,j]``) of a component, by index tuple."""
    found = {}
    for name, variable in component.variables.items():
        match = _ELEMENT_PATTERN.match(name)
        if match and match.group("base") == base:
            found[tuple(int(i) for i in match.group("index").split(","))] = variable
    return dict(sorted(found.items()))


def _unknown_variable(component: Component, name: str) -> str:
    names = list(component.variables) + sorted(
        {m.group("base") for m in map(_ELEMENT_PATTERN.match, component.variables) if m}
    )
    hint = difflib.get_close_matches(name, names, n=3)
    suggestion = f"; did you mean {', '.join(repr(h) for h in hint)}?" if hint else ""
    return f"component '{component.name}' has no variable '{name}'{suggestion}"


def _lookup(
    reference: str,
    components: Mapping[str, Component],
    unavailable: set[str],
    role: str,
    problems: list[str],
) -> list[tuple[tuple[int, ...] | None, Component, ModelVariable]] | None:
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
    component: Component,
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
            problem = _causality_problem(component, variable, kind, where)
            if problem is None:
                converted, expected = _coerce(variable, item)
                if expected is None:
                    resolved.append((variable, converted))
                    continue
                problem = f"{kind} '{component.name}.{variable.name}' = {item!r}: expected {expected}"
            problems.append(problem)
    return resolved


def _causality_problem(component: Component, variable: ModelVariable, kind: str, where: str) -> str | None:
    """Why `variable` cannot be set as a parameter or constant input, or None."""
    label = f"{component.name}.{variable.name}"
    if kind == "parameter":
        if variable.causality != "parameter" or variable.variability not in ("fixed", "tunable"):
            return (f"'{label}' is not a parameter (causality '{variable.causality}', "
                    f"variability '{variable.variability}'); [parameters] sets variables with "
                    "causality 'parameter' and variability 'fixed' or 'tunable'")
    elif variable.causality != "input":
        return (f"'{label}' is not an input (causality '{variable.causality}'); "
                f"{where} gives constant values to inputs")
    return None


def _resolve_links(
    description: SystemDescription,
    components: Mapping[str, Component],
    unavailable: set[str],
    problems: list[str],
) -> list[Link]:
    links: list[Link] = []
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
            elif source.type not in EXCHANGED_TYPES:
                problems.append(
                    f"{role} '{source_label}' is of type {source.type}; only "
                    f"{', '.join(EXCHANGED_TYPES)} variables can be connected"
                )
                ok = False
            if ok:
                links.append(Link(source_comp.name, source, target_comp.name, target))
    return links


def _describe_items(items) -> str:
    (_, component, _) = items[0]
    names = [v.name for _, _, v in items]
    shown = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
    return f"{component.name}: {len(names)} variable{'s' if len(names) != 1 else ''} ({shown})"


def _check_inputs(
    components: Mapping[str, Component], links: Sequence[Link], problems: list[str]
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
    components: Mapping[str, Component],
    unavailable: set[str],
    problems: list[str],
) -> list[RecordedVariable]:
    selected: list[tuple[str, ModelVariable]] = []
    if description.output_variables is None:
        for component in components.values():
            for variable in component.model.modelVariables:
                if variable.causality == "output" and variable.type in EXCHANGED_TYPES:
                    selected.append((component.name, variable))
    else:
        for reference in description.output_variables:
            items = _lookup(reference, components, unavailable, "output variable", problems)
            for _, component, variable in items or ():
                if variable.type not in EXCHANGED_TYPES:
                    problems.append(
                        f"output variable '{component.name}.{variable.name}' is of type "
                        f"{variable.type}; only {', '.join(EXCHANGED_TYPES)} can be recorded"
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
        recorded.append(RecordedVariable(column, component, by_key[(component, name)]))
    return recorded


def _evaluation_order(
    description: SystemDescription,
    components: Mapping[str, Component],
    links: Sequence[Link],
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
