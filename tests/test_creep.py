"""Kinematic creep of the force-driven plant: every CVT slips sideways by
delta_i = lambda_i / C_i under the lateral force lambda_i it carries (docs/force.md,
"Kinematic creep")."""

import dataclasses
import math
import re

import numpy as np
import pytest

from cobotfmi.cobots import JIB, SCOOTER, UNICYCLE
from cobotfmi.core.components import CobotComponent, ForceCobotComponent
from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.force import (constraint_force, creep_angles, energy_state, lateral_forces,
                                 speed_from_energy_state)
from cobotfmi.core.loop import integrate_force_motion
from cobotfmi.core.perturbation import PlantDisturbance, plant_perturbation
from cobotfmi.scenarios import FORCE_SCENARIOS
from cobotfmi.simulate import simulate_components

CASES = {
    "unicycle": (UNICYCLE, np.array([0.3, -0.2]), np.array([0.4]), np.array([50.0, 50.0]),
                 np.array([0.9])),
    "jib": (JIB, np.array([0.8, 0.3]), np.array([0.2]), np.array([20.0, 20.0]), np.array([0.7])),
    "scooter": (SCOOTER, np.array([0.1, 0.2, 0.3]), np.array([0.1, 0.3, -0.2]),
                np.array([50.0, 50.0, 5.0]), np.array([0.2, -0.3, 0.4])),
}


def independent_constraint_force(kin, R, phi, rates, F, M, b, v, h=1e-4):
    """F_c = M R'' - F + b R' at t0 + h, R'' by a central difference of R' = v T over
    the rigid plant's own motion (t0, t0 + 2h)."""
    T = kin.task_tangent(R, phi).T
    w = energy_state(T, M, v)
    velocities, state = [], (R, phi, w, T)
    for k in range(3):
        R_k, phi_k, w_k, T_k = state
        velocities.append((speed_from_energy_state(T_k, M, w_k) * T_k, R_k, phi_k, T_k))
        R_k, phi_k, w_k, _, _, est = integrate_force_motion(kin, R_k, phi_k, T_k, rates, F, M, b,
                                                            w_k, 0.0, 0.0, h, 4)
        state = (R_k, phi_k, w_k, est.T)
    (V0, *_), (V1, R1, phi1, T1), (V2, *_) = velocities
    a = (V2 - V0) / (2.0 * h)
    return M * a - F + b * V1, R1, phi1, T1, float(T1 @ V1)


@pytest.mark.parametrize("name", CASES)
def test_constraint_force_is_M_R_ddot_minus_F_plus_b_R_dot(name):
    """constraint_force against M R'' - F + b R' of the integrated rigid motion, and the
    lateral forces rebuild it, F_c = A^T lambda; the creep is -sign(u) lambda / C / beta'."""
    arch, R, phi, M, rates = CASES[name]
    kin = arch.kinematics()
    F, b, v = np.array([7.0, -12.0, 1.5])[:kin.task_dimension], 3.0, 0.6
    expected, R1, phi1, T1, v1 = independent_constraint_force(kin, R, phi, rates, F, M, b, v)
    Fc = constraint_force(kin, R1, phi1, T1, v1, rates, F, M, b)
    assert np.max(np.abs(Fc - expected)) < 1e-6 * np.max(np.abs(expected))
    assert abs(float(T1 @ Fc)) < 1e-12 * np.max(np.abs(Fc))
    C = np.full(kin.cvt_count, 2.0e4)
    lam = lateral_forces(kin, R1, phi1, T1, Fc, C)
    J = kin.coupling_jacobians(R1)
    A = np.array([-cvt.unit_tangent(a)[1] * J[i][0] + cvt.unit_tangent(a)[0] * J[i][1]
                  for i, (cvt, a) in enumerate(zip(kin.cvts, phi1))])
    assert np.max(np.abs(A.T @ lam - Fc)) < 1e-9 * np.max(np.abs(Fc))
    delta = creep_angles(kin, R1, phi1, T1, v1, lam, C)
    u = kin.coupling_speeds(R1, T1, v1, phi1)
    for i, cvt in enumerate(kin.cvts):
        assert delta[i] == pytest.approx(-math.copysign(1.0, u[i]) * lam[i] / C[i]
                                         / cvt.beta_rate(phi1[i]), rel=1e-12)


def test_unicycle_lateral_force_is_the_whole_constraint_force():
    """One wheel: lambda = n.F_c with n the wheel's normal (cos, sin rotated by +90 deg)."""
    kin = UNICYCLE.kinematics()
    arch, R, phi, M, rates = CASES["unicycle"]
    F, b, v = np.array([7.0, -12.0]), 3.0, 0.6
    expected, R1, phi1, T1, v1 = independent_constraint_force(kin, R, phi, rates, F, M, b, v)
    n = np.array([-math.sin(phi1[0]), math.cos(phi1[0])])
    lam = lateral_forces(kin, R1, phi1, T1, constraint_force(kin, R1, phi1, T1, v1, rates, F, M, b),
                         np.array([1e4]))
    assert lam[0] == pytest.approx(float(n @ expected), rel=1e-6)


def run_plant(C, steps=300, h=0.01):
    """The unicycle pushed sideways while it steers, with creep stiffness C (None: rigid)."""
    kin = UNICYCLE.kinematics()
    disturbance = None if C is None else PlantDisturbance(creep_stiffness=[C])
    plant = ForceCobotComponent(kin, [0.0, 0.0], [0.2], [50.0, 50.0], 2.0, 0.5,
                                disturbance=disturbance)
    E0 = plant.kinetic_energy
    for k in range(steps):
        plant.set_inputs([0.6 * math.sin(0.01 * k)], [10.0, 25.0 * math.cos(0.02 * k)])
        plant.advance(h)
    return plant, E0


def test_zero_stiffness_is_the_rigid_plant_bit_for_bit():
    assert plant_perturbation({"creep_stiffness": 0.0}, UNICYCLE.kinematics()).is_zero
    rigid, _ = run_plant(None)
    zero, _ = run_plant(0.0)
    assert zero.R.tolist() == rigid.R.tolist() and zero.w == rigid.w and zero.W == rigid.W


def test_stiff_creep_converges_to_the_rigid_plant_as_one_over_C():
    rigid, _ = run_plant(None)
    errors = [np.max(np.abs(run_plant(C)[0].R - rigid.R)) for C in (1e6, 1e8, 1e14)]
    assert errors[0] / errors[1] == pytest.approx(100.0, rel=0.01)   # 4.6e-5, 4.6e-7 m
    assert 0 < errors[2] < 1e-12                                     # 4.6e-13 m


def test_creep_conserves_the_energy_balance_and_heats_the_contact():
    """E - E0 = W - D with creep (the body moves ideally on the creeping direction); the
    contact heat sum C alpha^2 |u| is a separate, positive diagnostic."""
    plant, E0 = run_plant(1e4)
    scale = max(plant.kinetic_energy, abs(plant.work), plant.dissipation)
    assert abs(plant.kinetic_energy - E0 - (plant.work - plant.dissipation)) < 1e-10 * scale
    assert np.max(np.abs(plant.creep)) > 1e-4
    assert 0.0 < plant.creep_dissipation < 0.1 * scale


def test_creep_state_round_trip():
    plant, _ = run_plant(1e4, steps=20)
    state = plant.get_state()
    plant.advance(0.01)
    after = plant.R.tolist(), plant.creep.tolist()
    plant.set_state(state)
    plant.advance(0.01)
    assert (plant.R.tolist(), plant.creep.tolist()) == after


@pytest.mark.parametrize("spec, match", [({"creep_stiffness": -1.0}, "creep_stiffness"),
                                         ({"creep_stiffness": [1.0, 2.0]}, "expected 1"),
                                         ({"creep_stiffness": float("nan")}, "finite")])
def test_bad_creep_stiffness_is_refused(spec, match):
    with pytest.raises(CobotValueError, match=match):
        plant_perturbation(spec, UNICYCLE.kinematics())


def test_speed_drive_refuses_creep():
    with pytest.raises(CobotValueError, match="force-driven"):
        CobotComponent(UNICYCLE.kinematics(), [0.0, 0.0], [0.0],
                       disturbance=PlantDisturbance(creep_stiffness=[1e4]))


# stiffnesses that give about 1 mrad of creep at the scenario's largest lateral force
# (measured on the rigid run: 200 N on the unicycle, 360 N on the jib, h = 10 ms)
WALL_CREEP = {"unicycle-wall": 2.0e5, "jib-axis-wall": 3.6e5}


@pytest.mark.parametrize("name", WALL_CREEP)
def test_wall_scenarios_keep_their_crossing_within_a_millimetre_under_creep(name):
    scenario = FORCE_SCENARIOS[name]
    rigid = simulate_components(scenario, 0.01)
    creeping = simulate_components(
        dataclasses.replace(scenario, plant_perturbation={"creep_stiffness": WALL_CREEP[name]}),
        0.01)
    assert -np.min(creeping["wall_distance"]) <= 1e-3
    assert abs(np.min(creeping["wall_distance"]) - np.min(rigid["wall_distance"])) < 1e-3
    assert np.max(np.abs(creeping["R[1]"] - rigid["R[1]"])) > 0.0


# -- the sweep axis ------------------------------------------------------------------------

def test_creep_stiffness_is_a_sweep_axis():
    from cobotfmi.study import settings as study_settings
    from cobotfmi.study.cases import case_scenario, resolve_scenario
    base = resolve_scenario("unicycle-wall")
    study_settings.check_name("plant_perturbation.creep_stiffness", base)
    scenario = case_scenario(base, {"plant_perturbation.creep_stiffness": 2.0e5})
    assert scenario.plant_perturbation == {"creep_stiffness": 2.0e5}
    assert scenario.build().perturbation.creep_stiffness == (2.0e5,)
    assert study_settings.setting_unit("plant_perturbation.creep_stiffness", base) == "N/rad"
    speed_driven = case_scenario(resolve_scenario("jib-line"), {"plant_perturbation.creep_stiffness": 1e4})
    with pytest.raises(CobotValueError, match="creep_stiffness needs drive = 'force'"):
        speed_driven.build()


@pytest.fixture(scope="module")
def unicycle_fmus(tmp_path_factory):
    """The Unicycle's, the jib's and the Operator's FMUs, pythonfmu and native."""
    from cobotfmi import backends
    root = tmp_path_factory.mktemp("creep_models")
    backends.ensure_fmus([UNICYCLE, JIB], root, "pythonfmu")
    backends.ensure_fmus([UNICYCLE, JIB], root / "native", "native")
    return root


def test_creep_through_the_pythonfmu_plant_is_the_component_run(unicycle_fmus):
    """creep_stiffness[1] reaches the pythonfmu plant: the FMU run equals the in-process
    components to 1e-9 m (same Python per-step code, the engine's own stepping)."""
    from cobotfmi.cosim import simulate_fmi
    scenario = dataclasses.replace(FORCE_SCENARIOS["unicycle-wall"], duration=2.5,
                                   plant_perturbation={"creep_stiffness": 1.0e4})
    fmu = simulate_fmi(scenario, str(unicycle_fmus), step_size=0.01)
    components = simulate_components(scenario, 0.01)
    rigid = simulate_components(dataclasses.replace(scenario, plant_perturbation=None), 0.01)
    for column in ("R[1]", "R[2]", "phi[1]"):
        assert np.max(np.abs(fmu[column] - components[column])) < 1e-9
    assert np.max(np.abs(components["R[2]"] - rigid["R[2]"])) > 1e-4


@pytest.mark.parametrize("name", ["unicycle-wall", "jib-axis-wall"])
def test_native_and_pythonfmu_plants_agree_under_creep(unicycle_fmus, name):
    """The two twins of the creeping plant over a run with wall contact, to 1e-9
    (measured 1.6e-14 over the full unicycle-wall run, docs/force.md)."""
    from cobotfmi.cosim import simulate_fmi
    scenario = dataclasses.replace(FORCE_SCENARIOS[name], duration=2.5,
                                   plant_perturbation={"creep_stiffness": 1.0e4})
    python = simulate_fmi(scenario, str(unicycle_fmus), step_size=0.01)
    native = simulate_fmi(scenario, str(unicycle_fmus / "native"), step_size=0.01)
    assert native["mode_active"].tolist() == python["mode_active"].tolist()
    assert np.max(native["mode_active"]) == 2                     # the run reaches the wall
    for column in ("R[1]", "R[2]", "phi[1]", "v", "kinetic_energy", "work", "u[1]"):
        assert np.max(np.abs(native[column] - python[column])) < 1e-9, column


@pytest.mark.parametrize("backend", ["pythonfmu", "native"])
def test_fmu_state_round_trip_carries_the_creep(unicycle_fmus, backend):
    """Saved before the contact of unicycle-wall under creep and restored: the same rows
    (the held creep and the contact heat are part of the plant's FMU state)."""
    from cobotfmi.cosim import Engine, scenario_system
    directory = unicycle_fmus if backend == "pythonfmu" else unicycle_fmus / "native"
    scenario = dataclasses.replace(FORCE_SCENARIOS["unicycle-wall"],
                                   plant_perturbation={"creep_stiffness": 1.0e4})
    description = scenario_system(scenario, models_dir=str(directory))
    description.stop_time = 2.5
    with Engine(description, quiet=True) as engine:
        engine.initialize().step(1500)
        serialized = engine.serialize_state(engine.get_state())
        first = engine.rows
        engine.step(300)
        expected = engine.recorded[first:].copy()
        restored = engine.deserialize_state(serialized)
        engine.set_state(restored)
        engine.free_state(restored)
        first = engine.rows
        engine.step(300)
        actual = engine.recorded[first:].copy()
    assert np.array_equal(expected, actual)


@pytest.mark.parametrize("backend", ["pythonfmu", "native"])
def test_negative_creep_stiffness_is_an_fmi_error_naming_it(unicycle_fmus, backend):
    from cobotfmi.cosim import SimulationError, run_system, scenario_system
    directory = unicycle_fmus if backend == "pythonfmu" else unicycle_fmus / "native"
    description = scenario_system(dataclasses.replace(FORCE_SCENARIOS["unicycle-wall"], duration=0.1),
                                  models_dir=str(directory))
    assert "creep_stiffness[1]" not in description.components["plant"].parameters
    description.components["plant"].parameters["creep_stiffness[1]"] = -1.0
    with pytest.raises(SimulationError) as caught:
        run_system(description, quiet=True)
    assert caught.value.component == "plant" and caught.value.status == 3   # fmi2Error
    # refused where it is set (below the variable's min 0), naming the variable and the value
    assert any(re.search(r"'creep_stiffness\[1\]' = -1(\.0)? is outside \[min, max\]", m)
               for m in caught.value.log_messages), caught.value.log_messages
