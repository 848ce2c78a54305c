"""Base class of every cobotfmi pythonfmu slave: variables with units, complete
modelDescription.xml, a safe error path and FMU-state hooks.

The module imports only the standard library, numpy and pythonfmu, because it
runs inside FMUs (see "Module sharing" below).  Slave scripts derive from
:class:`CobotSlave`, implement :meth:`CobotSlave.step` (and optionally the
``on_*`` hooks) and declare their interface with :meth:`CobotSlave.add_real`,
:meth:`CobotSlave.add_integer`, :meth:`CobotSlave.add_boolean`,
:meth:`CobotSlave.add_string` and :meth:`CobotSlave.add_real_vector`.

How pythonfmu 0.7.0 behaves (read from its sources and measured here)
----------------------------------------------------------------------
Python side: ``site-packages/pythonfmu``.  C++ side: the prebuilt
``pythonfmu/resources/binaries/linux64/libpythonfmu-export.so``; its exported
symbols and strings match upstream NTNU-IHB/PythonFMU
``pythonfmu/pythonfmu-export/src/pythonfmu/{PySlaveInstance.cpp,fmi2.cpp,
Logger.hpp,PyState.hpp}``.  Behaviour marked *measured* was checked with
throw-away FMUs driven by ``fmpy.fmi2.FMU2Slave``.

XML generation
    ``builder.py:165-192`` (``get_model_description``) instantiates the slave
    class once at build time and calls ``instance.to_xml()`` with no
    arguments; ``builder.py:292-296`` then only overwrites the
    ``CoSimulation`` flags passed to ``build_FMU`` as keyword options.
    Overriding :meth:`to_xml` is therefore enough to complete the model
    description and no zip post-editing is needed.  ``fmi2slave.py:57-135``
    writes neither units, nor UnitDefinitions, nor InitialUnknowns, nor
    ``dependencies``; ``fmi2slave.py:120-121`` takes the start value of every
    variable that needs one from its getter (``__apply_start_value``,
    ``fmi2slave.py:137-151``), so the attribute values at the end of
    ``__init__`` are the start values.

Mapping Python results to FMI status codes
    * ``do_step`` returning a falsy value (including ``None``!) gives
      ``fmi2Discard``; truthy gives ``fmi2OK`` (``PySlaveInstance::Step``:
      ``PyObject_IsTrue``; ``fmi2.cpp`` ``fmi2DoStep``).  *Measured*.
    * The return values of ``setup_experiment``, ``enter_initialization_mode``,
      ``exit_initialization_mode``, ``terminate`` and of the setters are
      ignored (``Py_DECREF(f)`` only): returning ``False`` still gives
      ``fmi2OK`` (*measured* for ``exit_initialization_mode``).
    * A Python exception escaping *any* callback (including the getters,
      setters and the state functions) goes through ``handle_py_exception``,
      which throws ``pythonfmu::fatal_error``; every ``fmi2*`` wrapper maps
      it to **fmi2Fatal**, never ``fmi2Error``.  The status message is
      ``"Fatal py exception encountered: [doStep] PyObject_CallMethod\\n
      unknown error"``: the Python exception text is lost.  *Measured*.
    * Worse, ``handle_py_exception`` first calls ``cleanPyObject()``, which
      drops the references to the class, the instance and the log queue
      without clearing the pointers.  The instance survives only as long as
      a reference cycle keeps it alive (the getter lambdas reference
      ``self``); after ``gc.collect()`` the next call into the same FMU
      instance (``fmi2GetReal``, ``fmi2DoStep``, ...) is a use-after-free.
      *Measured*: segmentation fault of the host process.
    * An exception in the slave's module import or ``__init__`` makes
      ``fmi2Instantiate`` log ``fmi2Fatal`` and return NULL (fmpy: "Failed
      to instantiate model").  In one environment here this path ended the
      host with glibc "corrupted double-linked list" (SIGABRT), reproducibly,
      while the same FMU in other directory layouts and a minimal pythonfmu
      FMU failing the same way exited cleanly: treat it as memory-unsafe.
    * No Python-side action can produce ``fmi2Error`` with pythonfmu 0.7.0.

    Consequently :class:`CobotSlave` lets **no exception escape**: every FMI
    entry point, and at FMU runtime also the subclass ``__init__`` (once
    ``CobotSlave.__init__`` has run; told apart from the build-time
    instantiation by the ``logger`` keyword argument that only the C side
    passes, ``builder.py:183``), catches it, writes the message and
    traceback to the FMI log with status ``fmi2Error`` and *latches* the
    instance into an error state.  The master sees the error as
    ``fmi2Discard`` from the current ``fmi2DoStep`` (or, for errors in
    setters, getters, initialisation or state functions, which can only
    return ``fmi2OK``, from the next ``fmi2DoStep``); every later
    ``fmi2DoStep`` is refused with ``fmi2Discard`` and an error log message.
    After a discard pythonfmu answers ``fmi2GetBooleanStatus(fmi2Terminated)``
    with ``true`` and ``fmi2GetRealStatus(fmi2LastSuccessfulTime)`` with the
    start of the discarded step (*measured*).  Hence fmpy's
    ``FMU2Slave.doStep`` raises ``fmpy.fmi1.FMICallException`` with
    ``status == 2``, while fmpy's ``simulate_fmu`` **silently ends the run**
    at the last successful time and returns the truncated result without
    raising; :func:`cobotfmi.fmi.packaging.simulate_checked` turns that into
    an exception.  In both cases the host keeps running and the instance can
    still be terminated and freed.

Logging
    :meth:`Fmi2Slave.log` (``fmi2slave.py:306-329``) only appends a
    ``LogMsg`` to ``self.log_queue``.  The C++ side drains the queue after
    each *successful* callback (``clearLogBuffer``) and passes every message
    to ``PyLogger::log``, which forwards it to the master's
    ``fmi2CallbackLogger`` **only if logging was switched on**
    (``loggingOn`` of ``fmi2Instantiate`` or ``fmi2SetDebugLogging``), for
    every status including errors (``Logger.hpp``).  With fmpy use
    ``simulate_fmu(..., debug_logging=True, logger=...)`` or
    ``FMU2Slave.instantiate(loggingOn=True, callbacks=...)``.  The category
    is ``logStatusWarning``/``logStatusError``/... or ``logAll`` for
    ``fmi2OK``.  The message is passed as the printf *format* of the
    callback (the FMI 2.0 callback is variadic and fmpy's logger proxy
    formats it): a message containing ``%s`` or ``%n`` crashed the host
    (*measured*).  :meth:`CobotSlave.log` therefore escapes ``%`` as
    ``%%``, so formatting masters print the original text.

FMU state
    Supported, but off by default (``canGetAndSetFMUstate`` and
    ``canSerializeFMUstate`` default to ``false``, ``fmi2slave.py:19-26``;
    ``builder.py`` accepts them as ``build_FMU`` options).
    ``fmi2GetFMUstate`` calls the instance's ``_get_fmu_state()`` and keeps
    the returned Python object as the opaque state; ``fmi2SetFMUstate`` calls
    ``_set_fmu_state(state)``; ``fmi2FreeFMUstate`` drops the reference;
    ``fmi2SerializeFMUstate``/``fmi2DeSerializeFMUstate`` call the *class*
    attributes ``_fmu_state_to_bytes(state)`` / ``_fmu_state_from_bytes(b)``
    (static methods, no instance).  The default (``fmi2slave.py:279-301``)
    stores only the variable values, restores unknown keys with
    ``setattr`` and serialises with ``json``, which fails for numpy arrays.
    :class:`CobotSlave` replaces the four functions: the state holds the
    variable values, deep copies of the attributes named in
    :attr:`CobotSlave.fmu_state_attributes` (or whatever
    :meth:`CobotSlave.get_internal_state` returns), the error latch and the
    FMI phase; serialisation is JSON with numpy arrays tagged by dtype and
    shape (exact float round trip, no pickle).  Declaring
    ``fmu_state_attributes`` (even ``()``) switches both flags on.

Module sharing
    All pythonfmu FMUs in one process share one interpreter: if the host is
    already a Python process (fmpy) its interpreter is used
    (``PyState.hpp``: ``Py_Initialize`` only if ``!Py_IsInitialized()``).
    ``fmi2Instantiate`` inserts the FMU's ``resources`` directory at
    ``sys.path[0]`` and imports the module named in
    ``resources/slavemodule.txt`` with ``PyImport_ImportModule``, i.e. by
    name: a module (or package) already in ``sys.modules`` is reused, so
    the first FMU or host module loaded under a name wins.  ``findClass``
    then re-executes the module source (in the module's globals with a
    fresh locals dict) and takes the class with the deepest ``Fmi2Slave``
    ancestry, so keep exactly one concrete slave class per script.
    ``findClass`` ends with ``Py_DECREF(pGlobals)`` although ``pGlobals =
    PyModule_GetDict(pyModule)`` is a *borrowed* reference: every
    ``fmi2Instantiate`` steals one reference to the slave module's
    ``__dict__``.  *Measured*: the gap between ``gc.get_referrers`` and
    ``sys.getrefcount`` of that dict grows by one per instantiation; a slave
    script without functions of its own (a generated ``class X(Base):
    \"\"\"doc\"\"\"``) segfaulted at the second instantiation in a process
    or during the final garbage collection at exit.  :class:`CobotSlave`
    compensates: every creation of a subclass (the import, and each
    re-execution by ``findClass``) keeps one reference to the defining
    module's globals for the life of the process.  The
    FMU ships its own copy of pythonfmu's Python files in
    ``resources/pythonfmu``, which is only used when the host has not
    imported pythonfmu already.  Hence: give every slave script and every
    package shipped in an FMU a unique name (see
    :func:`cobotfmi.fmi.packaging.vendor_package`), and import nothing
    heavy (scipy, sympy, python-control) at FMU runtime.

Process exit
    ``libpythonfmu-export.so`` (every FMU's binary is a copy) keeps the
    embedded interpreter in a global ``std::shared_ptr<PyState>``, created by
    the first ``fmi2Instantiate``.  At process exit its C++ static destructor
    (registered with ``__cxa_atexit`` when the library is loaded) destroys
    it, and then the library's ``__attribute__((destructor))``
    ``onLibraryUnload`` calls the exported ``finalizePythonInterpreter``,
    which resets the same, already destroyed, shared_ptr: it decrements the
    use count inside the freed 128-byte control block (*measured* with
    valgrind: "Invalid read of size 4 in finalizePythonInterpreter ... inside
    a block of size 128 free'd ... by __run_exit_handlers"; disassembly of
    the 0.7.0 binary).  The library defines STB_GNU_UNIQUE symbols, so
    ``dlclose`` never unloads it and this always happens at exit.  In a C
    host where pythonfmu started the interpreter (and numpy is loaded) the
    write lands in a free-list pointer and glibc aborts during exit ("free():
    corrupted unsorted chunks", SIGABRT, in every run of the C host of
    ``tests/c_host`` with the project's FMUs and with a minimal pythonfmu FMU
    that only imports numpy; one without numpy happened to survive).  :class:`CobotSlave`
    works around it: on its first instantiation in an FMU binary it
    registers that binary's ``finalizePythonInterpreter`` with
    ``__cxa_atexit``; registered after the library's static destructor, it
    runs before it, resets the shared_ptr properly (finalising the
    interpreter if pythonfmu started it and no instance is alive) and leaves
    it empty, so that the static destructor and ``onLibraryUnload`` find
    nothing to free (see :func:`_guard_pythonfmu_exit`).
"""

from __future__ import annotations

import copy
import ctypes
import functools
import glob
import json
import math
import os
import re
import sys
import traceback
from abc import abstractmethod
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence, Union
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

__all__ = [
    "CobotSlave",
    "SlaveError",
    "DefaultExperiment",
    "Fmi2Status",
    "base_unit_of",
    "unit_definitions_element",
]

# ---------------------------------------------------------------------------
# Units
# ---------------------------------------------------------------------------

#: Exponent attributes of ``<BaseUnit>`` in FMI 2.0, in schema order.
BASE_UNIT_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# symbol -> (exponents of the SI base units, factor to the base unit)
_UNIT_SYMBOLS: dict[str, tuple[dict[str, int], float]] = {
    "m": ({"m": 1}, 1.0),
    "mm": ({"m": 1}, 1e-3),
    "cm": ({"m": 1}, 1e-2),
    "km": ({"m": 1}, 1e3),
    "s": ({"s": 1}, 1.0),
    "ms": ({"s": 1}, 1e-3),
    "min": ({"s": 1}, 60.0),
    "h": ({"s": 1}, 3600.0),
    "kg": ({"kg": 1}, 1.0),
    "g": ({"kg": 1}, 1e-3),
    "A": ({"A": 1}, 1.0),
    "K": ({"K": 1}, 1.0),
    "mol": ({"mol": 1}, 1.0),
    "cd": ({"cd": 1}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "deg": ({"rad": 1}, math.pi / 180.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "Hz": ({"s": -1}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0),
}

_UNIT_FACTOR_RE = re.compile(r"^([A-Za-z]+)(-?[0-9]+)?$")


def base_unit_of(unit: str) -> Optional[tuple[dict[str, int], float]]:
    """Express a unit string in SI base units, if it is understood.

    The syntax is the Modelica/FMI unit syntax restricted to what the project
    needs: factors joined by ``.``, integer exponents written after the symbol
    (``m2``, ``s-1``), and at most one ``/`` followed by a single factor or a
    parenthesised product, e.g. ``"m/s2"``, ``"N.m/rad"``, ``"kg.m2"``,
    ``"1/s"``, ``"kg/(m.s2)"``.  ``"1"`` is dimensionless.

    Parameters
    ----------
    unit : str
        Unit string as written in the ``unit`` attribute.

    Returns
    -------
    tuple of (dict, float) or None
        ``(exponents, factor)`` with the non-zero exponents of
        :data:`BASE_UNIT_EXPONENTS` and the factor such that
        ``value_in_base_units = factor * value``; ``None`` if the string
        contains an unknown symbol or cannot be parsed (the unit is then
        declared without ``<BaseUnit>``, which FMI 2.0 allows).
    """
    text = unit.strip()
    if not text:
        return None
    numerator, slash, denominator = text.partition("/")
    if "/" in denominator:
        return None
    denominator = denominator.strip()
    if denominator.startswith("(") and denominator.endswith(")"):
        denominator = denominator[1:-1]
    elif slash and "." in denominator:
        return None  # "a/b.c" is ambiguous; require "a/(b.c)"
    exponents: dict[str, int] = {}
    factor = 1.0
    for part, sign in ((numerator, 1), (denominator, -1)):
        if sign < 0 and not slash:
            continue
        part = part.strip()
        if part == "1":
            continue
        for token in part.split("."):
            match = _UNIT_FACTOR_RE.match(token.strip())
            if match is None or match.group(1) not in _UNIT_SYMBOLS:
                return None
            power = sign * int(match.group(2) or 1)
            dims, scale = _UNIT_SYMBOLS[match.group(1)]
            factor *= scale ** power
            for dim, exp in dims.items():
                exponents[dim] = exponents.get(dim, 0) + exp * power
    return {d: e for d, e in exponents.items() if e != 0}, factor


def unit_definitions_element(units: Iterable[str]) -> Element:
    """Build the ``<UnitDefinitions>`` element for a set of unit names.

    Parameters
    ----------
    units : iterable of str
        Unit names used by the model's Real variables.

    Returns
    -------
    xml.etree.ElementTree.Element
        ``<UnitDefinitions>`` with one ``<Unit>`` per distinct name (sorted).
        Units understood by :func:`base_unit_of` carry a ``<BaseUnit>``
        (``"1"`` gets an empty ``<BaseUnit/>``, i.e. dimensionless); other
        units are declared by name only.
    """
    root = Element("UnitDefinitions")
    for name in sorted(set(units)):
        unit_el = SubElement(root, "Unit", {"name": name})
        base = base_unit_of(name)
        if base is None:
            continue
        exponents, factor = base
        attrib = {d: str(exponents[d]) for d in BASE_UNIT_EXPONENTS if d in exponents}
        if factor != 1.0:
            attrib["factor"] = format_real(factor)
        SubElement(unit_el, "BaseUnit", attrib)
    return root


# ---------------------------------------------------------------------------
# FMI attribute rules
# ---------------------------------------------------------------------------

# Legal (causality, variability, initial) combinations of FMI 2.0 (Table of
# section 2.2.7); ``None`` for inputs, whose initial attribute must be absent.
_LEGAL_INITIAL: dict[tuple[str, str], tuple[Optional[str], ...]] = {
    ("parameter", "fixed"): ("exact",),
    ("parameter", "tunable"): ("exact",),
    ("calculatedParameter", "fixed"): ("calculated", "approx"),
    ("calculatedParameter", "tunable"): ("calculated", "approx"),
    ("input", "discrete"): (None,),
    ("input", "continuous"): (None,),
    ("output", "constant"): ("exact",),
    ("output", "discrete"): ("calculated", "exact", "approx"),
    ("output", "continuous"): ("calculated", "exact", "approx"),
    ("local", "constant"): ("exact",),
    ("local", "fixed"): ("calculated", "approx"),
    ("local", "tunable"): ("calculated", "approx"),
    ("local", "discrete"): ("calculated", "exact", "approx"),
    ("local", "continuous"): ("calculated", "exact", "approx"),
}

_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1

_STATE_KEY = "__cobotfmi_fmu_state__"
_INVALID_KEY = "__cobotfmi_invalid_state__"
_NDARRAY_KEY = "__ndarray__"

_UNSET: Any = object()

# One reference to the globals of the module defining each CobotSlave subclass, per
# class creation; never released.  Compensates pythonfmu's findClass, which
# Py_DECREFs the *borrowed* PyModule_GetDict() of the slave module on every
# fmi2Instantiate after re-executing the module (so after creating the class once
# more).  See the module docstring, "Module sharing".
_PINNED_MODULE_GLOBALS: list = []

Causality = Union[str, Fmi2Causality]
Variability = Union[str, Fmi2Variability, None]
InitialArg = Union[str, Fmi2Initial, None]
Names = Optional[Iterable[str]]


def format_real(value: float) -> str:
    """Format a float for FMI and SSP XML (xs:double lexical space): the shortest text
    that reads back as the same double, without a trailing ".0" (``-100``, ``0.25``)."""
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    text = repr(value)
    return text[:-2] if text.endswith(".0") else text


def _enum_name(value: Any, enum_type: type, what: str) -> str:
    if isinstance(value, enum_type):
        return value.name
    if isinstance(value, str) and value in enum_type.__members__:
        return value
    allowed = ", ".join(enum_type.__members__)
    raise ValueError(f"{what} must be one of {allowed} (string or {enum_type.__name__}), got {value!r}")


class SlaveError(Exception):
    """A problem a slave reports on purpose (bad parameter, infeasible input...).

    Raise it from :meth:`CobotSlave.step` or any ``on_*`` hook: the message is
    logged with status ``fmi2Error`` *without* a traceback and the instance
    enters the error state (see :meth:`CobotSlave.report_error`).  Any other
    exception is treated the same way but logged with its traceback, since it
    indicates a bug.
    """


class _VarInfo:
    """cobotfmi metadata of one registered variable."""

    __slots__ = ("var", "kind", "unit", "min", "max", "nominal", "depends_on", "initial_depends_on",
                 "free_input")

    def __init__(self, var, kind, unit, vmin, vmax, nominal, depends_on, initial_depends_on):
        self.var = var
        self.kind = kind
        self.unit = unit
        self.min = vmin
        self.max = vmax
        self.nominal = nominal
        self.depends_on = depends_on
        self.initial_depends_on = initial_depends_on
        #: an input without bounds: settable in every phase but "terminated", unchecked
        self.free_input = (var.causality.name == "input" and var.setter is not None
                           and vmin is None and vmax is None)

    @property
    def causality(self) -> str:
        return self.var.causality.name

    @property
    def variability(self) -> str:
        return self.var.variability.name

    @property
    def initial(self) -> Optional[str]:
        return None if self.var.initial is None else self.var.initial.name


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


class CobotSlave(Fmi2Slave):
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

    fmu_state_attributes: Optional[tuple[str, ...]] = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        _pin_defining_globals(cls)
        overridden = [name for name in _ENTRY_POINTS if name in cls.__dict__]
        if overridden:
            raise TypeError(
                f"{cls.__qualname__} overrides {', '.join(overridden)}: these are CobotSlave's "
                "exception-safe FMI entry points.  Implement step() and the on_*() / "
                "get_internal_state() / set_internal_state() hooks instead."
            )
        init = cls.__dict__.get("__init__")
        if init is not None:
            cls.__init__ = _guard_init(cls, init)
        attrs = cls.__dict__.get("fmu_state_attributes", None)
        if attrs is not None and (
            isinstance(attrs, str) or not all(isinstance(a, str) and a.isidentifier() for a in attrs)
        ):
            raise TypeError(
                f"{cls.__qualname__}.fmu_state_attributes must be None or a tuple of attribute "
                f"names, got {attrs!r}"
            )

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._cobot_info: dict[int, _VarInfo] = {}
        self._cobot_names: dict[str, int] = {}
        self._cobot_vectors: dict[str, list[str]] = {}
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
            _guard_pythonfmu_exit(kwargs.get("resources"))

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
            exception) reports an error, see the module docstring.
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

    def get_internal_state(self) -> dict[str, Any]:
        """Return the non-variable state to store in an FMU state.

        The default returns ``{name: getattr(self, name)}`` for
        :attr:`fmu_state_attributes`.  Override it (together with
        :meth:`set_internal_state`) for state held in other objects.  The
        result is deep-copied by the caller; its values must be ``None``,
        bool, int, float, str, numpy numbers, numeric/bool numpy arrays, or
        lists/tuples/dicts (string keys) of those.  Tuples come back as lists
        after serialisation.

        Returns
        -------
        dict
            Mapping of names to values.
        """
        names = type(self).fmu_state_attributes or ()
        missing = [n for n in names if not hasattr(self, n)]
        if missing:
            raise SlaveError(f"fmu_state_attributes names missing attribute(s) {missing} on {type(self).__name__}")
        return {name: getattr(self, name) for name in names}

    def set_internal_state(self, state: Mapping[str, Any]) -> None:
        """Restore what :meth:`get_internal_state` returned.

        The default writes numpy arrays of unchanged shape in place (so other
        objects holding a reference see the restored values) and assigns
        everything else.

        Parameters
        ----------
        state : mapping
            A private copy of a mapping returned by :meth:`get_internal_state`.
        """
        names = type(self).fmu_state_attributes or ()
        missing = [n for n in names if n not in state]
        if missing:
            raise SlaveError(f"FMU state lacks internal attribute(s) {missing}")
        for name in names:
            value = state[name]
            current = getattr(self, name, None)
            if (
                isinstance(current, np.ndarray)
                and isinstance(value, np.ndarray)
                and current.shape == value.shape
                and np.can_cast(value.dtype, current.dtype, casting="same_kind")
            ):
                current[...] = value
            else:
                setattr(self, name, value)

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
        """Log ``message`` with status ``fmi2Warning``; no effect on the status."""
        self.log(message, Fmi2Status.warning)

    def report_error(self, message: str) -> bool:
        """Report an error: log it and put the instance into the error state.

        The message is logged with status ``fmi2Error``.  The first error is
        kept (:attr:`error_message`); from then on every ``fmi2DoStep``
        returns ``fmi2Discard`` with an error log message (including the one
        in progress, if called from :meth:`step`).  Restoring an FMU state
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
    # Variable registration
    # ------------------------------------------------------------------

    def add_real(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        unit: str,
        description: str,
        start: Optional[float] = None,
        min: Optional[float] = None,
        max: Optional[float] = None,
        getter: Optional[Callable[[], float]] = None,
        setter: Optional[Callable[[float], None]] = None,
        *,
        nominal: Optional[float] = None,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> Real:
        """Register a Real variable with unit and description.

        Parameters
        ----------
        name : str
            Variable name.  Without ``getter`` it must be an identifier and
            the value lives in the attribute of that name.
        causality : str or Fmi2Causality
            ``"parameter"``, ``"calculatedParameter"``, ``"input"``,
            ``"output"`` or ``"local"``.
        variability : str, Fmi2Variability or None
            ``None`` selects ``"fixed"`` for (calculated) parameters and
            ``"continuous"`` otherwise.
        unit : str
            Unit (``"m"``, ``"rad/s"``, ``"1"`` for dimensionless, ...); see
            :func:`base_unit_of`.
        description : str
            Non-empty description.
        start : float, optional
            Start value; assigned to the backing attribute when there is no
            getter.  Required (or taken from the current attribute/getter
            value) for inputs, parameters and ``initial="exact"/"approx"``;
            not allowed with ``initial="calculated"``.
        min, max, nominal : float, optional
            Written to the XML; ``min``/``max`` are also enforced on every
            set (a value out of range is rejected and reported as error).
        getter, setter : callable, optional
            Access functions.  Inputs and parameters with a getter need a
            setter.
        initial : str or Fmi2Initial, optional
            ``None`` selects the FMI default: ``"exact"`` for parameters and
            constants, ``"calculated"`` for outputs, locals and calculated
            parameters, absent for inputs.
        depends_on : iterable of str or None
            Outputs only: names of the *inputs* this output depends on
            directly (feedthrough) at communication points; vector names
            stand for all their elements.  ``()`` (default) writes
            ``dependencies=""`` (no direct feedthrough); ``None`` omits the
            attribute (depends on all inputs).
        initial_depends_on : iterable of str or None
            Initial unknowns only (outputs with initial calculated/approx,
            calculated parameters): the inputs and ``initial="exact"``
            variables (e.g. parameters) the value depends on during
            initialisation.  ``None`` (default) omits the attribute (depends
            on all knowns).

        Returns
        -------
        pythonfmu.Real
            The registered variable.
        """
        return self._add(
            "Real", name, causality, variability, description, start, getter, setter,
            unit=unit, vmin=min, vmax=max, nominal=nominal, initial=initial,
            depends_on=depends_on, initial_depends_on=initial_depends_on,
        )

    def add_integer(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        description: str,
        start: Optional[int] = None,
        min: Optional[int] = None,
        max: Optional[int] = None,
        getter: Optional[Callable[[], int]] = None,
        setter: Optional[Callable[[int], None]] = None,
        *,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> Integer:
        """Register an Integer variable (FMI 2.0 Integers have no unit).

        ``variability=None`` selects ``"fixed"`` for (calculated) parameters
        and ``"discrete"`` otherwise (``"continuous"`` is illegal).  The
        other parameters are those of :meth:`add_real`.
        """
        return self._add(
            "Integer", name, causality, variability, description, start, getter, setter,
            vmin=min, vmax=max, initial=initial,
            depends_on=depends_on, initial_depends_on=initial_depends_on,
        )

    def add_boolean(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        description: str,
        start: Optional[bool] = None,
        getter: Optional[Callable[[], bool]] = None,
        setter: Optional[Callable[[bool], None]] = None,
        *,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> Boolean:
        """Register a Boolean variable (no unit, min or max in FMI 2.0).

        See :meth:`add_integer` for the defaults and :meth:`add_real` for the
        parameters.
        """
        return self._add(
            "Boolean", name, causality, variability, description, start, getter, setter,
            initial=initial, depends_on=depends_on, initial_depends_on=initial_depends_on,
        )

    def add_string(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        description: str,
        start: Optional[str] = None,
        getter: Optional[Callable[[], str]] = None,
        setter: Optional[Callable[[str], None]] = None,
        *,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> String:
        """Register a String variable (no unit, min or max in FMI 2.0).

        See :meth:`add_integer` for the defaults and :meth:`add_real` for the
        parameters.
        """
        return self._add(
            "String", name, causality, variability, description, start, getter, setter,
            initial=initial, depends_on=depends_on, initial_depends_on=initial_depends_on,
        )

    def add_real_vector(
        self,
        name: str,
        causality: Causality,
        variability: Variability,
        unit: Union[str, Sequence[str]],
        description: Union[str, Sequence[str]],
        start: Optional[Sequence[float]] = None,
        min: Union[None, float, Sequence[Optional[float]]] = None,
        max: Union[None, float, Sequence[Optional[float]]] = None,
        *,
        attr: Optional[str] = None,
        size: Optional[int] = None,
        nominal: Union[None, float, Sequence[Optional[float]]] = None,
        initial: InitialArg = None,
        depends_on: Names = (),
        initial_depends_on: Names = None,
    ) -> list[str]:
        """Register a vector as Real elements ``name[1]`` ... ``name[n]``.

        The elements read and write (in place) the 1-D float64 numpy array
        ``self.<attr>``; the attribute is looked up on every access, so it
        may be replaced by an array of the same length.

        Parameters
        ----------
        name : str
            Base name (an identifier); element ``i`` is ``f"{name}[{i}]"``
            (1-based, FMI "structured" naming).
        causality, variability, initial, depends_on, initial_depends_on
            As in :meth:`add_real`, applied to every element.
        unit, description : str or sequence of str
            One value for all elements or one per element.  A single
            description gets the suffix ``", element i of n"``.
        start : sequence of float, optional
            Initial contents; creates ``self.<attr>`` as a new array.
            Otherwise the existing attribute (or ``np.zeros(size)``) is used.
        min, max, nominal : float or sequence, optional
            One value for all elements or one per element (``None`` entries
            allowed).
        attr : str, optional
            Name of the backing attribute; defaults to ``name``.
        size : int, optional
            Length used to create a zero array if neither ``start`` nor the
            attribute exists.

        Returns
        -------
        list of str
            The element names.
        """
        self._require_init()
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"vector name must be an identifier, got {name!r}")
        if name in self._cobot_vectors or name in self._cobot_names:
            raise ValueError(f"variable or vector name {name!r} is already registered")
        attr = name if attr is None else attr
        if not isinstance(attr, str) or not attr.isidentifier():
            raise ValueError(f"attr must be an attribute name, got {attr!r}")
        if start is not None:
            array = np.array(start, dtype=np.float64)
            if array.ndim != 1:
                raise ValueError(f"start of vector {name!r} must be 1-D, got shape {array.shape}")
            setattr(self, attr, array)
        elif not hasattr(self, attr):
            if size is None:
                raise ValueError(
                    f"vector {name!r}: attribute self.{attr} does not exist; pass start=..., size=... "
                    "or create the array before calling add_real_vector"
                )
            setattr(self, attr, np.zeros(int(size)))
        array = getattr(self, attr)
        if not (isinstance(array, np.ndarray) and array.ndim == 1 and array.dtype == np.float64):
            raise TypeError(
                f"vector {name!r}: self.{attr} must be a 1-D float64 numpy array (written in place), "
                f"got {type(array).__name__} {getattr(array, 'dtype', '')} {getattr(array, 'shape', '')}"
            )
        n = array.shape[0]
        if n == 0 or (size is not None and int(size) != n):
            raise ValueError(f"vector {name!r}: backing array has length {n}, expected {size if size else '>= 1'}")

        def per_element(value, what, allow_none=True):
            if value is None or isinstance(value, (str, int, float, np.number)):
                return [value] * n
            values = list(value)
            if len(values) != n:
                raise ValueError(f"vector {name!r}: {what} has {len(values)} entries, expected {n}")
            return values

        units = per_element(unit, "unit")
        if isinstance(description, str):
            descriptions = [f"{description}, element {i + 1} of {n}" for i in range(n)]
        else:
            descriptions = per_element(description, "description")
        mins, maxs, nominals = per_element(min, "min"), per_element(max, "max"), per_element(nominal, "nominal")
        names = []
        for i in range(n):
            element = f"{name}[{i + 1}]"
            self._add(
                "Real", element, causality, variability, descriptions[i], None,
                (lambda i=i: float(getattr(self, attr)[i])),
                (lambda v, i=i: getattr(self, attr).__setitem__(i, v)),
                unit=units[i], vmin=mins[i], vmax=maxs[i], nominal=nominals[i], initial=initial,
                depends_on=depends_on, initial_depends_on=initial_depends_on,
            )
            names.append(element)
        self._cobot_vectors[name] = names
        return names

    def values_of(self, names: Iterable[str]) -> dict[str, Any]:
        """The current values of the registered variables and vectors called ``names``
        (vectors as float arrays); names not registered are left out."""
        values = {}
        for name in names:
            if name in self._cobot_vectors:
                values[name] = np.array([self._cobot_info[self._cobot_names[element]].var.getter()
                                         for element in self._cobot_vectors[name]], dtype=float)
            elif name in self._cobot_names:
                values[name] = self._cobot_info[self._cobot_names[name]].var.getter()
        return values

    def set_dependencies(self, name: str, *, depends_on: Names = _UNSET, initial_depends_on: Names = _UNSET) -> None:
        """Change the declared dependencies of a variable or of every element of a vector.

        Parameters
        ----------
        name : str
            Variable name or vector base name.
        depends_on, initial_depends_on : iterable of str or None
            As in :meth:`add_real`; omitted arguments are left unchanged.
        """
        self._require_init()
        targets = self._cobot_vectors.get(name, [name])
        for target in targets:
            if target not in self._cobot_names:
                raise KeyError(f"no variable or vector named {name!r}")
            info = self._cobot_info[self._cobot_names[target]]
            if depends_on is not _UNSET:
                info.depends_on = self._check_dep_arg(target, info.causality, info.initial, "depends_on", depends_on)
            if initial_depends_on is not _UNSET:
                info.initial_depends_on = self._check_dep_arg(
                    target, info.causality, info.initial, "initial_depends_on", initial_depends_on
                )

    def _require_init(self) -> None:
        if "_cobot_info" not in self.__dict__:
            raise TypeError(
                f"{type(self).__name__}.__init__ must call super().__init__(**kwargs) before registering variables"
            )

    @staticmethod
    def _check_dep_arg(name: str, causality: str, initial: Optional[str], what: str, value: Names) -> Optional[tuple[str, ...]]:
        if value is None:
            return None
        if isinstance(value, str):
            raise TypeError(f"{name}: {what} must be an iterable of variable names, not a string ({value!r})")
        names = tuple(value)
        if not all(isinstance(n, str) for n in names):
            raise TypeError(f"{name}: {what} must contain variable names, got {names!r}")
        if what == "depends_on" and names and causality != "output":
            raise ValueError(f"{name}: depends_on is only meaningful for outputs (causality is {causality})")
        if what == "initial_depends_on" and not CobotSlave._is_initial_unknown_kind(causality, initial):
            raise ValueError(
                f"{name}: initial_depends_on is only meaningful for initial unknowns (outputs with "
                f"initial calculated/approx and calculated parameters); causality={causality}, "
                f"initial={initial}"
            )
        return names

    @staticmethod
    def _is_initial_unknown_kind(causality: str, initial: Optional[str]) -> bool:
        return (causality == "output" and initial in ("calculated", "approx")) or causality == "calculatedParameter"

    @staticmethod
    def _is_initial_unknown(info: _VarInfo) -> bool:
        return CobotSlave._is_initial_unknown_kind(info.causality, info.initial)

    def _add(self, kind, name, causality, variability, description, start, getter, setter, *,
             unit=None, vmin=None, vmax=None, nominal=None, initial=None, depends_on=(),
             initial_depends_on=None):
        self._require_init()
        if not isinstance(name, str) or not name:
            raise ValueError(f"variable name must be a non-empty string, got {name!r}")
        if name in self._cobot_names or name in self._cobot_vectors:
            raise ValueError(f"variable name {name!r} is already registered")
        if not isinstance(description, str) or not description.strip():
            raise ValueError(f"variable {name!r}: description must be a non-empty string, got {description!r}")
        caus = _enum_name(causality, Fmi2Causality, f"variable {name!r}: causality")
        if caus not in ("parameter", "calculatedParameter", "input", "output", "local"):
            raise ValueError(f"variable {name!r}: causality {caus!r} is not supported by CobotSlave")
        if variability is None:
            if caus in ("parameter", "calculatedParameter"):
                var_name = "fixed"
            else:
                var_name = "continuous" if kind == "Real" else "discrete"
        else:
            var_name = _enum_name(variability, Fmi2Variability, f"variable {name!r}: variability")
        if kind != "Real" and var_name == "continuous":
            raise ValueError(f"variable {name!r}: {kind} variables cannot have variability 'continuous' (use 'discrete')")
        legal = _LEGAL_INITIAL.get((caus, var_name))
        if legal is None:
            raise ValueError(
                f"variable {name!r}: causality={caus!r} with variability={var_name!r} is not allowed by FMI 2.0"
            )
        if initial is None:
            init_name = legal[0]
        else:
            init_name = _enum_name(initial, Fmi2Initial, f"variable {name!r}: initial")
            if init_name not in legal:
                allowed = "absent" if legal == (None,) else ", ".join(str(x) for x in legal)
                raise ValueError(
                    f"variable {name!r}: initial={init_name!r} is illegal for causality={caus!r}, "
                    f"variability={var_name!r} (allowed: {allowed})"
                )
        needs_start = init_name in ("exact", "approx") or caus in ("input", "parameter") or var_name == "constant"
        if start is not None and not needs_start:
            raise ValueError(
                f"variable {name!r} has a start value but initial={init_name!r}: pass initial='exact' "
                "if the start value is the value after initialization (or 'approx' for an iteration "
                "start value), or drop start"
            )
        if kind == "Real":
            if not isinstance(unit, str) or not unit.strip():
                raise ValueError(f"Real variable {name!r}: unit must be a non-empty string (use '1' if dimensionless)")
        for label, bound in (("min", vmin), ("max", vmax), ("nominal", nominal)):
            if bound is None:
                continue
            if kind == "Real" and not math.isfinite(float(bound)):
                raise ValueError(f"variable {name!r}: {label} must be finite, got {bound!r}")
            if kind == "Integer" and (int(bound) != bound or not _INT32_MIN <= int(bound) <= _INT32_MAX):
                raise ValueError(f"variable {name!r}: {label} must be a 32-bit integer, got {bound!r}")
        if vmin is not None and vmax is not None and vmin > vmax:
            raise ValueError(f"variable {name!r}: min={vmin!r} is greater than max={vmax!r}")
        if nominal is not None and float(nominal) <= 0.0:
            raise ValueError(f"variable {name!r}: nominal must be > 0, got {nominal!r}")
        deps = self._check_dep_arg(name, caus, init_name, "depends_on", depends_on)
        initial_deps = self._check_dep_arg(name, caus, init_name, "initial_depends_on", initial_depends_on)
        coerce = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[kind]
        if start is not None:
            if kind == "Integer" and int(start) != start:
                raise ValueError(f"Integer variable {name!r}: start must be an integer, got {start!r}")
            if kind == "Boolean" and not isinstance(start, (bool, np.bool_)):
                raise TypeError(f"Boolean variable {name!r}: start must be a bool, got {start!r}")
            start = coerce(start)
        if getter is None:
            if not name.isidentifier():
                raise ValueError(
                    f"variable {name!r} is not an identifier: pass getter/setter, or use add_real_vector for arrays"
                )
            if start is not None:
                setattr(self, name, start)
            elif not hasattr(self, name):
                raise ValueError(
                    f"variable {name!r}: attribute self.{name} does not exist; set it before registering, "
                    "or pass start=... or getter=..."
                )
        elif setter is None and caus in ("input", "parameter"):
            raise ValueError(f"variable {name!r} ({caus}) has a getter but no setter; the master must be able to set it")
        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[kind]
        var = cls(
            name,
            causality=Fmi2Causality[caus],
            description=description.strip(),
            initial=None if init_name is None else Fmi2Initial[init_name],
            variability=Fmi2Variability[var_name],
            getter=getter,
            setter=setter,
        )
        self.register_variable(var, nested=False)
        info = _VarInfo(var, kind, unit.strip() if kind == "Real" else None, vmin, vmax, nominal, deps, initial_deps)
        self._cobot_info[var.value_reference] = info
        self._cobot_names[name] = var.value_reference
        return var

    # ------------------------------------------------------------------
    # modelDescription.xml
    # ------------------------------------------------------------------

    def to_xml(self, model_options: Optional[Mapping[str, Any]] = None) -> Element:
        """Build the complete modelDescription.xml (called by pythonfmu's builder).

        Adds to pythonfmu's output: the model description (class docstring
        fallback), the FMU-state flags, ``<UnitDefinitions>``, ``unit``,
        ``min``, ``max`` and ``nominal`` on the typed elements, and a
        ``<ModelStructure>`` with ``<Outputs>`` (with ``dependencies``) and
        ``<InitialUnknowns>``.

        Parameters
        ----------
        model_options : mapping, optional
            ``CoSimulation`` flags overriding the defaults.

        Returns
        -------
        xml.etree.ElementTree.Element
            The ``fmiModelDescription`` root element.

        Raises
        ------
        ValueError
            If a variable was registered without the ``add_*`` methods, a
            start value violates min/max, a dependency is illegal, or the
            FMU-state declaration is inconsistent.
        """
        self._require_init()
        problems = []
        for vr, var in self.vars.items():
            if vr not in self._cobot_info:
                problems.append(f"{var.name!r} was registered with register_variable(); use add_real/add_integer/...")
        if problems:
            raise ValueError("; ".join(problems))
        stateful = type(self).fmu_state_attributes is not None
        options = {"canGetAndSetFMUstate": stateful, "canSerializeFMUstate": stateful}
        options.update(model_options or {})
        if stateful:
            problem = _find_unserializable(self.get_internal_state(), "get_internal_state()")
            if problem:
                raise ValueError(f"{type(self).__name__}: FMU state cannot be serialized: {problem}")
        if getattr(type(self), "description", None) is None and self.description is None and type(self).__doc__:
            self.description = type(self).__doc__.strip().splitlines()[0].strip()

        self._cobot_strict = True
        try:
            root = super().to_xml(options)
        finally:
            self._cobot_strict = False

        for el, (vr, var) in zip(root.find("ModelVariables"), self.vars.items()):
            info = self._cobot_info[vr]
            typed = el.find(info.kind)
            start = getattr(var, "start", None)
            if start is not None and info.kind == "Real":
                typed.set("start", format_real(start))
            if start is not None and info.kind in ("Real", "Integer"):
                if (info.min is not None and start < info.min) or (info.max is not None and start > info.max):
                    raise ValueError(
                        f"variable {var.name!r}: start value {start!r} is outside [min, max] = [{info.min}, {info.max}]"
                    )
            if info.kind == "Real":
                typed.set("unit", info.unit)
            fmt = format_real if info.kind == "Real" else (lambda v: str(int(v)))
            for attr_name, value in (("min", info.min), ("max", info.max), ("nominal", info.nominal)):
                if value is not None:
                    typed.set(attr_name, fmt(value))

        units = [info.unit for info in self._cobot_info.values() if info.kind == "Real"]
        if units:
            children = list(root)
            position = next(i for i, child in enumerate(children) if child.tag == "CoSimulation") + 1
            root.insert(position, unit_definitions_element(units))

        old = root.find("ModelStructure")
        position = list(root).index(old)
        root.remove(old)
        root.insert(position, self._model_structure())
        return root

    def _model_structure(self) -> Element:
        structure = Element("ModelStructure")
        outputs = [vr for vr, info in self._cobot_info.items() if info.causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for vr in sorted(outputs):
                info = self._cobot_info[vr]
                attrib = {"index": str(vr + 1)}
                if info.depends_on is not None:
                    attrib["dependencies"] = self._dependency_indices(info, info.depends_on, initial=False)
                SubElement(node, "Unknown", attrib)
        unknowns = [vr for vr, info in self._cobot_info.items() if self._is_initial_unknown(info)]
        if unknowns:
            node = SubElement(structure, "InitialUnknowns")
            for vr in sorted(unknowns):
                info = self._cobot_info[vr]
                attrib = {"index": str(vr + 1)}
                if info.initial_depends_on is not None:
                    attrib["dependencies"] = self._dependency_indices(info, info.initial_depends_on, initial=True)
                SubElement(node, "Unknown", attrib)
        return structure

    def _dependency_indices(self, info: _VarInfo, names: Iterable[str], initial: bool) -> str:
        indices = set()
        for name in names:
            targets = self._cobot_vectors.get(name, [name])
            for target in targets:
                if target not in self._cobot_names:
                    known = ", ".join(sorted(self._cobot_names))
                    raise ValueError(f"{info.var.name}: dependency {target!r} is not a registered variable (known: {known})")
                dep = self._cobot_info[self._cobot_names[target]]
                if initial:
                    ok = dep.causality == "input" or dep.initial == "exact"
                    expected = "inputs or variables with initial='exact' (e.g. parameters)"
                else:
                    ok = dep.causality == "input"
                    expected = "inputs (FMI 2.0 co-simulation knowns at communication points)"
                if not ok:
                    what = "initial_depends_on" if initial else "depends_on"
                    raise ValueError(
                        f"{info.var.name}: {what} lists {target!r} (causality={dep.causality}, "
                        f"initial={dep.initial}), but only {expected} are allowed"
                    )
                indices.add(dep.var.value_reference + 1)
        return " ".join(str(i) for i in sorted(indices))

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
                if info is None or info.kind != kind:
                    raise SlaveError(self._describe_bad_vr(vr, kind))
                values.append(coerce(info.var.getter()))
            except BaseException as exc:
                self._report_exception(f"fmi2Get{kind}(vr={vr})", exc)
                values.append(fallback)
        return values

    def _set_values(self, kind: str, vrs, values) -> None:
        # Fast path: unbounded inputs of this kind outside the terminated phase need no
        # checks. Setting is idempotent, so a failure part-way repeats on the checked path.
        if self._cobot_phase != "terminated":
            try:
                infos = [self._cobot_info[vr] for vr in vrs]
                if all(info.free_input and info.kind == kind for info in infos):
                    for info, value in zip(infos, values):
                        info.var.setter(value)
                    return
            except BaseException:
                pass
        for vr, value in zip(vrs, values):
            try:
                info = self._cobot_info.get(vr)
                if info is None or info.kind != kind:
                    raise SlaveError(self._describe_bad_vr(vr, kind))
                problem = self._set_problem(info, value)
                if problem:
                    raise SlaveError(problem)
                info.var.setter(value)
                if info.causality == "parameter":
                    self.parameter_revision += 1
            except BaseException as exc:
                name = self._cobot_info[vr].var.name if vr in self._cobot_info else "?"
                self._report_exception(f"fmi2Set{kind}(vr={vr}, {name!r})", exc)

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

    # ------------------------------------------------------------------
    # FMU state
    # ------------------------------------------------------------------

    def _get_fmu_state(self) -> dict:
        """FMI entry point for ``fmi2GetFMUstate`` (do not override)."""
        try:
            if type(self).fmu_state_attributes is None:
                raise SlaveError(
                    f"{type(self).__name__} does not support FMU state (canGetAndSetFMUstate=false); "
                    "declare fmu_state_attributes to enable it"
                )
            variables = {var.name: var.getter() for var in self.vars.values()}
            internal = self.get_internal_state()
            problem = _find_unserializable(internal, "get_internal_state()")
            if problem:
                raise SlaveError(problem)
            return {
                _STATE_KEY: 1,
                "variables": variables,
                "internal": copy.deepcopy(dict(internal)),
                "error": self._cobot_error,
                "phase": self._cobot_phase,
            }
        except BaseException as exc:
            self._report_exception("fmi2GetFMUstate", exc)
            return {_STATE_KEY: 1, _INVALID_KEY: str(self._cobot_error)}

    def _set_fmu_state(self, state: dict) -> None:
        """FMI entry point for ``fmi2SetFMUstate`` (do not override)."""
        try:
            if not isinstance(state, dict) or state.get(_STATE_KEY) != 1:
                raise SlaveError("the FMU state was not produced by a CobotSlave")
            if _INVALID_KEY in state:
                raise SlaveError(f"the FMU state is invalid: {state[_INVALID_KEY]}")
            by_name = {var.name: var for var in self.vars.values()}
            unknown = sorted(set(state["variables"]) - set(by_name))
            if unknown:
                raise SlaveError(f"the FMU state contains unknown variables {unknown}")
            for name, value in state["variables"].items():
                setter = by_name[name].setter
                if setter is not None:
                    setter(value)
            self.set_internal_state(copy.deepcopy(state["internal"]))
            self._cobot_error = state["error"]
            self._cobot_phase = state["phase"]
        except BaseException as exc:
            self._report_exception("fmi2SetFMUstate", exc)

    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        """FMI entry point for ``fmi2SerializeFMUstate`` (do not override); never raises."""
        try:
            return json.dumps(state, default=_json_default, allow_nan=True, separators=(",", ":")).encode("utf-8")
        except BaseException as exc:
            invalid = {_STATE_KEY: 1, _INVALID_KEY: f"serialization failed: {type(exc).__name__}: {exc}"}
            return json.dumps(invalid).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict:
        """FMI entry point for ``fmi2DeSerializeFMUstate`` (do not override); never raises."""
        try:
            state = json.loads(bytes(data).decode("utf-8"), object_hook=_json_object_hook)
            if not isinstance(state, dict):
                raise ValueError(f"expected a JSON object, got {type(state).__name__}")
            return state
        except BaseException as exc:
            return {_STATE_KEY: 1, _INVALID_KEY: f"deserialization failed: {type(exc).__name__}: {exc}"}


def _pin_defining_globals(cls: type) -> None:
    """Keep one extra reference to the globals dict of the module that defines ``cls``."""
    frame = sys._getframe(1)
    while frame is not None and frame.f_globals.get("__name__") != cls.__module__:
        frame = frame.f_back
    if frame is not None:
        _PINNED_MODULE_GLOBALS.append(frame.f_globals)


#: Real paths of the FMU binaries whose exit-time use-after-free is guarded (this process).
_EXIT_GUARDED: set = set()


def _guard_pythonfmu_exit(resources: Optional[str]) -> None:
    """Register the FMU binary's ``finalizePythonInterpreter`` to run at process exit.

    Works around pythonfmu 0.7.0's use-after-free at exit (module docstring,
    "Process exit"): the handler runs before the library's static destructor
    and leaves the global ``shared_ptr<PyState>`` empty.  Calling
    ``finalizePythonInterpreter`` more than once is harmless (it resets an
    empty pointer).  The binary is found next to the FMU's ``resources``
    directory; opening it with ctypes returns the handle the host already
    holds (and keeps the library loaded, which it stays anyway).  Does
    nothing outside Linux, or if the binary or the symbol is not found.
    Never raises.
    """
    try:
        if not sys.platform.startswith("linux") or not resources:
            return
        root = os.path.dirname(os.path.abspath(str(resources)))
        for path in sorted(glob.glob(os.path.join(root, "binaries", "linux64", "*.so"))):
            real = os.path.realpath(path)
            if real in _EXIT_GUARDED:
                continue
            _EXIT_GUARDED.add(real)
            function = getattr(ctypes.CDLL(real), "finalizePythonInterpreter", None)
            if function is None:
                continue
            register = ctypes.CDLL(None).__cxa_atexit
            register.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
            register.restype = ctypes.c_int
            register(ctypes.cast(function, ctypes.c_void_p), None, None)
    except Exception:  # the workaround must never break an instantiation
        pass


def _guard_init(cls: type, init: Callable) -> Callable:
    """Wrap a subclass ``__init__`` so that FMU-runtime failures are reported, not raised.

    pythonfmu's C side passes ``logger`` and ``visible`` keyword arguments
    when it instantiates the slave in ``fmi2Instantiate``, the builder
    (``builder.py:183``) only ``instance_name`` and ``resources``.  At build
    time (and in tests) exceptions propagate; at runtime an exception raised
    after ``CobotSlave.__init__`` ran is logged and latched, because letting
    it escape takes pythonfmu's fatal path, which corrupted the heap of the
    host here (glibc "corrupted double-linked list", SIGABRT).  Only the
    outermost ``__init__`` of the instantiated class catches.
    """

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        if type(self) is not cls or "logger" not in kwargs:
            init(self, *args, **kwargs)
            return
        try:
            init(self, *args, **kwargs)
        except BaseException as exc:
            if "_cobot_info" not in self.__dict__:
                raise  # failed before CobotSlave.__init__: nothing to report through
            self._report_exception(f"{cls.__name__}.__init__", exc)

    return __init__


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biuf":
            raise TypeError(f"numpy arrays of dtype {obj.dtype} cannot be stored in an FMU state")
        return {_NDARRAY_KEY: obj.tolist(), "dtype": obj.dtype.str, "shape": list(obj.shape)}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"objects of type {type(obj).__name__} cannot be stored in an FMU state")


def _json_object_hook(obj: dict) -> Any:
    if _NDARRAY_KEY in obj and set(obj) == {_NDARRAY_KEY, "dtype", "shape"}:
        return np.array(obj[_NDARRAY_KEY], dtype=np.dtype(obj["dtype"])).reshape(obj["shape"])
    return obj


def _find_unserializable(value: Any, path: str) -> Optional[str]:
    """Return a description of the first value that the FMU-state JSON cannot hold."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return None
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "biuf":
            return None
        return f"{path} is a numpy array of dtype {value.dtype} (only bool/int/float arrays are supported)"
    if isinstance(value, np.generic):
        if value.dtype.kind in "biuf":
            return None
        return f"{path} is a numpy scalar of dtype {value.dtype}"
    if isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            problem = _find_unserializable(item, f"{path}[{i}]")
            if problem:
                return problem
        return None
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                return f"{path} has the non-string key {key!r}"
            problem = _find_unserializable(item, f"{path}[{key!r}]")
            if problem:
                return problem
        return None
    return f"{path} has unsupported type {type(value).__name__}"
