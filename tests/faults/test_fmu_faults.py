"""A hostile host and a sloppy one against the FMUs: no crash, no silent acceptance.

Every case (issue 10, "FMUs") runs in its own process (``fmu_driver.py``) with a
timeout, so that a crash fails the case instead of killing pytest; it asserts on the
exit code, the FMI status of each call and the log text. ``CASES`` is also run by
``before_after.py`` to measure the table of issue 10 on other builds of the FMUs.

What is checked where: the FMUs' front library (``fmu_src/cobotfmi/fmi/
instantiate_guard.c``) checks fmi2Instantiate's arguments, the call sequence, the
communication points, the FMU states' owners and lifetimes and the strings; the slave
base class (``fmi/slavebase``) everything about values.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

DRIVER = Path(__file__).with_name("fmu_driver.py")
sys.path.insert(0, str(Path(__file__).parents[1] / "native"))
from native_fmi_support import native_models  # noqa: E402,F401  (session fixture)

#: the cases the native FMUs (cobotfmi.native) do not pass yet, and why
NATIVE_GAPS: dict = {}
#: message fragments are those of the pythonfmu FMUs' front library and slaves; for the
#: native FMUs a case asserts the statuses, values and that an error was logged
LOOSE = {"on": False}
OK, DISCARD, ERROR = 0, 2, 3
RUN = [["setup"], ["enter"], ["exit"], ["step", 0.0, 0.001], ["step", 0.001, 0.001]]
START = [["instantiate"]] + RUN


def drive(models, tmp_path, fmus, actions, subdirs=None, timeout=300):
    """Run ``actions`` in a fresh process; return (exit code, reports, stderr)."""
    spec = {"fmus": {key: str(Path(models) / name) for key, name in fmus.items()},
            "unzip": str(tmp_path), "subdirs": subdirs or {}, "actions": actions}
    done = subprocess.run([sys.executable, str(DRIVER), json.dumps(spec)], capture_output=True,
                          text=True, timeout=timeout)
    reports = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    return done.returncode, reports, done.stderr


def errors(report):
    return [message for status, message in report["log"] if status >= ERROR]


def refused(report, *fragments):
    """The call returned fmi2Error and said why."""
    messages = errors(report)
    fragments = () if LOOSE["on"] else fragments
    return report["status"] == ERROR and any(all(f in m for f in fragments) for m in messages)


def instantiation_refused(report, *fragments):
    fragments = () if LOOSE["on"] else fragments
    return report["value"] is False and any(all(f in m for f in fragments) for m in errors(report))


@pytest.fixture(params=["pythonfmu", "native"])
def backend(request):
    """(backend name, directory of its FMUs)."""
    name = request.param
    models = request.getfixturevalue("fmus" if name == "pythonfmu" else "native_models")
    return name, Path(models)


def expect_native_gap(backend, case):
    if backend[0] == "native" and case in NATIVE_GAPS:
        pytest.xfail(f"native FMUs: {NATIVE_GAPS[case]}")


def runs_cleanly(reports):
    return all(r["status"] in (None, OK) and not errors(r) for r in reports)


#: steering angle of the jib at R = (1.0005, 0) m whose allowed direction is T = (-1, 0)
JIB_RADIALLY_INWARDS = -0.9553166181245093

#: case -> (FMUs by key, actions, unzip subdirectories, check of the reports)
CASES = {
    "resource-uri-file-single-slash": (
        {"a": "JibCobot.fmu"}, [["instantiate", {"location": "file:{resources}"}]] + RUN, None,
        lambda r: r[0]["value"] is True and runs_cleanly(r)),
    "resource-uri-file-localhost": (
        {"a": "JibCobot.fmu"}, [["instantiate", {"location": "file://localhost{resources}"}]] + RUN, None,
        lambda r: r[0]["value"] is True and runs_cleanly(r)),
    "unzipped-under-non-ascii-directory": (
        {"a": "JibCobot.fmu"}, START, {"a": "José/Ünïcode"},
        lambda r: r[0]["value"] is True and runs_cleanly(r)),
    "unzipped-under-percent-directory": (
        {"a": "JibCobot.fmu"}, START, {"a": "100% sure %41"},
        lambda r: r[0]["value"] is True and runs_cleanly(r)),
    "null-instance-name": (
        {"a": "JibCobot.fmu"}, [["instantiate", {"name": None}]], None,
        lambda r: instantiation_refused(r[0], "instanceName is NULL")),
    "wrong-guid": (
        {"a": "JibCobot.fmu"}, [["instantiate", {"guid": "{00000000-0000-0000-0000-000000000000}"}]], None,
        lambda r: instantiation_refused(r[0], "fmuGUID does not match", "00000000")),
    "empty-guid": (
        {"a": "JibCobot.fmu"}, [["instantiate", {"guid": ""}]], None,
        lambda r: instantiation_refused(r[0], "fmuGUID does not match")),
    # fmi2ModelExchange: refused by an FMU that declares co-simulation only (the pythonfmu
    # ones), accepted without an error by one that declares <ModelExchange> (the native ones)
    "model-exchange-request": (
        {"a": "JibCobot.fmu"}, [["declares", "ModelExchange"], ["instantiate", {"type": 0}]], None,
        lambda r: (r[1]["value"] is True and not errors(r[1])) if r[0]["value"]
        else instantiation_refused(r[1], "fmuType is not fmi2CoSimulation")),
    "unknown-fmu-type": (
        {"a": "JibCobot.fmu"}, [["instantiate", {"type": 2}]], None,
        lambda r: instantiation_refused(r[0], "fmuType is not fmi2CoSimulation")),
    "set-fmu-state-null": (
        {"a": "JibCobot.fmu"}, START + [["set_state", None], ["step", 0.002, 0.001]], None,
        lambda r: refused(r[6], "fmi2SetFMUstate", "NULL") and r[7]["status"] == OK),
    "set-string-not-utf8": (
        {"a": "Operator.fmu"}, [["instantiate"], ["set_string_bytes", "profile", "ff6a6f67"]] + RUN, None,
        lambda r: refused(r[1], "fmi2SetString", "not UTF-8") and runs_cleanly(r[2:])),
    "negative-step": (
        {"a": "JibCobot.fmu"}, [["instantiate"], ["set", "operator_speed", 1.0]] + RUN
        + [["get", "path_length"], ["step", 0.002, -0.001], ["get", "path_length"]], None,
        lambda r: refused(r[8], "communicationStepSize = -0.001", "> 0")
        and r[9]["value"] == r[7]["value"] > 0),
    "nan-step": (
        {"a": "JibCobot.fmu"}, START + [["step", 0.002, "nan"]], None,
        lambda r: refused(r[6], "communicationStepSize = nan")),
    "communication-point-jumps-forwards": (
        {"a": "JibCobot.fmu"}, START + [["step", 0.5, 0.001]], None,
        lambda r: refused(r[6], "currentCommunicationPoint = 0.5", "ended at 0.002")),
    "communication-point-jumps-backwards": (
        {"a": "JibCobot.fmu"}, START + [["step", 0.0, 0.001]], None,
        lambda r: refused(r[6], "currentCommunicationPoint = 0", "ended at 0.002")),
    "enter-initialization-mode-while-stepping": (
        {"a": "JibCobot.fmu"}, [["instantiate"], ["set", "operator_speed", 1.0]] + RUN
        + [["get", "path_length"], ["enter"], ["get", "path_length"], ["step", 0.002, 0.001]], None,
        lambda r: refused(r[8], "fmi2EnterInitializationMode", "phase 'step'")
        and r[9]["value"] == r[7]["value"] > 0 and r[10]["status"] == OK),
    "state-of-unicycle-restored-into-jib": (
        {"u": "UnicycleCobot.fmu", "j": "JibCobot.fmu"},
        START + [["get_state", "s"], ["serialize", "s"], ["use", "j"]] + START
        + [["deserialize", "t", "s"], ["get", "R[1]"], ["step", 0.002, 0.001]], None,
        lambda r: refused(r[15], "fmi2DeSerializeFMUstate", "another FMU") and r[17]["status"] == OK),
    "in-memory-state-of-another-instance": (
        {"u": "UnicycleCobot.fmu", "j": "JibCobot.fmu"},
        START + [["get_state", "s"], ["use", "j"]] + START + [["set_state", "s"]], None,
        lambda r: refused(r[14], "fmi2SetFMUstate", "not a state of this instance")),
    "serialize-freed-state": (
        {"a": "JibCobot.fmu"}, START + [["get_state", "s"], ["free_state", "s"], ["serialize", "s"]], None,
        lambda r: r[7]["status"] == OK and refused(r[8], "freed")),
    "error-status-from-the-failing-call": (
        {"a": "JibCobot.fmu"}, START + [["set", "rho", 2.0]], None,
        lambda r: refused(r[6], "'rho'", "cannot be set in phase 'step'")),
    "error-message-with-logging-off": (
        {"a": "JibCobot.fmu"}, [["instantiate", {"logging": 0}]] + RUN + [["set", "rho", 2.0]], None,
        lambda r: refused(r[6], "'rho'", "cannot be set")),
    "null-component": (
        {"a": "JibCobot.fmu"}, START + [["step_null_component"], ["step", 0.002, 0.001]], None,
        lambda r: r[6]["status"] == ERROR and r[7]["status"] == OK),
    "null-value-arrays": (
        {"a": "JibCobot.fmu"}, START + [["set_null_array"], ["step", 0.002, 0.001]], None,
        lambda r: refused(r[6], "fmi2SetReal", "NULL") and r[7]["status"] == OK),
    "steering-rate-1e9": (
        {"a": "UnicycleCobot.fmu"}, [["instantiate"], ["set", "steering_rate[1]", 1e9],
                                     ["set", "operator_speed", 1.0]] + RUN, None,
        lambda r: refused(r[6], "steering rates up to 1e+09 rad/s", "more than 10000",
                          "at most 1e-07 s")),
    "operator-speed-1e6": (
        {"a": "JibCobot.fmu"}, [["instantiate"], ["set", "operator_speed", 1e6]] + RUN, None,
        lambda r: refused(r[5], "operator_speed = 1e+06 m/s", "Runge-Kutta substeps")),
    "operator-speed-1e300": (
        {"a": "JibCobot.fmu"}, [["instantiate"], ["set", "operator_speed", 1e300]] + RUN, None,
        lambda r: refused(r[5], "operator_speed = 1e+300 m/s", "Runge-Kutta substeps")
        and not any("dependent" in m for m in errors(r[5]))),
    "jib-crosses-its-axis-between-samples": (
        {"a": "JibCobot.fmu"}, [["instantiate"], ["set", "R_start[1]", 1.0005],
                                ["set", "phi_start[1]", JIB_RADIALLY_INWARDS],
                                ["set", "operator_speed", 1.0], ["setup"], ["enter"], ["exit"],
                                ["steps", 0.0, 0.001, 1500], ["get", "R[1]"]], None,
        lambda r: refused(r[7], "JibCobot at t = 1 s", "boom axis P (r = 0)")
        and 0 < r[8]["value"] < 0.001),
}


@pytest.mark.parametrize("case", sorted(CASES), ids=sorted(CASES))
def test_fmu_fault(backend, tmp_path, case):
    keys, actions, subdirs, check = CASES[case]
    code, reports, stderr = drive(backend[1], tmp_path, keys, actions, subdirs)
    assert code == 0, f"host exited with {code}: {stderr[-2000:]}"
    assert len(reports) == len(actions), reports
    LOOSE["on"] = backend[0] == "native"
    try:
        passed = check(reports)
    finally:
        LOOSE["on"] = False
    if not passed:
        expect_native_gap(backend, case)
    assert passed, json.dumps(reports, indent=1)[-4000:]


def test_fmu_state_into_an_existing_state_reuses_it(backend, tmp_path):
    """20,000 fmi2GetFMUstate into one state grew the baseline by 43 MB (2.2 kB a call);
    here 2,000 calls may grow the process by less than 0.5 MB."""
    code, reports, stderr = drive(backend[1], tmp_path, {"a": "JibCobot.fmu"},
                                  START + [["repeat", "get_state", 200], ["repeat", "get_state", 2000]])
    assert code == 0, stderr[-2000:]
    status, growth = reports[-1]["status"], reports[-1]["value"]
    assert status == OK and growth["rss_kb"] < 500, growth


def test_instantiate_free_cycles_keep_memory_and_sys_path(backend, tmp_path):
    """3,000 cycles grew the baseline by ~4 kB and one sys.path entry each; here 300
    cycles (after 30 to warm up) add no sys.path entry and less than 0.3 MB."""
    code, reports, stderr = drive(backend[1], tmp_path, {"a": "Operator.fmu"},
                                  [["repeat", "cycle", 30], ["repeat", "cycle", 300]])
    assert code == 0, stderr[-2000:]
    status, growth = reports[-1]["status"], reports[-1]["value"]
    assert status == OK and growth["sys_path"] == 0 and growth["rss_kb"] < 300, growth


def test_every_fmu_has_a_default_experiment_of_the_scenarios(backend):
    from fmpy import read_model_description

    from cobotfmi.fmi.build import DEFAULT_STEP_SIZE, default_stop_time
    from cobotfmi.scenarios import SCENARIOS
    durations = {s.architecture.name: s.duration for s in SCENARIOS.values()}
    for fmu in sorted(backend[1].glob("*.fmu")):
        experiment = read_model_description(str(fmu)).defaultExperiment
        assert experiment is not None, fmu.name
        name = fmu.stem.replace("Cobot", "").replace("Controller", "")
        assert (float(experiment.startTime), float(experiment.stepSize)) == (0.0, DEFAULT_STEP_SIZE)
        assert float(experiment.stopTime) == default_stop_time(next(
            (s.architecture for s in SCENARIOS.values() if s.architecture.name == name), None))
        if name in durations:
            assert float(experiment.stopTime) >= durations[name], fmu.name


@pytest.mark.parametrize("inputs", [(2.0, 1.0), (40.0, 0.3), (0.0, 5.0)],
                         ids=["turning", "turning-fast", "straight-fast"])
def test_plant_answer_does_not_depend_on_the_communication_step(backend, tmp_path, inputs):
    """The stated tolerance (CobotPlantSlave): R after 1 s differs between steps of 1 ms,
    0.1 s and 0.25 s by less than 1e-6 m per metre travelled (the baseline: 1.8e-5 m at
    2 rad/s and 1 m/s)."""
    rate, speed = inputs
    finals = []
    for h, count in ((0.001, 1000), (0.1, 10), (0.25, 4)):
        actions = [["instantiate"], ["set", "steering_rate[1]", rate],
                   ["set", "operator_speed", speed], ["setup"], ["enter"], ["exit"],
                   ["steps", 0.0, h, count], ["get", "R[1]"], ["get", "R[2]"]]
        code, reports, stderr = drive(backend[1], tmp_path / str(h), {"a": "UnicycleCobot.fmu"},
                                      actions)
        assert code == 0 and reports[6]["status"] == OK, (stderr[-2000:], reports[6])
        finals.append((reports[7]["value"], reports[8]["value"]))
    travelled = speed * 1.0
    spread = max(abs(a - b) for final in finals[1:] for a, b in zip(final, finals[0]))
    if not spread < 1e-6 * travelled:
        expect_native_gap(backend, "communication-step-independence")
    assert spread < 1e-6 * travelled, (finals, spread)


MASTER_RUN = r'''
import dataclasses, sys, tempfile
from cobotfmi.cosim import run_system, scenario_system
from cobotfmi.scenarios import SCENARIOS
print("unzipping under", tempfile.gettempdir())
system = scenario_system(SCENARIOS["jib-line"], 0.001, 0.01, sys.argv[1])
result = run_system(dataclasses.replace(system, stop_time=0.05))
print("rows", len(result))
'''


def test_project_master_runs_with_a_non_ascii_temporary_directory(fmus, tmp_path):
    """The baseline's master died with SIGSEGV (exit 139), without a message, when
    TMPDIR held a non-ASCII character or a %: pythonfmu got the percent-encoded URI."""
    temporary = tmp_path / "José 100%"
    temporary.mkdir()
    done = subprocess.run([sys.executable, "-c", MASTER_RUN, str(fmus)], capture_output=True,
                          text=True, timeout=300, env={**os.environ, "TMPDIR": str(temporary)})
    assert done.returncode == 0, done.stderr[-2000:]
    assert "José 100%" in done.stdout and "rows 6" in done.stdout, done.stdout
