"""A hostile FMI 2.0 host for one FMU case, run in its own process by test_fmu_faults.py.

Usage: ``python fmu_driver.py SPEC_JSON``. SPEC: ``{"fmus": {key: fmu path}, "unzip":
directory, "actions": [[kind, *args], ...]}``. Each FMU is unzipped into
``<unzip>/<key>`` (or ``<unzip>/<subdir>`` with ``"subdirs": {key: name}``) and its
binary loaded with ctypes; calls go to the instance of the current key (``["use",
key]`` switches, the first key is current at the start). For each action one JSON line
is printed at once: ``{"kind", "status", "value", "log": [[status, message], ...]}``,
so that the lines before a crash survive it. ``status`` is the FMI status (0 OK, 2
discard, 3 error, 4 fatal) or None; the log holds the messages delivered during the call.
"""

import ctypes
import json
import math
import re
import sys
import zipfile
from ctypes import (CFUNCTYPE, POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_uint,
                    c_void_p)
from pathlib import Path

LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
ALLOCATE = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
FREE = CFUNCTYPE(None, c_void_p)
LIBC = ctypes.CDLL(None)
LIBC.calloc.restype = c_void_p
LIBC.calloc.argtypes = [c_size_t, c_size_t]
LIBC.free.argtypes = [c_void_p]


class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOCATE), ("freeMemory", FREE),
                ("stepFinished", c_void_p), ("componentEnvironment", c_void_p)]


MESSAGES = []


def _log(environment, instance, status, category, message):
    MESSAGES.append([status, (message or b"").decode(errors="replace").replace("%%", "%")])


CALLBACKS = Callbacks(LOGGER(_log), ALLOCATE(lambda n, s: LIBC.calloc(n, s)),
                      FREE(lambda p: LIBC.free(p)), None, None)

SIGNATURES = {
    "fmi2Instantiate": (c_void_p, [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]),
    "fmi2FreeInstance": (None, [c_void_p]),
    "fmi2SetupExperiment": (c_int, [c_void_p, c_int, c_double, c_double, c_int, c_double]),
    "fmi2EnterInitializationMode": (c_int, [c_void_p]),
    "fmi2ExitInitializationMode": (c_int, [c_void_p]),
    "fmi2Terminate": (c_int, [c_void_p]),
    "fmi2Reset": (c_int, [c_void_p]),
    "fmi2DoStep": (c_int, [c_void_p, c_double, c_double, c_int]),
    "fmi2GetReal": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]),
    "fmi2SetReal": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]),
    "fmi2SetInteger": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2SetString": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_char_p)]),
    "fmi2GetFMUstate": (c_int, [c_void_p, POINTER(c_void_p)]),
    "fmi2SetFMUstate": (c_int, [c_void_p, c_void_p]),
    "fmi2FreeFMUstate": (c_int, [c_void_p, POINTER(c_void_p)]),
    "fmi2SerializedFMUstateSize": (c_int, [c_void_p, c_void_p, POINTER(c_size_t)]),
    "fmi2SerializeFMUstate": (c_int, [c_void_p, c_void_p, c_void_p, c_size_t]),
    "fmi2DeSerializeFMUstate": (c_int, [c_void_p, c_void_p, c_size_t, POINTER(c_void_p)]),
}


class Fmu:
    """One unzipped FMU: its binary, variables, GUID and the current instance."""

    def __init__(self, fmu, directory):
        directory.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(directory)
        self.directory = directory
        text = (directory / "modelDescription.xml").read_text()
        self.guid = re.search(r'guid="([^"]*)"', text).group(1)
        self.kinds = re.findall(r'<(CoSimulation|ModelExchange)\b', text)
        identifier = re.search(r'<CoSimulation[^>]*modelIdentifier="([^"]*)"', text).group(1)
        self.vr = {m.group(1): int(m.group(2)) for m in re.finditer(
            r'<ScalarVariable\s[^>]*?name="([^"]*)"[^>]*?valueReference="(\d+)"', text, re.S)}
        self.lib = ctypes.CDLL(str(directory / "binaries" / "linux64" / f"{identifier}.so"))
        for name, (restype, argtypes) in SIGNATURES.items():
            function = getattr(self.lib, name)
            function.restype, function.argtypes = restype, argtypes
        self.component = None

    def location(self):
        return (self.directory / "resources").as_uri()


def _vrs(fmu, names):
    return (c_uint * len(names))(*[fmu.vr[n] for n in names])


def _instantiate(fmu, options):
    guid = options.get("guid", fmu.guid)
    location = options.get("location", fmu.location())
    location = location.replace("{resources}", str(fmu.directory / "resources")) if location else location
    name = options.get("name", "fault")
    fmu.component = fmu.lib.fmi2Instantiate(
        None if name is None else name.encode(), options.get("type", 1),
        None if guid is None else guid.encode(), None if location is None else location.encode(),
        byref(CALLBACKS), 0, options.get("logging", 1))
    return None, fmu.component is not None


def _state_slot(states, slot):
    return states.setdefault(slot, c_void_p(None))


def _serialize(fmu, states, slot):
    size = c_size_t(0)
    status = fmu.lib.fmi2SerializedFMUstateSize(fmu.component, _state_slot(states, slot), byref(size))
    if status > 1:
        return status, None
    buffer = ctypes.create_string_buffer(size.value)
    status = fmu.lib.fmi2SerializeFMUstate(fmu.component, _state_slot(states, slot), buffer, size.value)
    return status, buffer.raw.hex() if status <= 1 else None


def _rss_kb():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return None


def _repeat(fmu, states, kind, count):
    """Measure: RSS growth over ``count`` calls (kB) and the sys.path growth."""
    path_before, rss_before = len(sys.path), _rss_kb()
    worst = 0
    for _ in range(count):
        if kind == "get_state":
            worst = max(worst, fmu.lib.fmi2GetFMUstate(fmu.component, byref(_state_slot(states, "loop"))))
        else:
            _instantiate(fmu, {})
            worst = max(worst, 0 if fmu.component else 3)
            fmu.lib.fmi2FreeInstance(fmu.component)
            fmu.component = None
    del MESSAGES[:]
    return worst, {"rss_kb": _rss_kb() - rss_before, "sys_path": len(sys.path) - path_before}


def act(fmus, current, states, blobs, kind, args):
    """Run one action on ``fmus[current]``; return (status, value)."""
    fmu = fmus[current]
    lib, c = fmu.lib, fmu.component
    if kind == "instantiate":
        return _instantiate(fmu, args[0] if args else {})
    if kind == "declares":  # does the modelDescription.xml declare this kind (ModelExchange, ...)?
        return None, args[0] in fmu.kinds
    if kind == "setup":
        return lib.fmi2SetupExperiment(c, 0, 0.0, args[0] if args else 0.0, 0, 0.0), None
    if kind in ("enter", "exit", "terminate", "reset"):
        name = {"enter": "fmi2EnterInitializationMode", "exit": "fmi2ExitInitializationMode",
                "terminate": "fmi2Terminate", "reset": "fmi2Reset"}[kind]
        return getattr(lib, name)(c), None
    if kind == "step":
        return lib.fmi2DoStep(c, float(args[0]), float(args[1]), 1), None
    if kind == "set":
        return lib.fmi2SetReal(c, _vrs(fmu, [args[0]]), 1, (c_double * 1)(float(args[1]))), None
    if kind == "step_null_component":
        return lib.fmi2DoStep(None, 0.0, 0.001, 1), None
    if kind == "set_null_array":
        return lib.fmi2SetReal(c, None, 1, None), None
    if kind == "set_integer":
        return lib.fmi2SetInteger(c, _vrs(fmu, [args[0]]), 1, (c_int * 1)(int(args[1]))), None
    if kind == "steps":  # args: t0, h, count: contiguous steps; the worst status
        t0, h, count = float(args[0]), float(args[1]), int(args[2])
        return max(lib.fmi2DoStep(c, t0 + k * h, h, 1) for k in range(count)), None
    if kind == "get":
        value = (c_double * 1)()
        status = lib.fmi2GetReal(c, _vrs(fmu, [args[0]]), 1, value)
        return status, value[0] if math.isfinite(value[0]) else repr(value[0])
    if kind == "set_string_bytes":
        return lib.fmi2SetString(c, _vrs(fmu, [args[0]]), 1, (c_char_p * 1)(bytes.fromhex(args[1]))), None
    if kind == "get_state":
        return lib.fmi2GetFMUstate(c, byref(_state_slot(states, args[0]))), None
    if kind == "set_state":
        return lib.fmi2SetFMUstate(c, None if args[0] is None else _state_slot(states, args[0])), None
    if kind == "free_state":
        pointer = states.get(args[0], c_void_p(None))
        saved = c_void_p(pointer.value)
        status = lib.fmi2FreeFMUstate(c, byref(pointer))
        states[args[0]] = saved  # the host keeps the stale pointer (misuse under test)
        return status, None
    if kind == "serialize":
        status, blob = _serialize(fmu, states, args[0])
        blobs[args[0]] = blob
        return status, blob is not None
    if kind == "deserialize":
        data = bytes.fromhex(blobs[args[1]])
        buffer = ctypes.create_string_buffer(data, len(data))
        states[args[0]] = c_void_p(None)
        return lib.fmi2DeSerializeFMUstate(c, buffer, len(data), byref(states[args[0]])), None
    if kind == "free":
        lib.fmi2FreeInstance(c)
        fmu.component = None
        return None, None
    if kind == "repeat":
        return _repeat(fmu, states, args[0], int(args[1]))
    raise ValueError(f"unknown action {kind!r}")


def main():
    spec = json.loads(sys.argv[1])
    unzip, subdirs = Path(spec["unzip"]), spec.get("subdirs", {})
    fmus = {key: Fmu(path, unzip / subdirs.get(key, key)) for key, path in spec["fmus"].items()}
    current, states, blobs = next(iter(fmus)), {}, {}
    for kind, *args in spec["actions"]:
        del MESSAGES[:]
        if kind == "use":
            current, status, value = args[0], None, None
        else:
            status, value = act(fmus, current, states, blobs, kind, args)
        print(json.dumps({"kind": kind, "status": status, "value": value, "log": list(MESSAGES)}),
              flush=True)


if __name__ == "__main__":
    main()
