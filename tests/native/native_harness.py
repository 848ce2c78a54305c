"""Drive one FMU through fmpy's FMU2Slave with a list of actions (run as a subprocess).

    python native_harness.py '{"fmu": ..., "unzip": ..., "actions": [[kind, args...], ...]}'

For each action it prints one JSON line: the action, the FMI status the master saw
(0 OK ... 4 fatal; -1 for a Python-side failure, with its text as value), the value
read (if any) and the log messages delivered during the call (logging is on). States
and serialised states are kept in named slots. Used by tests/native/test_native_*.py,
so that an FMU that crashes fails a test instead of killing pytest.
"""

import ctypes
import json
import sys

import fmpy
from fmpy import read_model_description
from pathlib import Path

from fmpy.fmi2 import (FMU2Slave, fmi2EventInfo, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2FMUstate)

spec = json.loads(sys.argv[1])
model = read_model_description(spec["fmu"])
variables = {v.name: v for v in model.modelVariables}
unzipped = fmpy.extract(spec["fmu"], spec["unzip"])
messages = []


def logger(environment, instance, status, category, message):
    messages.append([status, (message or b"").decode(errors="replace").replace("%%", "%")])


callbacks = fmi2CallbackFunctions()
callbacks.logger = fmi2CallbackLoggerTYPE(logger)
callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
fmu = FMU2Slave(guid=model.guid, unzipDirectory=unzipped,
                modelIdentifier=model.coSimulation.modelIdentifier, instanceName="misuse")
states, blobs = {}, {}


def number(x):
    return {"nan": float("nan"), "inf": float("inf"), "-inf": float("-inf")}.get(x, x)


def setter(kind):
    return {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean,
            "String": fmu.setString}[kind]


def getter(kind):
    return {"Real": fmu.getReal, "Integer": fmu.getInteger, "Boolean": fmu.getBoolean,
            "String": fmu.getString}[kind]


def instantiate_raw(options):
    """fmi2Instantiate with explicit arguments; value: whether it returned an instance."""
    name = options.get("name", "misuse")
    location = options.get("location", "unzipped-uri")
    if location == "unzipped-uri":
        from pathlib import Path
        location = Path(unzipped).joinpath("resources").as_uri()
    fmu.component = fmu.fmi2Instantiate(
        None if name is None else name.encode(), options.get("type", 1),
        options.get("guid", model.guid).encode(), None if location is None else location.encode(),
        None if options.get("no_callbacks") else ctypes.byref(callbacks), 0, 1)
    return bool(fmu.component)


def deserialize(blob, slot):
    state = states.get(slot, fmi2FMUstate())
    fmu.fmi2DeSerializeFMUstate(fmu.component, (ctypes.c_char * len(blob)).from_buffer_copy(blob),
                                len(blob), ctypes.byref(state))
    states[slot] = state


def mutate(blob, how):
    """Bytes changed as the test asks: ["truncate", n], ["byte", i, v], None."""
    if how is None:
        return blob
    data = bytearray(blob)
    if how[0] == "truncate":
        return bytes(data[:how[1]])
    if how[0] == "byte":
        data[how[1]] = how[2]
        return bytes(data)
    raise ValueError(f"unknown mutation {how!r}")


class MECallError(Exception):
    """A model-exchange call that did not return fmi2OK (its status, as fmpy's exception)."""

    def __init__(self, function, status):
        super().__init__(f"{function} returned {status}")
        self.status = status


def me_call(function, *arguments):
    """Call the model-exchange function ``function`` of the FMU's library directly."""
    status = getattr(fmu.dll, function)(ctypes.c_void_p(fmu.component), *arguments)
    if status != 0:
        raise MECallError(function, status)


def doubles(values):
    return (ctypes.c_double * len(values))(*[float(number(v)) for v in values])


def act_model_exchange(kind, args):
    """The model-exchange actions (FMI 2.0 section 3), on the same library."""
    if kind == "instantiate_me":
        location = Path(unzipped).joinpath("resources").as_uri()
        fmu.component = fmu.fmi2Instantiate(b"misuse", 0, model.guid.encode(), location.encode(),
                                            ctypes.byref(callbacks), 0, 1)
        return bool(fmu.component)
    if kind == "enter_event_mode":
        return me_call("fmi2EnterEventMode")
    if kind == "new_discrete_states":
        info = fmi2EventInfo()
        return me_call("fmi2NewDiscreteStates", ctypes.byref(info))
    if kind == "enter_continuous":
        return me_call("fmi2EnterContinuousTimeMode")
    if kind == "completed_step":
        event, terminate = ctypes.c_int(), ctypes.c_int()
        return me_call("fmi2CompletedIntegratorStep", 1, ctypes.byref(event), ctypes.byref(terminate))
    if kind == "set_time":
        return me_call("fmi2SetTime", ctypes.c_double(number(args[0])))
    if kind == "set_states":
        return me_call("fmi2SetContinuousStates", doubles(args[0]), ctypes.c_size_t(len(args[0])))
    if kind in ("get_states", "derivatives", "event_indicators"):
        count = model.numberOfEventIndicators if kind == "event_indicators" else len(model.derivatives)
        values = (ctypes.c_double * max(count, 1))()
        function = {"get_states": "fmi2GetContinuousStates", "derivatives": "fmi2GetDerivatives",
                    "event_indicators": "fmi2GetEventIndicators"}[kind]
        me_call(function, values, ctypes.c_size_t(count))
        return [v if v == v else "nan" for v in values[:count]]
    raise ValueError(f"unknown action {kind!r}")


ME_ACTIONS = ("instantiate_me", "enter_event_mode", "new_discrete_states", "enter_continuous",
              "completed_step", "set_time", "set_states", "get_states", "derivatives",
              "event_indicators")


def act(kind, args):
    if kind in ME_ACTIONS:
        return act_model_exchange(kind, args)
    if kind == "instantiate":
        fmu.instantiate(visible=False, callbacks=callbacks, loggingOn=True)
    elif kind == "instantiate_raw":
        return instantiate_raw(args[0])
    elif kind == "setup":
        fmu.setupExperiment(startTime=args[0] if args else 0.0, stopTime=1.0)
    elif kind == "set":
        variable = variables[args[0]]
        setter(variable.type)([variable.valueReference], [number(args[1])])
    elif kind == "set_vr":  # ["set_vr", type, vr, value]
        setter(args[0])([args[1]], [number(args[2])])
    elif kind == "get":
        variable = variables[args[0]]
        value = getter(variable.type)([variable.valueReference])[0]
        return value.decode() if isinstance(value, bytes) else value
    elif kind == "get_vr":  # ["get_vr", vr] (Real) or ["get_vr", vr, type]
        return getter(args[1] if len(args) > 1 else "Real")([args[0]])[0]
    elif kind == "enter":
        fmu.enterInitializationMode()
    elif kind == "exit":
        fmu.exitInitializationMode()
    elif kind == "step":   # the status itself: fmpy raises only above fmi2Warning
        global step_status
        step_status = fmu.fmi2DoStep(fmu.component, number(args[0]), number(args[1]), 1)
    elif kind == "terminate":
        fmu.terminate()
    elif kind == "reset":
        fmu.reset()
    elif kind == "free":
        fmu.freeInstance()
    elif kind == "debug_logging":
        fmu.setDebugLogging(True, args[0])
    elif kind == "get_state":  # into slot args[0]; reuses it if it exists
        state = states.get(args[0], fmi2FMUstate())
        before = state.value
        fmu.fmi2GetFMUstate(fmu.component, ctypes.byref(state))
        states[args[0]] = state
        return {"reused": before is not None and before == state.value}
    elif kind == "set_state":
        fmu.setFMUstate(states[args[0]])
    elif kind == "free_state":
        fmu.freeFMUstate(states.pop(args[0]))
    elif kind == "serialize":  # state slot -> blob slot
        blobs[args[1]] = bytes(fmu.serializeFMUstate(states[args[0]]))
        return len(blobs[args[1]])
    elif kind == "save_blob":
        with open(args[1], "wb") as handle:
            handle.write(blobs[args[0]])
    elif kind == "load_blob":
        with open(args[0], "rb") as handle:
            blobs[args[1]] = handle.read()
    elif kind == "deserialize":  # ["deserialize", blob slot, state slot, mutation or None]
        deserialize(mutate(blobs[args[0]], args[2] if len(args) > 2 else None), args[1])
    elif kind == "last_successful_time":
        value = ctypes.c_double()
        fmu.fmi2GetRealStatus(fmu.component, 2, ctypes.byref(value))
        return value.value
    else:
        raise ValueError(f"unknown action {kind!r}")
    return None


for action in spec["actions"]:
    status, value, step_status = 0, None, 0
    try:
        value = act(action[0], action[1:])
        status = step_status
    except Exception as error:
        status = getattr(error, "status", None)
        if status is None:
            status, value = -1, f"{type(error).__name__}: {error}"
    if isinstance(value, float) and value != value:
        value = "nan"
    print(json.dumps({"action": action, "status": status, "value": value, "log": messages[:]}),
          flush=True)
    messages.clear()
