"""Misuse of the FMUs by a master: an FMI error status and a log message, never a crash.

Every test drives one FMU through :class:`fmpy.fmi2.FMU2Slave` in a separate Python
process (``HARNESS`` below), so that a crash fails the test instead of killing
pytest.  The harness runs a list of actions, records for each the FMI status the
master saw (0 OK, 2 discard, ...), the value read, and the log messages delivered
during the call (logging is on), and prints one JSON line per action.

What a master sees (see docs/fmi.md): an error found by an initialisation function or
by computing an output is logged with status fmi2Error (3) during that call, which
returns fmi2Error (the FMUs' front library, instantiate_guard.c, turns pythonfmu
0.7.0's fmi2OK into it); every later fmi2DoStep is refused with fmi2Error and the
first error's text.  A value a setter refuses (NaN, outside [min, max], not settable
now) and an unknown value reference are errors of that call only: nothing is stored
and the run goes on, as in the native FMUs (tests/native/test_misuse_table.py).  The
instance can still be terminated and freed.
"""

import json
import subprocess
import sys

import pytest


OK, ERROR = 0, 3

HARNESS = r'''
import ctypes, json, sys
import fmpy
from fmpy import read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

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

def number(x):
    return float("nan") if x == "nan" else x

for action in spec["actions"]:
    kind, args = action[0], action[1:]
    status, value = 0, None
    try:
        if kind == "instantiate":
            fmu.instantiate(visible=False, callbacks=callbacks, loggingOn=True)
        elif kind == "instantiate_at":  # fmi2Instantiate with an explicit fmuResourceLocation
            location = None if args[0] is None else args[0].encode()
            fmu.component = fmu.fmi2Instantiate(b"misuse", 1, model.guid.encode(), location,
                                                ctypes.byref(callbacks), 0, 1)
            value = bool(fmu.component)
        elif kind == "setup":
            fmu.setupExperiment(startTime=0.0, stopTime=1.0)
        elif kind == "set":
            variable, x = variables[args[0]], number(args[1])
            setter = {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean,
                      "String": fmu.setString}[variable.type]
            setter([variable.valueReference], [x])
        elif kind == "get":
            variable = variables[args[0]]
            getter = fmu.getBoolean if variable.type == "Boolean" else fmu.getReal
            value = getter([variable.valueReference])[0]
        elif kind == "get_vr":
            value = fmu.getReal([args[0]])[0]
        elif kind == "enter":
            fmu.enterInitializationMode()
        elif kind == "exit":
            fmu.exitInitializationMode()
        elif kind == "step":
            fmu.doStep(args[0], args[1])
        elif kind == "terminate":
            fmu.terminate()
        elif kind == "free":
            fmu.freeInstance()
        else:
            raise ValueError(f"unknown action {kind!r}")
    except Exception as error:
        status = getattr(error, "status", None)
        if status is None:
            status, value = -1, f"{type(error).__name__}: {error}"
    if isinstance(value, float) and value != value:
        value = "nan"
    print(json.dumps({"action": action, "status": status, "value": value, "log": messages[:]}), flush=True)
    messages.clear()
'''

INITIALIZE = [["instantiate"], ["setup"], ["enter"], ["exit"]]
END = [["terminate"], ["free"]]




def drive(fmus, tmp_path, fmu, actions):
    """Run the actions on ``fmu`` in a subprocess; return one report per action.

    Fails the test (with the process's output) if the process does not exit with
    status 0, i.e. if the FMU crashed or aborted the host.
    """
    spec = {"fmu": str(fmus / fmu), "unzip": str(tmp_path / "unzipped"), "actions": actions}
    process = subprocess.run([sys.executable, "-c", HARNESS, json.dumps(spec)], capture_output=True,
                             text=True, timeout=120)
    reports = [json.loads(line) for line in process.stdout.splitlines() if line.startswith("{")]
    done = [r["action"][0] for r in reports]
    assert process.returncode == 0, (
        f"the host process died with status {process.returncode} "
        f"({describe_status(process.returncode)}) after the actions {done}; stderr:\n{process.stderr[-2000:]}")
    assert len(reports) == len(actions), f"only {done} of {actions} ran; stderr:\n{process.stderr[-2000:]}"
    return reports


def describe_status(code):
    import signal
    if code < 0:
        return f"killed by {signal.Signals(-code).name}"
    return "exit code"


def errors_in(report):
    return [text for status, text in report["log"] if status == ERROR]


def assert_error_then_refused(reports, where, fragments):
    """fmi2Error and a message naming ``fragments`` from action ``where``, every other call
    before the first step OK, and every step refused with fmi2Error."""
    statuses = {tuple(map(str, r["action"])): r["status"] for r in reports}
    first_step = next(i for i, r in enumerate(reports) if r["action"][0] == "step")
    at = next(r for r in reports if r["action"][0] == where)
    assert at["status"] == ERROR, f"{where} returned {at['status']}, expected fmi2Error (3): {statuses}"
    before = reports[:reports.index(at)]
    after = [r for r in reports[first_step + 1:] if r["action"][0] != "step"]
    for report in before + after:  # between the error and the first step, calls may fail too
        assert report["status"] == OK, f"{report['action']} returned {report['status']}: {statuses}"
    messages = errors_in(at)
    assert messages, f"no fmi2Error message during {where}; log: {[r['log'] for r in reports]}"
    for fragment in fragments:
        assert any(fragment in m for m in messages), f"{fragment!r} not in the {where} error: {messages}"
    step = reports[first_step]
    assert step["status"] == ERROR, f"doStep returned {step['status']}, expected fmi2Error (3)"
    assert any("refused" in m and fragments[0] in m for m in errors_in(step)), step["log"]
    for report in reports[first_step + 1:]:
        if report["action"][0] == "step":
            assert report["status"] == ERROR


#: (FMU, parameter values, the call during which the error is reported, text it must contain)
BAD_PARAMETERS = {
    "path-type-ellipse": ("JibController.fmu", [["path_type", "ellipse"]], "exit",
                          ["path_type = 'ellipse'", "'line', 'circle', 'helix', 'spline'"]),
    "spline-with-two-waypoints": ("UnicycleController.fmu",
                                  [["path_type", "spline"], ["path_waypoints", "0 0; 1 1"]], "exit",
                                  ["spline needs at least 3", "got 2"]),
    "scooter-wheels-coincide-plant": ("ScooterCobot.fmu", [["l_21", 0.5], ["l_22", 0.0]], "enter",
                                      ["wheels 1 and 2 coincide"]),
    "scooter-wheels-coincide-controller": ("ScooterController.fmu", [["l_21", 0.5], ["l_22", 0.0]],
                                           "exit", ["wheels 1 and 2 coincide"]),
    "poles-in-the-right-half-plane": ("JibController.fmu", [["pole_1_real", 2.0]], "exit",
                                      ["open left half-plane", "got [2"]),
    "operator-profile-jog": ("Operator.fmu", [["profile", "jog"]], "enter",
                             ["profile = 'jog'", "'constant', 'ramp', 'table'"]),
}


@pytest.mark.parametrize("case", sorted(BAD_PARAMETERS), ids=sorted(BAD_PARAMETERS))
def test_invalid_parameter_is_an_error_by_exit_initialization_mode(fmus, tmp_path, case):
    fmu, values, where, fragments = BAD_PARAMETERS[case]
    actions = ([["instantiate"], ["setup"]] + [["set", *v] for v in values]
               + [["enter"], ["exit"], ["step", 0.0, 0.001], ["step", 0.001, 0.001]] + END)
    assert_error_then_refused(drive(fmus, tmp_path, fmu, actions), where, fragments)


@pytest.mark.parametrize("fmu, name", [("JibCobot.fmu", "steering_rate[1]"), ("JibController.fmu", "R[1]")],
                         ids=["plant-nan-steering-rate", "controller-nan-R"])
def test_nan_input_is_refused_by_the_set_and_the_run_goes_on(fmus, tmp_path, fmu, name):
    actions = INITIALIZE + [["step", 0.0, 0.001], ["set", name, "nan"], ["step", 0.001, 0.001],
                            ["step", 0.002, 0.001]] + END
    reports = drive(fmus, tmp_path, fmu, actions)
    assert [r["status"] for r in reports] == [OK] * 5 + [ERROR] + [OK] * 4
    assert any(f"'{name}' = nan is not a finite number" in m for m in errors_in(reports[5])), reports[5]["log"]


def test_output_read_after_a_refused_nan_input_is_finite(fmus, tmp_path):
    """Reading the controller's steering rate after a refused NaN R: the rate for the R
    held before, fmi2OK; the next step too."""
    actions = INITIALIZE + [["set", "R[1]", "nan"], ["get", "steering_rate[1]"], ["step", 0.0, 0.001]] + END
    reports = drive(fmus, tmp_path, "JibController.fmu", actions)
    assert reports[4]["status"] == ERROR
    assert reports[5]["status"] == OK and isinstance(reports[5]["value"], float), reports[5]
    assert reports[6]["status"] == OK


@pytest.mark.parametrize("setup", [[["instantiate"], ["setup"]], [["instantiate"], ["setup"], ["enter"]]],
                         ids=["before-initialization", "in-initialization-mode"])
def test_do_step_before_exit_initialization_mode_is_an_error(fmus, tmp_path, setup):
    reports = drive(fmus, tmp_path, "JibCobot.fmu", setup + [["step", 0.0, 0.001], ["free"]])
    step = reports[len(setup)]
    assert step["status"] == ERROR
    phase = "instantiated" if len(setup) == 2 else "initialization"
    assert any(f"called in phase '{phase}'" in m for m in errors_in(step)), step["log"]
    assert reports[-1]["status"] == OK


def test_setting_a_fixed_parameter_after_initialization_is_an_error_of_the_set(fmus, tmp_path):
    actions = INITIALIZE + [["set", "rho", 2.0], ["step", 0.0, 0.001]] + END
    reports = drive(fmus, tmp_path, "JibCobot.fmu", actions)
    assert [r["status"] for r in reports] == [OK] * 4 + [ERROR] + [OK] * 3
    message = errors_in(reports[4])
    assert any("'rho'" in m and "cannot be set in phase 'step'" in m and "value 2.0 ignored" in m
               for m in message), message


def test_unknown_value_reference_reads_nan_and_is_an_error_of_the_get(fmus, tmp_path):
    actions = INITIALIZE + [["get_vr", 9999], ["step", 0.0, 0.001]] + END
    reports = drive(fmus, tmp_path, "JibCobot.fmu", actions)
    assert [r["status"] for r in reports] == [OK] * 4 + [ERROR] + [OK] * 3  # fmpy drops the NaN
    assert any("unknown value reference 9999 (valid: 0.." in m for m in errors_in(reports[4])), reports[4]


def test_out_of_range_parameter_message_states_the_range_and_unit(fmus, tmp_path):
    reports = drive(fmus, tmp_path, "JibCobot.fmu", [["instantiate"], ["set", "rho", -1.0], ["free"]])
    message = errors_in(reports[1])[0]
    assert "'rho' = -1.0 is outside [min, max] = [1e-09, None] m/rad" in message, message


@pytest.mark.parametrize("location", ["file:///nonexistent/cobotfmi/resources", None, "", "http://example/x"],
                         ids=["nonexistent-directory", "null", "empty", "not-a-file-uri"])
def test_unusable_resource_location_fails_instantiation_without_crashing(fmus, tmp_path, location):
    """pythonfmu 0.7.0 itself crashes the host here (PyObject_Call(NULL) in
    PySlaveInstance for a wrong directory, std::logic_error through the C interface for
    NULL), before any Python of the FMU runs; the FMUs' front library
    (fmu_src/cobotfmi/fmi/instantiate_guard.c) rejects the location first."""
    reports = drive(fmus, tmp_path, "Operator.fmu", [["instantiate_at", location]])
    assert reports[0]["value"] is False, "fmi2Instantiate did not return NULL"
    messages = errors_in(reports[0])
    assert len(messages) == 1 and "fmuResourceLocation" in messages[0], reports[0]["log"]
    assert "expected" in messages[0] or "resources directory" in messages[0], messages[0]
