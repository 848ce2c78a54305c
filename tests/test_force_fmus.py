"""Force-driven cobots through the pythonfmu FMUs (issue 11): the parameter mapping, the
FMU interface, the wiring of force-driven systems, the four scenarios against the
closed form, the in-process components and the reference engine, the energy balance
through the FMU outputs, and bad input through the FMUs."""

import dataclasses
import importlib.util
import math
import re

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cobotfmi.core import parameters as mapping
from cobotfmi.core.errors import CobotValueError
from cobotfmi.cosim import (AlgebraicLoopError, Engine, SimulationError, System, run_system,
                            scenario_system, simulate_fmi, system_toml)
from cobotfmi.cosim.scenario_system import controller_settings
from cobotfmi.scenario import Scenario
from cobotfmi.scenarios import FORCE_SCENARIOS, SCENARIOS
from cobotfmi.simulate import simulate_components, simulate_reference

FREE = ("unicycle-free", "scooter-free")
WALLS = ("unicycle-wall", "jib-axis-wall")


@pytest.fixture(scope="session")
def force_fmu_runs(models):
    """Every force-driven scenario through the session's FMUs at h = 1 ms, once."""
    runs = {}

    def run(name):
        if name not in runs:
            runs[name] = simulate_fmi(FORCE_SCENARIOS[name], models)
        return runs[name]
    return run


def free_body(scenario, t):
    """The closed form of M R'' = F - b R' from R(0), R'(0) = v_start T(0), constant F:
    per coordinate R_k = R0_k + F_k t/b + (V0_k - F_k/b)(M_k/b)(1 - exp(-b t/M_k)), and
    R0_k + V0_k t + F_k t^2/(2 M_k) for b = 0."""
    built = scenario.build()
    M, b = built.M, scenario.damping
    F = np.array(scenario.operator["force"], dtype=float)
    R0, V0 = built.R0, scenario.v_start * built.T0
    t = np.asarray(t, dtype=float)[:, None]
    if b == 0.0:
        return R0 + V0 * t + F * t * t / (2.0 * M)
    return R0 + F * t / b + (V0 - F / b) * (M / b) * (1.0 - np.exp(-b * t / M))


# -- the parameter mapping ---------------------------------------------------------------

WALL_SPECS = [
    {"type": "line", "point": [1.0, 0.1 + 0.2], "direction": [0.0, 1.0], "free_side": "left"},
    {"type": "circle", "center": [0.0, -1.0 / 3.0], "radius": 0.3, "free_side": "right"},
    {"type": "circle", "center": [0.0, 0.0], "radius": 2.0, "axis1": [0.0, 1.0],
     "axis2": [-1.0, 0.0], "free_side": "left"},
    {"type": "spline", "waypoints": [[0.0, 0.0], [1.0, 1e-17], [2.0, -3.5]], "closed": False,
     "free_side": "left"},
    {"type": "spline", "waypoints": [[0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [1.0, -1.0]],
     "closed": True, "free_side": "right"},
]


def test_walls_text_round_trips_exactly():
    text = mapping.format_walls(WALL_SPECS)
    assert mapping.parse_walls(text, 2) == WALL_SPECS
    assert mapping.format_walls(mapping.parse_walls(text, 2)) == text
    assert mapping.parse_walls("", 2) == [] and mapping.format_walls([]) == ""


def test_walls_text_of_the_brief_parses():
    text = ("line point 1 0 direction 0 1 free left | circle center 0 0 radius 0.3 free right | "
            "spline waypoints 0 0; 1 1; 2 0 closed 0 free left")
    assert mapping.parse_walls(text, 2) == [
        {"type": "line", "point": [1.0, 0.0], "direction": [0.0, 1.0], "free_side": "left"},
        {"type": "circle", "center": [0.0, 0.0], "radius": 0.3, "free_side": "right"},
        {"type": "spline", "waypoints": [[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], "closed": False,
         "free_side": "left"}]


@pytest.mark.parametrize("text, match", [
    ("line point 1 0 direction 0 1", r"wall 1 \(line\): missing field\(s\) \['free'\]"),
    ("line point 1 0 direction 0 1 free left | circle center 0 radius 1 free left",
     r"wall 2 \(circle\): center needs 2 finite number"),
    ("line point 1 0 direction 0 1 free up", r"wall 1 \(line\): unexpected 'up'"),
    ("wedge point 1 0", r"wall 1: type 'wedge'; expected one of \['line', 'circle', 'spline'\]"),
    ("line point 1 0 heading 0 1 free left", r"wall 1 \(line\): unexpected 'heading'"),
    ("line point 1 0 direction 0 1 free left |", r"wall 2 is empty"),
    ("circle center 0 0 radius 1 radius 2 free left", r"wall 1 \(circle\): field 'radius' given twice"),
    ("line point nan 0 direction 0 1 free left", r"wall 1 \(line\): point needs 2 finite"),
    ("spline waypoints 0 0; 1 free left", r"wall 1 \(spline\): waypoints: point\(s\) \[2\]"),
    ("spline waypoints 0 0; 1 1 closed 2 free left", r"closed '2'; expected 'closed 0'"),
], ids=["no-free-side", "short-center", "bad-side", "bad-type", "bad-field", "empty-wall",
        "twice", "nan", "short-waypoint", "bad-closed"])
def test_bad_walls_text_names_the_wall_and_field(text, match):
    with pytest.raises(CobotValueError, match=match):
        mapping.parse_walls(text, 2)


def _as_floats(value):
    """Numbers as floats, in nested dicts and lists."""
    if isinstance(value, dict):
        return {k: _as_floats(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_as_floats(v) for v in value]
    return float(value) if isinstance(value, (int, float)) else value


@pytest.mark.parametrize("name", sorted(FORCE_SCENARIOS))
def test_force_scenario_parameters_round_trip(name):
    scenario = FORCE_SCENARIOS[name]
    built = scenario.build()
    operator = mapping.operator_parameters(scenario.operator)
    assert mapping.operator_parameters(mapping.operator_spec(operator)) == operator
    assert mapping.operator_spec(operator) == _as_floats(scenario.operator)
    settings = controller_settings(scenario)
    params = mapping.controller_parameters(mapping.architecture_parameters(built.kinematics),
                                           settings, (built.s_p0, built.s_p_prime0))
    assert mapping.controller_settings(params, built.kinematics.task_dimension) == settings
    drive = mapping.DriveSettings("force", scenario.mass, scenario.rotational_inertia,
                                  scenario.damping, scenario.v_start)
    assert mapping.drive_settings(mapping.drive_parameters(drive)) == drive


def test_speed_driven_scenarios_get_no_new_parameters():
    new = set(mapping.DRIVE_PARAMETERS) | set(mapping.MODE_PARAMETERS) | {"dimension", "force"}
    for scenario in SCENARIOS.values():
        system = scenario_system(scenario)
        for component in system.components.values():
            assert not new & set(component.parameters), (scenario.name, component.name)


@pytest.mark.parametrize("change, match", [
    ({"mass": 0.0}, r"mass must be finite and > 0 kg, got 0.0"),
    ({"mass": -50.0}, r"mass must be finite and > 0 kg"),
    ({"rotational_inertia": math.nan}, r"rotational_inertia must be finite and > 0"),
    ({"damping": -1.0}, r"damping must be finite and >= 0"),
    ({"drive": "torque"}, r"drive = 'torque'; expected one of \['speed', 'force'\]"),
    ({"v_start": math.inf}, r"v_start must be finite"),
], ids=["zero-mass", "negative-mass", "nan-inertia", "negative-damping", "bad-drive", "inf-speed"])
def test_bad_drive_parameters_are_named(change, match):
    with pytest.raises(CobotValueError, match=match):
        mapping.drive_settings({**mapping.drive_parameters(mapping.DriveSettings()), **change})


def test_operator_force_vector_is_padded_to_six_and_read_back():
    params = mapping.operator_parameters({"type": "force", "force": [5.0, 10.0, 1.0]})
    assert params == {"profile": "force", "dimension": 3, "force": [5.0, 10.0, 1.0, 0.0, 0.0, 0.0]}
    with pytest.raises(CobotValueError, match="entries beyond dimension = 2 must be 0"):
        mapping.operator_spec({**params, "dimension": 2})
    with pytest.raises(CobotValueError, match="same number"):
        mapping.operator_parameters({"type": "force", "force": [0.0] * 7})


# -- the FMU interface -------------------------------------------------------------------

@pytest.mark.parametrize("fmu", ["Operator.fmu", "UnicycleCobot.fmu", "UnicycleController.fmu",
                                 "JibController.fmu", "ScooterCobot.fmu"])
def test_rebuilt_fmus_pass_fmpy_validation(models, fmu):
    assert validate_fmu(str(models / fmu)) == []


def _dependencies(md):
    return {u.variable.name: sorted(d.name for d in u.dependencies or ()) for u in md.outputs}


def test_operator_force_depends_on_the_hand_inputs(models):
    md = read_model_description(models / "Operator.fmu")
    hand = sorted([f"R[{k}]" for k in range(1, 7)] + [f"R_dot[{k}]" for k in range(1, 7)])
    deps = _dependencies(md)
    assert all(deps[f"operator_force[{k}]"] == hand for k in range(1, 7))
    assert deps["operator_speed"] == []


def test_force_plant_outputs_depend_on_its_state_only(models):
    md = read_model_description(models / "ScooterCobot.fmu")
    units = {v.name: v.unit for v in md.modelVariables}
    assert [units[f"operator_force[{k}]"] for k in (1, 2, 3)] == ["N", "N", "N.m"]
    assert units["v"] == "m/s" and units["kinetic_energy"] == "J" and units["R_dot[3]"] == "rad/s"
    assert all(d == [] for d in _dependencies(md).values())


def test_controller_steering_rates_depend_on_the_operator_force(models):
    md = read_model_description(models / "UnicycleController.fmu")
    deps = _dependencies(md)
    for name in ("steering_rate[1]", "mode_active", "contact_count"):
        assert {"operator_force[1]", "operator_force[2]", "operator_speed"} <= set(deps[name])
    assert deps["wall_distance"] == ["R[1]", "R[2]"]
    kinds = {v.name: v.type for v in md.modelVariables}
    assert kinds["mode_active"] == kinds["contact_count"] == "Integer"
    assert kinds["walls"] == kinds["mode"] == "String"


# -- wiring ------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(FORCE_SCENARIOS))
def test_force_driven_system_is_ordered_plant_operator_controller(models, name):
    system = System.from_description(scenario_system(FORCE_SCENARIOS[name], models_dir=models))
    assert system.order == ["plant", "operator", "controller"]


def test_a_real_algebraic_loop_is_still_refused(models):
    """Feeding the controller's steering rate (which depends on the operator force) into
    the hand (whose force depends on it) is a loop."""
    description = scenario_system(FORCE_SCENARIOS["unicycle-wall"], models_dir=models)
    description.connections = [c for c in description.connections
                               if c.target != "operator.R_dot[1]"]
    description.connect("controller.steering_rate[1]", "operator.R_dot[1]")
    with pytest.raises(AlgebraicLoopError) as caught:
        System.from_description(description)
    assert "operator.operator_force[" in " ".join(caught.value.cycle)
    assert "controller.steering_rate[1]" in caught.value.cycle


def test_speed_driven_system_toml_gives_the_unused_inputs_constants():
    text = system_toml(SCENARIOS["jib-line"])
    assert "[components.plant.inputs]\noperator_force = [0.0, 0.0]" in text
    assert "[components.operator.inputs]\nR = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]" in text


# -- the scenarios through the FMUs ------------------------------------------------------

@pytest.mark.parametrize("name", FREE)
def test_free_mode_through_the_fmus_is_the_free_body(force_fmu_runs, name):
    result = force_fmu_runs(name)
    error = np.abs(result.vector("R") - free_body(FORCE_SCENARIOS[name], result.time)).max()
    assert error < 1e-3
    assert set(result["mode_active"]) == {1.0} and result["contact_count"][-1] == 0


@pytest.mark.parametrize("name", sorted(FORCE_SCENARIOS))
def test_fmus_are_thin_adapters_of_the_components(force_fmu_runs, name):
    """The FMU system and the same components stepped in-process (Gauss-Seidel, plant ->
    operator -> controller) agree to rounding."""
    fmi, components = force_fmu_runs(name), simulate_components(FORCE_SCENARIOS[name])
    assert fmi.columns[:len(components.columns)] == components.columns
    a, b = fmi.data[:, :len(components.columns)], components.data
    differ = ~(np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b)))  # wall_distance inf
    assert np.abs(a[differ] - b[differ]).max() < 1e-9


@pytest.mark.parametrize("name", sorted(FORCE_SCENARIOS))
def test_fmus_follow_the_reference_engine(force_fmu_runs, name):
    fmi, reference = force_fmu_runs(name), simulate_reference(FORCE_SCENARIOS[name])
    assert fmi.columns[:len(reference.columns)] == reference.columns
    # free mode: first order in h; walls: the switches fall on the 1 ms grid
    tolerance = 1e-3 if name in FREE else 1e-2
    assert np.abs(fmi.vector("R") - reference.vector("R")).max() < tolerance
    assert fmi["contact_count"][-1] == reference["contact_count"][-1]
    if name in WALLS:
        assert abs(fmi["wall_distance"].min() - reference["wall_distance"].min()) < 1e-3


@pytest.mark.parametrize("name", sorted(FORCE_SCENARIOS))
def test_energy_balance_through_the_fmu_outputs(force_fmu_runs, name):
    """E(t) - E(0) = W(t) - D(t) from the plant's outputs; E = m_T v^2/2."""
    result = force_fmu_runs(name)
    E, W, D = result["kinetic_energy"], result["work"], result["dissipation"]
    assert np.abs((E - E[0]) - (W - D)).max() <= 1e-8 * max(E.max(), W.max())
    built = FORCE_SCENARIOS[name].build()
    T, v = result.vector("T"), result["v"]
    np.testing.assert_allclose(E, 0.5 * np.einsum("ij,j,ij->i", T, built.M, T) * v * v,
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(result.vector("R_dot"), v[:, None] * T, rtol=0, atol=1e-12)
    assert np.all(np.diff(D) >= 0.0)


def test_unicycle_wall_contacts_once_and_releases_once(force_fmu_runs):
    result = force_fmu_runs("unicycle-wall")
    mode = result["mode_active"]
    switches = np.flatnonzero(np.diff(mode))
    assert [mode[i + 1] for i in switches] == [2.0, 1.0]  # contact, then release: no chatter
    assert result["contact_count"][-1] == 1
    assert any("released from the wall" in m for m in result.log_messages["controller"])


def test_run_from_the_command_line(models, tmp_path, capsys):
    from cobotfmi.cli import main
    assert main(["run", "unicycle-free", "--models", str(models), "--out", str(tmp_path),
                 "--no-figures", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "unicycle-free: fmi engine" in out and "energy balance" in out
    assert (tmp_path / "unicycle-free.csv").is_file()


# -- bad input through the FMUs ----------------------------------------------------------

def _changed(name, **changes):
    return dataclasses.replace(FORCE_SCENARIOS[name], **changes)


def _fails_at_start(description, component, match):
    with pytest.raises(SimulationError) as caught:
        run_system(description, quiet=True)
    error = caught.value
    assert error.component == component and error.status == 3  # fmi2Error
    assert any(re.search(match, m) for m in error.log_messages), error.log_messages


def test_non_positive_mass_is_an_fmi_error_naming_it(models):
    description = scenario_system(FORCE_SCENARIOS["unicycle-free"], models_dir=models)
    description.components["plant"].parameters["mass"] = 0.0
    _fails_at_start(description, "plant", r"mass must be finite and > 0 kg, got 0.0")


def test_bad_walls_text_is_an_fmi_error_naming_the_wall(models):
    description = scenario_system(FORCE_SCENARIOS["unicycle-wall"], models_dir=models)
    description.components["controller"].parameters["walls"] = "line point 1 direction 0 1 free left"
    _fails_at_start(description, "controller", r"wall 1 \(line\): point needs 2 finite")


def test_walls_mode_with_an_empty_walls_text_is_an_fmi_error(models):
    """A system file with mode "walls" and walls = "" is refused by the Controller FMU
    itself (before, it ran silently as free mode)."""
    description = scenario_system(FORCE_SCENARIOS["unicycle-wall"], models_dir=models)
    description.components["controller"].parameters["walls"] = ""
    _fails_at_start(description, "controller", r"mode 'walls' needs at least one wall")


def test_hand_without_waypoints_is_an_fmi_error(models):
    description = scenario_system(FORCE_SCENARIOS["unicycle-wall"], models_dir=models)
    description.components["operator"].parameters["hand_waypoints"] = ""
    _fails_at_start(description, "operator", r"hand model needs at least 2 waypoints")


def test_start_on_the_wrong_side_of_a_wall_is_an_fmi_error(models):
    description = scenario_system(FORCE_SCENARIOS["unicycle-wall"], models_dir=models)
    description.components["plant"].parameters["R_start"] = [1.5, 0.0]
    _fails_at_start(description, "controller", r"wrong side of wall 1")


def test_nan_force_is_refused_by_the_set_and_the_run_goes_on(models, tmp_path):
    from fmpy.fmi1 import FMICallException
    description = scenario_system(FORCE_SCENARIOS["unicycle-free"], models_dir=models)
    description.stop_time = 0.5
    with Engine(description, quiet=True) as engine:
        engine.initialize().step(100)
        plant = engine.instance("plant")
        with pytest.raises(FMICallException) as caught:
            plant.fmu.setReal([plant.component.variables["operator_force[2]"].valueReference],
                              [float("nan")])
        assert caught.value.status == 3   # fmi2Error from the set itself
        engine.run_to_end()
        data, columns = engine.recorded.copy(), list(engine.columns)
    R = data[:, [columns.index("R[1]"), columns.index("R[2]")]]
    assert data[-1, 0] == pytest.approx(0.5) and np.all(np.isfinite(R))


# -- FMU state and the committed system files ---------------------------------------------

def test_fmu_state_round_trip_across_a_wall_contact(models):
    """Saved before the contact of unicycle-wall and restored: the same contact, the
    same rows (the plant's energy state, the operator's time, the controller's mode)."""
    description = scenario_system(FORCE_SCENARIOS["unicycle-wall"], models_dir=models)
    description.stop_time = 2.5
    with Engine(description, quiet=True) as engine:
        engine.initialize().step(1500)
        state = engine.get_state()
        serialized = engine.serialize_state(state)
        first = engine.rows
        engine.step(500)
        expected = engine.recorded[first:].copy()
        restored = engine.deserialize_state(serialized)
        engine.set_state(restored)
        engine.free_state(restored)
        engine.free_state(state)
        first = engine.rows
        engine.step(500)
        actual = engine.recorded[first:].copy()
        column = engine.system.columns.index("contact_count")
    assert np.array_equal(expected, actual)
    assert expected[0, column] == 0 and expected[-1, column] == 1


@pytest.mark.parametrize("name", sorted(FORCE_SCENARIOS))
def test_committed_force_system_files_match_the_scenarios(name):
    from conftest import ROOT
    committed = (ROOT / "scenarios" / f"{name}.toml").read_text()
    assert committed == system_toml(FORCE_SCENARIOS[name]), (
        f"scenarios/{name}.toml is stale: run `cobot-fmi export-system {name}`")


@pytest.mark.parametrize("engine", ["fmpy-ssp", pytest.param("libcosim", marks=pytest.mark.skipif(
    importlib.util.find_spec("libcosimpy") is None, reason="libcosimpy is missing"))])
def test_force_driven_ssp_runs_in_other_masters(models, tmp_path, engine):
    """unicycle-wall as SSP through its first contact: libcosim and fmpy's SSP simulator
    (Jacobi) agree with the project's engine in the Jacobi scheme."""
    from cobotfmi.cosim.scenario_system import recorded
    from cobotfmi.ssp import export_ssp, run_ssp, run_ssp_fmpy, run_ssp_libcosim, validate_ssp
    scenario = FORCE_SCENARIOS["unicycle-wall"]
    path = export_ssp(scenario, tmp_path, models_dir=models)
    assert validate_ssp(path) == []
    record = recorded(scenario, 2)
    runner = {"fmpy-ssp": run_ssp_fmpy, "libcosim": run_ssp_libcosim}[engine]
    other = runner(path, stop_time=2.0, output_interval=0.01, record=record)
    ours = run_ssp(path, "jacobi", stop_time=2.0, output_interval=0.01, record=record)
    assert other.columns == ours.columns
    assert np.abs(other.data - ours.data).max() < 1e-9
    assert ours["contact_count"][-1] == 1


def test_analyze_refuses_force_driven_scenarios_clearly(tmp_path, capsys):
    from cobotfmi.cli import main
    assert main(["analyze", "unicycle-wall", "--out", str(tmp_path)]) == 2
    assert "unicycle-wall is force-driven" in capsys.readouterr().err


def test_walls_on_a_three_dimensional_cobot_are_refused_clearly():
    params = {"mode": "walls", "walls": "line point 1 0 direction 0 1 free left"}
    with pytest.raises(CobotValueError, match="two-dimensional task space; this cobot's has "
                                              "dimension 3"):
        mapping.mode_settings(params, 3)


# -- the Operator slave in-process -------------------------------------------------------

def _operator(**parameters):
    """The Operator slave in-process (no FMI), parameters set, initialised at t = 0."""
    from cobotfmi.native.model_description import slave_class
    slave = slave_class("operator")(instance_name="operator", resources=None)
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    for name, value in parameters.items():
        if isinstance(value, str):
            slave.set_string([vr[name]], [value])
        elif isinstance(value, int):
            slave.set_integer([vr[name]], [value])
        else:
            slave.set_real([vr[name]], [float(value)])
    slave.setup_experiment(0.0, 1.0, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave, vr


def _force(slave, vr):
    return slave.get_real([vr[f"operator_force[{k}]"] for k in range(1, 7)])


def test_operator_force_table_interpolates_and_pads_with_zeros():
    slave, vr = _operator(profile="force_table", dimension=2, table_times="0 1",
                          table_forces="0 0; 2 -4")
    assert _force(slave, vr) == [0.0] * 6
    slave.do_step(0.0, 0.25)
    assert _force(slave, vr) == [0.5, -1.0, 0.0, 0.0, 0.0, 0.0]
    assert slave.get_real([vr["operator_speed"]]) == [0.0]


def test_operator_hand_reads_the_cobot_motion():
    slave, vr = _operator(profile="hand", dimension=2, hand_times="0 1",
                          hand_waypoints="1 0; 1 0", hand_stiffness=300.0, hand_damping=30.0,
                          hand_force_limit=60.0)
    slave.set_real([vr["R[1]"], vr["R_dot[2]"]], [0.9, 0.5])
    # F = K (x_h - R) + B (x_h' - R_dot) = (30, -15) N, |F| < 60 N
    assert _force(slave, vr)[:3] == pytest.approx([30.0, -15.0, 0.0], abs=1e-12)
    slave.set_real([vr["R[1]"]], [0.0])  # F = (300, -15): scaled to |F| = 60 N
    F = np.array(_force(slave, vr)[:2])
    assert np.hypot(*F) == pytest.approx(60.0, rel=1e-12) and F[1] / F[0] == pytest.approx(-0.05)
    before = _force(slave, vr)
    slave.set_real([vr["R_dot[1]"]], [float("nan")])   # refused by the set: nothing stored
    assert slave.error_message is None and _force(slave, vr) == before
