"""The project's FMUs: validity, metadata, stable interfaces, and co-simulation accuracy."""

import json
import math
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cobotfmi.cli import main
from cobotfmi.cobots import JIB
from cobotfmi.core.components import CobotComponent
from cobotfmi.fmi import plant_slave
from cobotfmi.cosim import simulate_fmi, system_toml
from cobotfmi.scenarios import PAPER_SCENARIOS, SCENARIOS
from cobotfmi.simulate import simulate_reference

from conftest import ROOT

FROZEN = json.loads((Path(__file__).parent / "data" / "value_references.json").read_text())
FMU_NAMES = sorted(FROZEN)


@pytest.fixture(params=FMU_NAMES, ids=[n[:-4] for n in FMU_NAMES])
def fmu(request, models):
    return models / request.param


def test_fmu_passes_fmpy_validation(fmu):
    assert validate_fmu(str(fmu)) == []


def test_every_variable_has_a_description_and_every_real_a_defined_unit(fmu):
    md = read_model_description(fmu)
    defined = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, f"{v.name} has no description"
        if v.type == "Real":
            assert v.unit, f"{v.name} has no unit"
            assert v.unit in defined, f"{v.name}: unit {v.unit!r} is not in UnitDefinitions"


def test_value_references_are_frozen(fmu):
    md = read_model_description(fmu)
    assert {v.name: v.valueReference for v in md.modelVariables} == FROZEN[fmu.name]


def test_documentation_describes_the_fmu(fmu):
    with zipfile.ZipFile(fmu) as archive:
        html = archive.read("documentation/index.html").decode()
    assert fmu.stem in html and "Gillespie" in html


def test_shipped_modules_have_names_unique_to_the_project(fmu):
    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
        slave_module = archive.read("resources/slavemodule.txt").decode().strip()
    top_level = {n.split("/")[1].removesuffix(".py") for n in names
                 if n.startswith("resources/") and n.count("/") >= 1 and n != "resources/"}
    top_level -= {"slavemodule.txt", "pythonfmu", "cobotfmi_guid.txt"}  # not importable
    assert slave_module in top_level
    for name in top_level:
        assert re.fullmatch(r"cobotfmi_[a-z0-9_]+_[0-9a-f]{12}", name), name


def test_slave_scripts_differ_between_fmus(models):
    modules = []
    for name in FMU_NAMES:
        with zipfile.ZipFile(models / name) as archive:
            modules.append(archive.read("resources/slavemodule.txt").decode().strip())
    assert len(set(modules)) == len(modules)


def _outputs(fmu):
    md = read_model_description(fmu)
    return {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}


STANDALONE_RUNS = """
import sys
from fmpy import simulate_fmu
for name, start in [("JibCobot.fmu", {"steering_rate[1]": 0.3, "operator_speed": 1.0}),
                    ("JibController.fmu", {"R[1]": 1.5, "operator_speed": 1.0}),
                    ("Operator.fmu", {})]:
    result = simulate_fmu(sys.argv[1] + "/" + name, stop_time=0.01, step_size=0.001,
                          start_values=start)
    print(name, len(result))
"""


def test_fmus_of_one_build_run_one_after_another_in_one_process(models):
    """fmpy's simulate_fmu deletes each FMU's unzip directory after its run; the FMUs of a
    build share their runtime package by name, so the next FMU must still find its slave."""
    process = subprocess.run([sys.executable, "-c", STANDALONE_RUNS, str(models)],
                             capture_output=True, text=True, timeout=300)
    assert process.returncode == 0, process.stderr[-2000:]
    words = process.stdout.split()
    assert words[0::2] == ["JibCobot.fmu", "JibController.fmu", "Operator.fmu"]
    assert all(int(rows) > 1 for rows in words[1::2]), process.stdout


def test_plant_outputs_do_not_depend_directly_on_inputs(models):
    for name in ("JibCobot.fmu", "ScooterCobot.fmu", "UnicycleCobot.fmu"):
        outputs = _outputs(models / name)
        assert {"R[1]", "phi[1]", "T[1]", "q[1]", "u[1]", "wheel_disagreement"} <= set(outputs)
        assert all(deps == [] for deps in outputs.values()), name


def test_controller_steering_rates_depend_on_all_inputs(models):
    outputs = _outputs(models / "ScooterController.fmu")
    assert outputs["steering_rate[2]"] == sorted(
        ["phi[1]", "phi[2]", "phi[3]", "R[1]", "R[2]", "R[3]", "operator_speed",
         "operator_force[1]", "operator_force[2]", "operator_force[3]"])
    assert outputs["s_p"] == [] and outputs["R_p[1]"] == []


def test_parameters_state_their_ranges(models):
    def variables(name):
        return {v.name: v for v in read_model_description(models / name).modelVariables}
    jib = variables("JibController.fmu")
    assert float(jib["rho"].min) > 0.0
    assert float(jib["singularity_threshold"].min) > 0 and float(jib["singularity_threshold"].max) < 1
    assert float(jib["agreement_gain"].min) == 0.0
    plant = variables("JibCobot.fmu")
    assert (int(plant["substeps"].min), int(plant["substeps"].max)) == (1, 1000)
    assert jib["R[1]"].unit == "m" and variables("ScooterCobot.fmu")["R[3]"].unit == "rad"


@pytest.fixture(params=PAPER_SCENARIOS)
def paper_run(request, fmu_runs, reference_runs):
    return SCENARIOS[request.param], fmu_runs[request.param], reference_runs[request.param]


def test_cosimulation_stays_within_a_millimetre_of_the_reference(paper_run):
    scenario, fmi, reference = paper_run
    n = scenario.build().kinematics.task_dimension
    np.testing.assert_allclose(fmi.time, reference.time, atol=1e-9)
    deviation = np.abs(fmi.vector("R") - reference.vector("R")).max()
    assert deviation < 1e-3, f"{scenario.name}: {deviation:.3g}"
    assert fmi["path_distance"][-1] < 1e-6
    assert fmi.columns[:3 + n] == reference.columns[:3 + n]


def test_deviation_shrinks_in_proportion_to_the_step(models, fmu_runs, reference_runs):
    """The controller holds its steering rates over a step: first order in h."""
    scenario = SCENARIOS["jib-circle"]
    reference = reference_runs["jib-circle"]
    deviations = []
    for h in (0.004, 0.002, 0.001):
        result = simulate_fmi(scenario, models, step_size=h) if h != 0.001 else fmu_runs[scenario.name]
        R_ref = np.array([np.interp(result.time, reference.time, reference[f"R[{k}]"])
                          for k in (1, 2)]).T
        deviations.append(np.abs(result.vector("R") - R_ref).max())
    orders = np.log2(np.array(deviations[:-1]) / np.array(deviations[1:]))
    assert np.all((orders > 0.9) & (orders < 1.1)), (deviations, orders)


def _same_data(a, b):
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_data(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_data(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12)
    return a == b


def test_committed_system_files_match_the_scenarios():
    for name in SCENARIOS:
        committed = tomllib.loads((ROOT / "scenarios" / f"{name}.toml").read_text())
        assert _same_data(committed, tomllib.loads(system_toml(SCENARIOS[name]))), (
            f"scenarios/{name}.toml is stale: run `cobot-fmi export-system {name}`")


def test_run_system_from_a_committed_file(models, tmp_path):
    assert main(["run-system", str(ROOT / "scenarios" / "jib-line.toml"), "--models", str(models),
                 "--out", str(tmp_path), "--quiet"]) == 0
    header = (tmp_path / "jib-line.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and "R[1]" in header and "s_p" in header


def test_cli_runs_a_users_cobot_through_its_fmus(tmp_path):
    """`cobot-fmi run FILE.py:NAME` builds the FMUs of an architecture declared outside
    the package and runs its scenario through them."""
    spec = f"{ROOT / 'examples' / 'two_wheel_cart.py'}:cart-circle"
    models = tmp_path / "models"
    assert main(["run", spec, "--out", str(tmp_path), "--models", str(models), "--quiet",
                 "--no-figures"]) == 0
    assert (models / "TwoWheelCartController.fmu").is_file()
    header = (tmp_path / "cart-circle.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == ["time", "R[1]", "R[2]", "R[3]", "phi[1]", "phi[2]", "s_p", "path_distance"]


def test_build_command_builds_a_declared_architecture_by_path(tmp_path):
    assert main(["build", "--out", str(tmp_path), "--architecture",
                 str(ROOT / "examples" / "two_wheel_cart.py")]) == 0
    assert {p.name for p in tmp_path.glob("*.fmu")} == set(FMU_NAMES)


def test_cosimulation_through_an_operator_reversal(models):
    """The operator pushes forwards, stops and pushes backwards: through the FMUs the
    jib still converges onto its circle, and stays within the bound of the reference."""
    import dataclasses
    scenario = dataclasses.replace(SCENARIOS["jib-circle"], operator={
        "type": "table", "times": [0.0, 3.0, 4.0], "speeds": [1.0, 1.0, -1.0]})
    fmi, reference = simulate_fmi(scenario, models), simulate_reference(scenario)
    # At the reversal the command jumps (dR' is taken along the direction of motion),
    # which a held command follows a step late: measured 1.1e-3 at 1 ms, first order
    # in h (2.2e-3 at 2 ms, 5.6e-4 at 0.5 ms), so this run is held to 2e-3.
    assert np.abs(fmi.vector("R") - reference.vector("R")).max() < 2e-3
    assert fmi["path_distance"][-1] < 1e-5


class _JibPlant(plant_slave.CobotPlantSlave):
    """The Jib plant slave, in-process (no FMI)."""

    MAPS = JIB.maps()


def _vr(slave, name):
    return next(v.value_reference for v in slave.vars.values() if v.name == name)


def test_plant_builds_its_core_objects_once_per_initialisation(monkeypatch):
    built = []

    def counting(*args):
        built.append(args)
        return CobotComponent(*args)

    monkeypatch.setattr(plant_slave, "CobotComponent", counting)
    slave = _JibPlant(instance_name="plant")
    slave.set_real([_vr(slave, "R_start[1]"), _vr(slave, "R_start[2]")], [1.5, 0.5])
    slave.setup_experiment(0.0, 1.0, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert len(built) == 1 and slave.error_message is None
    np.testing.assert_array_equal(slave.R, [1.5, 0.5])


def test_plant_rebuilds_for_a_parameter_set_in_initialisation_mode(monkeypatch):
    built = []

    def counting(*args):
        built.append(args)
        return CobotComponent(*args)

    monkeypatch.setattr(plant_slave, "CobotComponent", counting)
    slave = _JibPlant(instance_name="plant")
    slave.setup_experiment(0.0, 1.0, None)
    slave.enter_initialization_mode()
    np.testing.assert_array_equal(slave.R, [1.0, 0.0])  # the default start, readable now
    slave.set_real([_vr(slave, "R_start[1]")], [2.0])
    slave.exit_initialization_mode()
    assert len(built) == 2 and slave.error_message is None
    np.testing.assert_array_equal(slave.R, [2.0, 0.0])
