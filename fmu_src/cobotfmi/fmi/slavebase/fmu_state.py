"""FMU state of a CobotSlave: fmi2Get/SetFMUstate and fmi2(De)SerializeFMUstate.

The state holds every variable value, a deep copy of what
:meth:`FmuStateSupport.get_internal_state` returns, the error latch and the FMI
phase. Serialisation is JSON with numpy arrays tagged by dtype and shape (an exact
float round trip, no pickle). Design notes: ``docs/fmi.md``, "FMU state".
"""

from __future__ import annotations

import copy
import json
from typing import Any, Mapping, Optional

import numpy as np

from .errors import SlaveError

_STATE_KEY = "__cobotfmi_fmu_state__"
_INVALID_KEY = "__cobotfmi_invalid_state__"
_NDARRAY_KEY = "__ndarray__"


class FmuStateSupport:
    """Mixin of :class:`~.slave.CobotSlave`: its FMU-state entry points and hooks.

    Relies on the slave's ``vars`` (pythonfmu), ``fmu_state_attributes``,
    ``_report_exception``, ``_cobot_error`` and ``_cobot_phase``.
    """

    fmu_state_attributes: Optional[tuple[str, ...]] = None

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
            problem = find_unserializable(internal, "get_internal_state()")
            if problem:
                raise SlaveError(problem)
            return {
                _STATE_KEY: 1,
                "model": type(self).__qualname__,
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
            if state.get("model") != type(self).__qualname__:
                raise SlaveError(f"the FMU state was saved by {state.get('model')!r}, not by "
                                 f"{type(self).__qualname__!r}; refused")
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


def find_unserializable(value: Any, path: str) -> Optional[str]:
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
            problem = find_unserializable(item, f"{path}[{i}]")
            if problem:
                return problem
        return None
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                return f"{path} has the non-string key {key!r}"
            problem = find_unserializable(item, f"{path}[{key!r}]")
            if problem:
                return problem
        return None
    return f"{path} has unsupported type {type(value).__name__}"
