"""Stopping a co-simulation on SIGINT (Ctrl-C) or SIGTERM, cleanly and promptly.

The FMUs of the pythonfmu backend run their Python code in the master's own
interpreter, so a :class:`KeyboardInterrupt` raised by Python's default SIGINT
handler lands, more often than not, inside an FMU call, where the slave turns it
into an FMI status (or worse).  :func:`stop_on_signals` therefore installs
handlers that only *record* the signal while an engine is stepping
(:func:`deferring`); the engine looks at :func:`requested` between blocks of
steps (at least every few milliseconds) and raises :class:`Interrupted` itself,
outside any FMU call, after writing the rows recorded so far.  Outside the
engine's loop, or at a second signal, the handler raises :class:`Interrupted`
at once.

It sits at the top of the package, apart from :mod:`cobotfmi.cosim`, because the
command line installs its handlers before it imports anything heavy: importing it
loads neither numpy nor fmpy.
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["Interrupted", "check", "deferring", "requested", "stop_on_signals"]

_state = {"signal": None, "deferring": 0}


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal; :attr:`signal_number` says which.

    :attr:`exit_status` is the shell's convention, 128 + signal number
    (130 for SIGINT, 143 for SIGTERM).
    """

    def __init__(self, signal_number: int, message: str = ""):
        super().__init__(message or f"interrupted by {signal.Signals(signal_number).name}")
        self.signal_number = signal_number

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signal_number).name

    @property
    def exit_status(self) -> int:
        return 128 + self.signal_number


def requested() -> int | None:
    """The number of the signal received and not yet acted on, or None."""
    return _state["signal"]


def check() -> None:
    """Raise :class:`Interrupted` if a signal was received (and forget it)."""
    number = _state["signal"]
    if number is not None:
        _state["signal"] = None
        raise Interrupted(number)


def _handler(number, frame):
    if _state["deferring"] and _state["signal"] is None:
        _state["signal"] = number  # the engine acts on it between steps
        return
    _state["signal"] = None
    raise Interrupted(number)


@contextlib.contextmanager
def deferring():
    """While inside, a signal is recorded for :func:`check` instead of raising at once."""
    _state["deferring"] += 1
    try:
        yield
    finally:
        _state["deferring"] -= 1


@contextlib.contextmanager
def stop_on_signals(signals=(signal.SIGINT, signal.SIGTERM)):
    """Install the handlers for `signals` (main thread only; restored on exit).

    A signal whose handler was set to "ignore" stays ignored.  In other threads
    this does nothing (Python delivers signals to the main thread only).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}
    for number in signals:
        current = signal.getsignal(number)
        if current is signal.SIG_IGN:
            continue
        previous[number] = current
        signal.signal(number, _handler)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
