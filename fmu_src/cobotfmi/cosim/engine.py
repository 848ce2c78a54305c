"""The fixed-step co-simulation engine: one stepping loop for every FMU system.

:class:`Engine` runs a checked :class:`~cobotfmi.cosim.wiring.System` step by
step (:meth:`Engine.initialize`, :meth:`Engine.step`, :meth:`Engine.run_to_end`),
saves and restores FMU states, records the output grid into one
:class:`~cobotfmi.results.SimulationResult` and streams it to CSV while it runs.
Two schemes (see ``docs/engine.md``):

``"gauss-seidel"``
    At t_k, in evaluation order: set each component's inputs from the outputs
    already read and read its outputs; then set the inputs fed from later
    components; then doStep all.  The project's scheme.
``"jacobi"``
    doStep all, read every output, then set every input (libcosim's and fmpy's
    SSP simulator's scheme); initialisation is the same as Gauss-Seidel's.
"""

from __future__ import annotations

import collections
import ctypes
import math
import os
import signal
import sys
import time as _time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2True
from fmpy.model_description import ModelVariable

from ..results import CsvWriter, ResultFileError, SimulationResult
from .. import interrupt
from .description import SystemDescription, SystemDescriptionError, load_system
from .instance import FMI2_FATAL, FMI2_WARNING, Instance, SimulationError, Unzipped, fmi_function, status_label
from .wiring import Link, System

__all__ = ["SCHEMES", "Engine", "run_system"]

SCHEMES = ("gauss-seidel", "jacobi")
_PROGRESS_INTERVAL_S = 0.25
_FLUSH_INTERVAL_S = 1.0
_STEPS_BETWEEN_CLOCK_CHECKS = 64
#: The most memory the recorded rows may take (bytes); more is refused before the run.
MAX_RECORD_BYTES = 2 * 1024**3
#: Inputs of one component and type fed from this many runs of consecutive buffer slots
#: or fewer are set with one call per run straight from the buffer (no gather).
_MAX_DIRECT_SETS = 2

_SET_FUNCTIONS = {"Real": "fmi2SetReal", "Integer": "fmi2SetInteger",
                  "Enumeration": "fmi2SetInteger", "Boolean": "fmi2SetBoolean"}
_GET_FUNCTIONS = {"Real": "fmi2GetReal", "Integer": "fmi2GetInteger",
                  "Enumeration": "fmi2GetInteger", "Boolean": "fmi2GetBoolean"}
# FMI types whose values share a buffer (fmi2Boolean and fmi2Integer are both C int)
_BUFFER_KIND = {"Real": "real", "Integer": "int", "Enumeration": "int", "Boolean": "int"}


class _Transfer:
    """Input values of one component and one FMI type, gathered by index."""

    def __init__(self, source_indices: list[int], dtype, ctype):
        self.indices = np.asarray(source_indices, dtype=np.intp)
        self.buffer = np.zeros(len(source_indices), dtype=dtype)
        self.pointer = self.buffer.ctypes.data_as(ctypes.POINTER(ctype))


def _contiguous_runs(indices: Sequence[int]) -> list[tuple[int, int]]:
    """``(position, length)`` of the runs of consecutive values in `indices`."""
    runs: list[tuple[int, int]] = []
    for position, index in enumerate(indices):
        if runs and indices[position - 1] == index - 1:
            runs[-1] = (runs[-1][0], runs[-1][1] + 1)
        else:
            runs.append((position, 1))
    return runs


def _vr_array(variables: Sequence[ModelVariable]):
    return (ctypes.c_uint * len(variables))(*(v.valueReference for v in variables))


class Engine:
    """A checked system's FMU instances, stepped on the communication grid.

    Parameters
    ----------
    system : System or SystemDescription
        The system (a description is checked with :meth:`System.from_description`).
    scheme : {"gauss-seidel", "jacobi"}
    out_csv : path-like, optional
        CSV file written while stepping (flushed about once a second).
    quiet : bool
        No progress line and no echo of FMU warnings.
    progress : bool or text stream, optional
        None: a progress line on stderr if it is a terminal and not `quiet`;
        True: on stderr; a stream: there; False: never.
    fmu_logging : bool
        Instantiate with ``loggingOn`` (pythonfmu forwards messages only then).
    instance_prefix : str
        Prefix of the FMI instance names (to tell several engines apart).
    column_names : mapping, optional
        ``"component.variable"`` -> result column name, for columns to rename.
    models_dir : path-like, optional
        Directory searched first for relative FMU paths of a description.

    Attributes
    ----------
    k : int
        Communication steps done; the current time is ``start + k h``.
    columns : list of str
        Result columns, ``"time"`` first.
    """

    def __init__(self, system: System | SystemDescription, *, scheme: str = "gauss-seidel",
                 out_csv=None, quiet: bool = False, progress: bool | TextIO | None = None,
                 fmu_logging: bool = True, instance_prefix: str = "",
                 column_names: Mapping[str, str] | None = None, models_dir=None):
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {', '.join(SCHEMES)}; got {scheme!r}")
        if not isinstance(system, System):
            system = System.from_description(system, models_dir=models_dir)
        self.system = system
        self.description = system.description
        self.scheme = scheme
        self.csv_path = Path(out_csv) if out_csv is not None else None
        self.fmu_logging = fmu_logging
        if progress is None:
            progress = (not quiet) and sys.stderr.isatty()
        if progress is True:
            progress = sys.stderr
        self.progress_stream: TextIO | None = progress or None
        self.echo_stream: TextIO | None = None if quiet else sys.stderr
        self.instances = [Instance(i, system.components[name], instance_prefix + name)
                          for i, name in enumerate(system.order)]
        self.by_name = {inst.name: inst for inst in self.instances}
        names = dict(column_names or {})
        self.columns = [names.get(system.variables.get(c, ""), c) for c in system.columns]
        self.variables = {names.get(q, c): q for c, q in system.variables.items()}
        self.start = self.description.start_time
        self.stop = self.description.stop_time
        self.h = self.description.step_size
        self.n_steps = system.n_steps
        self.every = system.record_every
        n_rows = self.n_steps // self.every + 1 + (1 if self.n_steps % self.every else 0)
        if n_rows * len(self.columns) * 8 > MAX_RECORD_BYTES:
            raise SystemDescriptionError([
                f"recording {n_rows:.3g} rows of {len(self.columns)} columns would take "
                f"{n_rows * len(self.columns) * 8 / 1024**3:.3g} GiB of memory, more than the "
                f"{MAX_RECORD_BYTES / 1024**3:g} GiB allowed; use a larger output_interval "
                f"(now {self.every * self.h!r} s) or a larger step_size"], self.description.name)
        self.data = np.empty((n_rows, len(self.columns)))
        self.rows = 0
        self.rows_written = 0
        self.k = 0
        self.stepping_wall_time = 0.0
        self.phase = "loading"
        self.current: Instance | None = None  # the instance of the call under way
        self.csv: CsvWriter | None = None
        self.kept_csv: Path | None = None  # where the CSV rows are after close()
        self.rows_kept = 0
        self.unzipped: Unzipped | None = None
        self.started = _time.perf_counter()
        self.wall_time = math.nan

    # -- life cycle --------------------------------------------------------

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def time(self) -> float:
        """Current communication point in s."""
        return self.start + self.k * self.h

    @property
    def recorded(self) -> np.ndarray:
        """The rows recorded so far (a view; ``time`` first)."""
        return self.data[:self.rows]

    @property
    def logs(self) -> dict[str, list[str]]:
        """Captured log messages per component."""
        return {inst.name: inst.messages for inst in self.instances}

    def instance(self, name: str) -> Instance:
        """The instance of component `name`."""
        return self.by_name[name]

    def instantiate(self) -> "Engine":
        """Open the CSV file, load and instantiate every FMU, set it up, prepare the exchange."""
        if self.csv_path is not None and self.csv is None:  # refused before any FMU is loaded
            self.csv = CsvWriter(self.csv_path, self.columns)
            self.csv_header_end = self.csv.header_end
        with self._guard("loading"):
            self.unzipped = Unzipped()
            echo_prefix = "\n" if self.progress_stream is self.echo_stream else ""
            for inst in self.instances:
                # A signal recorded while an FMU was loading (run() defers signals: a
                # pythonfmu FMU runs Python inside fmi2Instantiate) is acted on before
                # the next one is loaded, not after all of them (seconds later).
                interrupt.check()
                self.current = inst
                inst.load(self.unzipped, self.echo_stream, echo_prefix, self.fmu_logging)
                interrupt.check()
                inst.set_up(self.start, self.stop)
            self.current = None
            interrupt.check()
            self._build_plan()
        return self

    def initialize(self) -> "Engine":
        """Initialisation mode with one exchange, then the exchange at the start time (row 1).

        Instantiates first if that has not been done.
        """
        if self.unzipped is None:
            self.instantiate()
        with self._guard("initialization"):
            for inst in self.instances:
                self.current = inst
                inst.call("enterInitializationMode")
            self._execute(self.exchange)
            for inst in self.instances:
                self.current = inst
                inst.call("exitInitializationMode")
                inst.initialized = True
            self.current = None
            self.k = 0
            self.rows = 0
            if self.csv is not None and self.rows_written:  # after reset(): start the file again
                self.csv.truncate(self.csv_header_end)
                self.rows_written = 0
            self._execute(self.exchange)
            self._record_first_row()
        return self

    def step(self, count: int = 1) -> "Engine":
        """Do `count` communication steps, recording on the output grid.

        Raises
        ------
        SimulationError
            If an FMU call returns fmi2Discard or worse.
        ValueError
            If fewer than `count` steps remain to the stop time.
        """
        if count < 0 or self.k + count > self.n_steps:
            raise ValueError(f"cannot do {count} steps: {self.n_steps - self.k} remain to "
                             f"t = {self.stop} s")
        with self._guard("stepping"), interrupt.deferring():
            self._advance(self.k + count)
        return self

    def run_to_end(self) -> "Engine":
        """Step to the stop time and write the remaining rows."""
        self.step(self.n_steps - self.k)
        with self._guard("writing results"):
            self._write_pending_rows()
        if self.progress_stream is not None:
            self._report_progress(self.stepping_wall_time, final=True)
        return self

    def run(self) -> SimulationResult:
        """Instantiate, initialise, step to the stop time, release; return the result.

        SIGINT (Ctrl-C) is handled here (:mod:`cobotfmi.interrupt`): the run stops at the
        next block of steps, the rows recorded so far are kept, and
        :class:`~cobotfmi.interrupt.Interrupted` is raised.  The messages of
        :class:`SimulationError` and :class:`~cobotfmi.interrupt.Interrupted` say how many
        rows the CSV file holds, counted after it was closed.
        """
        with interrupt.stop_on_signals((signal.SIGINT,)), interrupt.deferring():
            try:
                self.initialize()
                interrupt.check()
                self.run_to_end()
            except (SimulationError, interrupt.Interrupted) as error:
                self.close()
                raise self._with_kept_rows(error) from error.__cause__
            except BaseException:
                self.close()
                raise
            self.close()
            interrupt.check()  # a signal after the last check: the results are complete
        return self.result()

    def _with_kept_rows(self, error):
        """`error` with a last line on what the CSV file holds (or that none was written)."""
        if isinstance(error, interrupt.Interrupted):
            lines = [f"simulation of system '{self.description.name}' interrupted by "
                     f"{error.signal_name} at t = {self.time:.6g} s after {self.k} of {self.n_steps} steps"]
            error.results = self.result()
        else:
            lines = [str(error)]
        if self.csv_path is not None:
            if self.kept_csv is not None:
                rows = self.rows_kept
                last = float(self.data[rows - 1, 0]) if rows else math.nan
                lines.append(f"partial results ({rows} rows up to t = {last:.6g} s) kept in {self.kept_csv}"
                             if rows else f"no results kept: {self.kept_csv} holds only the header row")
            else:
                lines.append(f"no results file written ({self.csv_path})")
        error.args = ("\n".join(lines),)
        error.csv_path = self.kept_csv
        return error

    def terminate(self) -> None:
        """fmi2Terminate every initialised instance."""
        for inst in self.instances:
            if inst.initialized:
                self.current = inst
                with self._guard("termination"):
                    inst.call("terminate")
                inst.initialized = False
        self.current = None

    def close(self) -> None:
        """Release every instance (reverse order), close the CSV file, remove extracted FMUs."""
        for inst in reversed(self.instances):
            inst.release()
        if self.csv is not None:
            csv, self.csv = self.csv, None
            try:
                if csv.failed is None and csv.rows_written < self.rows:
                    csv.write_rows(self.data[csv.rows_written:self.rows])
            except ResultFileError as error:
                warnings.warn(str(error), RuntimeWarning, stacklevel=2)
            finally:
                self.rows_kept = csv.rows_written
                self.rows_written = csv.rows_written
                self.kept_csv = csv.close(keep=csv.rows_written > 0)
        if self.unzipped is not None:
            self.unzipped.remove()
        self.wall_time = _time.perf_counter() - self.started

    def flush(self) -> None:
        """Write the rows recorded so far to the CSV file (done about once a second anyway)."""
        self._write_pending_rows()

    def result(self) -> SimulationResult:
        """The rows recorded so far."""
        return SimulationResult(
            self.columns, self.data[:self.rows].copy(), "fmi", self.description.name,
            variables=self.variables, csv_path=self.csv_path, n_steps=self.k, step_size=self.h,
            wall_time=(self.wall_time if not math.isnan(self.wall_time)
                       else _time.perf_counter() - self.started),
            stepping_wall_time=self.stepping_wall_time, log_messages=self.logs)

    def connected_input_values(self) -> dict[tuple[str, str], float]:
        """``(component, input) -> value`` last set on every connected input."""
        values = {}
        for link in self.system.links:
            kind, index = self.slots[(link.source_component, link.source.name)]
            buffer = self.real_values if kind == "real" else self.int_values
            values[(link.target_component, link.target.name)] = float(buffer[index])
        return values

    # -- FMU states --------------------------------------------------------

    def get_state(self) -> dict[str, Any]:
        """Save every FMU's state (fmi2GetFMUstate) and the engine's own."""
        self._write_pending_rows()
        states = self._each("getFMUstate")
        position = self.csv.position() if self.csv is not None else None
        return {"fmus": states, "k": self.k, "rows": self.rows, "csv_position": position, **self._buffers()}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore a state of :meth:`get_state` (or :meth:`deserialize_state`); drop later rows.

        Rows recorded after the state are dropped, also from the CSV file.
        """
        with self._guard("restoring a state"):
            for name, fmu_state in state["fmus"].items():
                self.current = self.by_name[name]
                self.current.call("setFMUstate", fmu_state)
            self.current = None
        self.k = state["k"]
        self.real_values[:] = state["real_values"]
        self.int_values[:] = state["int_values"]
        if state["rows"] < self.rows:
            self.rows = state["rows"]
        if self.csv is not None and self.rows < self.rows_written:  # drop the later rows from the file
            self.csv.truncate(state["csv_position"])
            self.rows_written = self.rows

    def free_state(self, state: Mapping[str, Any]) -> None:
        """fmi2FreeFMUstate for every FMU state in `state`."""
        self._each("freeFMUstate", state["fmus"])

    def serialize_state(self, state: Mapping[str, Any]) -> dict[str, Any]:
        """fmi2SerializeFMUstate of every FMU state: a picklable dict of bytes and numbers."""
        return {**state, "fmus": self._each("serializeFMUstate", state["fmus"])}

    def deserialize_state(self, serialized: Mapping[str, Any]) -> dict[str, Any]:
        """fmi2DeSerializeFMUstate into this engine's instances (inverse of :meth:`serialize_state`)."""
        return {**serialized, "fmus": self._each("deSerializeFMUstate", serialized["fmus"])}

    def reset(self) -> "Engine":
        """fmi2Reset every instance, set it up again and re-initialise (first row recorded)."""
        for inst in self.instances:
            self.current = inst
            with self._guard("reset"):
                inst.call("reset")
                inst.initialized = False
                inst.set_up(self.start, self.stop)
        self.current = None
        return self.initialize()

    def _each(self, method: str, arguments: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Call an fmpy state method on every instance (with its own argument, if given)."""
        out = {}
        with self._guard("state handling"):
            for inst in self.instances:
                if arguments is not None and inst.name not in arguments:
                    continue
                self.current = inst
                extra = () if arguments is None else (arguments[inst.name],)
                out[inst.name] = inst.call(method, *extra)
            self.current = None
        return out

    def _buffers(self) -> dict[str, np.ndarray]:
        return {"real_values": self.real_values.copy(), "int_values": self.int_values.copy()}

    # -- the exchange plan -------------------------------------------------

    def _build_plan(self) -> None:
        """Resolve value references, buffers and FMI calls for exchange and recording.

        Every variable read from an FMU gets a slot in one of two shared
        buffers (``real_values``: float64; ``int_values``: C int, for
        Integer, Enumeration and Boolean), contiguous per component and
        type so that one get call fills it.  Each input vector (per target
        component, type, and forward/backward direction) is gathered from
        those buffers with one ``ndarray.take`` into a preallocated array
        and passed to one set call.  An operation is the tuple
        ``(take, take_args, fmi_function, fmi_args, instance)``.
        """
        slots, reads = self._allocate_slots()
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
            function = fmi_function(inst.fmu, _GET_FUNCTIONS[fmi_type])
            operation = (None, None, function, (handles[inst.name], vrs, ctypes.c_size_t(len(variables)),
                                                pointer), inst)
            (gets[inst.name] if is_exchange else self.record_reads).append(operation)
        forward, backward = self._input_operations(slots, buffers, handles)
        # Gauss-Seidel: per component in order, forward inputs then reads;
        # then the inputs fed from later components (or the component itself).
        self.exchange: list[tuple] = []
        for inst in self.instances:
            self.exchange += forward[inst.name] + gets[inst.name]
        self.exchange += backward
        if self.scheme == "gauss-seidel":
            self.step_exchange = self.exchange
        else:  # Jacobi: read every output, then set every input
            self.step_exchange = ([op for inst in self.instances for op in gets[inst.name]]
                                  + [op for inst in self.instances for op in forward[inst.name]]
                                  + backward)
        # doStep(handle, t, h, noSetFMUStatePriorToCurrentPoint): all share
        # one c_double holding the current communication point
        self.communication_point = ctypes.c_double(self.start)
        step_size = ctypes.c_double(self.h)
        no_set_prior = ctypes.c_int(fmi2True)
        self.steppers = [
            (fmi_function(inst.fmu, "fmi2DoStep"),
             (handles[inst.name], self.communication_point, step_size, no_set_prior), inst)
            for inst in self.instances
        ]
        self._plan_recording(slots)
        self.slots = slots

    def _allocate_slots(self):
        """Buffer slots of the variables read: every step (connected) or when recording only."""
        exchanged: dict[str, dict[str, ModelVariable]] = {inst.name: {} for inst in self.instances}
        record_only: dict[str, dict[str, ModelVariable]] = {inst.name: {} for inst in self.instances}
        for link in self.system.links:
            exchanged[link.source_component][link.source.name] = link.source
        for item in self.system.recorded:
            if item.variable.name not in exchanged[item.component]:
                record_only[item.component][item.variable.name] = item.variable
        merge_record_reads = self.every == 1  # read with the exchange: saves a call
        slots: dict[tuple[str, str], tuple[str, int]] = {}
        counts = {"real": 0, "int": 0}
        reads: list[tuple[Instance, str, list[ModelVariable], int, bool]] = []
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
        return slots, reads

    def _input_operations(self, slots, buffers, handles):
        """Set operations per target component: forward (source earlier) and backward."""
        position = {inst.name: inst.index for inst in self.instances}
        forward: dict[str, list[tuple]] = {inst.name: [] for inst in self.instances}
        backward: list[tuple] = []
        grouped: dict[tuple[str, str, bool], list[Link]] = collections.defaultdict(list)
        for link in self.system.links:
            is_back = position[link.source_component] >= position[link.target_component]
            grouped[(link.target_component, link.target.type, is_back)].append(link)
        for (target, fmi_type, is_back), links in grouped.items():
            inst = self.by_name[target]
            values, ctype = buffers[_BUFFER_KIND[fmi_type]]
            function = fmi_function(inst.fmu, _SET_FUNCTIONS[fmi_type])
            sources = [slots[(link.source_component, link.source.name)][1] for link in links]
            runs = _contiguous_runs(sources)
            if len(runs) <= _MAX_DIRECT_SETS:  # set straight from the shared buffer
                operations = []
                for first, count in runs:
                    vrs = _vr_array([link.target for link in links[first:first + count]])
                    pointer = ctypes.cast(values.ctypes.data + sources[first] * values.itemsize,
                                          ctypes.POINTER(ctype))
                    self._keep_alive += [vrs, pointer]
                    operations.append((None, None, function,
                                       (handles[inst.name], vrs, ctypes.c_size_t(count), pointer), inst))
            else:  # gather the values with one take into a buffer of their own
                transfer = _Transfer(sources, values.dtype, ctype)
                vrs = _vr_array([link.target for link in links])
                self._keep_alive += [transfer, vrs]
                operations = [(values.take, (transfer.indices, None, transfer.buffer, "clip"), function,
                               (handles[inst.name], vrs, ctypes.c_size_t(len(links)), transfer.pointer), inst)]
            (backward if is_back else forward[target]).extend(operations)
        backward.sort(key=lambda op: op[4].index)
        return forward, backward

    def _plan_recording(self, slots) -> None:
        """Data columns 1.. and the real / int buffer slots they are copied from."""
        real_columns, real_sources, int_columns, int_sources = [], [], [], []
        for column, item in enumerate(self.system.recorded, start=1):
            kind, index = slots[(item.component, item.variable.name)]
            (real_columns if kind == "real" else int_columns).append(column)
            (real_sources if kind == "real" else int_sources).append(index)
        self.record_real = (np.array(real_columns, dtype=np.intp), np.array(real_sources, dtype=np.intp))
        self.record_int = (np.array(int_columns, dtype=np.intp), np.array(int_sources, dtype=np.intp))

    def replace_fmi_functions(self, function) -> None:
        """Call `function` instead of every FMI function of the plan.

        For measuring the engine's own cost per step (benchmarks/bench_cosim.py):
        `function` is a C function returning fmi2OK at once.
        """
        def swap(operations):
            return [(take, take_args, function, args, inst) for take, take_args, _, args, inst in operations]
        self.exchange, self.step_exchange = swap(self.exchange), swap(self.step_exchange)
        self.record_reads = swap(self.record_reads)
        self.steppers = [(function, args, inst) for _, args, inst in self.steppers]

    # -- stepping ----------------------------------------------------------

    def _execute(self, operations: Sequence[tuple]) -> None:
        """Run exchange-style operations outside the hot loop."""
        for take, take_args, function, args, inst in operations:
            self.current = inst
            if take is not None:
                take(*take_args)
            status = function(*args)
            if status > FMI2_WARNING:
                inst.failed_status = status
                raise FMICallException(function.__name__, status)
        self.current = None

    def _record_first_row(self) -> None:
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

    def _advance(self, k_end: int) -> None:
        """The communication loop from step :attr:`k` to `k_end` (the hot path).

        Over 60 lines on purpose: everything the loop touches is bound to a
        local name first, and nothing in it allocates per variable, so that
        the engine adds well under a microsecond per FMI call.
        """
        start, h, n_steps, every = self.start, self.h, self.n_steps, self.every
        exchange, steppers, record_reads = self.step_exchange, self.steppers, self.record_reads
        data = self.data
        real_values, int_values = self.real_values, self.int_values
        real_columns, real_sources = self.record_real
        int_columns, int_sources = self.record_int
        record_real, record_int = real_columns.size > 0, int_columns.size > 0
        communication_point = self.communication_point
        warning = FMI2_WARNING
        clock = _time.perf_counter
        began = clock()
        next_report = began + _PROGRESS_INTERVAL_S
        last_flush = began
        rows = self.rows
        inst = None
        k = self.k
        next_record = min((k // every + 1) * every, n_steps)  # the stop time is always recorded
        try:
            while k < k_end:
                chunk_end = min(k_end, k + _STEPS_BETWEEN_CLOCK_CHECKS)
                while k < chunk_end:
                    communication_point.value = start + k * h
                    for do_step, args, inst in steppers:
                        status = do_step(*args)
                        if status > warning:
                            raise FMICallException("fmi2DoStep", status)
                    k += 1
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
                        row[0] = start + k * h
                        if record_real:
                            row[real_columns] = real_values[real_sources]
                        if record_int:
                            row[int_columns] = int_values[int_sources]
                        rows += 1
                        next_record = min(next_record + every, n_steps)
                inst = None
                if interrupt.requested() is not None:
                    self.rows, self.k = rows, k
                    interrupt.check()
                now = clock()
                if now >= next_report:
                    self.rows, self.k = rows, k
                    if self.progress_stream is not None:
                        self._report_progress(self.stepping_wall_time + now - began)
                    next_report = now + _PROGRESS_INTERVAL_S
                    if now - last_flush >= _FLUSH_INTERVAL_S:
                        self._write_pending_rows()
                        last_flush = now
        except FMICallException as error:
            inst.failed_status = error.status
            raise
        finally:
            self.current = inst
            self.rows, self.k = rows, k
            self.stepping_wall_time += clock() - began

    # -- output and failure --------------------------------------------------

    def _report_progress(self, elapsed: float, final: bool = False) -> None:
        simulated = self.k * self.h
        percent = 100.0 * self.k / self.n_steps
        speed = f"{simulated / elapsed:.1f}x real time" if elapsed > 0 else ""
        line = (f"\r{self.description.name}: t = {self.time:.3f} / {self.stop:g} s "
                f"({percent:5.1f} %), {speed}   ")
        try:
            self.progress_stream.write(line + ("\n" if final else ""))
            self.progress_stream.flush()
        except Exception:
            pass

    def _write_pending_rows(self) -> None:
        if self.csv is None or self.csv.failed is not None or self.rows_written >= self.rows:
            return
        self.csv.write_rows(self.data[self.rows_written:self.rows])
        self.rows_written = self.rows

    def _guard(self, phase: str):
        return _FailureGuard(self, phase)

    def failure(self, error: Exception, phase: str) -> SimulationError:
        """The :class:`SimulationError` for `error` raised during `phase`."""
        failed = self.current
        function = getattr(error, "function", None) if isinstance(error, FMICallException) else None
        status = getattr(error, "status", None) if isinstance(error, FMICallException) else None
        where = f"component '{failed.name}'" if failed is not None else "the master"
        detail = (f"{function} returned fmi2{status_label(status).capitalize()} (status {status})" if function
                  else f"{type(error).__name__}: {error}")
        log = failed.messages if failed is not None else []
        lines = [f"simulation of system '{self.description.name}' failed during {phase}: {where} at "
                 f"t = {self.time:.6g} s: {detail}"]
        if log:
            lines.append("FMU log of '%s' (last %d messages):" % (failed.name, min(len(log), 20)))
            lines += ["  " + m.replace("\n", "\n    ") for m in log[-20:]]
        if failed is not None and status is not None and status >= FMI2_FATAL:
            lines.append(f"'{failed.name}' is not terminated or freed: FMI 2.0 allows no call after fmi2Fatal")
        return SimulationError("\n".join(lines), component=failed.name if failed is not None else None,
                               time=self.time, function=function, status=status, csv_path=self.csv_path,
                               log_messages=log, results=self.result())

    def save_partial_rows(self) -> None:
        """Write the rows recorded so far; warn (do not raise) if that fails."""
        try:
            self._write_pending_rows()
        except Exception as write_error:
            warnings.warn(f"could not write partial results to {self.csv_path}: {write_error}",
                          RuntimeWarning, stacklevel=3)


class _FailureGuard:
    """Turns an exception in an engine phase into a :class:`SimulationError`; keeps the rows."""

    def __init__(self, engine: Engine, phase: str):
        self.engine, self.phase = engine, phase

    def __enter__(self):
        self.engine.phase = self.phase
        return self

    def __exit__(self, kind, error, traceback):
        if error is None or isinstance(error, SimulationError):
            return False
        self.engine.save_partial_rows()
        if not isinstance(error, Exception):  # KeyboardInterrupt etc.: keep rows, re-raise
            return False
        raise self.engine.failure(error, self.phase) from error


def run_system(description: SystemDescription | System | str | os.PathLike, out_csv=None,
               quiet: bool = False, progress: bool | TextIO | None = None, models_dir=None,
               fmu_logging: bool = True, scheme: str = "gauss-seidel",
               column_names: Mapping[str, str] | None = None,
               tolerance: float = 1e-10) -> SimulationResult:
    """Check and simulate a system from start to stop time.

    Parameters
    ----------
    description : SystemDescription, System, or path-like
        The system: a description, an already checked :class:`System`, or
        the path of a TOML system file.
    out_csv : path-like, optional
        CSV file written while running; None keeps the results in memory.
    quiet, progress, fmu_logging, scheme, column_names
        See :class:`Engine`.
    tolerance : float
        Relative tolerance of the solver of the model-exchange components (absolute:
        tolerance / 100); unused by a system of co-simulation components.
    models_dir : path-like, optional
        Directory searched first for relative FMU paths.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SystemDescriptionError, WiringError, AlgebraicLoopError
        If the description is invalid (before any FMU is loaded).
    SimulationError
        If an FMU fails during the run; the partial results stay in the CSV file.
    cobotfmi.results.ResultFileError
        If `out_csv` cannot be written, or another run is writing it (before any FMU
        is loaded).
    cobotfmi.interrupt.Interrupted
        On SIGINT (a KeyboardInterrupt): the rows so far stay in the CSV file.
    """
    if isinstance(description, (str, os.PathLike)):
        description = load_system(description, models_dir=models_dir)
        models_dir = None
    spec = description.description if isinstance(description, System) else description
    kinds = {c.kind for c in spec.components.values()}
    if "me" in kinds:
        if kinds != {"me"}:
            raise SystemDescriptionError(
                [f"components {sorted(n for n, c in spec.components.items() if c.kind == 'me')} "
                 "are model exchange and the others co-simulation; a system of both kinds is "
                 "not supported yet: make every component kind = \"me\" or none"],
                str(spec.source) if spec.source else None)
        from .model_exchange import simulate_model_exchange
        system = description if isinstance(description, System) else System.from_description(
            description, models_dir=models_dir)
        if out_csv is not None:
            raise SystemDescriptionError(["a model-exchange system keeps its results in memory; "
                                          "out_csv is not supported for it yet"])
        return simulate_model_exchange(system, rtol=tolerance, atol=tolerance / 100.0,
                                       column_names=column_names)
    engine = Engine(description, scheme=scheme, out_csv=out_csv, quiet=quiet, progress=progress,
                    fmu_logging=fmu_logging, column_names=column_names, models_dir=models_dir)
    return engine.run()
