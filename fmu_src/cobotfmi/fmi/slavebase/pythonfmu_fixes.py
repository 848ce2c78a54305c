"""Workarounds for defects of pythonfmu 0.7.0 (see ``docs/fmi.md``).

* :func:`pin_defining_globals`: ``findClass`` over-releases the slave module's dict.
* :func:`guard_pythonfmu_exit`: the exit-time use-after-free of the interpreter's
  ``shared_ptr``.
* :func:`drop_repeated_sys_path_entries`: every ``fmi2Instantiate`` inserts the
  resources directory into ``sys.path`` once more.
* :func:`guard_init`: an exception escaping a slave's ``__init__`` at FMU runtime
  takes pythonfmu's memory-unsafe fatal path.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
import sys
from typing import Callable, Optional

def keep_module_globals_alive(module_globals: dict) -> None:
    """Add one reference, never released, to a slave module's globals dict.

    Compensates pythonfmu's findClass, which Py_DECREFs the *borrowed*
    PyModule_GetDict() of the slave module on every fmi2Instantiate after
    re-executing the module. The generated slave scripts call it on each
    re-execution; :func:`pin_defining_globals` on each class creation (scripts that
    create their class anew each time). See ``docs/fmi.md``, "Module sharing".
    """
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(module_globals))


def pin_defining_globals(cls: type) -> None:
    """Keep one extra reference to the globals dict of the module that defines ``cls``."""
    frame = sys._getframe(1)
    while frame is not None and frame.f_globals.get("__name__") != cls.__module__:
        frame = frame.f_back
    if frame is not None:
        keep_module_globals_alive(frame.f_globals)


#: Real paths of the FMU binaries whose exit-time use-after-free is guarded (this process).
_EXIT_GUARDED: set = set()


def guard_pythonfmu_exit(resources: Optional[str]) -> None:
    """Register the FMU binary's ``finalizePythonInterpreter`` to run at process exit.

    Works around pythonfmu 0.7.0's use-after-free at exit (``docs/fmi.md``,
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


def drop_repeated_sys_path_entries() -> None:
    """Remove the later copies of entries that occur more than once in ``sys.path``.

    pythonfmu 0.7.0's ``PySlaveInstance`` inserts the FMU's resources directory at
    the front of ``sys.path`` on every ``fmi2Instantiate`` and never removes it:
    3,000 instantiate/free cycles left 3,006 entries. The first copy stays (the
    slave's runtime package is imported from it). Never raises.
    """
    try:
        seen: set = set()
        kept = []
        for entry in sys.path:
            if entry not in seen:
                seen.add(entry)
                kept.append(entry)
        if len(kept) != len(sys.path):
            sys.path[:] = kept
    except Exception:  # the workaround must never break an instantiation
        pass


def guard_init(cls: type, init: Callable) -> Callable:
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
