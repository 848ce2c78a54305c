"""The native Cobot FMUs as FMI 2.0 model exchange: the same plant, a tool's own solver.

* Every Cobot FMU declares ModelExchange next to CoSimulation; fmpy's validation and
  the FMI compliance checker (fmuCheck, FMI Library) pass it in model exchange.
* Under fmpy's simulate_fmu (CVode, relative tolerance 1e-10) the model-exchange plant
  agrees with the co-simulation plant (RK4, 1 ms) driven by the same inputs to the
  co-simulation plant's stated 1e-6 length units per length unit travelled.
* Its derivatives are core.loop.motion_rates, to 1e-14.
* The jib's boom axis is a state event, at the time of the closed form.
* Misuse in model exchange is fmi2Error with a message naming the call.
"""

import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.validation import validate_fmu

from cobotfmi.cobots import JIB, SCOOTER, UNICYCLE
from cobotfmi.core.loop import motion_rates
from native_fmi_support import native_models  # noqa: F401  (session fixture)
from native_fmi_support import ERROR, OK, drive, errors_in, load_cart, ROOT

CART = load_cart()[0]
FMU_CHECK = ROOT.parent.parent / "shared" / "tools" / "fmuCheck.linux64"
if not FMU_CHECK.is_file():
    FMU_CHECK = Path("/work/shared/tools/fmuCheck.linux64")

#: FMU -> (architecture, start values: constant inputs and a start, stop time in s)
RUNS = {
    "JibCobot.fmu": (JIB, {"operator_speed": 0.3, "steering_rate[1]": 0.2}, 3.0),
    "UnicycleCobot.fmu": (UNICYCLE, {"operator_speed": 0.5, "steering_rate[1]": 0.4}, 4.0),
    "ScooterCobot.fmu": (SCOOTER, {"operator_speed": 0.4, "steering_rate[1]": 0.1,
                                   "steering_rate[2]": 0.1, "steering_rate[3]": 0.1}, 3.0),
    "TwoWheelCartCobot.fmu": (CART, {"operator_speed": 0.4, "steering_rate[1]": 0.15,
                                     "steering_rate[2]": 0.15}, 3.0),
}
STATED = 1e-6   # the plant's stated error, length units per length unit travelled


def outputs_of(model):
    return [v.name for v in model.modelVariables if v.causality == "output"]


@pytest.mark.parametrize("name", sorted(RUNS))
def test_cobot_fmu_declares_both_kinds_and_passes_fmpy_validation(native_models, name):
    model = read_model_description(str(native_models / name))
    assert model.coSimulation is not None and model.modelExchange is not None
    assert model.modelExchange.modelIdentifier == model.coSimulation.modelIdentifier
    states = [d.variable.derivative.name for d in model.derivatives]
    architecture = RUNS[name][0]
    n, p = architecture.maps().TASK_DIMENSION, len(architecture.maps().CVTS)
    assert states == [f"R[{k}]" for k in range(1, n + 1)] + [f"phi[{i}]" for i in range(1, p + 1)] \
        + ["path_length"]
    assert model.numberOfEventIndicators == 2 * max(len(architecture.domain), 1)
    assert validate_fmu(str(native_models / name)) == []


@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("name", sorted(RUNS))
def test_fmu_compliance_checker_is_clean(native_models, tmp_path, name, kind):
    if not FMU_CHECK.is_file():
        pytest.skip(f"the FMI compliance checker is not at {FMU_CHECK}")
    result = subprocess.run([str(FMU_CHECK), "-k", kind, "-h", "1e-3", "-s", "2", "-o",
                             str(tmp_path / "out.csv"), str(native_models / name)],
                            capture_output=True, text=True, timeout=300, cwd=tmp_path)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text[-3000:]
    assert "FMU reported:\n\t0 warning(s) and error(s)" in text, text[-3000:]
    assert "0 Warning(s)\n\t0 Error(s)" in text, text[-3000:]


@pytest.mark.parametrize("name", sorted(RUNS))
def test_model_exchange_under_cvode_agrees_with_the_cosimulation_plant(native_models, name):
    _, start, stop = RUNS[name]
    fmu = str(native_models / name)
    model = read_model_description(fmu)
    columns = [c for c in outputs_of(model) if c.startswith(("R[", "phi[", "T[")) or c == "path_length"]
    me = simulate_fmu(fmu, fmi_type="ModelExchange", stop_time=stop, start_values=start,
                      relative_tolerance=1e-10, output_interval=0.01, output=columns)
    cs = simulate_fmu(fmu, fmi_type="CoSimulation", stop_time=stop, start_values=start,
                      step_size=1e-3, output_interval=1e-3, output=columns)
    cs = cs[::10]
    assert len(me) == len(cs) and np.allclose(me["time"], cs["time"], atol=1e-9)
    travelled = cs["path_length"][-1]
    assert travelled > 0.5
    R = [c for c in columns if c.startswith("R[")]
    difference = max(np.max(np.abs(me[c] - cs[c])) for c in R)
    print(f"{name}: |R_ME - R_CS| <= {difference:.2e} over {travelled:.3f} length units")
    assert difference <= STATED * travelled
    for c in columns:   # phi is exact in both (linear in t), T and path_length follow R
        assert np.max(np.abs(me[c] - cs[c])) <= 1e-5, c


def _logger(messages):
    def log(environment, instance, status, category, message):
        messages.append((status, (message or b"").decode(errors="replace")))
    return fmi2CallbackLoggerTYPE(log)


class ModelExchangeInstance:
    """An FMU2Model instantiated, initialised and in continuous-time mode."""

    def __init__(self, fmu, directory, start=()):
        self.model = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.model.modelVariables}
        self.messages = []
        unzipped = fmpy.extract(str(fmu), str(directory))
        self.fmu = FMU2Model(guid=self.model.guid, unzipDirectory=unzipped,
                             modelIdentifier=self.model.modelExchange.modelIdentifier,
                             instanceName="me")
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = _logger(self.messages)
        self.callbacks.allocateMemory = fmpy.fmi2.fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmpy.fmi2.fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)
        for name, value in dict(start).items():
            self.fmu.setReal([self.vr[name]], [value])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.fmu.newDiscreteStates()
        self.fmu.enterContinuousTimeMode()
        self.nx = self.model.numberOfContinuousStates

    def get(self, *names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def set_states(self, x):
        x = np.ascontiguousarray(x, dtype=float)
        self.fmu.setContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), len(x))

    def derivatives(self):
        dx = np.zeros(self.nx)
        self.fmu.getDerivatives(dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), self.nx)
        return dx


@pytest.mark.parametrize("name", sorted(RUNS))
def test_derivatives_are_the_core_motion_rates(native_models, tmp_path, name, rng):
    architecture, start, _ = RUNS[name]
    kinematics = architecture.kinematics()
    n, p = architecture.maps().TASK_DIMENSION, len(architecture.maps().CVTS)
    instance = ModelExchangeInstance(native_models / name, tmp_path / "me", start)
    T0 = instance.get(*[f"T[{k}]" for k in range(1, n + 1)])
    rates = np.array([start.get(f"steering_rate[{i}]", 0.0) for i in range(1, p + 1)])
    s_dot = start["operator_speed"]
    R0 = instance.get(*[f"R[{k}]" for k in range(1, n + 1)])
    worst = 0.0
    for _ in range(50):
        R = R0 + rng.uniform(-0.05, 0.05, n)
        phi = rng.uniform(-math.pi, math.pi, p) * 0.05
        instance.set_states(np.concatenate([R, phi, [0.25]]))
        dx = instance.derivatives()
        R_dot, phi_dot, estimate = motion_rates(kinematics, R, phi, T0, rates, s_dot)
        expected = np.concatenate([R_dot, phi_dot, [abs(s_dot)]])
        worst = max(worst, float(np.max(np.abs(dx - expected))))
        # the outputs at that state agree with the same derivatives and tangent
        T = instance.get(*[f"T[{k}]" for k in range(1, n + 1)])
        assert np.allclose(T, estimate.T, rtol=0, atol=1e-14)
        assert np.allclose(instance.get(*[f"R_dot[{k}]" for k in range(1, n + 1)]), R_dot, atol=1e-14)
    instance.fmu.terminate()
    instance.fmu.freeInstance()
    assert worst <= 1e-14, worst


def test_the_jib_reaching_its_boom_axis_is_a_state_event_at_the_closed_form_time(native_models):
    """Heading straight at the axis from r = 1 m at 0.5 m/s, the margin r^2 reaches the
    edge 1e-12 at r = 1e-6 m: t = (1 - 1e-6)/0.5 s. The run ends there with fmi2Error
    from fmi2NewDiscreteStates (the event), the co-simulation plant's message."""
    kinematics = JIB.kinematics()
    phi0 = float(kinematics.steering_angles(np.array([1.0, 0.0]), np.array([-1.0, 0.0]))[0])
    messages = []
    with pytest.raises(Exception, match="fmi2NewDiscreteStates failed"):
        simulate_fmu(str(native_models / "JibCobot.fmu"), fmi_type="ModelExchange", stop_time=3.0,
                     start_values={"operator_speed": 0.5, "phi_start[1]": phi0},
                     relative_tolerance=1e-10, output_interval=0.01,
                     logger=lambda *args: messages.append(args[-1].decode()))
    event = [m for m in messages if "reached the edge of the domain" in m]
    assert event and "boom axis" in event[0], messages
    t_event = float(event[0].split("at t = ")[1].split(" s:")[0])
    print(f"axis event at t = {t_event!r} s, closed form {(1 - 1e-6) / 0.5!r} s")
    assert abs(t_event - (1 - 1e-6) / 0.5) <= 1e-6


def test_model_exchange_fmu_state_restores_the_run(native_models, tmp_path):
    start = RUNS["JibCobot.fmu"][1]
    instance = ModelExchangeInstance(native_models / "JibCobot.fmu", tmp_path / "me", start)
    fmu = instance.fmu
    x = np.array([0.9, 0.1, 0.05, 0.2])
    instance.set_states(x)
    fmu.setTime(0.5)
    state = fmu.getFMUstate()
    before = instance.derivatives(), instance.get("T[1]", "T[2]", "q[1]", "path_length")
    instance.set_states(np.array([0.5, 0.5, 1.0, 0.7]))
    fmu.setTime(1.5)
    fmu.setFMUstate(state)
    after = instance.derivatives(), instance.get("T[1]", "T[2]", "q[1]", "path_length")
    blob = fmu.serializeFMUstate(state)
    fmu.freeFMUstate(state)
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    again = instance.derivatives()
    fmu.freeFMUstate(restored)
    fmu.terminate()
    fmu.freeInstance()
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])
    assert np.array_equal(before[0], again)


# -- misuse: the same rules as co-simulation, in the model-exchange phases ---------------


def assert_error_naming(report, *fragments):
    assert report["status"] == ERROR, f"{report['action']} returned {report['status']}: {report['log']}"
    messages = errors_in(report)
    for fragment in fragments:
        assert any(fragment in m for m in messages), f"{fragment!r} not in {messages}"


ME_INITIALIZE = [["instantiate_me"], ["setup"], ["enter"], ["exit"], ["new_discrete_states"],
                 ["enter_continuous"]]


def test_do_step_on_a_model_exchange_instance_is_an_error(native_models, tmp_path):
    reports = drive(native_models / "JibCobot.fmu", tmp_path,
                    ME_INITIALIZE + [["step", 0.0, 0.001], ["get", "R[1]"], ["terminate"], ["free"]])
    assert_error_naming(reports[6], "fmi2DoStep must not be called in phase 'continuous-time mode'")
    assert [r["status"] for r in reports[7:]] == [OK, OK, OK]


def test_model_exchange_calls_on_a_cosimulation_instance_are_errors(native_models, tmp_path):
    actions = [["instantiate"], ["setup"], ["enter"], ["get_states"], ["exit"], ["enter_event_mode"],
               ["derivatives"], ["step", 0.0, 0.001], ["free"]]
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    for i in (3, 5, 6):
        assert_error_naming(reports[i], "is a model-exchange function", "co-simulation")
    assert [reports[i]["status"] for i in (4, 7, 8)] == [OK, OK, OK]


def test_model_exchange_calls_out_of_sequence_are_errors(native_models, tmp_path):
    actions = [["instantiate_me"], ["setup"], ["enter"], ["exit"], ["set_states", [1.0, 0.0, 0.0, 0.0]],
               ["completed_step"], ["enter_continuous"], ["new_discrete_states"], ["terminate"], ["free"]]
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    assert_error_naming(reports[4], "fmi2SetContinuousStates must not be called in phase 'event mode'")
    assert_error_naming(reports[5], "fmi2CompletedIntegratorStep must not be called in phase 'event mode'")
    assert reports[6]["status"] == OK
    assert_error_naming(reports[7], "fmi2NewDiscreteStates must not be called in phase 'continuous-time mode'")
    assert [r["status"] for r in reports[8:]] == [OK, OK]


@pytest.mark.parametrize("states, fragment", [
    ([1.0, 0.0, 0.0], "x has 3 elements; this FMU has 4"),
    ([1.0, "nan", 0.0, 0.0], "x[1] = nan is not a finite number; states ignored"),
], ids=["wrong-length", "nan"])
def test_bad_continuous_states_are_refused_and_the_run_goes_on(native_models, tmp_path, states, fragment):
    actions = ME_INITIALIZE + [["set_states", states], ["get_states"], ["derivatives"], ["terminate"],
                               ["free"]]
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    assert_error_naming(reports[6], fragment)
    assert reports[7]["status"] == OK and reports[7]["value"][:2] == [1.0, 0.0]
    assert [r["status"] for r in reports[8:]] == [OK, OK, OK]


@pytest.mark.parametrize("name, value", [("steering_rate[1]", "nan"), ("operator_speed", "inf")])
def test_non_finite_input_is_refused_in_continuous_time_mode(native_models, tmp_path, name, value):
    actions = ME_INITIALIZE + [["set", name, value], ["derivatives"], ["terminate"], ["free"]]
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    assert_error_naming(reports[6], f"'{name}' = {value}", "not a finite number")
    assert [r["status"] for r in reports[7:]] == [OK, OK, OK]


def test_fixed_parameter_after_initialization_and_outputs_are_refused(native_models, tmp_path):
    actions = ME_INITIALIZE + [["set", "rho", 2.0], ["set", "R[1]", 2.0], ["enter_event_mode"],
                               ["set", "rho", 2.0], ["terminate"], ["free"]]
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    assert_error_naming(reports[6], "'rho'", "cannot be set in phase 'continuous-time mode'")
    assert_error_naming(reports[7], "'R[1]'")
    assert_error_naming(reports[9], "'rho'", "cannot be set in phase 'event mode'")


@pytest.mark.parametrize("values, fragments", [
    ([["rho", -1.0]], ["'rho' = -1 is outside [min, max]"]),
    ([["drive", "force"]], ["drive = 'force' is available in co-simulation only"]),
    ([["noise_R[1]", 0.01]], ["sensor noise is drawn per communication step"]),
], ids=["rho-negative", "force-drive", "noise"])
def test_bad_setups_are_errors_of_the_call_that_meets_them(native_models, tmp_path, values, fragments):
    actions = ([["instantiate_me"], ["setup"]] + [["set", *v] for v in values]
               + [["enter"], ["exit"], ["new_discrete_states"], ["free"]])
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    failing = next(r for r in reports if r["status"] != OK)
    assert_error_naming(failing, *fragments)
    assert reports[-1]["status"] == OK


# -- the controller: s_p, s_p' as continuous states, the steering law without hold -------

CONTROLLERS = {"JibController.fmu": JIB, "UnicycleController.fmu": UNICYCLE,
               "ScooterController.fmu": SCOOTER, "TwoWheelCartController.fmu": CART}


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_controller_fmu_declares_both_kinds_and_passes_fmpy_validation(native_models, name):
    model = read_model_description(str(native_models / name))
    assert model.coSimulation is not None and model.modelExchange is not None
    assert [d.variable.derivative.name for d in model.derivatives] == ["s_p", "s_p_prime"]
    assert model.numberOfEventIndicators == 0
    assert validate_fmu(str(native_models / name)) == []


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_fmu_compliance_checker_is_clean_on_the_controller(native_models, tmp_path, kind):
    if not FMU_CHECK.is_file():
        pytest.skip(f"the FMI compliance checker is not at {FMU_CHECK}")
    result = subprocess.run([str(FMU_CHECK), "-k", kind, "-h", "1e-3", "-s", "2", "-o",
                             str(tmp_path / "out.csv"), str(native_models / "JibController.fmu")],
                            capture_output=True, text=True, timeout=300, cwd=tmp_path)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text[-3000:]
    assert "FMU reported:\n\t0 warning(s) and error(s)" in text, text[-3000:]
    assert "0 Warning(s)\n\t0 Error(s)" in text, text[-3000:]


@pytest.mark.parametrize("path_type", ["line", "circle"])
def test_model_exchange_controller_is_the_limit_of_the_cosimulation_one(native_models, path_type):
    """Inputs R, phi, s_dot held (set at every step): the co-simulation controller holds
    s_p'' over each step, so it differs from the model-exchange one by O(h); the
    difference falls tenfold with the step (first order) toward the model-exchange run."""
    fmu = str(native_models / "JibController.fmu")
    values = {"R[1]": 1.0, "R[2]": 0.05, "phi[1]": -0.9, "operator_speed": 0.3}
    inputs = np.array([(0.0, *values.values()), (2.0, *values.values())],
                      dtype=[("time", float)] + [(k, float) for k in values])
    start = {**values, "path_type": path_type}
    columns = ["s_p", "s_p_prime", "steering_rate[1]"]
    me = simulate_fmu(fmu, fmi_type="ModelExchange", stop_time=2.0, start_values=start, input=inputs,
                      relative_tolerance=1e-10, output_interval=0.5, output=columns)
    errors = []
    for h in (1e-3, 1e-4):
        cs = simulate_fmu(fmu, fmi_type="CoSimulation", stop_time=2.0, start_values=start, input=inputs,
                          step_size=h, output_interval=h, output=columns)[::int(round(0.5 / h))]
        assert len(cs) == len(me)
        errors.append(max(float(np.max(np.abs(me[c] - cs[c]))) for c in columns))
    print(f"{path_type}: |CS - ME| = {errors[0]:.2e} at h = 1 ms, {errors[1]:.2e} at 0.1 ms")
    assert errors[0] < 0.05 and 7.0 < errors[0] / errors[1] < 13.0


def test_controller_modes_other_than_path_are_refused_in_model_exchange(native_models, tmp_path):
    actions = [["instantiate_me"], ["setup"], ["set", "mode", "free"], ["enter"], ["exit"], ["free"]]
    reports = drive(native_models / "UnicycleController.fmu", tmp_path, actions)
    assert_error_naming(reports[4], "mode = 'free' is available in co-simulation only")
    assert reports[5]["status"] == OK


# -- the Operator: outputs of time, time events at the profile's breakpoints ----------------


def test_operator_declares_both_kinds_and_passes_fmpy_validation(native_models):
    model = read_model_description(str(native_models / "Operator.fmu"))
    assert model.coSimulation is not None and model.modelExchange is not None
    assert model.derivatives == [] and model.numberOfEventIndicators == 0
    assert validate_fmu(str(native_models / "Operator.fmu")) == []


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_fmu_compliance_checker_is_clean_on_the_operator(native_models, tmp_path, kind):
    if not FMU_CHECK.is_file():
        pytest.skip(f"the FMI compliance checker is not at {FMU_CHECK}")
    result = subprocess.run([str(FMU_CHECK), "-k", kind, "-h", "1e-3", "-s", "2", "-o",
                             str(tmp_path / "out.csv"), str(native_models / "Operator.fmu")],
                            capture_output=True, text=True, timeout=300, cwd=tmp_path)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text[-3000:]
    assert "0 Warning(s)\n\t0 Error(s)" in text, text[-3000:]


@pytest.mark.parametrize("start", [
    {"profile": "table", "table_times": "0 0.37 1.13", "table_speeds": "0 0.5 0.1"},
    {"profile": "ramp", "ramp_peak_time": 0.37, "ramp_end_time": 1.13},
], ids=["table", "ramp"])
def test_operator_breakpoints_are_time_events_and_the_speeds_those_of_cosimulation(native_models, start):
    fmu = str(native_models / "Operator.fmu")
    me = simulate_fmu(fmu, fmi_type="ModelExchange", stop_time=2.0, start_values=start,
                      output_interval=0.25, output=["operator_speed"])
    times = list(me["time"])
    assert times.count(0.37) == 2 and times.count(1.13) == 2   # before and after each event
    cs = simulate_fmu(fmu, fmi_type="CoSimulation", stop_time=2.0, start_values=start,
                      step_size=0.01, output_interval=0.01, output=["operator_speed"])
    at = {round(t, 9): v for t, v in zip(cs["time"], cs["operator_speed"])}
    for t, v in zip(me["time"], me["operator_speed"]):
        assert v == pytest.approx(at[round(t, 9)], abs=1e-15), t
