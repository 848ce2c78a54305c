"""Misuse of the native FMUs by a master: fmi2Error from the failing call itself, with a
log message naming what was wrong, never a crash (tests/test_fmu_misuse.py, stricter).

Each case drives one FMU in a separate process (native_harness.py). The native FMUs
return fmi2Error (3) from the call that got something wrong: a setter refuses the
value (and stores nothing, so a master that sets a valid value next can go on), an
illegal call in the instance's phase is refused, and an invalid parameter found by the
model puts the instance into the error phase, from which fmi2Reset recovers it. The
cases both backends answer alike are in test_misuse_table.py.
"""

import json
import subprocess
import sys
import textwrap

import pytest

from native_fmi_support import native_models  # noqa: F401  (session fixture)
from native_fmi_support import ERROR, OK, drive, errors_in

INITIALIZE = [["instantiate"], ["setup"], ["enter"], ["exit"]]
END = [["terminate"], ["free"]]


def statuses(reports):
    return [r["status"] for r in reports]


def assert_error_naming(report, *fragments):
    assert report["status"] == ERROR, f"{report['action']} returned {report['status']}: {report['log']}"
    messages = errors_in(report)
    assert messages, f"no fmi2Error message during {report['action']}"
    for fragment in fragments:
        assert any(fragment in m for m in messages), f"{fragment!r} not in {messages}"


#: (FMU, parameter values, the call that must fail, text its message must contain);
#: tests/test_fmu_misuse.py BAD_PARAMETERS on the native FMUs
BAD_PARAMETERS = {
    "rho-negative": ("JibCobot.fmu", [["rho", -1.0]], "set",
                     ["'rho' = -1 is outside [min, max] = [1e-09, +inf] m/rad", "value ignored"]),
    "path-type-ellipse": ("JibController.fmu", [["path_type", "ellipse"]], "exit",
                          ["path_type = 'ellipse'", "'line', 'circle', 'helix', 'spline'"]),
    "spline-with-two-waypoints": ("UnicycleController.fmu",
                                  [["path_type", "spline"], ["path_waypoints", "0 0; 1 1"]], "exit",
                                  ["spline needs at least 3", "got 2"]),
    "scooter-wheels-coincide-plant": ("ScooterCobot.fmu", [["l_21", 0.5], ["l_22", 0.0]], "exit",
                                      ["wheels 1 and 2 coincide"]),
    "scooter-wheels-coincide-controller": ("ScooterController.fmu", [["l_21", 0.5], ["l_22", 0.0]],
                                           "exit", ["wheels 1 and 2 coincide"]),
    "poles-in-the-right-half-plane": ("JibController.fmu", [["pole_1_real", 2.0]], "exit",
                                      ["open left half-plane", "got [2"]),
    "operator-profile-jog": ("Operator.fmu", [["profile", "jog"]], "exit",
                             ["profile = 'jog'", "'constant', 'ramp', 'table'"]),
    "substeps-zero": ("JibCobot.fmu", [["substeps", 0]], "set",
                      ["'substeps' = 0 is outside [min, max] = [1, 1000]"]),
    "threshold-above-max": ("JibController.fmu", [["singularity_threshold", 1.5]], "set",
                            ["'singularity_threshold' = 1.5 is outside [min, max] = [1e-06, 0.99] 1"]),
}


@pytest.mark.parametrize("case", sorted(BAD_PARAMETERS), ids=sorted(BAD_PARAMETERS))
def test_invalid_parameter_is_an_error_of_the_call_that_meets_it(native_models, tmp_path, case):
    fmu, values, where, fragments = BAD_PARAMETERS[case]
    actions = ([["instantiate"], ["setup"]] + [["set", *v] for v in values]
               + [["enter"], ["exit"], ["step", 0.0, 0.001]] + END)
    reports = drive(native_models / fmu, tmp_path, actions)
    failing = next(r for r in reports if r["action"][0] == where and r["status"] != OK)
    assert_error_naming(failing, *fragments)
    before = reports[:reports.index(failing)]
    assert all(r["status"] == OK for r in before), statuses(reports)
    assert reports[-1]["status"] == OK  # fmi2FreeInstance
    if where == "set":  # the value was refused, nothing else changed: the run goes on
        assert statuses(reports)[len(values) + 2:] == [OK] * 5
    else:  # the model found it: error phase, no step, no terminate
        assert_error_naming(reports[-3], "fmi2DoStep must not be called in phase 'error'")
        assert reports[-2]["status"] == ERROR


@pytest.mark.parametrize("fmu, name", [("JibCobot.fmu", "steering_rate[1]"),
                                       ("JibController.fmu", "R[1]"),
                                       ("JibController.fmu", "operator_speed")],
                         ids=["plant-steering-rate", "controller-R", "controller-speed"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_input_is_refused_and_the_run_goes_on(native_models, tmp_path, fmu, name, value):
    actions = INITIALIZE + [["step", 0.0, 0.001], ["get", name], ["set", name, value], ["get", name],
                            ["step", 0.001, 0.001]] + END
    reports = drive(native_models / fmu, tmp_path, actions)
    assert_error_naming(reports[6], f"'{name}' = {value}", "not a finite number")
    assert reports[7]["value"] == reports[5]["value"], "the refused value was stored"
    assert statuses(reports) == [OK] * 6 + [ERROR] + [OK] * 4


def test_output_read_after_a_refused_input_is_finite(native_models, tmp_path):
    actions = INITIALIZE + [["set", "R[1]", "nan"], ["get", "steering_rate[1]"], ["step", 0.0, 0.001]] + END
    reports = drive(native_models / "JibController.fmu", tmp_path, actions)
    assert reports[4]["status"] == ERROR
    assert reports[5]["status"] == OK and isinstance(reports[5]["value"], float)
    assert reports[6]["status"] == OK


@pytest.mark.parametrize("setup", [[["instantiate"], ["setup"]], [["instantiate"], ["setup"], ["enter"]]],
                         ids=["before-initialization", "in-initialization-mode"])
def test_do_step_before_exit_initialization_mode_is_an_error(native_models, tmp_path, setup):
    reports = drive(native_models / "JibCobot.fmu", tmp_path, setup + [["step", 0.0, 0.001], ["free"]])
    phase = "instantiated" if len(setup) == 2 else "initialization mode"
    assert_error_naming(reports[len(setup)], f"fmi2DoStep must not be called in phase '{phase}'")
    assert reports[-1]["status"] == OK


@pytest.mark.parametrize("t, h, fragment", [
    (0.002, 0.001, "currentCommunicationPoint = 0.002, but the FMU is at t = 0.001"),
    (0.0, 0.001, "currentCommunicationPoint = 0, but the FMU is at t = 0.001"),
    ("nan", 0.001, "currentCommunicationPoint = nan"),
    (0.001, 0.0, "communicationStepSize = 0; expected a positive finite step"),
    (0.001, -0.001, "communicationStepSize = -0.001"),
    (0.001, "inf", "communicationStepSize = inf"),
    (0.001, "nan", "communicationStepSize = nan"),
], ids=["skipped-point", "repeated-point", "nan-point", "zero-step", "negative-step", "infinite-step",
        "nan-step"])
def test_do_step_checks_the_communication_point_and_the_step(native_models, tmp_path, t, h, fragment):
    actions = INITIALIZE + [["step", 0.0, 0.001], ["step", t, h], ["step", 0.001, 0.001],
                            ["last_successful_time"]] + END
    reports = drive(native_models / "JibController.fmu", tmp_path, actions)
    assert_error_naming(reports[5], fragment, "step refused")
    assert statuses(reports) == [OK] * 5 + [ERROR] + [OK] * 4
    assert reports[7]["value"] == pytest.approx(0.002)


def test_setting_a_fixed_parameter_after_initialization_is_refused(native_models, tmp_path):
    actions = INITIALIZE + [["set", "rho", 2.0], ["get", "rho"], ["step", 0.0, 0.001]] + END
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    assert_error_naming(reports[4], "'rho'", "cannot be set in phase 'step complete'", "value ignored")
    assert reports[5]["value"] == 1.0
    assert statuses(reports)[5:] == [OK] * 4


@pytest.mark.parametrize("name", ["R[1]", "path_length"], ids=["R", "path_length"])
def test_setting_an_output_is_refused_in_every_phase(native_models, tmp_path, name):
    actions = [["instantiate"], ["set", name, 1.0], ["setup"], ["enter"], ["set", name, 1.0], ["exit"],
               ["set", name, 1.0], ["free"]]
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    for index in (1, 4, 6):
        assert_error_naming(reports[index], f"'{name}'")
    assert statuses(reports)[::1] == [OK, ERROR, OK, OK, ERROR, OK, ERROR, OK]


def test_unknown_value_reference_and_wrong_type_are_errors(native_models, tmp_path):
    actions = INITIALIZE + [["get_vr", 9999], ["set_vr", "Real", 9999, 1.0], ["get_vr", 0, "String"],
                            ["set_vr", "Integer", 0, 3], ["step", 0.0, 0.001]] + END
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    from fmpy import read_model_description
    last = len(read_model_description(str(native_models / "JibCobot.fmu")).modelVariables) - 1
    assert_error_naming(reports[4], f"fmi2GetReal: unknown value reference 9999 (valid: 0..{last})")
    assert_error_naming(reports[5], "fmi2SetReal: unknown value reference 9999")
    assert_error_naming(reports[6], "value reference 0 is 'rho', a Real variable, not a String")
    assert_error_naming(reports[7], "value reference 0 is 'rho', a Real variable, not a Integer")
    assert statuses(reports)[8:] == [OK] * 3


def test_calls_out_of_sequence_are_errors(native_models, tmp_path):
    actions = [["instantiate"], ["exit"], ["get", "operator_speed"], ["terminate"], ["setup"], ["enter"],
               ["setup"], ["enter"], ["exit"], ["exit"], ["terminate"], ["terminate"], ["step", 0.0, 0.001],
               ["set", "speed", 2.0], ["free"]]
    reports = drive(native_models / "Operator.fmu", tmp_path, actions)
    assert statuses(reports) == [OK, ERROR, ERROR, ERROR, OK, OK, ERROR, ERROR, OK, ERROR, OK, ERROR,
                                 ERROR, ERROR, OK]
    assert_error_naming(reports[1], "fmi2ExitInitializationMode must not be called in phase 'instantiated'")
    assert_error_naming(reports[2], "fmi2GetReal must not be called in phase 'instantiated'")
    assert_error_naming(reports[6], "fmi2SetupExperiment must not be called in phase 'initialization mode'")
    assert_error_naming(reports[12], "fmi2DoStep must not be called in phase 'terminated'")


def test_reset_recovers_from_an_invalid_parameter(native_models, tmp_path):
    run = [["setup"], ["enter"], ["exit"], ["step", 0.0, 0.001], ["step", 0.001, 0.001],
           ["get", "operator_speed"]]
    actions = ([["instantiate"], ["setup"], ["set", "profile", "jog"], ["enter"], ["exit"], ["reset"]]
               + run + [["terminate"], ["reset"]] + run + END)
    reports = drive(native_models / "Operator.fmu", tmp_path, actions)
    assert reports[4]["status"] == ERROR
    assert statuses(reports[5:]) == [OK] * (len(actions) - 5)
    assert reports[11]["value"] == reports[19]["value"] == 1.0


@pytest.mark.parametrize("location", [
    "file:///nonexistent/cobotfmi/resources", "file:/nonexistent/resources",
    "file://localhost/nonexistent/resources", "unzipped-uri", None, "", "http://example/x",
    "file:///tmp/ä ö/resources"],
    ids=["nonexistent-directory", "file-one-slash", "file-host", "the-fmu's-own", "null", "empty",
         "not-a-file-uri", "non-ascii"])
def test_any_resource_location_is_accepted_because_none_is_needed(native_models, tmp_path, location):
    actions = [["instantiate_raw", {"location": location}], ["setup"], ["enter"], ["exit"],
               ["step", 0.0, 0.001], ["get", "operator_speed"]] + END
    reports = drive(native_models / "Operator.fmu", tmp_path, actions)
    assert reports[0]["value"] is True, reports[0]["log"]
    assert statuses(reports) == [OK] * len(actions)
    assert reports[5]["value"] == 1.0


@pytest.mark.parametrize("options, fragment", [
    ({"guid": "{00000000-0000-0000-0000-000000000000}"}, "does not match this FMU's"),
    ({"type": 7}, "fmuType must be fmi2ModelExchange = 0 or fmi2CoSimulation = 1, got 7"),
    ({"name": None}, "instanceName is NULL"),
], ids=["wrong-guid", "unknown-fmu-type", "null-instance-name"])
def test_unusable_instantiation_returns_null_with_a_message(native_models, tmp_path, options, fragment):
    reports = drive(native_models / "Operator.fmu", tmp_path, [["instantiate_raw", options]])
    assert reports[0]["value"] is False
    assert any(fragment in m for m in errors_in(reports[0])), reports[0]["log"]


def test_null_callbacks_return_null_without_a_crash(native_models, tmp_path):
    reports = drive(native_models / "Operator.fmu", tmp_path, [["instantiate_raw", {"no_callbacks": True}]])
    assert reports[0]["value"] is False


def test_unknown_log_category_is_an_error(native_models, tmp_path):
    actions = [["instantiate"], ["debug_logging", ["logAll", "logStatusError"]],
               ["debug_logging", ["logEverything"]], ["free"]]
    reports = drive(native_models / "Operator.fmu", tmp_path, actions)
    assert statuses(reports) == [OK, OK, ERROR, OK]
    assert_error_naming(reports[2], "unknown log category 'logEverything'")


def test_strings_are_copied_in_and_out(native_models, tmp_path):
    actions = [["instantiate"], ["get", "path_waypoints"], ["setup"],
               ["set", "path_type", "spline"], ["set", "path_waypoints", "0 0; 1 0; 1 1; 0 1"],
               ["set", "path_closed", True], ["enter"], ["get", "path_waypoints"], ["exit"],
               ["get", "path_type"], ["step", 0.0, 0.001], ["get", "path_distance"]] + END
    reports = drive(native_models / "UnicycleController.fmu", tmp_path, actions)
    assert reports[1]["status"] == ERROR  # no getter before initialisation mode
    assert statuses(reports)[2:] == [OK] * (len(actions) - 2)
    assert reports[7]["value"] == "0 0; 1 0; 1 1; 0 1" and reports[9]["value"] == "spline"


MEMORY_CHECK = textwrap.dedent(r'''
    import ctypes, json, sys
    import _ctypes
    import fmpy
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu_path, unzip, cycles, reloads = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    model = read_model_description(fmu_path)
    directory = fmpy.extract(fmu_path, unzip)
    identifier = model.coSimulation.modelIdentifier
    variables = {v.name: v for v in model.modelVariables}

    def rss_kib():
        with open("/proc/self/statm") as handle:
            return int(handle.read().split()[1]) * 4

    def cycle(fmu):
        fmu.instantiate(loggingOn=False)
        fmu.setupExperiment(startTime=0.0)
        fmu.setString([variables["path_type"].valueReference], ["spline"])
        fmu.setString([variables["path_waypoints"].valueReference], ["2 0; 0 2; -2 0; 0 -2"])
        fmu.setBoolean([variables["path_closed"].valueReference], [True])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 0.001)
        state = fmu.getFMUstate()
        blob = fmu.serializeFMUstate(state)
        other = fmu.deSerializeFMUstate(blob)
        fmu.setFMUstate(other)
        fmu.freeFMUstate(state)
        fmu.freeFMUstate(other)
        fmu.reset()
        fmu.fmi2FreeInstance(fmu.component)  # fmpy's freeInstance() also unloads the library

    fmu = FMU2Slave(guid=model.guid, unzipDirectory=directory, modelIdentifier=identifier,
                    instanceName="cycle")
    for _ in range(50):  # warm-up: allocator pools, lazy symbol binding
        cycle(fmu)
    before = rss_kib()
    for _ in range(cycles):
        cycle(fmu)
    after_cycles = rss_kib()
    fmu.freeLibrary()
    for _ in range(reloads):  # dlopen, instantiate, free, dlclose
        other = FMU2Slave(guid=model.guid, unzipDirectory=directory, modelIdentifier=identifier,
                          instanceName="reload")
        cycle(other)
        other.freeLibrary()
        del other
    print(json.dumps({"before": before, "after_cycles": after_cycles, "after_reloads": rss_kib()}))
''')


@pytest.mark.parametrize("name", ["UnicycleController.fmu"])
def test_a_thousand_instantiate_free_cycles_do_not_grow_the_resident_memory(native_models, tmp_path, name):
    process = subprocess.run([sys.executable, "-c", MEMORY_CHECK, str(native_models / name),
                              str(tmp_path / "unzipped"), "1000", "200"], capture_output=True,
                             text=True, timeout=300)
    assert process.returncode == 0, process.stderr[-2000:]
    memory = json.loads(process.stdout.strip().splitlines()[-1])
    growth = memory["after_cycles"] - memory["before"]
    assert growth < 1024, f"1000 cycles grew the resident memory by {growth} KiB"
    assert memory["after_reloads"] - memory["after_cycles"] < 2048, memory
