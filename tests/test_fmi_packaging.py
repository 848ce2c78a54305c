"""Tests of the FMI packaging layer: the cobotfmi.fmi.slavebase framework and
cobotfmi.fmi.packaging.

The demo FMU (tests/fmu_fixtures/cobotfmi_test_demo_integrator.py) is built once
per module.  Scenarios that could crash the interpreter (error paths) run in
subprocesses so that a failure shows up as a test failure, not a dead pytest.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FMU_SRC = ROOT / "fmu_src"
FMI_PACKAGE = FMU_SRC / "cobotfmi" / "fmi"
DEMO_SCRIPT = Path(__file__).resolve().parent / "fmu_fixtures" / "cobotfmi_test_demo_integrator.py"
VENDORED = "cobotfmi_test_demo_fmi"
DOC_TEXT = "Demo integrator FMU.\nx = x0 + integral of u dt; y = x + u * 1 s."

if str(FMU_SRC) not in sys.path:
    sys.path.insert(0, str(FMU_SRC))

from cobotfmi.fmi.packaging import (  # noqa: E402
    FmuBuildError,
    FmuSimulationError,
    VendoringError,
    build_fmu,
    check_model_description,
    probe_runtime_imports,
    simulate_checked,
    vendor_package,
)
from cobotfmi.fmi.slavebase import CobotSlave, Fmi2Status, SlaveError, base_unit_of  # noqa: E402

FMI2_OK, FMI2_DISCARD, FMI2_ERROR = 0, 2, 3


@pytest.fixture(scope="module")
def fmi_runtime(tmp_path_factory) -> Path:
    """A package with just the packaging layer's runtime part (``__init__`` and the
    ``slavebase`` framework).

    The real fmi/ directory also holds the project's slaves, which import ``..core`` and
    therefore only work inside a runtime package that also contains core/.
    """
    root = tmp_path_factory.mktemp("runtime") / "fmi"
    root.mkdir()
    shutil.copy2(FMI_PACKAGE / "__init__.py", root / "__init__.py")
    shutil.copytree(FMI_PACKAGE / "slavebase", root / "slavebase",
                    ignore=shutil.ignore_patterns("__pycache__"))
    return root


@pytest.fixture(scope="module")
def demo_fmu(tmp_path_factory, fmi_runtime) -> Path:
    out = tmp_path_factory.mktemp("fmu")
    return build_fmu(DEMO_SCRIPT, out, packages={VENDORED: fmi_runtime}, documentation=DOC_TEXT)


@pytest.fixture(scope="module")
def model_xml(demo_fmu) -> ET.Element:
    with zipfile.ZipFile(demo_fmu) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


def _variables(root):
    return root.findall("ModelVariables/ScalarVariable")


def _index(root, name) -> int:
    names = [sv.get("name") for sv in _variables(root)]
    return names.index(name) + 1


def _run_python(code: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=timeout
    )


# ---------------------------------------------------------------------------
# The built FMU and its modelDescription.xml
# ---------------------------------------------------------------------------


def test_build_places_fmu_and_passes_fmpy_validation(demo_fmu):
    from fmpy.validation import validate_fmu

    assert demo_fmu.name == "CobotfmiTestDemoIntegrator.fmu"
    assert demo_fmu.is_file()
    assert validate_fmu(str(demo_fmu)) == []
    assert check_model_description(demo_fmu) == []


def test_fmu_contents(demo_fmu):
    with zipfile.ZipFile(demo_fmu) as zf:
        names = set(zf.namelist())
        assert zf.read("resources/slavemodule.txt").decode().strip() == DEMO_SCRIPT.stem
        index_html = zf.read("documentation/index.html").decode("utf-8")
    assert f"resources/{DEMO_SCRIPT.stem}.py" in names
    assert f"resources/{VENDORED}/__init__.py" in names
    assert f"resources/{VENDORED}/slavebase/slave.py" in names
    assert not any("__pycache__" in n for n in names)
    assert "x = x0 + integral of u dt" in index_html and index_html.lstrip().startswith("<!DOCTYPE html>")


def test_every_variable_has_description_and_every_real_a_defined_unit(model_xml):
    units = {u.get("name"): u for u in model_xml.findall("UnitDefinitions/Unit")}
    assert set(units) == {"m", "m/s"}
    assert units["m"].find("BaseUnit").attrib == {"m": "1"}
    assert units["m/s"].find("BaseUnit").attrib == {"m": "1", "s": "-1"}
    # UnitDefinitions must follow CoSimulation (schema order)
    tags = [child.tag for child in model_xml]
    assert tags.index("UnitDefinitions") == tags.index("CoSimulation") + 1
    for sv in _variables(model_xml):
        assert sv.get("description", "").strip(), sv.get("name")
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit") in units, sv.get("name")
    x0 = next(sv for sv in _variables(model_xml) if sv.get("name") == "x0").find("Real")
    assert (x0.get("min"), x0.get("max"), x0.get("unit")) == ("-100", "100", "m")


def test_causality_initial_and_start_attributes(model_xml):
    attrs = {sv.get("name"): sv.attrib for sv in _variables(model_xml)}
    assert "initial" not in attrs["u"]
    assert attrs["x0"]["initial"] == "exact" and attrs["x0"]["variability"] == "fixed"
    for name in ("x", "y", "z[1]", "z[2]", "n_steps"):
        assert attrs[name]["causality"] == "output"
        assert attrs[name]["initial"] == "calculated"
    starts = {sv.get("name"): sv[0].get("start") for sv in _variables(model_xml)}
    assert starts["u"] == "0" and starts["x0"] == "0" and starts["fail"] == "false"
    assert starts["x"] is None and starts["n_steps"] is None


def test_model_structure_outputs_and_initial_unknowns(model_xml):
    i = lambda name: str(_index(model_xml, name))  # noqa: E731
    outputs = {u.get("index"): u.get("dependencies") for u in model_xml.findall("ModelStructure/Outputs/Unknown")}
    assert outputs == {i("x"): "", i("y"): i("u"), i("z[1]"): "", i("z[2]"): "", i("n_steps"): ""}
    initial = {u.get("index"): u.get("dependencies") for u in model_xml.findall("ModelStructure/InitialUnknowns/Unknown")}
    assert initial == {
        i("x"): i("x0"),
        i("y"): " ".join(sorted((i("u"), i("x0")), key=int)),
        i("z[1]"): None,  # attribute absent: may depend on all knowns
        i("z[2]"): None,
        i("n_steps"): "",
    }
    order = [int(u.get("index")) for u in model_xml.findall("ModelStructure/InitialUnknowns/Unknown")]
    assert order == sorted(order)


def test_fmu_state_flags_declared(model_xml):
    cs = model_xml.find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate") == "true" and cs.get("canSerializeFMUstate") == "true"


# ---------------------------------------------------------------------------
# Simulation
# ---------------------------------------------------------------------------


def test_simulation_with_constant_input_integrates_exactly(demo_fmu):
    from fmpy import simulate_fmu

    result = simulate_fmu(
        str(demo_fmu), stop_time=1.0, output_interval=0.1, start_values={"x0": 1.0, "u": 2.0}
    )
    t = result["time"]
    assert t[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(result["x"], 1.0 + 2.0 * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["y"], result["x"] + 2.0 * 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["z[1]"], result["x"], rtol=0, atol=0)
    assert result["n_steps"][-1] == 10


def test_simulation_with_ramp_input_gives_left_riemann_sum(demo_fmu):
    from fmpy import simulate_fmu

    h, stop = 0.01, 1.0
    signal = np.array([(0.0, 0.0), (stop, stop)], dtype=[("time", np.float64), ("u", np.float64)])
    result = simulate_fmu(
        str(demo_fmu), stop_time=stop, output_interval=h, start_values={"x0": 0.5}, input=signal
    )
    n = len(result) - 1
    # fmpy sets u(t_k) = t_k before each step; the FMU holds it over the step
    expected = 0.5 + h * h * n * (n - 1) / 2
    assert result["x"][-1] == pytest.approx(expected, abs=1e-12)
    assert abs(result["x"][-1] - (0.5 + stop**2 / 2)) <= h * stop / 2 + 1e-12


def test_simulate_fmu_truncates_silently_and_simulate_checked_raises(demo_fmu):
    from fmpy import simulate_fmu

    # pythonfmu reports fmi2Terminated=true after the discard, so fmpy just stops
    raw = simulate_fmu(str(demo_fmu), stop_time=1.0, output_interval=0.1, start_values={"fail": True})
    assert raw["time"][-1] == 0.0

    with pytest.raises(FmuSimulationError, match="RuntimeError: integrator failure requested") as info:
        simulate_checked(demo_fmu, stop_time=1.0, output_interval=0.1, start_values={"fail": True})
    assert "stopped at t=0.0 s instead of 1.0 s; 1 error message(s) logged" in str(info.value)
    assert info.value.result["time"][-1] == 0.0

    ok = simulate_checked(demo_fmu, output_interval=0.1, start_values={"u": 1.0})  # stop time from DefaultExperiment
    assert ok["time"][-1] == pytest.approx(1.0) and ok["x"][-1] == pytest.approx(1.0)


def test_fmu_state_get_set_and_serialize(demo_fmu):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(demo_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(str(demo_fmu))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="state_test")
    fmu.instantiate()
    try:
        fmu.setReal([vr["x0"], vr["u"]], [0.0, 1.0])
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t, h = 0.0, 0.1
        for _ in range(5):
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
        saved = fmu.getFMUstate()
        x_saved = fmu.getReal([vr["x"]])[0]
        for _ in range(5):
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
        assert fmu.getReal([vr["x"]])[0] == pytest.approx(1.0)
        assert fmu.getInteger([vr["n_steps"]])[0] == 10

        fmu.setFMUstate(saved)
        assert fmu.getReal([vr["x"]])[0] == x_saved == pytest.approx(0.5)
        assert fmu.getInteger([vr["n_steps"]])[0] == 5

        blob = fmu.serializeFMUstate(saved)
        fmu.doStep(currentCommunicationPoint=0.5, communicationStepSize=h)
        restored = fmu.deSerializeFMUstate(blob)
        fmu.setFMUstate(restored)
        assert fmu.getReal([vr["x"], vr["z[1]"], vr["z[2]"]]) == [x_saved, x_saved, 1.0]
        assert fmu.getInteger([vr["n_steps"]])[0] == 5
        fmu.freeFMUstate(saved)
        fmu.freeFMUstate(restored)
        fmu.terminate()
    finally:
        fmu.freeInstance()


_ERROR_SCENARIO = textwrap.dedent(r"""
    import gc, json, sys
    from ctypes import byref
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException, calloc, free
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    path = sys.argv[1]
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(path)
    logs = []
    def logger(env, instance, status, category, message):
        logs.append([instance.decode(), int(status), (category or b"").decode(), message.decode()])
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))

    def start(name, **reals):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate(loggingOn=True, callbacks=callbacks)
        if reals:
            fmu.setReal([vr[k] for k in reals], list(reals.values()))
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        return fmu

    out = {}
    # 1) exception inside do_step
    fmu = start("failing", u=1.0)
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
    fmu.setBoolean([vr["fail"]], [True])
    try:
        fmu.doStep(currentCommunicationPoint=0.1, communicationStepSize=0.1)
        out["step_status"] = 0
    except FMICallException as exc:
        out["step_status"] = exc.status
    out["x_after_error"] = fmu.getReal([vr["x"]])[0]
    gc.collect()  # with pythonfmu's own error path this frees the instance -> segfault below
    fmu.setBoolean([vr["fail"]], [False])
    try:
        fmu.doStep(currentCommunicationPoint=0.1, communicationStepSize=0.1)
        out["retry_status"] = 0
    except FMICallException as exc:
        out["retry_status"] = exc.status
    fmu.terminate()
    fmu.freeInstance()
    gc.collect()

    # 2) out-of-range parameter: rejected and reported by that set call only; the
    #    instance goes on with the value it had (no error state), its steps are OK
    fmu = start("range", x0=1000.0)
    out["x0_after_bad_set"] = fmu.getReal([vr["x0"]])[0]
    try:
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
        out["range_step_status"] = 0
    except FMICallException as exc:
        out["range_step_status"] = exc.status
    out["range_x_after_step"] = fmu.getReal([vr["x"]])[0]
    fmu.terminate()
    fmu.freeInstance()

    # 3) the process and a fresh instance are still fine
    fmu = start("healthy", u=3.0)
    for k in range(4):
        fmu.doStep(currentCommunicationPoint=0.1 * k, communicationStepSize=0.1)
    out["healthy_x"] = fmu.getReal([vr["x"]])[0]
    fmu.terminate()
    fmu.freeInstance()
    gc.collect()
    out["logs"] = logs
    print("RESULT " + json.dumps(out))
""")


def test_errors_reach_master_as_status_and_log_and_host_survives(demo_fmu):
    proc = _run_python(_ERROR_SCENARIO, str(demo_fmu))
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT "))
    out = json.loads(line[len("RESULT "):])
    logs = out["logs"]

    # exception in do_step -> fmi2Discard (pythonfmu 0.7.0 cannot return fmi2Error) + error log
    assert out["step_status"] == FMI2_DISCARD
    failing = [entry for entry in logs if entry[0] == "failing"]
    errors = [msg for _, status, cat, msg in failing if status == FMI2_ERROR and cat == "logStatusError"]
    assert any(
        "fmi2DoStep(t=0.1, h=0.1) raised RuntimeError: integrator failure requested "
        "(100% intentional, %s %n are literal)" in msg and "Traceback" in msg
        for msg in errors
    ), failing
    assert out["x_after_error"] == pytest.approx(0.1)
    # the instance stays in the error state: later steps are refused, not silently continued
    assert out["retry_status"] == FMI2_DISCARD
    assert any("refused: the instance is in error state" in msg for msg in errors)

    # a refused set is an error of that call only (docs/fmi.md): logged with fmi2Error (which
    # the front library, not installed in this bare FMU, would return from fmi2SetReal),
    # nothing stored, no error state: the first step is OK from the unchanged x0
    assert out["x0_after_bad_set"] == 0.0
    assert out["range_step_status"] == FMI2_OK
    assert out["range_x_after_step"] == 0.0
    range_errors = [msg for name, status, _, msg in logs if name == "range" and status == FMI2_ERROR]
    assert any("'x0' = 1000.0 is outside [min, max] = [-100.0, 100.0] m" in msg for msg in range_errors)
    assert not any("error state" in msg for msg in range_errors), range_errors

    assert out["healthy_x"] == pytest.approx(1.2)
    assert not [entry for entry in logs if entry[0] == "healthy"]


def test_fmu_runs_in_fresh_isolated_interpreter_without_heavy_imports(demo_fmu):
    report = probe_runtime_imports(demo_fmu, stop_time=1.0, step_size=0.1, start_values={"x0": 1.0, "u": 2.0})
    assert report.error is None, report.log
    assert report.clean
    assert report.forbidden_imported == [] and report.attempted == [] and report.baseline == []
    assert report.final_values["x"] == pytest.approx(3.0)
    assert report.final_values["y"] == pytest.approx(5.0)
    files = report.new_modules
    # everything the FMU needs beyond numpy and the standard library comes from its own resources
    for name in ("pythonfmu", f"{VENDORED}.slavebase", DEMO_SCRIPT.stem):
        assert "/resources/" in files[name].replace("\\", "/"), (name, files[name])
    fmpy_side = {"fmpy", "lxml", "numpy", "cython_runtime"}
    shipped = {"pythonfmu", VENDORED, DEMO_SCRIPT.stem}
    unexpected = {
        m.split(".")[0] for m in files
        if m.split(".")[0] not in sys.stdlib_module_names | fmpy_side | shipped and not m.startswith("_")
    }
    assert not unexpected


def test_runtime_import_probe_detects_a_forbidden_import(demo_fmu):
    # negative control: pythonfmu imports uuid when the FMU is loaded, so the probe must see it.
    # (Recording only: a blocked import would make the instantiation fail, and pythonfmu's
    # failed-instantiation path corrupts the heap of the host.)
    report = probe_runtime_imports(demo_fmu, forbidden=("uuid",), block=False, stop_time=0.05, step_size=0.05)
    assert report.error is None and report.returncode == 0
    assert report.attempted[0] == "uuid" and report.forbidden_imported == ["uuid"]
    assert not report.clean


# ---------------------------------------------------------------------------
# CobotSlave in-process (no FMU): registration rules, error path, state
# ---------------------------------------------------------------------------


class _Toy(CobotSlave):
    """Toy slave for in-process tests."""

    fmu_state_attributes = ("buffer", "history")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mode = "ok"
        self.buffer = np.arange(3.0)
        self.history = [1, 2]
        self.add_real("u", "input", None, "rad/s", "angular velocity", start=0.0, min=-1.0, max=1.0)
        self.add_real("k", "parameter", "fixed", "1", "gain", start=2.0)
        self.add_real("out", "output", None, "rad", "output", getter=self._out)
        self.add_real_vector("q", "output", None, "m", "buffer", attr="buffer")

    def _out(self):
        if self.mode == "getter":
            raise ZeroDivisionError("bad getter")
        return self.k * self.u

    def step(self, current_time, step_size):
        if self.mode == "slave_error":
            raise SlaveError("speed limit exceeded, expected |u| <= 1 rad/s")
        if self.mode == "bug":
            raise KeyError("missing")
        if self.mode == "discard":
            return self.discard_step("step too large, retry with h <= 0.01 s")
        self.buffer += step_size
        return None  # None counts as success


def _toy(**kwargs) -> _Toy:
    slave = _Toy(instance_name="toy", **kwargs)
    slave.setup_experiment(0.0, 1.0, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave


def _messages(slave):
    return [(m.status, m.category, m.msg) for m in slave.log_queue]


def test_step_return_values_map_to_ok_and_discard():
    slave = _toy()
    assert slave.do_step(0.0, 0.1) is True
    slave.mode = "discard"
    assert slave.do_step(0.1, 0.1) is False
    assert slave.error_message is None  # discard does not latch
    assert (Fmi2Status.discard, "logStatusDiscard", "step too large, retry with h <= 0.01 s") in _messages(slave)
    slave.mode = "ok"
    assert slave.do_step(0.1, 0.01) is True


def test_slave_error_and_bug_are_logged_and_latched():
    slave = _toy()
    slave.mode = "slave_error"
    assert slave.do_step(0.0, 0.1) is False
    assert slave.error_message == "fmi2DoStep(t=0.0, h=0.1): speed limit exceeded, expected |u| <= 1 rad/s"
    status, category, msg = _messages(slave)[-1]
    assert (status, category) == (Fmi2Status.error, "logStatusError") and "Traceback" not in msg
    slave.mode = "ok"
    assert slave.do_step(0.1, 0.1) is False  # refused while in error state

    other = _toy()
    other.mode = "bug"
    assert other.do_step(0.0, 0.1) is False
    assert other.error_message.startswith("fmi2DoStep(t=0.0, h=0.1) raised KeyError")
    assert "Traceback" in _messages(other)[-1][2]


def test_init_failure_at_fmu_runtime_is_reported_not_raised():
    class FailingInit(CobotSlave):
        """Fails in __init__."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_real("a", "input", None, "m", "a", start=0.0)
            raise RuntimeError("cannot load the cobot geometry")

        def step(self, current_time, step_size):
            return True

    with pytest.raises(RuntimeError, match="geometry"):  # build time / tests: raised
        FailingInit(instance_name="build")
    # FMU runtime (pythonfmu passes logger= and visible=): logged and latched instead
    slave = FailingInit(instance_name="runtime", resources="/nonexistent", logger=0, visible=False)
    assert slave.error_message.startswith("FailingInit.__init__ raised RuntimeError: cannot load the cobot geometry")
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 0.1) is False


def test_log_escapes_percent_for_printf_style_loggers():
    slave = _Toy(instance_name="toy")
    slave.log_info("100% done, %s")
    assert slave.log_queue[-1].msg == "100%% done, %%s"


def test_setters_check_range_phase_and_type():
    """A refused value is logged with fmi2Error and not stored, and none of the call's
    values is; the instance does not enter the error state (an error of that call only,
    as in the native FMUs)."""
    from pythonfmu.enums import Fmi2Status

    def assert_refused(slave, fragment):
        last = slave.log_queue[-1]
        assert last.status == Fmi2Status.error and fragment in last.msg, last.msg
        assert slave.error_message is None

    slave = _Toy(instance_name="toy")
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    slave.set_real([vr["u"]], [5.0])
    assert slave.u == 0.0
    assert_refused(slave, "outside [min, max]")
    slave.set_real([vr["u"]], [math.nan])
    assert slave.u == 0.0
    assert_refused(slave, "'u' = nan is not a finite number")

    slave = _toy()
    slave.set_real([vr["k"]], [3.0])  # fixed parameter after initialization
    assert slave.k == 2.0
    assert_refused(slave, "cannot be set in phase 'step'")

    slave = _toy()
    slave.set_integer([vr["u"]], [1])
    assert_refused(slave, "is a Real, not a Integer")
    slave = _toy()
    slave.set_real([vr["out"]], [1.0])
    assert_refused(slave, "cannot be set")
    slave = _toy()
    slave.set_real([vr["u"], vr["q[2]"]], [0.5, 7.0])
    assert slave.u == 0.0 and slave.buffer[1] == 1.0   # nothing stored
    assert_refused(slave, "'q[2]'")


def test_failing_getter_returns_nan_and_reports():
    slave = _toy()
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    slave.mode = "getter"
    value = slave.get_real([vr["out"], vr["k"]])
    assert math.isnan(value[0]) and value[1] == 2.0
    assert "ZeroDivisionError: bad getter" in slave.error_message


def test_in_memory_and_serialized_state_roundtrip():
    slave = _toy()
    slave.u = 0.25
    slave.do_step(0.0, 0.5)
    state = slave._get_fmu_state()
    blob = _Toy._fmu_state_to_bytes(state)
    buffer_ref = slave.buffer
    slave.do_step(0.5, 0.5)
    slave.u = -0.5
    slave.history.append(3)
    slave._set_fmu_state(state)
    assert slave.u == 0.25 and slave.history == [1, 2]
    np.testing.assert_array_equal(slave.buffer, [0.5, 1.5, 2.5])
    assert slave.buffer is buffer_ref  # restored in place
    slave.do_step(0.5, 0.5)
    slave._set_fmu_state(_Toy._fmu_state_from_bytes(blob))
    np.testing.assert_array_equal(slave.buffer, [0.5, 1.5, 2.5])
    assert slave.buffer.dtype == np.float64 and slave.error_message is None

    slave._set_fmu_state(_Toy._fmu_state_from_bytes(b"not json"))
    assert "deserialization failed" in slave.error_message
    slave._set_fmu_state(state)  # the error latch is part of the state: restoring a healthy state clears it
    assert slave.error_message is None and slave.do_step(0.5, 0.5) is True


def test_state_requires_opt_in():
    class Stateless(CobotSlave):
        """No state."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_real("a", "output", None, "m", "a", start=1.0, initial="exact")

        def step(self, current_time, step_size):
            return True

    slave = Stateless(instance_name="s")
    root = slave.to_xml()
    assert root.find("CoSimulation").get("canGetAndSetFMUstate") == "false"
    slave._get_fmu_state()
    assert "does not support FMU state" in slave.error_message


def test_registration_errors_name_the_problem():
    class Probe(CobotSlave):
        """Registration probe."""

        def step(self, current_time, step_size):
            return True

    slave = Probe(instance_name="p")
    slave.v = 0.0
    with pytest.raises(ValueError, match="unit must be a non-empty string"):
        slave.add_real("v", "input", None, "", "velocity")
    with pytest.raises(ValueError, match="description must be a non-empty string"):
        slave.add_real("v", "input", None, "m/s", " ")
    with pytest.raises(ValueError, match="has a start value but initial='calculated'"):
        slave.add_real("w", "output", None, "m", "w", start=1.0)
    with pytest.raises(ValueError, match="cannot have variability 'continuous'"):
        slave.add_integer("n", "output", "continuous", "count", getter=lambda: 0)
    with pytest.raises(ValueError, match="is not allowed by FMI 2.0"):
        slave.add_real("p", "parameter", "continuous", "m", "p", start=0.0)
    with pytest.raises(ValueError, match="depends_on is only meaningful for outputs"):
        slave.add_real("v", "input", None, "m/s", "velocity", depends_on=("x",))
    with pytest.raises(ValueError, match="attribute self.missing does not exist"):
        slave.add_real("missing", "input", None, "m", "missing")
    slave.add_real("v", "input", None, "m/s", "velocity")
    with pytest.raises(ValueError, match="already registered"):
        slave.add_real("v", "input", None, "m/s", "velocity")

    slave.add_real("g", "parameter", None, "1", "gain", start=1.0)
    slave.add_real("o", "output", None, "m", "out", getter=lambda: 0.0, depends_on=("g",))
    with pytest.raises(ValueError, match=r"o: depends_on lists 'g' \(causality=parameter"):
        slave.to_xml()
    slave.set_dependencies("o", depends_on=("v",), initial_depends_on=("nope",))
    with pytest.raises(ValueError, match="dependency 'nope' is not a registered variable"):
        slave.to_xml()
    slave.set_dependencies("o", initial_depends_on=("g", "v"))
    structure = slave.to_xml().find("ModelStructure")
    assert structure.find("Outputs/Unknown").get("dependencies") == "1"
    assert structure.find("InitialUnknowns/Unknown").get("dependencies") == "1 2"

    slave.start_too_big = 5.0
    slave.add_real("start_too_big", "parameter", None, "m", "p", max=1.0)
    with pytest.raises(ValueError, match="outside \\[min, max\\]"):
        slave.to_xml()


def test_entry_points_cannot_be_overridden():
    with pytest.raises(TypeError, match="overrides do_step"):

        class Bad(CobotSlave):  # noqa: F841
            def do_step(self, current_time, step_size):
                return True

    with pytest.raises(TypeError, match="overrides log"):

        class BadLog(CobotSlave):  # noqa: F841
            def log(self, msg, status=Fmi2Status.ok, category=None, debug=None):
                pass


def test_register_variable_bypass_is_rejected_at_xml_time():
    from pythonfmu import Real

    class Raw(CobotSlave):
        """Raw registration."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.a = 0.0
            self.register_variable(Real("a", causality=__import__("pythonfmu").Fmi2Causality.input))

        def step(self, current_time, step_size):
            return True

    with pytest.raises(ValueError, match="registered with register_variable"):
        Raw(instance_name="r").to_xml()


@pytest.mark.parametrize(
    "unit, expected",
    [
        ("m", ({"m": 1}, 1.0)),
        ("rad", ({"rad": 1}, 1.0)),
        ("s", ({"s": 1}, 1.0)),
        ("m/s", ({"m": 1, "s": -1}, 1.0)),
        ("rad/s", ({"rad": 1, "s": -1}, 1.0)),
        ("1", ({}, 1.0)),
        ("m/s2", ({"m": 1, "s": -2}, 1.0)),
        ("N.m/rad", ({"kg": 1, "m": 2, "s": -2, "rad": -1}, 1.0)),
        ("kg/(m.s2)", ({"kg": 1, "m": -1, "s": -2}, 1.0)),
        ("deg", ({"rad": 1}, math.pi / 180)),
        ("furlong/fortnight", None),
        ("m/s.kg", None),
    ],
)
def test_base_unit_of(unit, expected):
    assert base_unit_of(unit) == expected


def test_unknown_unit_is_declared_without_base_unit():
    class Odd(CobotSlave):
        """Odd unit."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_real("a", "parameter", None, "furlong", "distance", start=1.0)
            self.add_real("b", "parameter", None, "1", "ratio", start=1.0)

        def step(self, current_time, step_size):
            return True

    units = {u.get("name"): u for u in Odd(instance_name="o").to_xml().findall("UnitDefinitions/Unit")}
    assert units["furlong"].find("BaseUnit") is None
    assert units["1"].find("BaseUnit").attrib == {}


# ---------------------------------------------------------------------------
# packaging helpers
# ---------------------------------------------------------------------------


def test_vendor_package_copies_under_new_name(tmp_path):
    src = tmp_path / "srcpkg_for_vendor_test"
    (src / "sub").mkdir(parents=True)
    (src / "mod.py").write_text("from .sub import helper\nVALUE = helper.X\n")
    (src / "sub" / "helper.py").write_text("X = 42\n")
    (src / "__pycache__").mkdir()
    (src / "__pycache__" / "junk.pyc").write_bytes(b"\0")
    dest = vendor_package(src, "cobotfmi_test_vendored_pkg", tmp_path / "out")
    assert dest == tmp_path / "out" / "cobotfmi_test_vendored_pkg"
    assert (dest / "__init__.py").is_file()  # namespace package made regular
    assert not (dest / "__pycache__").exists()
    check = "import sys; sys.path.insert(0, sys.argv[1]); import cobotfmi_test_vendored_pkg.mod as m; print(m.VALUE)"
    assert _run_python(check, str(dest.parent)).stdout.strip() == "42"
    with pytest.raises(VendoringError, match="already exists"):
        vendor_package(src, "cobotfmi_test_vendored_pkg", tmp_path / "out")
    vendor_package(src, "cobotfmi_test_vendored_pkg", tmp_path / "out", overwrite=True)


def test_vendor_package_rejects_absolute_self_imports_and_bad_names(fmi_runtime, tmp_path):
    src = tmp_path / "selfimp"
    src.mkdir()
    (src / "__init__.py").write_text("")
    (src / "a.py").write_text("import os\nfrom selfimp.b import thing\n")
    with pytest.raises(VendoringError, match=r"a.py:2: import of 'selfimp.b'"):
        vendor_package(src, "cobotfmi_test_selfimp", tmp_path / "out")
    with pytest.raises(VendoringError, match="plain identifier"):
        vendor_package(fmi_runtime, "not-valid", tmp_path / "out")
    with pytest.raises(VendoringError, match="already importable"):
        vendor_package(fmi_runtime, "json", tmp_path / "out")


def test_vendor_package_rejects_relative_imports_above_the_root(tmp_path):
    src = tmp_path / "leaky"
    (src / "sub").mkdir(parents=True)
    (src / "__init__.py").write_text("")
    (src / "sub" / "__init__.py").write_text("from .. import sibling\n")  # fine: stays inside leaky
    (src / "sub" / "deep.py").write_text("from ...outside import thing\n")
    with pytest.raises(VendoringError, match=r"deep.py:1: relative import '...outside' leaves the package"):
        vendor_package(src, "cobotfmi_test_leaky", tmp_path / "out")


def test_runtime_root_with_core_and_fmi_can_be_vendored(tmp_path):
    # the layout cobotfmi.fmi.build ships: core/ and fmi/ side by side, "from ..core" inside fmi/
    root = tmp_path / "runtime_stage"
    shutil.copytree(FMU_SRC / "cobotfmi" / "core", root / "core")
    (root / "fmi").mkdir()
    (root / "__init__.py").write_text("")
    (root / "fmi" / "__init__.py").write_text("")
    (root / "fmi" / "uses_core.py").write_text("from ..core import errors\nfrom .slavebase import CobotSlave\n")
    shutil.copytree(FMI_PACKAGE / "slavebase", root / "fmi" / "slavebase",
                    ignore=shutil.ignore_patterns("__pycache__"))
    dest = vendor_package(root, "cobotfmi_test_runtime_copy", tmp_path / "out")
    check = ("import sys; sys.path.insert(0, sys.argv[1]); import cobotfmi_test_runtime_copy.fmi.uses_core as m; "
             "print(m.errors.__name__, sorted(k for k in sys.modules if k.split('.')[0] in ('sympy', 'scipy')))")
    assert _run_python(check, str(dest.parent)).stdout.split() == ["cobotfmi_test_runtime_copy.core.errors", "[]"]


def test_build_rejects_colliding_module_name(tmp_path):
    script = tmp_path / "json.py"
    script.write_text("")
    with pytest.raises(FmuBuildError, match="collides with an importable module"):
        build_fmu(script, tmp_path / "out")


def test_build_reports_slave_errors_clearly(fmi_runtime, tmp_path):
    script = tmp_path / "cobotfmi_test_broken_slave.py"
    script.write_text(textwrap.dedent(f"""
        from {VENDORED}.slavebase import CobotSlave

        class CobotfmiTestBrokenSlave(CobotSlave):
            \"\"\"Declares an illegal dependency.\"\"\"

            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.add_real("k", "parameter", None, "1", "gain", start=1.0)
                self.add_real("y", "output", None, "m", "out", getter=lambda: 0.0, depends_on=("k",))

            def step(self, current_time, step_size):
                return True
    """))
    with pytest.raises(FmuBuildError) as info:
        build_fmu(script, tmp_path / "out", packages={VENDORED: fmi_runtime}, documentation="broken")
    assert "y: depends_on lists 'k' (causality=parameter" in str(info.value)
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_rebuild_after_loading_the_fmu_in_this_process(demo_fmu, fmi_runtime, tmp_path):
    # simulating demo_fmu in-process leaves its modules in sys.modules / its resources on
    # sys.path; that is the FMU's own copy and must not count as a name collision
    from fmpy import simulate_fmu

    simulate_fmu(str(demo_fmu), stop_time=0.02, output_interval=0.01)
    assert DEMO_SCRIPT.stem in sys.modules
    rebuilt = build_fmu(DEMO_SCRIPT, tmp_path, packages={VENDORED: fmi_runtime}, documentation=DOC_TEXT)
    assert rebuilt.is_file()


def test_project_files_are_importable_at_build_time_and_runtime(fmi_runtime, tmp_path):
    helper = tmp_path / "cobotfmi_test_helper_constants.py"
    helper.write_text("GAIN = 3.0\n")
    script = tmp_path / "cobotfmi_test_gain_slave.py"
    script.write_text(textwrap.dedent(f"""
        from {VENDORED}.slavebase import CobotSlave
        from cobotfmi_test_helper_constants import GAIN

        class CobotfmiTestGainSlave(CobotSlave):
            \"\"\"Multiplies its input by a constant from a project file.\"\"\"

            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.u = 0.0
                self.add_real("u", "input", None, "N", "force", start=0.0)
                self.add_real("y", "output", None, "N", "amplified force", getter=lambda: GAIN * self.u,
                              depends_on=("u",))

            def step(self, current_time, step_size):
                return True
    """))
    fmu = build_fmu(script, tmp_path / "out", project_files=[helper], packages={VENDORED: fmi_runtime},
                    documentation="gain")
    with zipfile.ZipFile(fmu) as zf:
        assert "resources/cobotfmi_test_helper_constants.py" in zf.namelist()
        root = ET.fromstring(zf.read("modelDescription.xml"))
    assert root.find("UnitDefinitions/Unit").find("BaseUnit").attrib == {"kg": "1", "m": "1", "s": "-2"}
    result = simulate_checked(fmu, stop_time=0.1, output_interval=0.05, start_values={"u": 2.0})
    assert result["y"][-1] == pytest.approx(6.0)


_LIVE_INSTANCES = textwrap.dedent(r"""
    import gc, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(sys.argv[1])
    unzipdir = extract(sys.argv[1])
    fmus = []
    for i in range(4):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"i{i}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
        fmus.append(fmu)
        gc.collect()
    values = [fmu.getReal([0])[0] for fmu in fmus]
    for fmu in fmus:
        fmu.terminate()
        fmu.freeInstance()
    gc.collect()
    print("VALUES", values)
""")


def test_slave_script_without_functions_survives_repeated_instantiation(fmi_runtime, tmp_path):
    # pythonfmu's findClass Py_DECREFs the borrowed module dict of the slave script on every
    # fmi2Instantiate; a script without functions of its own then segfaulted (measured: 3 of 3
    # runs without CobotSlave's compensation, 0 of 3 with it)
    base = tmp_path / "cobotfmi_test_bare_base.py"
    base.write_text(textwrap.dedent(f"""
        from {VENDORED}.slavebase import CobotSlave

        class BareBase(CobotSlave):
            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.add_real("x", "output", None, "m", "constant output", start=1.0, initial="exact")

            def step(self, current_time, step_size):
                return True
    """))
    script = tmp_path / "cobotfmi_test_bare_slave.py"
    script.write_text('from cobotfmi_test_bare_base import BareBase\n\n\n'
                      'class CobotfmiTestBareSlave(BareBase):\n    """Bare slave."""\n')
    fmu = build_fmu(script, tmp_path / "out", project_files=[base], packages={VENDORED: fmi_runtime},
                    documentation="bare")
    proc = subprocess.run([sys.executable, "-I", "-c", _LIVE_INSTANCES, str(fmu)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert "VALUES [1.0, 1.0, 1.0, 1.0]" in proc.stdout


def test_documentation_folder_requires_index_html(fmi_runtime, tmp_path):
    (tmp_path / "doc").mkdir()
    (tmp_path / "doc" / "readme.txt").write_text("x")
    with pytest.raises(FmuBuildError, match="has no index.html"):
        build_fmu(DEMO_SCRIPT, tmp_path / "out", packages={VENDORED: fmi_runtime}, documentation=tmp_path / "doc")
