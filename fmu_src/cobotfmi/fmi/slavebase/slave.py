"""The base class of every cobotfmi pythonfmu slave: safe FMI entry points.

:class:`CobotSlave` implements pythonfmu's entry points so that no exception escapes
into pythonfmu (whose error path is memory-unsafe): failures are logged with status
fmi2Error and latch the instance into an error state, after which fmi2DoStep returns
fmi2Discard (pythonfmu's status for a falsy ``do_step``; the front library of the
project's FMUs, ``fmi/instantiate_guard.c``, turns every call that logged an error into
fmi2Error). Subclasses declare their variables (:mod:`.variables`), implement
:meth:`CobotSlave.step` and the ``on_*`` hooks, and may support FMU state
(:mod:`.fmu_state`). Design notes and measured pythonfmu 0.7.0 behaviour:
``docs/fmi.md``.
"""

from __future__ import annotations

import gc
import math
import traceback
from abc import abstractmethod
from typing import Any, Optional

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from .errors import SlaveError
from .fmu_state import FmuStateSupport
from .pythonfmu_fixes import (drop_repeated_sys_path_entries, guard_init, guard_pythonfmu_exit,
                              pin_defining_globals)
from .variables import VariableDeclarations, _VarInfo

_ENTRY_POINTS = (
    "do_step",
    "setup_experiment",
    "enter_initialization_mode",
    "exit_initialization_mode",
    "terminate",
    "get_real",
    "get_integer",
    "get_boolean",
    "get_string",
    "set_real",
    "set_integer",
    "set_boolean",
    "set_string",
    "_get_fmu_state",
    "_set_fmu_state",
    "_fmu_state_to_bytes",
    "_fmu_state_from_bytes",
    "_get_log_queue",
    "log",
)


class CobotSlave(VariableDeclarations, FmuStateSupport, Fmi2Slave):
    """Base class of the project's pythonfmu co-simulation slaves.

    Subclasses call ``super().__init__(**kwargs)`` first, create their
    attributes, register their interface with the ``add_*`` methods and
    implement :meth:`step`.  The FMI entry points of pythonfmu (``do_step``,
    ``setup_experiment``, ``get_real``, ``set_real``, ...) are implemented
    here as safe wrappers and must not be overridden (enforced when the
    subclass is created); use the hooks instead:

    ========================================  ===============================
    FMI call                                  hook
    ========================================  ===============================
    ``fmi2SetupExperiment``                   :meth:`on_setup_experiment`
    ``fmi2EnterInitializationMode``           :meth:`on_enter_initialization_mode`
    ``fmi2ExitInitializationMode``            :meth:`on_exit_initialization_mode`
    ``fmi2DoStep``                            :meth:`step`
    ``fmi2Terminate``                         :meth:`on_terminate`
    ``fmi2Get/SetFMUstate``                   :meth:`get_internal_state`,
                                              :meth:`set_internal_state`
    ========================================  ===============================

    Attributes
    ----------
    description : str, optional
        Class attribute: model description; defaults to the first line of the
        class docstring.
    fmu_state_attributes : tuple of str or None
        Class attribute.
        ``None`` (default): the FMU declares no FMU-state support.  A tuple
        (possibly empty) of attribute names: ``canGetAndSetFMUstate`` and
        ``canSerializeFMUstate`` are declared ``true`` and these attributes
        (numbers, strings, numpy arrays, lists/dicts of those) are saved and
        restored together with all variable values.
    default_experiment : pythonfmu.DefaultExperiment, optional
        Class attribute, written to ``<DefaultExperiment>`` by pythonfmu.
    start_time, stop_time, tolerance : float or None
        Values received by ``fmi2SetupExperiment``.
    """

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        pin_defining_globals(cls)
        overridden = [name for name in _ENTRY_POINTS if name in cls.__dict__]
        if overridden:
            raise TypeError(
                f"{cls.__qualname__} overrides {', '.join(overridden)}: these are CobotSlave's "
                "exception-safe FMI entry points.  Implement step() and the on_*() / "
                "get_internal_state() / set_internal_state() hooks instead."
            )
        init = cls.__dict__.get("__init__")
        if init is not None:
            cls.__init__ = guard_init(cls, init)
        attrs = cls.__dict__.get("fmu_state_attributes", None)
        if attrs is not None and (
            isinstance(attrs, str) or not all(isinstance(a, str) and a.isidentifier() for a in attrs)
        ):
            raise TypeError(
                f"{cls.__qualname__}.fmu_state_attributes must be None or a tuple of attribute "
                f"names, got {attrs!r}"
            )

    def __init__(self, **kwargs):
        # A freed instance is a reference cycle (its variables' getters hold the slave;
        # pythonfmu only drops its reference), so without a collection here 300
        # instantiate/free cycles of the Operator FMU grew a host by 0.5-0.8 MB until the
        # garbage collector ran; with it, by nothing (tests/faults/test_fmu_faults.py).
        gc.collect()
        super().__init__(**kwargs)
        self._init_declarations()
        self._cobot_error: Optional[str] = None
        self._cobot_phase = "instantiated"
        self._cobot_strict = False
        #: counts the parameter values set through FMI (fmi2Set*): slaves compare it to
        #: rebuild their core objects only when a parameter changed since they built them
        self.parameter_revision = 0
        self.start_time: Optional[float] = None
        self.stop_time: Optional[float] = None
        self.tolerance: Optional[float] = None
        if "logger" in kwargs:  # instantiated by fmi2Instantiate, not by the builder
            guard_pythonfmu_exit(kwargs.get("resources"))
            drop_repeated_sys_path_entries()

    # ------------------------------------------------------------------
    # Hooks for subclasses
    # ------------------------------------------------------------------

    @abstractmethod
    def step(self, current_time: float, step_size: float) -> Optional[bool]:
        """Advance the model from ``current_time`` by ``step_size`` (abstract).

        Parameters
        ----------
        current_time : float
            Communication point at the start of the step [s].
        step_size : float
            Communication step size [s].

        Returns
        -------
        bool or None
            ``None`` or ``True``: step done (``fmi2OK``).  ``False``: step
            discarded (``fmi2Discard``) without entering the error state; see
            :meth:`discard_step`.  Raising :class:`SlaveError` (or any other
            exception) reports an error (see :meth:`report_error`).
        """
        raise NotImplementedError(f"{type(self).__qualname__} must implement step(current_time, step_size)")

    def on_setup_experiment(self, start_time: float, stop_time: Optional[float], tolerance: Optional[float]) -> None:
        """Hook for ``fmi2SetupExperiment`` (times are also stored on ``self``)."""

    def on_enter_initialization_mode(self) -> None:
        """Hook for ``fmi2EnterInitializationMode``."""

    def on_exit_initialization_mode(self) -> None:
        """Hook for ``fmi2ExitInitializationMode``: parameters and inputs are set."""

    def on_terminate(self) -> None:
        """Hook for ``fmi2Terminate``."""

    # ------------------------------------------------------------------
    # Error reporting and logging
    # ------------------------------------------------------------------

    def log(self, msg: Any, status: Fmi2Status = Fmi2Status.ok, category: Optional[str] = None, debug=None) -> None:
        """Queue a message for the master's FMI logger.

        ``%`` is escaped as ``%%`` because pythonfmu passes the message as
        the printf format of ``fmi2CallbackLogger`` (an unescaped ``%s``
        crashes the host).  Messages reach the master only if it enabled
        logging (``loggingOn``).

        Parameters
        ----------
        msg : object
            Message (converted with ``str``).
        status : Fmi2Status
            Status attached to the message.
        category : str, optional
            Log category; by default derived from the status
            (``logStatusError``, ..., ``logAll`` for ok).
        debug : None
            Ignored (deprecated pythonfmu argument).
        """
        super().log(str(msg).replace("%", "%%"), Fmi2Status(status), category)

    def log_info(self, message: str) -> None:
        """Log ``message`` with status ``fmi2OK`` (category ``logAll``)."""
        self.log(message, Fmi2Status.ok)

    def log_warning(self, message: str) -> None:
        """Log ``message`` with status ``fmi2Warning``: the call that logs it returns
        ``fmi2Warning`` (the front library, unless it fails)."""
        self.log(message, Fmi2Status.warning)

    def report_error(self, message: str) -> bool:
        """Report an error: log it and put the instance into the error state.

        The message is logged with status ``fmi2Error``.  The first error is
        kept (:attr:`error_message`); from then on every ``fmi2DoStep``
        returns ``fmi2Discard`` with an error log message (including the one
        in progress, if called from :meth:`step`), which the front library
        turns into ``fmi2Error``, as it does for the call that reported it.  Restoring an FMU state
        saved before the error clears it; ``fmi2Reset`` creates a new
        instance.

        Parameters
        ----------
        message : str
            What went wrong and what was expected.

        Returns
        -------
        bool
            Always ``False``, so ``return self.report_error("...")`` ends a
            :meth:`step`.
        """
        if self._cobot_error is None:
            self._cobot_error = str(message)
        self.log(message, Fmi2Status.error)
        return False

    def discard_step(self, message: str) -> bool:
        """Refuse the current step without entering the error state.

        Logs ``message`` with status ``fmi2Discard``; returning the result
        from :meth:`step` makes ``fmi2DoStep`` return ``fmi2Discard``, after
        which the master may retry (e.g. with a smaller step or after
        restoring an FMU state).  Note that pythonfmu 0.7.0 then reports
        ``fmi2Terminated = true``, so masters that query it (fmpy's
        ``simulate_fmu``) end the simulation instead of retrying.

        Returns
        -------
        bool
            Always ``False``.
        """
        self.log(message, Fmi2Status.discard)
        return False

    @property
    def error_message(self) -> Optional[str]:
        """First error reported since instantiation, or ``None``."""
        return self._cobot_error

    @property
    def fmi_phase(self) -> str:
        """``"instantiated"``, ``"initialization"``, ``"step"`` or ``"terminated"``."""
        return self._cobot_phase

    def _report_exception(self, where: str, exc: BaseException) -> None:
        if self._cobot_strict:
            raise exc
        if isinstance(exc, SlaveError):
            self.report_error(f"{where}: {exc}")
            return
        first = f"{where} raised {type(exc).__name__}: {exc}"
        details = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        if self._cobot_error is None:
            self._cobot_error = first
        self.log(f"{first}\n{details}", Fmi2Status.error)

    # ------------------------------------------------------------------
    # Safe FMI entry points (called by pythonfmu's C++ wrapper)
    # ------------------------------------------------------------------

    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None, tolerance: Optional[float] = None):
        """FMI entry point (do not override): store the times and call :meth:`on_setup_experiment`."""
        try:
            self.start_time, self.stop_time, self.tolerance = start_time, stop_time, tolerance
            self.on_setup_experiment(start_time, stop_time, tolerance)
        except BaseException as exc:
            self._report_exception("fmi2SetupExperiment", exc)

    def enter_initialization_mode(self):
        """FMI entry point (do not override): call :meth:`on_enter_initialization_mode`."""
        try:
            self._cobot_phase = "initialization"
            self.on_enter_initialization_mode()
        except BaseException as exc:
            self._report_exception("fmi2EnterInitializationMode", exc)

    def exit_initialization_mode(self):
        """FMI entry point (do not override): call :meth:`on_exit_initialization_mode`."""
        try:
            self._cobot_phase = "step"
            self.on_exit_initialization_mode()
        except BaseException as exc:
            self._report_exception("fmi2ExitInitializationMode", exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """FMI entry point (do not override): call :meth:`step` safely.

        Returns
        -------
        bool
            ``True`` (``fmi2OK``) or ``False`` (``fmi2Discard``: step
            discarded, error reported, or instance already in error state).
        """
        if self._cobot_error is not None:
            self.log(
                f"fmi2DoStep(t={current_time!r}, h={step_size!r}) refused: the instance is in error state "
                f"since: {self._cobot_error}",
                Fmi2Status.error,
            )
            return False
        if self._cobot_phase != "step":
            return self.report_error(
                f"fmi2DoStep(t={current_time!r}) called in phase {self._cobot_phase!r}; "
                "expected after fmi2ExitInitializationMode and before fmi2Terminate"
            )
        try:
            result = self.step(current_time, step_size)
        except BaseException as exc:
            self._report_exception(f"fmi2DoStep(t={current_time!r}, h={step_size!r})", exc)
            return False
        if self._cobot_error is not None:
            return False
        return True if result is None else bool(result)

    def terminate(self):
        """FMI entry point (do not override): call :meth:`on_terminate`."""
        try:
            self._cobot_phase = "terminated"
            self.on_terminate()
        except BaseException as exc:
            self._report_exception("fmi2Terminate", exc)

    def _get_values(self, kind: str, vrs, coerce, fallback) -> list:
        # Fast path: every reference valid and of this kind, no getter raises.
        try:
            infos = [self._cobot_info[vr] for vr in vrs]
            if all(info.kind == kind for info in infos):
                return [coerce(info.var.getter()) for info in infos]
        except BaseException:
            pass  # the checked path below reports what went wrong
        values = []
        for vr in vrs:
            try:
                info = self._cobot_info.get(vr)
                if info is None or info.kind != kind:   # an error of this call only
                    self.log(f"fmi2Get{kind}(vr={vr}): {self._describe_bad_vr(vr, kind)}", Fmi2Status.error)
                    values.append(fallback)
                    continue
                values.append(coerce(info.var.getter()))
            except BaseException as exc:
                self._report_exception(f"fmi2Get{kind}(vr={vr})", exc)
                values.append(fallback)
        return values

    def _set_values(self, kind: str, vrs, values) -> None:
        # Fast path: finite values of unbounded inputs of this kind outside the terminated
        # phase need no further checks. Setting is idempotent, so a failure part-way
        # repeats on the checked path.
        if self._cobot_phase != "terminated":
            try:
                infos = [self._cobot_info[vr] for vr in vrs]
                if all(info.free_input and info.kind == kind for info in infos) and (
                        kind != "Real" or all(math.isfinite(value) for value in values)):
                    for info, value in zip(infos, values):
                        info.var.setter(value)
                    return
            except BaseException:
                pass
        # Checked path, as the native FMUs: every value is checked first and none is
        # stored if one is refused; a refused value is an error of this call only (logged
        # with fmi2Error, which the front library returns), the instance goes on as before.
        infos = []
        for vr, value in zip(vrs, values):
            info = self._cobot_info.get(vr)
            name = f", {info.var.name!r}" if info is not None else ""
            try:
                problem = (self._describe_bad_vr(vr, kind) if info is None or info.kind != kind
                           else self._set_problem(info, value))
            except BaseException as exc:
                problem = f"{type(exc).__name__}: {exc}"
            if problem:
                self.log(f"fmi2Set{kind}(vr={vr}{name}): {problem}", Fmi2Status.error)
                return
            infos.append(info)
        for info, value in zip(infos, values):
            try:
                info.var.setter(value)
                if info.causality == "parameter":
                    self.parameter_revision += 1
            except BaseException as exc:
                self._report_exception(f"fmi2Set{kind}(vr={info.var.value_reference}, {info.var.name!r})", exc)

    def _describe_bad_vr(self, vr: int, kind: str) -> str:
        info = self._cobot_info.get(vr)
        if info is None:
            return f"unknown value reference {vr} (valid: 0..{len(self.vars) - 1})"
        return f"value reference {vr} ({info.var.name!r}) is a {info.kind}, not a {kind}"

    def _set_problem(self, info: _VarInfo, value) -> Optional[str]:
        phase, caus, var = self._cobot_phase, info.causality, info.variability
        if phase == "terminated":
            allowed = False
        elif var == "constant" or info.var.setter is None:
            allowed = False
        elif caus == "input" or (caus == "parameter" and var == "tunable"):
            allowed = True
        elif caus == "parameter":  # fixed
            allowed = phase in ("instantiated", "initialization")
        else:  # output, local, calculatedParameter: only start values before initialization ends
            allowed = phase in ("instantiated", "initialization") and info.initial in ("exact", "approx")
        if not allowed:
            return (
                f"{info.var.name!r} (causality={caus}, variability={var}, initial={info.initial}) "
                f"cannot be set in phase {phase!r}; value {value!r} ignored"
            )
        if info.kind == "Real" and not math.isfinite(value):
            return f"{info.var.name!r} = {value!r} is not a finite number; value ignored"
        if info.kind in ("Real", "Integer"):
            if (info.min is not None and not value >= info.min) or (info.max is not None and not value <= info.max):
                return (
                    f"{info.var.name!r} = {value!r} is outside [min, max] = [{info.min}, {info.max}]"
                    f"{' ' + info.unit if info.unit else ''}; value ignored"
                )
        return None

    def get_real(self, vrs):
        """FMI entry point (do not override); failures give NaN and an error report."""
        return self._get_values("Real", vrs, float, math.nan)

    def get_integer(self, vrs):
        """FMI entry point (do not override); failures give 0 and an error report."""
        return self._get_values("Integer", vrs, int, 0)

    def get_boolean(self, vrs):
        """FMI entry point (do not override); failures give False and an error report."""
        return self._get_values("Boolean", vrs, bool, False)

    def get_string(self, vrs):
        """FMI entry point (do not override); failures give "" and an error report."""
        return self._get_values("String", vrs, str, "")

    def set_real(self, vrs, values):
        """FMI entry point (do not override); checks phase, type and min/max."""
        self._set_values("Real", vrs, values)

    def set_integer(self, vrs, values):
        """FMI entry point (do not override); checks phase, type and min/max."""
        self._set_values("Integer", vrs, values)

    def set_boolean(self, vrs, values):
        """FMI entry point (do not override); checks phase and type."""
        self._set_values("Boolean", vrs, values)

    def set_string(self, vrs, values):
        """FMI entry point (do not override); checks phase and type."""
        self._set_values("String", vrs, values)
