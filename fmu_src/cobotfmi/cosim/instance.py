"""FMU instances: unzipping, loading, the FMI 2.0 life cycle, log capture, call failures.

Every FMI call failure, in any phase, becomes one :class:`SimulationError`
naming the component, the FMI function, its status, the communication point
and the component's last log messages.  Log messages of all instances arrive
through one logger callback and are routed by ``componentEnvironment`` to the
:class:`InstanceLog` of their instance.
"""

from __future__ import annotations

import atexit
import collections
import ctypes
import itertools
import os
import shutil
import sys
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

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
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelVariable

from .description import ScalarValue
from .wiring import Component

__all__ = ["FMI2_ERROR", "FMI2_FATAL", "FMI2_WARNING", "Instance", "InstanceLog", "SimulationError",
           "Unzipped", "status_label"]

STATUS_LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")
FMI2_WARNING = 1
FMI2_ERROR = 3
FMI2_FATAL = 4
#: Messages kept per instance (the oldest are dropped).
MAX_LOG_MESSAGES = 1000


class InstantiationError(RuntimeError):
    """An FMU could not be instantiated (fmi2Instantiate returned NULL, or no GUID)."""


class SimulationError(RuntimeError):
    """An FMU call failed (status fmi2Discard or worse) or the run failed in the master.

    Attributes
    ----------
    component : str or None
        Name of the component whose call failed (None if the failure was in
        the master itself, e.g. writing the CSV file).
    time : float
        Communication point at which the failure happened, in s.
    function : str or None
        FMI function that failed (e.g. ``"fmi2DoStep"``), if known.
    status : int or None
        FMI status returned by that function, if known.
    csv_path : pathlib.Path or None
        The CSV file holding the rows recorded before the failure.
    log_messages : list of str
        The failing component's log messages.
    results : SimulationResult or None
        The rows recorded before the failure.
    """

    def __init__(self, message: str, *, component: str | None, time: float, function: str | None,
                 status: int | None, log_messages: Sequence[str] = (), csv_path: Path | None = None,
                 results=None):
        super().__init__(message)
        self.component = component
        self.time = time
        self.function = function
        self.status = status
        self.csv_path = csv_path
        self.log_messages = list(log_messages)
        self.results = results


def status_label(status: int | None) -> str:
    """``"discard"``, ``"error"``, ... for an fmi2Status; ``"unknown"`` for None."""
    if status is None:
        return "unknown"
    return STATUS_LABELS[status].lower() if 0 <= status < len(STATUS_LABELS) else "illegal"


class InstanceLog:
    """Log messages of one FMU instance, received through the logger callback."""

    def __init__(self, component: str, echo: TextIO | None, echo_prefix: str = ""):
        self.component = component
        self.echo = echo
        self.echo_prefix = echo_prefix  # "\n" to end a progress line first
        self.messages: collections.deque[str] = collections.deque(maxlen=MAX_LOG_MESSAGES)

    def add(self, status: int, category: bytes | None, message: bytes | None) -> None:
        """Keep one message; echo it if it is a warning or worse."""
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        text = (message or b"").decode("utf-8", errors="replace").rstrip()
        cat = (category or b"").decode("utf-8", errors="replace")
        line = f"[{label}] {cat + ': ' if cat else ''}{text}"
        self.messages.append(line)
        if self.echo is not None and status >= FMI2_WARNING:
            self.echo.write(f"{self.echo_prefix}{self.component}: {line}\n")


#: componentEnvironment token -> log of the live instance it belongs to
LOG_SINKS: dict[int, InstanceLog] = {}
_log_tokens = itertools.count(1)


def _dispatch_fmu_log(environment, instance_name, status, category, message):
    """Logger callback shared by all instances; routes by componentEnvironment."""
    try:
        sink = LOG_SINKS.get(environment or 0)
        if sink is not None:
            sink.add(status, category, message)
        else:  # an FMU not run by this engine (fmpy's default behaviour)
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
        addLoggerProxy(ctypes.byref(callbacks))
    except Exception:
        pass
    return callbacks


class _Extracted:
    """FMU files extracted once per process and content, into one temporary directory.

    An FMU library that cannot be unloaded (pythonfmu's, which holds the
    interpreter; the front library pins itself) stays mapped after
    fmi2FreeInstance and dlclose.  Extracting the same FMU afresh for every run
    mapped a new copy of its libraries each time (about 1 MB per run, from
    deleted directories); here a run reuses the directory of an earlier run of
    the same file content, so dlopen finds the library already loaded.  The
    directory is removed when the process exits (also after SIGINT and SIGTERM
    handled by :mod:`.interrupt`).
    """

    def __init__(self):
        self.root: str | None = None
        self.directories: dict[tuple, str] = {}

    def directory(self, fmu_path: Path) -> str:
        info = fmu_path.stat()
        key = (str(fmu_path.resolve()), info.st_size, info.st_mtime_ns, info.st_ino)
        if key not in self.directories or not os.path.isdir(self.directories[key]):
            if self.root is None or not os.path.isdir(self.root):
                self.root = tempfile.mkdtemp(prefix="cobotfmi_engine_")
                atexit.register(self.remove)
            target = os.path.join(self.root, f"{len(self.directories)}_{fmu_path.stem}")
            self.directories[key] = str(fmpy.extract(str(fmu_path), target))
        return self.directories[key]

    def remove(self) -> None:
        if self.root is not None:
            shutil.rmtree(self.root, ignore_errors=True)
            sys.path[:] = [p for p in sys.path if not str(p).startswith(self.root)]
            self.root = None
            self.directories.clear()


_EXTRACTED = _Extracted()


class Unzipped:
    """The extracted directories of a run's FMU files (shared per process, see :class:`_Extracted`)."""

    def __init__(self):
        self.directories: dict[Path, str] = {}

    @property
    def root(self) -> str | None:
        return _EXTRACTED.root

    def directory(self, fmu_path: Path) -> str:
        """The extracted directory of an FMU file (an FMU directory is used as it is)."""
        if fmu_path not in self.directories:
            if fmu_path.is_dir():
                self.directories[fmu_path] = str(fmu_path)
            else:
                self.directories[fmu_path] = _EXTRACTED.directory(fmu_path)
        return self.directories[fmu_path]

    def remove(self) -> None:
        """Forget this run's directories and take the sys.path entries pythonfmu FMUs added for
        them off again (the files stay for the next run until the process exits)."""
        self.directories.clear()
        root = _EXTRACTED.root
        if root is not None:
            sys.path[:] = [p for p in sys.path if not str(p).startswith(root)]


def fmi_function(fmu: FMU2Slave, name: str):
    """A ctypes function pointer to the FMI function `name`, returning fmi2Status.

    A new, unprototyped pointer from the FMU library fmpy loaded (fmpy's own
    function objects keep their argument types): the engine calls it with
    ready-made ctypes arguments, which skips per-call argument conversion
    (about 0.3 us instead of 0.6-0.7 us per call).
    """
    function = fmu.dll[name]
    function.restype = ctypes.c_int
    function.argtypes = None
    return function


def set_value(fmu: FMU2Slave, variable: ModelVariable, value: ScalarValue) -> None:
    """Set one parameter or constant input by its FMI type."""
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


class Instance:
    """One component's FMU instance: load, instantiate, set up, initialise, release.

    Failing fmpy calls raise :class:`fmpy.fmi1.FMICallException`; the
    instance remembers the status (see :meth:`release`), the engine turns
    the exception into a :class:`SimulationError`.
    """

    def __init__(self, index: int, component: Component, instance_name: str):
        self.index = index
        self.component = component
        self.name = component.name
        self.instance_name = instance_name
        self.fmu: FMU2Slave | None = None
        self.handle = None
        self.log: InstanceLog | None = None
        self.token: int | None = None
        self.initialized = False
        self.failed_status: int | None = None

    def load(self, unzipped: Unzipped, echo: TextIO | None, echo_prefix: str, logging: bool) -> None:
        """Load the FMU library and instantiate it; its messages go to :attr:`log`."""
        component = self.component
        model = component.model
        directory = unzipped.directory(component.fmu_path)
        self.token = next(_log_tokens)
        self.log = InstanceLog(self.name, echo, echo_prefix)
        LOG_SINKS[self.token] = self.log
        fmu = FMU2Slave(guid=model.guid, unzipDirectory=directory,
                        modelIdentifier=model.coSimulation.modelIdentifier,
                        instanceName=self.instance_name)
        self.fmu = fmu  # library loaded: freed in release from here on
        if not (model.guid or "").strip():
            raise InstantiationError(f"the modelDescription.xml of {component.fmu_path} has no guid")
        try:
            fmu.instantiate(visible=False, callbacks=_callbacks(self.token), loggingOn=logging)
        except Exception as error:
            if fmu.component is not None:
                raise
            raise InstantiationError(
                f"fmi2Instantiate returned NULL: {component.fmu_path} refused to instantiate with "
                f"the GUID {model.guid} of its modelDescription.xml (a GUID that does not match the "
                f"FMU's binary, or another reason its log gives)") from error
        self.handle = fmu.component

    def set_up(self, start_time: float, stop_time: float) -> None:
        """fmi2SetupExperiment, then the parameter values and constant inputs."""
        self.call("setupExperiment", tolerance=None, startTime=start_time, stopTime=stop_time)
        for variable, value in self.component.parameter_values + self.component.constant_inputs:
            self.call_function(set_value, self.fmu, variable, value)

    def call(self, method: str, *args, **kwargs):
        """Call the fmpy method `method` of the FMU; remember the status if it fails."""
        return self.call_function(getattr(self.fmu, method), *args, **kwargs)

    def call_function(self, function, *args, **kwargs):
        """Call `function`; an FMICallException's status is remembered for :meth:`release`."""
        try:
            return function(*args, **kwargs)
        except FMICallException as error:
            self.failed_status = error.status
            raise

    @property
    def messages(self) -> list[str]:
        """The log messages captured so far."""
        return list(self.log.messages) if self.log is not None else []

    def release(self) -> None:
        """Terminate (if initialised) and free the instance; unload its library.

        An instance that returned fmi2Fatal is left alone: FMI 2.0 allows no
        further call to it, and pythonfmu 0.7.0 releases the slave's Python
        objects when it reports the exception, so fmi2FreeInstance would free
        them a second time and crash the interpreter.  Its library stays
        loaded.  An instance that returned fmi2Error is freed but not
        terminated.
        """
        fmu = self.fmu
        if fmu is None:
            return
        self.fmu = None
        try:
            if self.failed_status is None or self.failed_status < FMI2_FATAL:
                self._terminate_and_free(fmu)
        finally:
            if self.token is not None:
                LOG_SINKS.pop(self.token, None)

    def _terminate_and_free(self, fmu: FMU2Slave) -> None:
        if self.initialized and (self.failed_status is None or self.failed_status < FMI2_ERROR):
            try:
                fmu.terminate()
            except Exception as error:
                warnings.warn(f"fmi2Terminate of component '{self.name}' failed: {error}",
                              RuntimeWarning, stacklevel=3)
        self.initialized = False
        if self.handle is not None:
            try:
                fmu.fmi2FreeInstance(self.handle)
            except Exception as error:
                warnings.warn(f"fmi2FreeInstance of component '{self.name}' failed: {error}",
                              RuntimeWarning, stacklevel=3)
            self.handle = None
        try:
            fmu.freeLibrary()
        except Exception:
            pass
