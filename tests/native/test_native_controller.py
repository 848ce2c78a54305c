"""The C controller and plant (cobot_controller.c, cobot_plant.c) against the Python core.

Outer-loop gains from poles (and the pole errors); controller commands at random inputs
for every cobot and path type, with the singularity bound, the steering-rate limit,
reversals and the wheel agreement of redundant cobots (1e-12); the Jacobi prediction; the
plant's integrator with substeps; and a whole closed loop of 2000 steps of controller
and plant in C against the same loop of the Python components, for every paper scenario
and the cart example (the slip scenarios with the integral loop's state z and the plant's
sideslip), plus one with reversals and a steering-rate limit (1e-9 on R, phi, s_p, s_p'
and the steering rates).
"""

import dataclasses
import re
import math

import numpy as np
import pytest

from cobotfmi.core.components import SteeringComponent, CobotComponent
from cobotfmi.core.controller import PathFollowingLaw, gains_from_poles
from cobotfmi.core.errors import ControllerDesignError
from cobotfmi.core.loop import SteeringLaw
from cobotfmi.core.paths import make_path
from cobotfmi.scenarios import SCENARIOS
from native_core_build import NativeError, compiler, library, project_conftest
from parity import RELATIVE
from shared_builds import run_directory

_shared = project_conftest()
ARCHITECTURES, CART_MODULE, random_unit = _shared.ARCHITECTURES, _shared.CART_MODULE, _shared.random_unit

pytestmark = pytest.mark.skipif(compiler() is None,
                                reason="no C compiler (gcc or cc) on PATH: the native runtime "
                                       "cannot be compiled")

#: per-call agreement with the numpy controller, relative to max(1, |value|) (tests/parity.py)
CALL_TOLERANCE = RELATIVE
LOOP_TOLERANCE = 1e-9


def native_for(architecture, tmp_path_factory):
    return library(architecture, run_directory(tmp_path_factory) / "native-core")


def close(actual, expected, what, tolerance=CALL_TOLERANCE):
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    scale = np.maximum(1.0, np.abs(expected))
    error = np.max(np.abs(actual - expected) / scale) if actual.size else 0.0
    assert error <= tolerance, f"{what}: relative difference {error:.3g}\nC  {actual}\nPy {expected}"


def paths_for(n):
    """One path of every type the task dimension allows (core/paths.make_path specs)."""
    specs = [{"type": "line", "point": [0.2] * n, "direction": [1.0] + [0.5] * (n - 1)},
             {"type": "circle", "center": [0.1] * n, "radius": 1.3},
             {"type": "spline", "closed": True,
              "waypoints": [[2.0, 0.0] + [0.0] * (n - 2), [0.0, 1.5] + [0.5] * (n - 2),
                            [-2.0, 0.0] + [1.0] * (n - 2), [0.0, -1.5] + [0.5] * (n - 2)]}]
    if n >= 3:
        specs.append({"type": "helix", "center": [0.0] * n, "radius": 1.0, "rise_per_radian": 0.5})
    return specs


@pytest.mark.parametrize("poles", [(-2.0, -2.0), (-1.0, -3.0), (-3.0, -1.0), (-1 + 2j, -1 - 2j),
                                   (-1 - 2j, -1 + 2j), (-0.5, -40.0)])
def test_gains_from_poles_agree(poles, tmp_path_factory):
    native = native_for(ARCHITECTURES["jib"][0], tmp_path_factory)
    assert native.gains(poles) == gains_from_poles(poles)


@pytest.mark.parametrize("poles, message", [
    ((1.0, -2.0), r"open left half-plane .* got \[1\]"),
    ((-1 + 1j, -2 - 1j), "conjugate pair"),
    ((-1 + 1j, -1.0), "conjugate pair"),
    ((math.nan, -1.0), "finite"),
    ((0.0, 0.0), r"open left half-plane .* got \[0, 0\]")])
def test_bad_poles_are_reported(poles, message, tmp_path_factory):
    native = native_for(ARCHITECTURES["jib"][0], tmp_path_factory)
    with pytest.raises(ControllerDesignError):
        gains_from_poles(poles)
    with pytest.raises(NativeError, match=message):
        native.gains(poles)


def python_component(kin, spec, s_p0, s_p_prime0, limit=math.inf, threshold=0.05, gain=10.0):
    path = make_path(spec, kin.task_dimension)
    steering = SteeringLaw(kin, PathFollowingLaw(path, singularity_threshold=threshold),
                                  gain, limit)
    return SteeringComponent(steering, s_p0, s_p_prime0)


def compare_outputs(native, c, component, what):
    out = native.controller_output(c)
    expected = component.output
    # s_p'' = -(T . w) / c with c = T . T_p (bounded below by the threshold): M^-1 amplifies
    # the rounding of T . w by 1 / |c|, and kappa N, s_p'' and the steering rates carry it
    c_used = max(abs(expected.command.singularity_margin),
                 component.steering.path_following.singularity_threshold)
    conditioned = CALL_TOLERANCE * max(1.0, 1.0 / c_used)
    close(out["rates"], expected.steering_rates, f"{what}: steering rates", conditioned)
    close(out["T"], expected.T, f"{what}: T")
    close(out["kN"], expected.command.kN, f"{what}: kappa N", conditioned)
    close(out["R_p"], expected.command.R_p, f"{what}: R_p")
    close(out["dR"], expected.command.dR, f"{what}: dR")
    close([out["s_p_ddot"], out["progress_ratio_rate"]],
          [expected.command.s_p_ddot, expected.progress_ratio_rate], f"{what}: s_p''", conditioned)
    close([out["margin"], out["disagreement"]],
          [expected.command.singularity_margin, expected.disagreement], f"{what}: scalars")
    assert (out["limited"], out["rate_limited"]) == (expected.command.limited, expected.rate_limited), what
    return out


@pytest.mark.parametrize("name", sorted(ARCHITECTURES))
def test_controller_commands_agree_at_random_inputs(name, tmp_path_factory):
    """Every path type; forward and backward; with and without the rate limit; T nearly
    perpendicular to T_p (the singularity bound) on some trials."""
    architecture, sampler = ARCHITECTURES[name]
    kin = architecture.kinematics()
    native = native_for(architecture, tmp_path_factory)
    ckin = native.kinematics()
    rng = np.random.default_rng(17)
    limited = {"command": 0, "rate": 0}
    for spec in paths_for(kin.task_dimension):
        path = native.path(spec)
        for trial in range(12):
            R = sampler(rng)
            phi = kin.steering_angles(R, random_unit(rng, kin.task_dimension)) + rng.normal(scale=0.05, size=kin.cvt_count)
            s_dot = rng.uniform(-1.5, 1.5)
            s_p0, s_p_prime0 = rng.uniform(0.0, 3.0), rng.uniform(0.3, 1.5)
            limit = 0.8 if trial % 3 == 0 else math.inf
            threshold = 0.9 if trial % 4 == 1 else 0.05
            component = python_component(kin, spec, s_p0, s_p_prime0, limit, threshold)
            c = native.controller(ckin, path, threshold=threshold, limit=limit,
                                  is_helix=spec["type"] == "helix", s_p0=s_p0, s_p_prime0=s_p_prime0)
            component.set_inputs(R, phi, s_dot)
            component.initialize()
            native.controller_set_inputs(c, R, phi, s_dot)
            native.controller_initialize(c)
            out = compare_outputs(native, c, component, f"{spec['type']} trial {trial}")
            limited["command"] += out["limited"]
            limited["rate"] += out["rate_limited"]
    assert limited["command"] and limited["rate"], f"the bounds were never exercised: {limited}"


@pytest.mark.parametrize("name", sorted(ARCHITECTURES))
def test_initial_state_advance_and_jacobi_prediction_agree(name, tmp_path_factory):
    """Default initial state (closest point, T . T_p), three steps with held rates, the
    prediction of the inputs at the end of the last step, and the path distance."""
    architecture, sampler = ARCHITECTURES[name]
    kin = architecture.kinematics()
    native = native_for(architecture, tmp_path_factory)
    ckin = native.kinematics()
    rng = np.random.default_rng(23)
    spec = paths_for(kin.task_dimension)[-1]
    path = native.path(spec)
    R = sampler(rng)
    phi = kin.steering_angles(R, random_unit(rng, kin.task_dimension))
    component = python_component(kin, spec, None, None)
    c = native.controller(ckin, path, is_helix=spec["type"] == "helix")
    component.set_inputs(R, phi, 0.7)
    component.initialize()
    native.controller_set_inputs(c, R, phi, 0.7)
    native.controller_initialize(c)
    for step in range(3):
        state = native.controller_state(c)
        close([state["s_p"], state["s_p_prime"], state["path_distance"]],
              [component.s_p, component.progress_ratio, component.path_distance()], f"state {step}")
        out = compare_outputs(native, c, component, f"step {step}")
        held = out["rates"] * 0.9
        component.advance(0.01, held)
        native.controller_advance(c, 0.01, held)
        assert native.controller_predict(c) is component.predict_inputs() is True
        assert native.controller_predict(c) is component.predict_inputs() is False
        compare_outputs(native, c, component, f"prediction {step}")


@pytest.mark.parametrize("name", sorted(ARCHITECTURES))
@pytest.mark.parametrize("substeps", [1, 3])
def test_plant_steps_agree(name, substeps, tmp_path_factory):
    architecture, sampler = ARCHITECTURES[name]
    kin = architecture.kinematics()
    native = native_for(architecture, tmp_path_factory)
    ckin = native.kinematics()
    rng = np.random.default_rng(29)
    R0 = sampler(rng)
    phi0 = kin.steering_angles(R0, random_unit(rng, kin.task_dimension))
    plant = CobotComponent(kin, R0, phi0, substeps)
    cplant = native.plant(ckin, R0, phi0, substeps)
    for step in range(20):
        rates, s_dot = rng.normal(scale=0.5, size=kin.cvt_count), rng.uniform(-1.0, 1.0)
        plant.set_inputs(rates, s_dot)
        plant.advance(0.02)
        native.plant_step(cplant, rates, s_dot, 0.02)
        state = native.plant_state(cplant)
        for key in ("R", "phi", "T", "q", "u"):
            close(state[key], getattr(plant, key), f"step {step}: {key}", 1e-11)
        close(state["disagreement"], plant.disagreement, f"step {step}: disagreement", 1e-11)


def test_plant_errors_are_reported(tmp_path_factory):
    jib, _ = ARCHITECTURES["jib"]
    native = native_for(jib, tmp_path_factory)
    ckin = native.kinematics()
    with pytest.raises(NativeError, match="is singular"):
        native.plant(ckin, [0.0, 0.0], [0.0])
    with pytest.raises(NativeError, match="substeps must be a positive integer, got 0"):
        native.plant(ckin, [1.0, 0.0], [0.0], substeps=0)
    plant = native.plant(ckin, [1.0, 0.0], [0.0])
    with pytest.raises(NativeError, match="plant input steering_rate must be finite"):
        native.plant_step(plant, [math.nan], 1.0, 0.01)
    with pytest.raises(NativeError, match="plant input operator_speed must be finite"):
        native.plant_step(plant, [0.0], math.inf, 0.01)


# -- the whole closed loop -------------------------------------------------------------------

def loop_scenarios():
    scenarios = dict(SCENARIOS)
    scenarios.update(CART_MODULE.SCENARIOS)
    reversing = dataclasses.replace(
        SCENARIOS["jib-circle"], name="jib-circle-reversing", steering_rate_limit=1.5,
        operator={"type": "table", "times": [0.0, 3.0, 4.0, 7.0, 8.0],
                  "speeds": [1.0, 1.0, -0.8, -0.8, 1.2]})
    scenarios[reversing.name] = reversing
    return scenarios


LOOP_SCENARIOS = loop_scenarios()


def python_loop(built, steps, h):
    """The same loop as h_closed_loop in native_core_harness.c, with the Python components."""
    controller, plant, operator = built.components()
    speeds, rows = [], []
    for _ in range(steps):
        s_dot = operator.speed
        speeds.append(s_dot)
        controller.set_inputs(plant.R, plant.phi, s_dot)
        rates = controller.output.steering_rates.copy()
        plant.set_inputs(rates, s_dot)
        controller.advance(h, rates)
        plant.advance(h)
        operator.advance(h)
        rows.append([*plant.R, *plant.phi, controller.s_p, controller.progress_ratio, *rates])
    return np.array(speeds), np.array(rows)


@pytest.mark.parametrize("name", sorted(LOOP_SCENARIOS))
def test_closed_loop_of_2000_steps_agrees(name, tmp_path_factory):
    scenario = LOOP_SCENARIOS[name]
    built = scenario.build()
    kin = built.kinematics
    steps, h = 2000, 0.005
    speeds, expected = python_loop(built, steps, h)
    native = native_for(scenario.architecture, tmp_path_factory)
    parameters = [kin.parameters[i] for i in range(len(kin.parameters))]
    ckin = native.kinematics(parameters if parameters else None)
    path = native.path(scenario.path)
    c = native.controller(ckin, path, poles=scenario.poles, threshold=scenario.singularity_threshold,
                          agreement_gain=scenario.agreement_gain, limit=scenario.steering_rate_limit,
                          is_helix=scenario.path["type"] == "helix", s_p0=scenario.s_p0,
                          s_p_prime0=scenario.s_p_prime0, outer_loop=scenario.outer_loop)
    # the plant perturbation: the slip scenarios' sideslip (no sensor noise, no creep here)
    disturbance = built.perturbation and built.perturbation.disturbance()
    assert disturbance is None or (disturbance.sensor_noise is None
                                   and getattr(disturbance, "creep_stiffness", None) is None), name
    sideslip = None if disturbance is None else disturbance.sideslip
    plant = native.plant(ckin, built.R0, built.phi0 if sideslip is None else built.phi0 + sideslip)
    state = native.plant_state(plant)
    reported = state["phi"] if sideslip is None else state["phi"] - sideslip
    native.controller_set_inputs(c, state["R"], reported, speeds[0])
    native.controller_initialize(c)
    initial = native.controller_state(c)
    close([initial["s_p"], initial["s_p_prime"]], [built.s_p0, built.s_p_prime0], "initial state")
    trace, _ = native.closed_loop(c, plant, speeds, h, sideslip)
    n, p = kin.task_dimension, kin.cvt_count
    columns = {"R": slice(0, n), "phi": slice(n, n + p), "s_p": slice(n + p, n + p + 1),
               "s_p_prime": slice(n + p + 1, n + p + 2), "steering rates": slice(n + p + 2, None)}
    for what, columns_of in columns.items():
        error = np.max(np.abs(trace[:, columns_of] - expected[:, columns_of]))
        assert error <= LOOP_TOLERANCE, f"{name}: {what} differs by up to {error:.3g}"
    # the loop did something: the cobot moved along the path
    assert np.max(np.abs(expected[-1, :n] - built.R0)) > 0.1


# -- the role models behind model.h: errors as fmi2Error with a message naming the variable --

@pytest.fixture(scope="module")
def jib_native_fmus(tmp_path_factory):
    """JibController.fmu and JibCobot.fmu, native (built with native-fmi's build)."""
    from cobotfmi.native.build import build_native_fmu
    directory = tmp_path_factory.mktemp("native-jib")
    jib = ARCHITECTURES["jib"][0]
    return {role: build_native_fmu(role, directory, jib, validate=False) for role in ("controller", "cobot")}


def run_native(fmu_path, directory, parameters=(), inputs=(), steps=0):
    """Instantiate in-process (a native FMU needs no Python), set parameters, initialise,
    step; returns (the first FMI call that failed or None, the logged messages)."""
    import fmpy
    from fmpy import read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    model = read_model_description(str(fmu_path))
    variables = {v.name: v for v in model.modelVariables}
    messages = []

    def logger(environment, instance, status, category, message):
        messages.append((status, (message or b"").decode(errors="replace")))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    fmu = FMU2Slave(guid=model.guid, unzipDirectory=fmpy.extract(str(fmu_path), str(directory)),
                    modelIdentifier=model.coSimulation.modelIdentifier, instanceName="errors")
    fmu.instantiate(callbacks=callbacks, loggingOn=True)
    failed = None

    def assign(name, value):
        v = variables[name]
        setter = {"Real": fmu.setReal, "Boolean": fmu.setBoolean, "String": fmu.setString,
                  "Integer": fmu.setInteger}[v.type]
        setter([v.valueReference], [value])

    try:
        fmu.setupExperiment(startTime=0.0)
        for name, value in parameters:
            assign(name, value)
        fmu.enterInitializationMode()
        for name, value in inputs:
            assign(name, value)
        failed = "fmi2ExitInitializationMode"
        fmu.exitInitializationMode()
        for k in range(steps):
            failed = f"fmi2DoStep {k}"
            fmu.doStep(0.01 * k, 0.01)
        failed = None
    except Exception:  # fmpy raises on fmi2Error
        pass
    finally:
        fmu.freeInstance()
    return failed, [text for status, text in messages if status >= 3]


@pytest.mark.parametrize("parameters, inputs, message", [
    ([("pole_1_real", 1.0)], [], r"pole_1_real, pole_1_imag, pole_2_real, pole_2_imag: poles must lie in the open left"),
    ([("pole_1_imag", 1.0)], [], "pole_1_real, pole_1_imag, pole_2_real, pole_2_imag: complex poles"),
    ([("path_type", "zigzag")], [], r"path parameters: path_type = 'zigzag'; expected one of"),
    ([("path_type", "spline"), ("path_waypoints", "1 2; 3")], [], r"path_waypoints: point\(s\) \[2\]"),
    ([], [("R[1]", 0.0), ("R[2]", 0.0)], r"inputs R, phi at initialisation: Jib: configuration R = \[0, 0\] is singular"),
    ([("outer_loop", "pid")], [], r"outer_loop = 'pid'; expected one of \['paper', 'integral'\]"),
    ([("outer_loop", "integral"), ("pole_3_real", 0.5)], [], r"poles must lie in the open left half-plane .* got \[0.5\]"),
    ([("outer_loop", "integral"), ("pole_3_imag", 1.0)], [], "complex poles must come as a conjugate pair"),
    ([("outer_loop", "integral"), ("mode", "free")], [], "outer_loop = 'integral' is for mode 'path'"),
])
def test_controller_model_reports_bad_set_up_by_name(jib_native_fmus, tmp_path, parameters, inputs, message):
    failed, errors = run_native(jib_native_fmus["controller"], tmp_path, parameters, inputs)
    assert failed == "fmi2ExitInitializationMode", errors
    assert any(re.search(message, text) for text in errors), errors


def test_models_report_errors_during_steps_and_run_when_set_up_well(jib_native_fmus, tmp_path):
    failed, errors = run_native(jib_native_fmus["controller"], tmp_path / "good", [], [("operator_speed", 1.0)],
                                steps=20)
    assert failed is None and not errors
    failed, errors = run_native(jib_native_fmus["cobot"], tmp_path / "plant", [("R_start[1]", 0.0)])
    assert failed == "fmi2ExitInitializationMode"
    assert any("R_start: Jib: configuration R = [0, 0] is singular" in text for text in errors), errors
    failed, errors = run_native(jib_native_fmus["cobot"], tmp_path / "plant-good",
                                [("R_start[1]", 0.5), ("R_start[2]", 0.0), ("phi_start[1]", math.atan(-math.sqrt(2)))],
                                [("operator_speed", 1.0)], steps=60)
    # phi = atan(-sqrt 2) steers the cart straight towards the boom axis: r = 0 after 0.5 s
    assert failed is not None and failed.startswith("fmi2DoStep"), "the cobot should reach r = 0"
    assert any(re.search(r"JibCobot at t = 0\.4\d* s: .*(is singular|must be finite)", text) for text in errors), errors
