"""SSP export of the scenario systems, and the same SSP in fmpy's SSP simulator and libcosim.

Both engines step all FMUs in parallel and exchange afterwards (Jacobi; see
docs/engine.md), so they cannot reproduce the project's engine (Gauss-Seidel) to
1e-9.  They are compared to 1e-9 with the project's engine in its ``"jacobi"`` scheme
(:func:`cobotfmi.ssp.run_ssp`), and their accuracy against the reference simulator is pinned
to the measured values below.  The controller FMU answers a Jacobi master's read
after a step with its outputs for the cobot's predicted state at the new time
(:meth:`cobotfmi.core.components.SteeringComponent.predict_inputs`), so the
Jacobi scheme stays within the 1e-3 bound too (without that prediction it missed
it by 10x on jib-circle).
"""

import dataclasses
import importlib.util
import json
import subprocess
import sys
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import read_ssd

from cobotfmi.cli import main
from cobotfmi.cosim import RECORDED, run_system, scenario_system
from cobotfmi.scenarios import PAPER_SCENARIOS, SCENARIOS
from cobotfmi.ssp import (SSP_NAMESPACES, export_ssp, run_ssp, run_ssp_fmpy, run_ssp_libcosim,
                          ssp_experiment, ssp_system, validate_ssp)

needs_libcosim = pytest.mark.skipif(importlib.util.find_spec("libcosimpy") is None,
                                    reason="libcosimpy (a test dependency: pip install -e '.[test]') is missing")

NS = {k: v for k, v in SSP_NAMESPACES.items()}
BOUND = 1e-3  # the project's correctness bound: max |R - R_reference| at h = 1 ms
#: max |R - R_reference| at h = 1 ms of the Jacobi scheme (libcosim, fmpy's SSP simulator),
#: measured; the project engine's are 7.18e-4, 9.00e-4 and 2.43e-4.
JACOBI_DEVIATION = {"jib-line": 7.523e-4, "jib-circle": 9.095e-4, "scooter-helix": 2.429e-4}
ENGINES = {"libcosim": run_ssp_libcosim, "fmpy-ssp": run_ssp_fmpy}
ENGINE_PARAMS = [pytest.param("fmpy-ssp"), pytest.param("libcosim", marks=needs_libcosim)]




@pytest.fixture(scope="module")
def ssp_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("ssp")


@pytest.fixture(scope="module")
def ssp_files(fmus, ssp_dir):
    """Scenario -> SSP with the FMUs' whole interface as connectors."""
    return {name: export_ssp(name, ssp_dir, models_dir=fmus) for name in PAPER_SCENARIOS}


@pytest.fixture(scope="module")
def lean_ssp_files(fmus, ssp_dir):
    """Scenario -> SSP with only the connected connectors (fmpy reads every output connector)."""
    return {name: export_ssp(name, ssp_dir, models_dir=fmus, connectors="connected", name=f"{name}-lean")
            for name in PAPER_SCENARIOS}


@pytest.fixture(scope="module")
def references(reference_runs):
    return {name: reference_runs[name] for name in PAPER_SCENARIOS}


@pytest.fixture(scope="module")
def jib_line_runs(fmus, ssp_files):
    """jib-line recorded as in simulate_fmi by each engine and by the Jacobi loop."""
    path = ssp_files["jib-line"]
    runs = {engine: run(path, output_interval=0.01, record=RECORDED) for engine, run in ENGINES.items()
            if engine != "libcosim" or importlib.util.find_spec("libcosimpy") is not None}
    runs["jacobi-loop"] = run_ssp(path, "jacobi", output_interval=0.01, record=RECORDED)
    runs["master"] = run_ssp(path, "gauss-seidel", output_interval=0.01, record=RECORDED)
    return runs


def ssd_root(path):
    with zipfile.ZipFile(path) as archive:
        return ET.fromstring(archive.read("SystemStructure.ssd"))


def max_deviation(a, b, columns=None):
    columns = [c for c in (columns or a.columns) if c != "time"]
    return max(float(np.abs(a[c] - b[c]).max()) for c in columns)


# -- the archive ---------------------------------------------------------------------


def test_archive_holds_the_ssd_the_fmus_and_one_parameter_set_per_component(ssp_files):
    with zipfile.ZipFile(ssp_files["jib-line"]) as archive:
        names = set(archive.namelist())
    assert names == {"SystemStructure.ssd", "resources/Operator.fmu", "resources/JibCobot.fmu",
                     "resources/JibController.fmu", "resources/operator.ssv", "resources/plant.ssv",
                     "resources/controller.ssv"}
    components = ssd_root(ssp_files["jib-line"]).findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [(c.get("name"), c.get("source")) for c in components] == [
        ("operator", "resources/Operator.fmu"), ("plant", "resources/JibCobot.fmu"),
        ("controller", "resources/JibController.fmu")]


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_archive_is_valid_against_the_ssp_schema_and_its_fmus(ssp_files, lean_ssp_files, name):
    assert validate_ssp(ssp_files[name]) == []
    assert validate_ssp(lean_ssp_files[name]) == []


def _rewrite(path, target, member, edit):
    with zipfile.ZipFile(path) as source, zipfile.ZipFile(target, "w") as copy:
        for item in source.namelist():
            data = source.read(item)
            if item == member:
                data = edit(data.decode()).encode()
            if data is not None:
                copy.writestr(item, data)
    return target


CORRUPTIONS = {
    "missing-version": ("SystemStructure.ssd", lambda t: t.replace(' version="1.0"', "", 1),
                        "attribute 'version' is required"),
    "wrong-connector-kind": ("SystemStructure.ssd",
                             lambda t: t.replace('name="R[1]" kind="output"', 'name="R[1]" kind="input"', 1),
                             "connector 'R[1]' has kind 'input' but the FMU variable has causality 'output'"),
    "wrong-unit": ("SystemStructure.ssd", lambda t: t.replace('unit="m/s"', 'unit="km/h"', 1),
                   "has unit 'km/h' but the FMU variable has unit 'm/s'"),
    "unknown-parameter": ("resources/plant.ssv", lambda t: t.replace('name="rho"', 'name="rhoo"'),
                          "parameter 'rhoo' is not a variable of the FMU"),
    "parameter-of-the-wrong-type": ("resources/controller.ssv",
                                    lambda t: t.replace('<ssv:String value="line" />',
                                                        '<ssv:Real value="1.0" />'),
                                    "'path_type' is given as Real but the FMU variable is a String"),
    "connection-to-an-output": ("SystemStructure.ssd",
                                lambda t: t.replace('endElement="controller" endConnector="R[1]"',
                                                    'endElement="controller" endConnector="s_p"', 1),
                                "must go from an output to an input"),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS), ids=sorted(CORRUPTIONS))
def test_validation_names_what_is_wrong(ssp_files, tmp_path, case):
    member, edit, expected = CORRUPTIONS[case]
    broken = _rewrite(ssp_files["jib-line"], tmp_path / "broken.ssp", member, edit)
    problems = validate_ssp(broken)
    assert any(expected in p for p in problems), problems


def test_connectors_have_the_fmu_variables_types_and_units(ssp_files, tmp_path):
    root = ssd_root(ssp_files["scooter-helix"])
    units = {u.get("name") for u in root.findall("ssd:Units/ssc:Unit", NS)}
    connected = {(c.get("endElement"), c.get("endConnector"))
                 for c in root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)}
    for component in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        fmu = tmp_path / f"{component.get('name')}.fmu"
        with zipfile.ZipFile(ssp_files["scooter-helix"]) as archive:
            fmu.write_bytes(archive.read(component.get("source")))
        model = read_model_description(str(fmu))
        # every output and every connected input (the unconnected ones, such as the force
        # inputs of a speed-driven system, take the constants bound by the parameter set)
        interface = {v.name: v for v in model.modelVariables if v.causality == "output" or (
            v.causality == "input" and (component.get("name"), v.name) in connected)}
        connectors = component.findall("ssd:Connectors/ssd:Connector", NS)
        assert sorted(c.get("name") for c in connectors) == sorted(interface)
        for connector in connectors:
            variable = interface[connector.get("name")]
            typed = connector[0]
            assert typed.tag == f"{{{NS['ssc']}}}{variable.type}"
            if variable.type == "Real":
                assert typed.get("unit") == variable.unit and variable.unit in units


def test_parameter_values_round_trip_exactly(fmus, ssp_files, tmp_path):
    for name in PAPER_SCENARIOS:
        original = scenario_system(SCENARIOS[name], 0.001, None, fmus)
        read = ssp_system(ssp_files[name], tmp_path / name)
        for component, spec in original.components.items():
            expected = {}
            for key, value in spec.parameters.items():
                if isinstance(value, list):
                    expected.update({f"{key}[{i}]": v for i, v in enumerate(value, start=1)})
                else:
                    expected[key] = value
            got = read.components[component].parameters
            assert got == expected, f"{name}.{component}: {set(got.items()) ^ set(expected.items())}"
            assert all(type(got[k]) is type(v) or isinstance(v, float) for k, v in expected.items())
        assert (read.start_time, read.stop_time, read.step_size) == (0.0, original.stop_time, 0.001)


def test_connected_inputs_start_at_their_sources_initial_values(ssp_files):
    """So that fmpy's SSP simulator, which sets no input during initialization, starts right."""
    with zipfile.ZipFile(ssp_files["scooter-helix"]) as archive:
        ssv = ET.fromstring(archive.read("resources/controller.ssv"))
    values = {p.get("name"): float(p[0].get("value")) for p in ssv.findall("ssv:Parameters/ssv:Parameter", NS)
              if p.get("name").startswith(("R[", "phi["))}
    assert values == {"R[1]": 1.5, "R[2]": 0.0, "R[3]": np.pi / 2,
                      "phi[1]": np.pi / 2, "phi[2]": np.pi / 2, "phi[3]": np.pi / 2}


def test_default_experiment_states_the_step_for_libcosim(ssp_files):
    experiment = ssp_experiment(ssp_files["jib-line"])
    assert (experiment.start_time, experiment.stop_time, experiment.step_size) == (0.0, 10.0, 0.001)


def test_fmpy_reads_the_archive(ssp_files):
    ssd = read_ssd(str(ssp_files["jib-line"]))  # validates the SSD and the .ssv files
    assert [c.name for c in ssd.system.elements] == ["operator", "plant", "controller"]
    assert len(ssd.system.connections) == 6  # scalar: speed x2, R[1], R[2], phi[1], steering_rate[1]
    assert all(len(c.parameterBindings[0].parameterValues[0].parameters) > 0 for c in ssd.system.elements)


def test_the_project_master_runs_the_archive_like_the_scenario(fmus, ssp_files, tmp_path):
    original = dataclasses.replace(scenario_system(SCENARIOS["jib-line"], 0.001, 0.01, fmus), stop_time=2.0)
    from_ssp = ssp_system(ssp_files["jib-line"], tmp_path, output_variables=RECORDED, stop_time=2.0)
    from_ssp.output_interval = 0.01
    assert np.array_equal(run_system(from_ssp, quiet=True).data, run_system(original, quiet=True).data)


# -- fmpy's SSP simulator as shipped -----------------------------------------------------

UNMODIFIED = r'''
import json, sys
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import ParameterSet, read_ssd
path, with_parameters = sys.argv[1], sys.argv[2] == "1"
parameters = None
if with_parameters:
    parameters = ParameterSet(name="bindings")
    for component in read_ssd(path).system.elements:
        for p in component.parameterBindings[0].parameterValues[0].parameters:
            p.name = f"{component.name}.{p.name}"
            parameters.parameters.append(p)
try:
    simulate_ssp(path, stop_time=0.01, step_size=0.001, parameter_set=parameters)
    print(json.dumps({"error": None}))
except Exception as error:
    print(json.dumps({"error": f"{type(error).__name__}: {error}"}))
'''


@pytest.mark.parametrize("with_parameters, expected", [
    (True, "Unsupported type: String"),
    (False, "fmi2DoStep failed with status 3 (error)"),
], ids=["with-the-bindings-as-parameter-set", "without-parameters"])
def test_fmpy_simulate_ssp_as_shipped_cannot_run_the_system(ssp_files, with_parameters, expected):
    """Why run_ssp_fmpy corrects fmpy's simulator (see cobotfmi.ssp): strings, and inputs at 0."""
    process = subprocess.run([sys.executable, "-c", UNMODIFIED, str(ssp_files["jib-line"]),
                              "1" if with_parameters else "0"], capture_output=True, text=True, timeout=120)
    assert process.returncode == 0, process.stderr[-2000:]
    assert expected in json.loads(process.stdout.splitlines()[-1])["error"]


# -- libcosim -------------------------------------------------------------------------


@needs_libcosim
def test_libcosim_loads_the_archive(ssp_files):
    from libcosimpy.CosimExecution import CosimExecution

    execution = CosimExecution.from_ssp_file(str(ssp_files["jib-line"]), step_size=1_000_000)
    assert sorted(info.name.decode() for info in execution.slave_infos()) == ["controller", "operator",
                                                                               "plant"]


# -- schemes and accuracy ---------------------------------------------------------------


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
def test_engine_agrees_with_the_jacobi_loop_to_1e9(jib_line_runs, engine):
    run, loop = jib_line_runs[engine], jib_line_runs["jacobi-loop"]
    assert run.columns == loop.columns
    assert np.array_equal(run.time, loop.time)
    deviation = max_deviation(run, loop)
    assert deviation < 1e-9, f"{engine} differs from the Jacobi loop by {deviation:.3g}"


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
def test_engine_differs_from_the_project_master_by_its_scheme(jib_line_runs, engine):
    """Jacobi vs Gauss-Seidel: the controller's prediction holds the operator speed of
    the step before, so under the paper's speed ramp a small difference remains, far
    above 1e-9 and far below the correctness bound."""
    deviation = max_deviation(jib_line_runs[engine], jib_line_runs["master"], ["R[1]", "R[2]"])
    assert 1e-9 < deviation < 2e-4, f"{engine} vs the master: {deviation:.3g}"


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
@pytest.mark.parametrize("engine", ENGINE_PARAMS)
def test_engine_deviation_from_the_reference_is_the_measured_one(jib_line_runs, lean_ssp_files, references,
                                                                engine, name):
    """Within the 1e-3 bound for every paper scenario, and as measured."""
    if name == "jib-line":
        result = jib_line_runs[engine]
    else:
        result = ENGINES[engine](lean_ssp_files[name], output_interval=0.01, record=["plant.R"])
    deviation = float(np.abs(result.vector("R") - references[name].vector("R")).max())
    assert deviation == pytest.approx(JACOBI_DEVIATION[name], rel=0.05), (
        f"{engine} on {name}: max |R - R_ref| = {deviation:.4g}, documented {JACOBI_DEVIATION[name]:.4g}")
    assert deviation < BOUND


# -- command line ------------------------------------------------------------------------


def test_cli_export_ssp_writes_a_valid_archive(fmus, tmp_path, capsys):
    assert main(["export-ssp", "jib-circle", "--out", str(tmp_path), "--models", str(fmus)]) == 0
    assert validate_ssp(tmp_path / "jib-circle.ssp") == []
    assert f"wrote {tmp_path / 'jib-circle.ssp'}" in capsys.readouterr().out


@pytest.mark.parametrize("engine", [pytest.param("libcosim", marks=needs_libcosim), "fmpy"])
def test_cli_run_ssp_writes_a_csv(ssp_files, tmp_path, engine):
    assert main(["run-ssp", str(ssp_files["jib-line"]), "--engine", engine, "--stop", "0.5",
                 "--out", str(tmp_path)]) == 0
    csv = tmp_path / f"jib-line-{engine}.csv"
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape[0] == 51 and data[-1, 0] == pytest.approx(0.5)
