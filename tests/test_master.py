"""Tests of the co-simulation engine :mod:`cobotfmi.cosim`.

The FMUs are tiny pythonfmu slaves from ``tests/master_fixtures`` (an
integrator without direct feedthrough, a gain with direct feedthrough, a
two-channel integrator with array variables and an Integer/Boolean
pass-through), built once per test session.  Their ``to_xml`` adds the
``ModelStructure`` dependencies that pythonfmu 0.7.0 leaves out.
"""

from __future__ import annotations

import csv
import gc
import io
import re
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

from cobotfmi.cosim import (
    AlgebraicLoopError,
    Connection,
    Engine,
    SimulationError,
    System,
    SystemDescription,
    SystemDescriptionError,
    WiringError,
    load_system,
    run_system,
)
from cobotfmi.cosim.instance import LOG_SINKS
from cobotfmi.cosim.wiring import direct_feedthrough
from cobotfmi.results import SimulationResult

FIXTURE_DIR = Path(__file__).parent / "master_fixtures"
FIXTURE_SCRIPTS = {
    "integrator": "cobotfmi_master_fixture_integrator.py",
    "gain": "cobotfmi_master_fixture_gain.py",
    "vector": "cobotfmi_master_fixture_vector.py",
    "logic": "cobotfmi_master_fixture_logic.py",
}


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """Build the fixture FMUs once per session; kind -> path of the .fmu file."""
    builder = pytest.importorskip("pythonfmu.builder").FmuBuilder
    if not builder.has_binary():
        pytest.skip("pythonfmu has no binary for this platform")
    destination = tmp_path_factory.mktemp("master_fmus")
    return {
        kind: Path(builder.build_FMU(FIXTURE_DIR / script, dest=destination,
                                     needsExecutionTool="false"))
        for kind, script in FIXTURE_SCRIPTS.items()
    }


def feedback_loop(fmus, k=-2.0, step_size=1e-3, stop_time=1.0, **timing) -> SystemDescription:
    """x' = k x: integrator output through a gain back into the integrator."""
    system = SystemDescription(name="feedback", stop_time=stop_time, step_size=step_size, **timing)
    system.add_component("integrator", fmus["integrator"], parameters={"x0": 1.0})
    system.add_component("gain", fmus["gain"], parameters={"k": k})
    system.connect("integrator.x", "gain.u")
    system.connect("gain.y", "integrator.u")
    return system


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(newline="") as stream:
        rows = list(csv.reader(stream))
    return rows[0], np.array(rows[1:], dtype=float).reshape(len(rows) - 1, len(rows[0]))


# --------------------------------------------------------------------------
# Numerics and ordering
# --------------------------------------------------------------------------


def test_feedback_loop_is_first_order_accurate(fmus):
    errors = {}
    for h in (2e-3, 1e-3, 5e-4):
        results = run_system(feedback_loop(fmus, k=-2.0, step_size=h), quiet=True)
        t, x = results.time, results["x"]
        steps = np.arange(len(t))
        # Gauss-Seidel exchange: the gain sees x(t_k) -> exactly explicit Euler
        np.testing.assert_allclose(x, (1.0 - 2.0 * h) ** steps, rtol=1e-12)
        np.testing.assert_allclose(t, steps * h, rtol=0, atol=1e-15)
        errors[h] = np.max(np.abs(x - np.exp(-2.0 * t)))
    assert errors[1e-3] == pytest.approx(errors[2e-3] / 2, rel=0.05)
    assert errors[5e-4] == pytest.approx(errors[1e-3] / 2, rel=0.05)
    assert errors[1e-3] < 1e-3


def test_order_follows_direct_feedthrough_not_declaration(fmus):
    # declared against the data flow: stepping in declaration order would make
    # gain2 read gain1.y of the previous communication point
    system = SystemDescription(name="chain", stop_time=0.05, step_size=1e-3)
    system.add_component("gain2", fmus["gain"], parameters={"k": 3.0})
    system.add_component("gain1", fmus["gain"], parameters={"k": 2.0})
    system.add_component("integrator", fmus["integrator"], parameters={"x0": 0.5},
                         inputs={"u": 1.0})
    system.connect("gain1.y", "gain2.u")
    system.connect("integrator.x", "gain1.u")
    checked = System.from_description(system)
    assert checked.order == ["integrator", "gain1", "gain2"]
    results = run_system(checked, quiet=True)
    x = results["x"]
    np.testing.assert_allclose(x, 0.5 + results.time, rtol=1e-12)
    np.testing.assert_allclose(results["gain1.y"], 2.0 * x, rtol=1e-12)
    np.testing.assert_allclose(results["gain2.y"], 6.0 * x, rtol=1e-12)
    assert results["steps"][-1] == 50


def test_missing_dependencies_attribute_means_feedthrough_from_all_inputs():
    from fmpy.model_description import ModelDescription, ModelVariable, Unknown

    u1 = ModelVariable(name="u1", causality="input", type="Real")
    u2 = ModelVariable(name="u2", causality="input", type="Real")
    y_all = ModelVariable(name="y_all", causality="output", type="Real")
    y_none = ModelVariable(name="y_none", causality="output", type="Real")
    y_u2 = ModelVariable(name="y_u2", causality="output", type="Real")
    y_unlisted = ModelVariable(name="y_unlisted", causality="output", type="Real")
    model = ModelDescription(modelVariables=[u1, u2, y_all, y_none, y_u2, y_unlisted])
    model.outputs = [Unknown(variable=y_all, dependencies=None),
                     Unknown(variable=y_none, dependencies=[]),
                     Unknown(variable=y_u2, dependencies=[u2])]
    assert direct_feedthrough(model) == {
        "y_all": {"u1", "u2"}, "y_none": set(), "y_u2": {"u2"}, "y_unlisted": {"u1", "u2"},
    }


def test_algebraic_loop_is_detected(fmus):
    system = SystemDescription(name="loop", stop_time=1.0)
    system.add_component("gain1", fmus["gain"])
    system.add_component("gain2", fmus["gain"])
    system.connect("gain1.y", "gain2.u")
    system.connect("gain2.y", "gain1.u")
    with pytest.raises(AlgebraicLoopError, match="algebraic loop") as caught:
        System.from_description(system)
    assert isinstance(caught.value, WiringError)
    assert set(caught.value.cycle) == {"gain1.y", "gain2.u", "gain2.y", "gain1.u"}


def test_gain_fed_back_onto_itself_is_an_algebraic_loop(fmus):
    system = SystemDescription(name="self_loop", stop_time=1.0)
    system.add_component("gain", fmus["gain"])
    system.connect("gain.y", "gain.u")
    with pytest.raises(AlgebraicLoopError, match=r"gain\.y -> gain\.u -> gain\.y"):
        System.from_description(system)


def test_components_that_need_each_other_first_cannot_be_ordered(fmus):
    # no variable-level loop, but each component has an output with direct
    # feedthrough from an input fed by the other one
    system = SystemDescription(name="crossed", stop_time=1.0)
    system.add_component("first", fmus["logic"], inputs={"count_in": 0})
    system.add_component("second", fmus["logic"], inputs={"enable": True})
    system.connect("first.count_out", "second.count_in")
    system.connect("second.active", "first.enable")
    with pytest.raises(AlgebraicLoopError, match=r"components first -> second -> first .* cannot "
                                                 r"be ordered") as caught:
        System.from_description(system)
    assert caught.value.cycle == ["first", "second", "first"]


def test_integer_outputs_and_constant_inputs(fmus):
    system = SystemDescription(name="ramp", stop_time=0.01, step_size=1e-3)
    system.add_component("integrator", fmus["integrator"], parameters={"x0": 0}, inputs={"u": 2})
    results = run_system(system, quiet=True)
    assert results.columns == ["time", "x", "steps"]
    np.testing.assert_array_equal(results["steps"], np.arange(11))
    np.testing.assert_allclose(results["integrator.x"], 2.0 * results.time, rtol=1e-12)


def test_integer_and_boolean_signals_and_parameters(fmus):
    system = SystemDescription(name="logic", stop_time=0.005, step_size=1e-3)
    system.add_component("logic", fmus["logic"], parameters={"offset": 10, "invert": True},
                         inputs={"enable": False})
    system.add_component("integrator", fmus["integrator"], inputs={"u": 0.0})
    system.connect("integrator.steps", "logic.count_in")
    system.output_variables = ["logic.count_out", "logic.active", "integrator.steps"]
    checked = System.from_description(system)
    assert checked.order == ["integrator", "logic"]
    results = run_system(checked, quiet=True)
    np.testing.assert_array_equal(results["count_out"], 10 + np.arange(6))
    np.testing.assert_array_equal(results["active"], np.ones(6))
    system.components["logic"].parameters["invert"] = 1
    with pytest.raises(WiringError, match=r"parameter 'logic.invert' = 1: expected true or false"):
        System.from_description(system)
    system.components["logic"].parameters.update(invert=False, offset=1.5)
    with pytest.raises(WiringError, match=r"parameter 'logic.offset' = 1.5: expected an integer"):
        System.from_description(system)


# --------------------------------------------------------------------------
# Wiring checks
# --------------------------------------------------------------------------


def wiring_problems(system: SystemDescription) -> list[str]:
    with pytest.raises(WiringError) as caught:
        System.from_description(system)
    return caught.value.problems


@pytest.mark.parametrize(
    "change, expected",
    [
        (lambda s: s.connect("nothere.x", "gain.u"), r"unknown component 'nothere'"),
        (lambda s: s.connections.__setitem__(0, Connection("integrator.nope", "gain.u")),
         r"'integrator.nope'.*no variable 'nope'"),
        (lambda s: s.connections.__setitem__(0, Connection("gain.k", "gain.u")),
         r"'gain.k' is not an output"),
        (lambda s: s.connections.__setitem__(1, Connection("gain.y", "integrator.x")),
         r"'integrator.x' is not an input"),
        (lambda s: s.connections.__setitem__(0, Connection("integrator.steps", "gain.u")),
         r"type mismatch: 'integrator.steps' is Integer but 'gain.u' is Real"),
        (lambda s: (s.add_component("other", s.components["integrator"].fmu, inputs={"u": 0.0}),
                    s.connect("other.x", "gain.u")),
         r"input 'gain.u' is connected 2 times \(from integrator.x, other.x\)"),
        (lambda s: s.connections.pop(0), r"input 'gain.u' is not connected"),
        (lambda s: s.components["integrator"].parameters.update(x=2.0),
         r"'integrator.x' is not a parameter \(causality 'output'"),
        (lambda s: s.components["gain"].parameters.update(kk=2.0),
         r"parameter 'gain.kk'.*no variable 'kk'.*did you mean 'k'"),
        (lambda s: s.components["gain"].parameters.update(k="fast"),
         r"parameter 'gain.k' = 'fast': expected a number"),
        (lambda s: s.components["integrator"].inputs.update(u=1.0),
         r"input 'integrator.u' is connected .* and also given a constant"),
        (lambda s: s.components["gain"].inputs.update(k=1.0), r"'gain.k' is not an input"),
        (lambda s: setattr(s.components["gain"], "fmu", "no_such_gain.fmu"),
         r"component 'gain': FMU file 'no_such_gain.fmu' not found"),
        (lambda s: setattr(s, "output_variables", ["gain.nothing"]),
         r"output variable 'gain.nothing'.*no variable 'nothing'"),
    ],
    ids=["unknown-component", "unknown-variable", "from-non-output", "to-non-input",
         "type-mismatch", "input-connected-twice", "input-unconnected", "not-a-parameter",
         "unknown-parameter", "parameter-type", "constant-on-connected-input",
         "constant-on-non-input", "unknown-fmu-file", "unknown-output-variable"],
)
def test_wiring_error_names_the_offending_variable(fmus, change, expected):
    system = feedback_loop(fmus)
    system.output_variables = ["integrator.x"]
    change(system)
    problems = wiring_problems(system)
    assert any(re.search(expected, p) for p in problems), problems


def test_wiring_error_reports_all_problems_at_once(fmus):
    system = feedback_loop(fmus)
    system.components["gain"].parameters["kk"] = 1.0
    system.components["integrator"].parameters["x"] = 1.0
    system.connect("integrator.steps", "gain.k")
    with pytest.raises(WiringError) as caught:
        System.from_description(system)
    message = str(caught.value)
    assert len(caught.value.problems) == 4, caught.value.problems
    for name in ("gain.kk", "integrator.x", "integrator.steps", "gain.k"):
        assert name in message
    assert isinstance(caught.value, ValueError)


def test_list_parameters_must_match_array_size(fmus):
    system = SystemDescription(name="vec", stop_time=0.01)
    system.add_component("a", fmus["vector"], parameters={"x0": [1.0, 2.0, 3.0], "rate": [1.0]},
                         inputs={"u": [0.0, 0.0]})
    problems = wiring_problems(system)
    assert any("got 3 values for the 2 elements x0[1..2]" in p for p in problems), problems
    assert any("'a.rate' is a scalar but got a list" in p for p in problems), problems


def test_vector_connection_sides_must_match(fmus):
    system = SystemDescription(name="vec", stop_time=0.01)
    system.add_component("a", fmus["vector"], inputs={"u": [0.0, 0.0]})
    system.add_component("g", fmus["gain"])
    system.connect("a.x", "g.u")
    problems = wiring_problems(system)
    assert any("do not match element by element" in p and "a: 2 variables (x[1], x[2])" in p
               for p in problems), problems


# --------------------------------------------------------------------------
# Results, CSV, progress
# --------------------------------------------------------------------------


def test_csv_has_header_and_rows_on_the_output_grid(fmus, tmp_path):
    system = feedback_loop(fmus, step_size=1e-3, stop_time=0.1, output_interval=0.01)
    system.output_variables = ["integrator.x", "gain.y", "integrator.steps"]
    out = tmp_path / "nested" / "feedback.csv"
    results = run_system(system, out_csv=out, quiet=True)
    header, rows = read_csv(out)
    assert header == ["time", "x", "y", "steps"] == results.columns
    assert results.csv_path == out
    np.testing.assert_allclose(rows[:, 0], np.linspace(0.0, 0.1, 11), atol=1e-15)
    np.testing.assert_array_equal(rows, results.data)  # repr round-trips exactly
    np.testing.assert_array_equal(rows[:, 3], np.arange(0, 101, 10))
    assert results.n_steps == 100
    assert results.variables == {"x": "integrator.x", "y": "gain.y", "steps": "integrator.steps"}


def test_stop_time_off_the_output_grid_is_still_recorded(fmus):
    results = run_system(feedback_loop(fmus, stop_time=0.025, output_interval=0.01), quiet=True)
    np.testing.assert_allclose(results.time, [0.0, 0.01, 0.02, 0.025], atol=1e-15)


def test_results_accessors(fmus):
    results = run_system(feedback_loop(fmus, stop_time=0.01), quiet=True)
    assert set(results.as_dict()) == {"time", "x", "steps", "y"}
    np.testing.assert_array_equal(results.as_dict()["y"], results["gain.y"])
    assert "integrator.x" in results and "x" in results
    with pytest.raises(KeyError, match="no column 'z'"):
        results["z"]
    assert results.n_steps == 10 and results.wall_time > 0
    assert results.real_time_factor > 0


def test_progress_line_can_be_forced_to_a_stream(fmus):
    stream = io.StringIO()
    run_system(feedback_loop(fmus, stop_time=0.05), progress=stream)
    text = stream.getvalue()
    assert "feedback: t = 0.050 / 0.05 s (100.0 %)" in text and "x real time" in text


def test_no_progress_when_quiet_or_not_a_terminal(fmus, capsys):
    run_system(feedback_loop(fmus, stop_time=0.01))  # pytest's stderr is not a TTY
    run_system(feedback_loop(fmus, stop_time=0.01), quiet=True, progress=None)
    assert capsys.readouterr().err == ""


# --------------------------------------------------------------------------
# Failures
# --------------------------------------------------------------------------


def test_failing_fmu_raises_with_partial_csv_and_log(fmus, tmp_path):
    system = SystemDescription(name="failing", stop_time=1.0, step_size=1e-3)
    system.add_component("healthy", fmus["integrator"], inputs={"u": 1.0})
    system.add_component("integrator", fmus["integrator"],
                         parameters={"x0": 0.0, "fail_at_time": 0.0105}, inputs={"u": 1.0})
    out = tmp_path / "failing.csv"
    with pytest.raises(SimulationError) as caught:
        run_system(system, out_csv=out, quiet=True)
    error = caught.value
    assert error.component == "integrator"
    assert error.function == "fmi2DoStep" and error.status == 4
    assert error.time == pytest.approx(0.011)
    assert error.csv_path == out
    assert any("integrator gives up at t=0.011" in m for m in error.log_messages)
    assert "component 'integrator'" in str(error) and str(out) in str(error)
    header, rows = read_csv(out)
    assert header == ["time", "healthy.x", "healthy.steps", "integrator.x", "integrator.steps"]
    np.testing.assert_allclose(rows[:, 0], np.arange(12) * 1e-3, atol=1e-15)  # up to t = 0.011
    np.testing.assert_allclose(rows[-1, 3], 0.011, rtol=1e-12)
    np.testing.assert_array_equal(error.results.data, rows)
    assert LOG_SINKS == {}  # all instances released
    # the healthy instance's log stayed separate
    assert not any("gives up" in m for m in error.results.log_messages["healthy"])


@pytest.mark.parametrize("fail_at_time", [0.0, 0.3])
def test_runs_keep_working_after_a_fatal_fmu_error(fmus, fail_at_time):
    # pythonfmu 0.7.0 releases a slave's Python objects when it reports a
    # Python exception as fmi2Fatal; freeing that instance again crashed the
    # interpreter (after a few hundred steps of allocations), so the master
    # must not call the FMU after fmi2Fatal.
    system = SystemDescription(name="failing", stop_time=0.5, step_size=1e-3)
    system.add_component("integrator", fmus["integrator"],
                         parameters={"fail_at_time": fail_at_time}, inputs={"u": 1.0})
    system.add_component("bystander", fmus["integrator"], inputs={"u": 1.0})
    for _ in range(3):
        with pytest.raises(SimulationError, match=f"at t = {fail_at_time:g} s"):
            run_system(system, quiet=True)
        gc.collect()
    assert run_system(feedback_loop(fmus, stop_time=0.01), quiet=True).n_steps == 10
    assert LOG_SINKS == {}


# --------------------------------------------------------------------------
# TOML descriptions
# --------------------------------------------------------------------------

ROTATION_TOML = """
    [system]
    name = "rotation"
    step_size = 0.01
    stop_time = 1.0

    [components.a]
    fmu = "{fmu}"
    [components.a.parameters]
    rate = 1.0
    x0 = [1.0, 0.5]

    [components.b]
    fmu = "{fmu}"
    [components.b.parameters]
    rate = -1
    "x0[2]" = 0.25

    [[connections]]
    from = "a.x"
    to = "b.u"

    [[connections]]
    from = "b.x"
    to = "a.u"

    [output]
    variables = ["a.x", "b.x[2]"]
"""


def expected_rotation(steps: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Explicit Euler for a' = b, b' = -a with a(0) = (1, 0.5), b(0) = (0, 0.25)."""
    a, b = np.array([1.0, 0.5]), np.array([0.0, 0.25])
    history_a, history_b = [a.copy()], [b.copy()]
    for _ in range(steps):
        a, b = a + h * b, b - h * a
        history_a.append(a.copy())
        history_b.append(b.copy())
    return np.array(history_a), np.array(history_b)


def test_toml_with_vector_shorthand_and_models_dir(fmus, tmp_path):
    scenario = tmp_path / "scenarios" / "rotation.toml"
    scenario.parent.mkdir()
    scenario.write_text(textwrap.dedent(ROTATION_TOML.format(fmu=fmus["vector"].name)))
    description = load_system(scenario, models_dir=fmus["vector"].parent)
    assert description.name == "rotation" and description.step_size == 0.01
    assert description.components["a"].parameters["x0"] == [1.0, 0.5]
    system = System.from_description(description)
    assert system.connections == ["a.x[1] -> b.u[1]", "a.x[2] -> b.u[2]",
                                  "b.x[1] -> a.u[1]", "b.x[2] -> a.u[2]"]
    assert system.columns == ["time", "x[1]", "a.x[2]", "b.x[2]"]
    results = run_system(system, quiet=True)
    a, b = expected_rotation(100, 0.01)
    np.testing.assert_allclose(results["a.x[1]"], a[:, 0], rtol=1e-12)
    np.testing.assert_allclose(results["a.x[2]"], a[:, 1], rtol=1e-12)
    np.testing.assert_allclose(results["b.x[2]"], b[:, 1], rtol=1e-12)


def test_toml_fmu_paths_fall_back_to_the_toml_directory(fmus, tmp_path):
    shutil.copy(fmus["vector"], tmp_path / "vector.fmu")
    scenario = tmp_path / "rotation.toml"
    scenario.write_text(textwrap.dedent(ROTATION_TOML.format(fmu="vector.fmu")))
    results = run_system(scenario, models_dir=tmp_path / "elsewhere", quiet=True)
    assert results.scenario_name == "rotation" and len(results) == 101


def test_toml_default_outputs_are_all_outputs(fmus, tmp_path):
    scenario = tmp_path / "defaults.toml"
    scenario.write_text(textwrap.dedent(f"""
        [system]
        stop_time = 0.002
        [components.integrator]
        fmu = "{fmus['integrator'].as_posix()}"
        [components.integrator.inputs]
        u = 1.0
    """))
    description = load_system(scenario)
    assert description.name == "defaults" and description.step_size == 1e-3
    results = run_system(description, quiet=True)
    assert results.columns == ["time", "x", "steps"] and len(results) == 3


@pytest.mark.parametrize(
    "toml, expected",
    [
        ("[system]\nstop_time = 1.0\nstpe_size = 0.01\n", r"unknown key 'stpe_size'.*did you mean 'step_size'"),
        ("[system]\nstep_size = 0.01\n", r"stop_time is required"),
        ("[system]\nstop_time = 'long'\n", r"stop_time must be a number"),
        ("[system]\nstop_time = 1.0\n[components.a]\nfmu = 3\n", r"fmu must be the path of an .fmu file"),
        ("[system]\nstop_time = 1.0\n[[connections]]\nfrom = 'a.x'\n", r"needs from = .* and to ="),
        ("[system\n", r"not valid TOML"),
    ],
)
def test_toml_schema_errors(tmp_path, toml, expected):
    scenario = tmp_path / "bad.toml"
    scenario.write_text(toml)
    with pytest.raises(SystemDescriptionError, match=expected):
        load_system(scenario)


@pytest.mark.parametrize(
    "timing, expected",
    [
        (dict(stop_time=0.0105), r"not a whole number of communication steps"),
        (dict(stop_time=1.0, output_interval=0.0015), r"not a whole multiple of step_size"),
        (dict(stop_time=1.0, step_size=-1e-3), r"step_size must be positive"),
        (dict(stop_time=-1.0), r"must be greater than start_time"),
    ],
)
def test_timing_must_be_on_the_communication_grid(fmus, timing, expected):
    system = feedback_loop(fmus, **{"step_size": 1e-3, **timing})
    with pytest.raises(SystemDescriptionError, match=expected):
        System.from_description(system)


def test_duplicate_component_name_is_rejected(fmus):
    system = feedback_loop(fmus)
    with pytest.raises(SystemDescriptionError, match="defined twice"):
        system.add_component("gain", fmus["gain"])
    with pytest.raises(SystemDescriptionError, match="without '.'"):
        system.add_component("a.b", fmus["gain"])


# --------------------------------------------------------------------------
# The engine step by step, and its schemes
# --------------------------------------------------------------------------


def test_jacobi_scheme_feeds_every_input_the_output_of_the_previous_step(fmus):
    # Jacobi: after a step the gain's output is still k * x of the step before, so the
    # integrator holds u = k x_(k-1) over [t_k, t_k+1]: x_(k+1) = x_k + h k x_(k-1).
    h, k = 1e-3, -2.0
    with Engine(feedback_loop(fmus, k=k, step_size=h, stop_time=0.02), scheme="jacobi", quiet=True) as engine:
        x = engine.initialize().run_to_end().result()["x"]
    expected = [1.0, 1.0 + h * k]
    while len(expected) < len(x):
        expected.append(expected[-1] + h * k * expected[-2])
    np.testing.assert_allclose(x, expected, rtol=1e-12)
    gauss_seidel = run_system(feedback_loop(fmus, k=k, step_size=h, stop_time=0.02), quiet=True)["x"]
    assert np.abs(gauss_seidel - x).max() > 1e-7


def test_unknown_scheme_is_refused(fmus):
    with pytest.raises(ValueError, match="scheme must be one of gauss-seidel, jacobi; got 'newton'"):
        Engine(feedback_loop(fmus), scheme="newton")


def test_stepping_past_the_stop_time_is_refused(fmus):
    with Engine(feedback_loop(fmus, stop_time=0.01), quiet=True) as engine:
        engine.initialize().step(8)
        with pytest.raises(ValueError, match="cannot do 3 steps: 2 remain to t = 0.01 s"):
            engine.step(3)
        engine.step(2)
        assert engine.k == 10 and engine.time == pytest.approx(0.01)


def test_csv_is_written_while_stepping_and_reads_back_exactly(fmus, tmp_path):
    out = tmp_path / "streamed.csv"
    with Engine(feedback_loop(fmus, stop_time=0.5), out_csv=out, quiet=True) as engine:
        engine.initialize().step(200)
        engine.flush()  # into the temporary file beside `out`, renamed to `out` when closed
        assert len(engine.csv.temporary.read_text().splitlines()) == 1 + 201
        assert engine.csv.temporary.parent == out.parent and not out.exists()
        result = engine.run_to_end().result()
    back = SimulationResult.read_csv(out)
    assert back.columns == result.columns
    assert np.array_equal(back.data, result.data)  # repr: the exact doubles


def test_failure_during_a_step_names_component_function_status_and_time(fmus):
    system = SystemDescription(name="failing", stop_time=0.1, step_size=1e-3)
    system.add_component("integrator", fmus["integrator"],
                         parameters={"fail_at_time": 0.005}, inputs={"u": 1.0})
    with Engine(system, quiet=True) as engine:
        engine.initialize().step(5)
        with pytest.raises(SimulationError, match="failed during stepping") as caught:
            engine.step()
    error = caught.value
    assert (error.component, error.function, error.status) == ("integrator", "fmi2DoStep", 4)
    assert error.time == pytest.approx(0.005)
    assert any("gives up at t=0.005" in m for m in error.log_messages)
    assert len(error.results) == 6
    assert LOG_SINKS == {}


def test_restoring_a_state_drops_the_later_rows_from_the_csv_file(fmus, tmp_path):
    out = tmp_path / "rollback.csv"
    with Engine(feedback_loop(fmus, stop_time=0.3), out_csv=out, quiet=True) as engine:
        engine.initialize().step(100)
        state = engine.get_state()
        engine.step(150)
        engine.flush()  # rows 101..250 are in the file
        engine.set_state(state)
        engine.free_state(state)
        result = engine.run_to_end().result()
    back = SimulationResult.read_csv(out)
    assert len(back) == 301
    assert np.array_equal(back.data, result.data)
    np.testing.assert_allclose(back.time, np.arange(301) * 1e-3, atol=1e-12)


def test_reset_starts_the_csv_file_again(fmus, tmp_path):
    out = tmp_path / "reset.csv"
    with Engine(feedback_loop(fmus, stop_time=0.05), out_csv=out, quiet=True) as engine:
        first = engine.initialize().run_to_end().result()
        second = engine.reset().run_to_end().result()
    assert np.array_equal(first.data, second.data)
    assert np.array_equal(SimulationResult.read_csv(out).data, second.data)
