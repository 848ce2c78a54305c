"""Plant perturbations the controller does not know about (issue 12; docs/perturbations.md).

* A zero perturbation is the nominal plant bit for bit (components, reference engine,
  system description).
* Sideslip: closed form on the unicycle (a wheel heading straight with slip delta
  moves at heading phi + delta); the tetrahedral CVT's coupling direction turns by
  (d beta / d phi) delta to first order (finite differences).
* Geometry error changes the plant, not the controller.
* Sensor noise: the generator's statistics, reproducibility with the seed, the FMU
  state round trip reproducing the noise.
* Bad specifications are refused naming the entry.
"""

import dataclasses
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cobotfmi.cobots import JIB, UNICYCLE
from cobotfmi.core import parameters as mapping
from cobotfmi.core.components import CobotComponent, ForceCobotComponent
from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.loop import CobotMotion
from cobotfmi.core.perturbation import (PlantDisturbance, SensorNoise, plant_perturbation,
                                        splitmix64, standard_normal)
from cobotfmi.cosim import scenario_system, simulate_fmi
from cobotfmi.cosim.scenario_system import system_toml
from cobotfmi.scenarios import FORCE_SCENARIOS, SCENARIOS
from cobotfmi.simulate import simulate_components, simulate_reference

#: a perturbation that is zero in every entry, for each cobot
ZERO = {"jib-line": {"parameters": {"rho": 1.0}, "sideslip": 0.0,
                     "sensor_noise": {"R": 0.0, "phi": 0.0, "seed": 12}},
        "scooter-helix": {"parameters": {"l_11": 0.5}, "sideslip": [0.0, 0.0, 0.0],
                          "sensor_noise": {"R": [0.0, 0.0, 0.0], "phi": 0.0, "seed": 3}}}
#: one of each perturbation, for each cobot
PERTURBATIONS = {
    "jib-line": {"geometry": {"parameters": {"rho": 1.1}}, "sideslip": {"sideslip": 0.02},
                 "noise": {"sensor_noise": {"R": 1e-3, "phi": 2e-3, "seed": 7}}},
    "scooter-helix": {"geometry": {"parameters": {"l_11": 0.52, "l_22": 0.413}},
                      "sideslip": {"sideslip": [0.02, -0.01, 0.03]},
                      "noise": {"sensor_noise": {"R": [1e-3, 1e-3, 2e-3], "phi": 1e-3, "seed": 7}}},
}
CASES = [(name, kind) for name in PERTURBATIONS for kind in PERTURBATIONS[name]]


def perturbed(name, spec, duration=2.0):
    return dataclasses.replace(SCENARIOS[name], duration=duration, plant_perturbation=spec)


def co_simulate(scenario, h=0.001):
    """Gauss-Seidel through the core components; the controller reads the measured
    outputs. Returns the plant's R and phi and the steering rates per step."""
    controller, plant, operator = scenario.build().components()
    rows = []
    for _ in range(round(scenario.duration / h)):
        controller.set_inputs(plant.R_measured, plant.phi_measured, operator.speed)
        rates = controller.output.steering_rates
        plant.set_inputs(rates, operator.speed)
        controller.advance(h, rates)
        plant.advance(h)
        operator.advance(h)
        rows.append(np.concatenate([plant.R, plant.phi, rates]))
    return np.array(rows)


def co_simulate_nominal_motion(scenario, h=0.001):
    """The same loop with the plant as before issue 12: core.loop.CobotMotion itself."""
    built = scenario.build()
    controller, _, operator = built.components()
    motion = CobotMotion(built.kinematics, built.R0, built.phi0)
    rows = []
    for _ in range(round(scenario.duration / h)):
        controller.set_inputs(motion.R, motion.phi, operator.speed)
        rates = controller.output.steering_rates
        controller.advance(h, rates)
        motion.step(h, rates, operator.speed)
        operator.advance(h)
        rows.append(np.concatenate([motion.R, motion.phi, rates]))
    return np.array(rows)


# -- zero perturbation --------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(ZERO))
def test_zero_perturbation_is_the_nominal_plant_bit_for_bit(name):
    nominal = dataclasses.replace(SCENARIOS[name], duration=1.5)
    zero = dataclasses.replace(nominal, plant_perturbation=ZERO[name])
    assert zero.build().perturbation.is_zero
    expected = co_simulate_nominal_motion(nominal)
    assert np.array_equal(co_simulate(nominal), expected)
    assert np.array_equal(co_simulate(zero), expected)


@pytest.mark.parametrize("name", sorted(ZERO))
def test_zero_perturbation_leaves_the_system_and_the_reference_unchanged(name):
    nominal = dataclasses.replace(SCENARIOS[name], duration=1.0)
    zero = dataclasses.replace(nominal, plant_perturbation=ZERO[name])
    assert system_toml(zero) == system_toml(nominal)
    assert np.array_equal(simulate_reference(zero).data, simulate_reference(nominal).data)


# -- sideslip -----------------------------------------------------------------------------

def test_sideslip_turns_a_straight_wheel_by_delta():
    """Unicycle heading phi, no steering, speed 1 for 1.5 s with slip delta: it moves
    1.5 m at heading phi + delta, reports phi, and T is the realised direction."""
    kin = UNICYCLE.kinematics()
    phi, delta, R0 = 0.3, 0.05, np.array([0.2, -0.4])
    plant = CobotComponent(kin, R0, [phi], disturbance=PlantDisturbance([delta]))
    plant.set_inputs([0.0], 1.0)
    for _ in range(3):
        plant.advance(0.5)
    expected = R0 + 1.5 * np.array([math.cos(phi + delta), math.sin(phi + delta)])
    np.testing.assert_allclose(plant.R, expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(plant.phi, [phi], rtol=0, atol=1e-15)
    heading = math.atan2(*(plant.R - R0)[::-1])
    assert heading == pytest.approx(phi + delta, abs=1e-13)
    np.testing.assert_allclose(plant.T, [math.cos(phi + delta), math.sin(phi + delta)], atol=1e-15)


def test_sideslip_while_steering_keeps_the_realised_angle_offset():
    """Steering at a constant rate with slip delta is the unslipped motion started from
    phi + delta: a circle of the same radius, turned by delta."""
    kin = UNICYCLE.kinematics()
    phi, delta, rate = 0.1, -0.04, 0.8
    slipping = CobotComponent(kin, [1.0, 0.0], [phi], disturbance=PlantDisturbance([delta]))
    shifted = CobotComponent(kin, [1.0, 0.0], [phi + delta])
    for plant in (slipping, shifted):
        plant.set_inputs([rate], 0.5)
        for _ in range(20):
            plant.advance(0.05)
    np.testing.assert_allclose(slipping.R, shifted.R, rtol=0, atol=1e-14)
    np.testing.assert_allclose(slipping.phi + delta, shifted.phi, rtol=0, atol=1e-14)


def test_sideslip_of_a_tetrahedral_cvt_turns_its_coupling_direction_by_beta_rate_delta():
    """Jib: the coupling-space direction J_1 T of the realised motion turns by
    beta(phi + delta) - beta(phi) = (d beta / d phi) delta + O(delta^2)."""
    kin = JIB.kinematics()
    R, phi = np.array([1.2, 0.7]), 0.4
    J = kin.coupling_jacobians(R)[0]

    def angle(delta):
        direction = J @ kin.task_tangent(R, [phi + delta]).T
        return math.atan2(direction[1], direction[0])
    rate = kin.cvts[0].beta_rate(phi)
    errors = []
    for delta in (1e-2, 5e-3, 2.5e-3):
        turned = (angle(delta) - angle(0.0) + math.pi) % (2 * math.pi) - math.pi
        errors.append(abs(turned - rate * delta))
    assert errors[0] < 1e-3
    assert errors[1] / errors[0] == pytest.approx(0.25, abs=0.02)  # second order in delta
    assert errors[2] / errors[1] == pytest.approx(0.25, abs=0.02)


def test_sideslip_on_the_force_driven_plant_is_the_unslipped_motion_from_phi_plus_delta():
    """Force drive: with slip delta the plant moves as the unslipped one started at
    phi + delta, pushed by the same force, and reports phi (energy balance intact)."""
    kin = UNICYCLE.kinematics()
    phi, delta, F = 0.3, 0.05, [2.0, 1.0]
    slipping = ForceCobotComponent(kin, [0.0, 0.0], [phi], [1.5, 1.5], 0.4, 0.2,
                                   disturbance=PlantDisturbance([delta]))
    shifted = ForceCobotComponent(kin, [0.0, 0.0], [phi + delta], [1.5, 1.5], 0.4, 0.2)
    for plant in (slipping, shifted):
        plant.set_inputs([0.3], F)
        for _ in range(40):
            plant.advance(0.025)
    np.testing.assert_allclose(slipping.R, shifted.R, rtol=0, atol=1e-14)
    np.testing.assert_allclose(slipping.phi + delta, shifted.phi, rtol=0, atol=1e-14)
    assert slipping.v == pytest.approx(shifted.v, abs=1e-14)
    assert slipping.kinetic_energy - 0.5 * 1.5 * 0.2**2 == pytest.approx(
        slipping.work - slipping.dissipation, abs=1e-9)


def test_force_driven_components_use_the_perturbation():
    """unicycle-free through the components: a zero perturbation changes nothing, noise
    on the measured R and phi changes the run; the reference engine refuses it."""
    nominal = dataclasses.replace(FORCE_SCENARIOS["unicycle-free"], duration=1.0)
    zero = dataclasses.replace(nominal, plant_perturbation={"sideslip": 0.0})
    noisy = dataclasses.replace(nominal, plant_perturbation={"sensor_noise": {"phi": 0.01}})
    expected = simulate_components(nominal).data
    assert np.array_equal(simulate_components(zero).data, expected)
    assert not np.allclose(simulate_components(noisy).data, expected, rtol=0, atol=1e-6)
    with pytest.raises(CobotValueError, match="does not apply plant perturbations"):
        simulate_reference(noisy)


@pytest.mark.parametrize("name", sorted(PERTURBATIONS))
def test_sideslip_leaves_an_offset_the_nominal_plant_does_not(name):
    nominal, slipping = (co_simulate(perturbed(name, spec, 2.0)) for spec in
                         (None, PERTURBATIONS[name]["sideslip"]))
    assert not np.allclose(nominal, slipping, rtol=0, atol=1e-6)


# -- geometry error -----------------------------------------------------------------------

def test_geometry_error_changes_the_plant_not_the_controller(fmus):
    scenario = perturbed("jib-line", {"parameters": {"rho": 1.1}})
    built = scenario.build()
    assert dict(zip(built.kinematics.parameter_names, built.kinematics.parameters)) == {"rho": 1.0}
    assert built.plant_kinematics.parameters == (1.1,)
    controller, plant, _ = built.components()
    assert controller.kinematics is built.kinematics and plant.kinematics is built.plant_kinematics
    # the same steering angle allows another direction in the plant (except a purely
    # tangential motion, where rho does not count: the start heading +y)
    phi = built.phi0 + 0.3
    assert not np.allclose(built.plant_kinematics.task_tangent(built.R0, phi).T,
                           built.kinematics.task_tangent(built.R0, phi).T, rtol=0, atol=1e-3)
    system = scenario_system(scenario, models_dir=fmus)
    assert system.components["plant"].parameters["rho"] == 1.1
    assert system.components["controller"].parameters["rho"] == 1.0


@pytest.mark.parametrize("name", sorted(PERTURBATIONS))
def test_plant_parameters_map_back_to_the_perturbation(name):
    scenario = perturbed(name, {**PERTURBATIONS[name]["geometry"], **PERTURBATIONS[name]["sideslip"],
                                **PERTURBATIONS[name]["noise"]})
    built = scenario.build()
    nominal = mapping.architecture_parameters(built.kinematics)
    plant = mapping.plant_parameters(nominal, built.R0, built.phi0, perturbation=built.perturbation)
    assert mapping.plant_perturbation_of(plant, nominal) == built.perturbation
    assert plant_perturbation(built.perturbation.as_dict(), built.kinematics) == built.perturbation


# -- sensor noise -------------------------------------------------------------------------

def test_splitmix64_is_the_published_generator():
    """The first outputs of splitmix64 seeded with 0 (Vigna's reference code):
    state 0, 1 golden step, 2 golden steps."""
    golden = 0x9E3779B97F4A7C15
    assert splitmix64(0) == 0xE220A8397B1DCDAF
    assert splitmix64(golden) == 0x6E789E6AA1B965F4
    assert splitmix64((2 * golden) % 2**64) == 0x06C45D188009454F


def test_noise_is_standard_normal():
    count = 20000
    samples = np.array([standard_normal(11, step, 2) for step in range(count)])
    bound = 4.0 / math.sqrt(count)
    assert abs(samples.mean()) < bound
    assert abs(samples.std() - 1.0) < 4.0 / math.sqrt(2 * count)
    assert abs(np.mean(samples**3)) < 4.0 * math.sqrt(15.0 / count)  # skewness 0
    assert abs(np.mean(samples**4) - 3.0) < 4.0 * math.sqrt(96.0 / count)  # kurtosis 3
    other = np.array([standard_normal(11, step, 3) for step in range(count)])
    assert abs(np.corrcoef(samples, other)[0, 1]) < bound
    assert abs(np.corrcoef(samples[:-1], samples[1:])[0, 1]) < bound


def test_noise_is_reproducible_with_its_seed():
    noise = SensorNoise((1e-3, 2e-3), (5e-3,), seed=42)
    first = [noise.measure([1.0, 2.0], [0.5], step) for step in range(50)]
    again = [SensorNoise((1e-3, 2e-3), (5e-3,), seed=42).measure([1.0, 2.0], [0.5], step)
             for step in range(50)]
    other = [SensorNoise((1e-3, 2e-3), (5e-3,), seed=43).measure([1.0, 2.0], [0.5], step)
             for step in range(50)]
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(first, again))
    assert not any(np.array_equal(a[0], b[0]) for a, b in zip(first, other))


def test_measured_outputs_carry_noise_of_the_set_deviation():
    """The plant's measured R and phi minus the true ones, over 3000 steps, have mean 0
    and the standard deviations asked for, per channel."""
    kin = JIB.kinematics()
    sigma_R, sigma_phi = (1e-3, 4e-3), (2e-3,)
    plant = CobotComponent(kin, [1.5, 0.0], [0.9],
                           disturbance=PlantDisturbance(None, SensorNoise(sigma_R, sigma_phi, 5)))
    plant.set_inputs([0.1], 0.3)
    errors = []
    for _ in range(3000):
        plant.advance(0.001)
        errors.append(np.concatenate([plant.R_measured - plant.R, plant.phi_measured - plant.phi]))
    errors = np.array(errors)
    sigma = np.array(sigma_R + sigma_phi)
    assert np.all(np.abs(errors.mean(axis=0)) < 4.0 * sigma / math.sqrt(len(errors)))
    np.testing.assert_allclose(errors.std(axis=0), sigma, rtol=4.0 / math.sqrt(2 * len(errors)))


def open_plant(fmu, directory, parameters):
    """An initialised pythonfmu or native plant FMU (fmpy), with its variables by name."""
    md = read_model_description(fmu)
    variables = {v.name: v for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, str(directory)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="plant")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    for name, value in parameters.items():
        if isinstance(value, int):
            slave.setInteger([variables[name].valueReference], [value])
        else:
            slave.setReal([variables[name].valueReference], [float(value)])
    slave.exitInitializationMode()
    return slave, variables


def read(slave, variables, names):
    return np.array(slave.getReal([variables[n].valueReference for n in names]))


NOISY_JIB = {"noise_R[1]": 1e-3, "noise_R[2]": 2e-3, "noise_phi[1]": 3e-3, "noise_seed": 9,
             "R_start[1]": 1.5, "phi_start[1]": 0.9, "operator_speed": 0.5, "steering_rate[1]": 0.2}
MEASURED = ["R[1]", "R[2]", "phi[1]", "R_measured[1]", "R_measured[2]", "phi_measured[1]"]


def run_plant(slave, variables, steps, h=0.001, start=0):
    rows = []
    for k in range(start, start + steps):
        slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        rows.append(read(slave, variables, MEASURED))
    return np.array(rows)


def test_plant_fmu_noise_is_the_core_generator_and_survives_a_state_round_trip(fmus, tmp_path):
    slave, variables = open_plant(fmus / "JibCobot.fmu", tmp_path, NOISY_JIB)
    try:
        first = read(slave, variables, MEASURED)
        noise = SensorNoise((1e-3, 2e-3), (3e-3,), 9)
        assert np.array_equal(first[3:], np.concatenate(noise.measure(first[:2], first[2:3], 0)))
        run_plant(slave, variables, 20)
        state = slave.serializeFMUstate(slave.getFMUstate())
        ahead = run_plant(slave, variables, 30, start=20)
        for row, step in zip(ahead, range(21, 51)):
            assert np.array_equal(row[3:], np.concatenate(noise.measure(row[:2], row[2:3], step)))
        slave.setFMUstate(slave.deSerializeFMUstate(state))
        assert np.array_equal(run_plant(slave, variables, 30, start=20), ahead)
    finally:
        slave.terminate()
        slave.freeInstance()


# -- systems and engines ------------------------------------------------------------------

def test_controller_is_wired_from_the_measured_outputs_only_with_sensor_noise(fmus):
    def sources(spec):
        system = scenario_system(perturbed("jib-line", spec), models_dir=fmus)
        return {c.target: c.source for c in system.connections}
    assert sources(None)["controller.R"] == "plant.R"
    assert sources(PERTURBATIONS["jib-line"]["sideslip"])["controller.phi"] == "plant.phi"
    noisy = sources(PERTURBATIONS["jib-line"]["noise"])
    assert noisy["controller.R"] == "plant.R_measured"
    assert noisy["controller.phi"] == "plant.phi_measured"


_NOMINAL = {}


def nominal_runs(name, fmus):
    """(FMU result, reference result) of the unperturbed scenario, cut to 1.5 s."""
    if name not in _NOMINAL:
        scenario = perturbed(name, None, 1.5)
        _NOMINAL[name] = (simulate_fmi(scenario, fmus),
                          simulate_reference(scenario, output_interval=0.01))
    return _NOMINAL[name]


@pytest.mark.parametrize("name,kind", CASES, ids=[f"{n}-{k}" for n, k in CASES])
def test_fmus_and_reference_engine_agree_under_each_perturbation(fmus, name, kind):
    """The same perturbation in both engines over 1.5 s: the FMUs (h = 1 ms) within the
    project's 1e-3 of the reference simulator, and the perturbation's effect on R (the
    perturbed run minus the nominal one, which cancels the first-order step error
    common to both) the same in both to 5 % of its size. Noise: the FMU controller
    holds its steering rates from R(t_k) + n_k, the reference engine's sees
    R(t) + n_k: their responses to the same noise differ at first order in h (22 % on
    Scooter's helix), so 30 %, while another seed misses by more than 60 %."""
    scenario = perturbed(name, PERTURBATIONS[name][kind], 1.5)
    fmu = simulate_fmi(scenario, fmus)
    reference = simulate_reference(scenario, output_interval=0.01, noise_step=0.001)
    assert len(fmu) == len(reference)
    assert float(np.abs(fmu.vector("R") - reference.vector("R")).max()) < 1e-3
    fmu_nominal, reference_nominal = nominal_runs(name, fmus)
    effect = reference.vector("R") - reference_nominal.vector("R")
    fmu_effect = fmu.vector("R") - fmu_nominal.vector("R")
    size = float(np.abs(effect).max())
    assert size > 1e-5
    tolerance = 0.3 if kind == "noise" else 0.05
    assert float(np.abs(fmu_effect - effect).max()) < tolerance * size
    if kind == "noise":
        spec = PERTURBATIONS[name][kind]
        other = perturbed(name, {"sensor_noise": {**spec["sensor_noise"], "seed": 8}}, 1.5)
        other_effect = (simulate_reference(other, output_interval=0.01).vector("R")
                        - reference_nominal.vector("R"))
        assert float(np.abs(fmu_effect - other_effect).max()) > 0.6 * size


# -- bad input ----------------------------------------------------------------------------

BAD = [
    ({"sidelsip": 0.1}, "unknown key.*sidelsip"),
    ({"parameters": {"radius": 1.0}}, "no parameter.*radius"),
    ({"parameters": {"rho": -1.0}}, "plant_perturbation parameters: .*rho = -1.0"),
    ({"parameters": {"rho": float("nan")}}, r"parameter rho\[1\] must be finite"),
    ({"sideslip": [0.1, 0.2]}, "sideslip has 2 entries; expected 1"),
    ({"sideslip": float("nan")}, r"sideslip\[1\] must be finite"),
    ({"sideslip": 2.0}, "sideslip"),
    ({"sensor_noise": {"R": [1e-3], "seed": 1}}, "sensor_noise R has 1 entries; expected 2"),
    ({"sensor_noise": {"R": -1e-3}}, "standard deviation and must be >= 0"),
    ({"sensor_noise": {"phi": float("inf")}}, "must be finite"),
    ({"sensor_noise": {"R": 1e-3, "seed": -4}}, "seed must be an integer"),
    ({"sensor_noise": {"R": 1e-3, "sigma": 1}}, "unknown key.*sigma"),
    ({"sensor_noise": 0.1}, "sensor_noise must be a table"),
    ("rho", "plant_perturbation must be a table"),
]


@pytest.mark.parametrize("spec,message", BAD, ids=[m for _, m in BAD])
def test_bad_perturbation_is_refused_naming_the_entry(spec, message):
    with pytest.raises(CobotValueError, match=message):
        perturbed("jib-line", spec).build()


@pytest.mark.parametrize("parameters,message", [
    ({"sideslip": [0.1, 2.0, 0.0]}, r"sideslip\[2\]"),
    ({"noise_R": [0.0, -1.0, 0.0]}, r"noise_R\[2\]"),
    ({"noise_phi": [0.0, 0.0, float("nan")]}, r"noise_phi\[3\]")])
def test_plant_fmu_parameters_are_checked(parameters, message):
    with pytest.raises(CobotValueError, match=message):
        mapping.plant_disturbance(parameters)
