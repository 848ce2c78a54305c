"""Running an SSP archive: with the project's engine, with fmpy's SSP simulator, with libcosim.

All three return a :class:`~cobotfmi.results.SimulationResult` with the same
columns; fmpy and libcosim are the *other* engines the SSP is checked against
(their schemes are described in ``docs/engine.md``).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import shutil
import sys
import tempfile
import time as _time
import zipfile
from pathlib import Path

import fmpy
import numpy as np
from fmpy import read_model_description
from fmpy.ssp import simulation as fsim
from fmpy.ssp.ssd import Component, ParameterSet, read_ssd

try:  # optional: libcosimpy is a test dependency (pip install -e '.[test]')
    from libcosimpy._internal import get_last_error_message, libcosimc
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
except ImportError as error:
    _LIBCOSIM_IMPORT_ERROR: ImportError | None = error
else:
    _LIBCOSIM_IMPORT_ERROR = None

from ..cosim import Engine, System, SystemDescription
from ..cosim.engine import MAX_RECORD_BYTES
from .. import interrupt
from ..cosim.wiring import MAX_STEPS
from ..results import SimulationResult, renamed_columns
from .archive import SspError, ssp_experiment

__all__ = ["libcosim_version", "run_ssp", "run_ssp_fmpy", "run_ssp_libcosim", "ssp_system"]

def _timing(path, step_size, stop_time) -> tuple[float, float, float, int]:
    experiment = ssp_experiment(path)
    h = step_size if step_size is not None else experiment.step_size
    stop = stop_time if stop_time is not None else experiment.stop_time
    if h is None or stop is None:
        raise SspError(f"{path}: no step size or stop time in the SSP's default experiment; pass "
                       "step_size= and stop_time=")
    for name, value in (("step_size", h), ("stop_time", stop)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SspError(f"{name} must be a finite number of seconds, got {value!r}")
    if not h > 0:
        raise SspError(f"step_size must be positive, got {h!r} s")
    start = experiment.start_time
    if not stop > start:
        raise SspError(f"stop_time ({stop!r} s) must be greater than start_time ({start!r} s)")
    if (stop - start) / h > MAX_STEPS:
        raise SspError(f"(stop_time - start_time) / step_size = {(stop - start) / h:.3g} steps is more "
                       f"than the {MAX_STEPS:.0e} the engines accept; use a larger step_size")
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
    """Read an SSP archive into a :class:`~cobotfmi.cosim.SystemDescription`.

    The archive is read with fmpy's SSP reader (which validates it against
    the SSP 1.0 schemas) and its FMUs are extracted into ``directory``, so
    the system can be run by the project's engine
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





def _result(recorded, data, engine, name, wall_time):
    """A :class:`~cobotfmi.results.SimulationResult` of recorded ``(column, component.variable)``."""
    names = renamed_columns()
    columns = ["time"] + [names.get(qualified, column) for column, qualified in recorded]
    variables = {names.get(qualified, column): qualified for column, qualified in recorded}
    return SimulationResult(columns, data, engine, name, variables=variables, wall_time=wall_time)


def run_ssp(path, scheme="gauss-seidel", step_size=None, stop_time=None, output_interval=None, record=None,
            out_csv=None):
    """Run an SSP archive with the project's engine (:class:`~cobotfmi.cosim.Engine`).

    Parameters as :func:`run_ssp_fmpy`, and

    scheme : {"gauss-seidel", "jacobi"}
        The engine's stepping scheme; "jacobi" is fmpy's and libcosim's.
    out_csv : path-like, optional
        CSV file written while stepping.

    Returns
    -------
    SimulationResult
        Engine ``"engine-gauss-seidel"`` or ``"engine-jacobi"``.
    """
    path = Path(path)
    _, stop, h, _ = _timing(path, step_size, stop_time)
    _record_every(h, output_interval)
    with tempfile.TemporaryDirectory(prefix="cobotfmi-engine-ssp-") as tmp:
        description = ssp_system(path, tmp, output_variables=record, step_size=h, stop_time=stop)
        description.output_interval = output_interval
        result = Engine(description, scheme=scheme, quiet=True, out_csv=out_csv,
                        column_names=renamed_columns()).run()
    result.engine = f"engine-{scheme}"
    return result


def _recorded(path, directory, record, step_size=None, stop_time=None):
    """The engine's column names and ``component.variable`` names for the recorded variables."""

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
    if isinstance(output_interval, bool) or not isinstance(output_interval, (int, float)) \
            or not math.isfinite(output_interval) or not output_interval > 0:
        raise SspError(f"output_interval must be a positive, finite number of seconds, got {output_interval!r}")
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





def _fmpy_set_value(original):
    """fmpy.ssp.simulation.set_value with String support and xs:boolean parsing (docs/engine.md)."""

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

    set_value.__doc__ = fsim.set_value.__doc__
    return set_value


@contextlib.contextmanager
def _fixed_fmpy_set_value():

    original = fsim.set_value
    fsim.set_value = _fmpy_set_value(original)
    try:
        yield
    finally:
        fsim.set_value = original


def _fmpy_parameter_set(ssd):
    """(1) The SSD's parameter bindings, with the hierarchical names fmpy's set_parameters expects."""
    parameter_set = ParameterSet(name="bindings")
    for name, parameters in _component_parameter_sets(ssd).items():
        for parameter in parameters:
            parameter.name = f"{name}.{parameter.name}"
            parameter_set.parameters.append(parameter)
    return parameter_set


def _fmpy_output_connectors(path, components, recorded):
    """fmpy's output connectors of the recorded ``(column, component.variable)``."""
    output_connectors = {}
    for component in components:
        for connector in component.connectors:
            if connector.kind == "output":
                output_connectors[f"{component.name}.{connector.name}"] = connector
    missing = [qualified for _, qualified in recorded if qualified not in output_connectors]
    if missing:
        raise SspError(f"{path}: fmpy's SSP simulator records only output connectors; "
                       f"{missing} are not output connectors in the SSD")
    return [output_connectors[qualified] for _, qualified in recorded]


def _fmpy_initial_exchange(components, connections):
    """(3) Consistent connector values at t_0 before fmpy's first step.

    Read the outputs after initialization; then, as libcosim does, N =
    len(components) times: set the inputs from the input connectors, read the
    outputs, apply the connections (the values at t_0 are then consistent along
    every feedthrough chain).  The first pass only reads: an input still at 0.0
    (R = 0) would make the controller report a singular configuration.
    """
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


def run_ssp_fmpy(path, step_size=None, stop_time=None, output_interval=None, record=None):
    """Run an SSP archive with fmpy's SSP simulator (:mod:`fmpy.ssp.simulation`).

    fmpy's reader, ``instantiate_fmu``, ``do_step``, ``free_fmu`` and its
    Jacobi loop are used as they are, with the four corrections listed in the
    docs/engine.md (parameter bindings, String/Boolean parameters, an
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

    started = _time.perf_counter()
    path = Path(path)
    start, stop, h, n_steps = _timing(path, step_size, stop_time)
    every = _record_every(h, output_interval)
    with tempfile.TemporaryDirectory(prefix="cobotfmi-fmpy-ssp-") as tmp, _restore_sys_path():
        description, _, recorded = _recorded(path, tmp, record, h, stop)
        ssd = read_ssd(str(path))
        fsim.add_path(ssd.system)
        components = fsim.find_components(ssd.system)
        connections = fsim.get_connections(ssd.system)
        parameter_set = _fmpy_parameter_set(ssd)  # (1)
        sources = _fmpy_output_connectors(path, components, recorded)
        unzipdir = fmpy.extract(str(path))
        instantiated = []
        rows = _record_rows(n_steps, every)
        data = np.empty((len(rows), len(recorded) + 1))
        row = 0
        with interrupt.deferring():
            try:
                for connector in fsim.find_connectors(ssd.system):
                    connector.value = 0.0
                with _fixed_fmpy_set_value():  # (2)
                    for component in components:
                        fsim.instantiate_fmu(component, unzipdir, start, stop, parameter_set)
                        instantiated.append(component)
                _fmpy_initial_exchange(components, connections)  # (3)
                data[row] = [start] + [float(c.value) for c in sources]
                row += 1
                for k in range(n_steps):
                    t = start + k * h  # (4)
                    if interrupt.requested() is not None:  # SIGINT/SIGTERM, recorded outside the FMUs
                        interrupt.check()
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
    return _result(recorded, data[:row], "fmpy-ssp", description.name, _time.perf_counter() - started)






def _require_libcosim() -> None:
    if _LIBCOSIM_IMPORT_ERROR is not None:
        raise ImportError(f"libcosim runs need libcosimpy (pip install -e '.[test]'): "
                          f"{_LIBCOSIM_IMPORT_ERROR}") from _LIBCOSIM_IMPORT_ERROR


def _libcosim_error() -> str:
    try:
        return get_last_error_message()
    except Exception:  # pragma: no cover - the message itself failed
        return "(no message from libcosim)"


def libcosim_version() -> str:
    """Version of the libcosim library inside libcosimpy, e.g. ``"0.11.2"``."""
    _require_libcosim()
    class _Version(ctypes.Structure):
        _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int), ("patch", ctypes.c_int)]

    function = libcosimc().cosim_libcosim_version
    function.restype = _Version
    version = function()
    return f"{version.major}.{version.minor}.{version.patch}"


def _libcosim_observe(execution, recorded, n_steps):
    """A time-series observer of the recorded variables; ``(slave index, reference, type)`` each."""
    indices = {info.name.decode(): info.index for info in execution.slave_infos()}
    variables = {}
    for name, index in indices.items():
        for v in execution.slave_variables(index):
            variables[(name, v.name.decode())] = (v.reference, CosimVariableType(v.type))
    if (n_steps + 2) * (len(recorded) + 1) * 8 > MAX_RECORD_BYTES:
        raise SspError(f"libcosim's observer would buffer {n_steps + 2:.3g} samples of {len(recorded)} "
                       f"variables, more than {MAX_RECORD_BYTES / 1024**3:g} GiB; use a larger step_size")
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 2)
    execution.add_observer(observer)
    plan = []
    for _, qualified in recorded:
        component, _, variable = qualified.partition(".")
        reference, kind = variables[(component, variable)]
        if kind not in (CosimVariableType.REAL, CosimVariableType.INTEGER):
            raise SspError(f"{qualified} is a {kind.name.lower()} variable; libcosim's time series "
                           "observer records only Real and Integer variables")
        if not observer.start_time_series(indices[component], reference, kind):
            raise SspError(f"libcosim cannot observe {qualified}: {_libcosim_error()}")
        plan.append((indices[component], reference, kind))
    return observer, plan


def _libcosim_samples(observer, index, reference, kind, steps, n_steps, qualified):
    """The observed values of one variable at the step counts `steps`."""
    getter = (observer.time_series_real_samples if kind == CosimVariableType.REAL
              else observer.time_series_integer_samples)
    # libcosimpy 0.0.6 trims its sample arrays by counting step numbers equal to 0, so
    # a request starting at step 0 loses its last sample: ask for step 0 separately.
    _, numbers0, values0 = getter(index, reference, from_step=0, sample_count=2)
    _, numbers, values = getter(index, reference, from_step=1, sample_count=n_steps)
    by_step = dict(zip(list(numbers0[:1]) + list(numbers), list(values0[:1]) + list(values)))
    try:
        return [by_step[k] for k in steps]
    except KeyError as error:
        raise SspError(f"libcosim returned no sample for step {error} of {qualified} "
                       f"(got steps {min(numbers)}..{max(numbers)})") from None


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
    _require_libcosim()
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
            observer, plan = _libcosim_observe(execution, recorded, n_steps)
            if not execution.simulate_until(to_ns(stop)):
                raise SspError(f"libcosim simulation of {path.name} failed at t = "
                               f"{execution.status().current_time * 1e-9:.6g} s: {_libcosim_error()}")
            steps = _record_rows(n_steps, every)
            data = np.empty((len(steps), len(plan) + 1))
            data[:, 0] = [start + k * h for k in steps]
            for j, (index, reference, kind) in enumerate(plan, start=1):
                data[:, j] = _libcosim_samples(observer, index, reference, kind, steps, n_steps,
                                               recorded[j - 1][1])
        finally:
            del execution
    return _result(recorded, data, "libcosim", description.name, _time.perf_counter() - started)


