"""Studies (``cobot-fmi sweep``), serial in-process: specs refused before anything runs,
deterministic cases, metrics, settings applied to scenarios, resume, failed cases, the
report and the command line. The cluster runs are in test_sweep_cluster.py."""

import math
import textwrap

import numpy as np
import pyarrow.parquet as pq
import pytest

from cobotfmi import cli
from cobotfmi.study import SpecError, expand, load_spec, run_study
from cobotfmi.study import settings as study_settings
from cobotfmi.study.cases import case_scenario, resolve_scenario
from cobotfmi.study.metrics import case_metrics, verdict
from cobotfmi.study.storage import CaseStore, schema

#: A tiny grid: the jib 1 cm off its line at 1 m/s, 2 s at large steps (20-40 steps per case).
TINY = """
[study]
name = "tiny"
seed = 7
[study.set]
offset = 0.01
duration = 2.0
[[group]]
scenario = "jib-line"
[group.grid]
step_size = [0.05, 0.1]
"operator.speed" = [0.5, 1.0]
"""


def write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def columns_without_wall_time(table):
    return {name: table.column(name).to_pylist() for name in table.column_names if name != "wall_time"}


# -- specs refused, naming the entry -------------------------------------------------------

BAD_SPECS = {
    "unknown setting": ('[[group]]\nscenario = "jib-line"\n[group.grid]\n"operator.sped" = [1.0]\n',
                        r"grid axis 'operator.sped'"),
    "unknown field": ('[[group]]\nscenario = "jib-line"\n[group.grid]\npolse = [-1.0]\n',
                      r"unknown setting 'polse'.*expected one of"),
    "empty axis": ('[[group]]\nscenario = "jib-line"\n[group.grid]\nstep_size = []\n',
                   r"grid axis 'step_size' is empty"),
    "axis not a list": ('[[group]]\nscenario = "jib-line"\n[group.grid]\nstep_size = 0.1\n',
                        r"grid axis 'step_size' = 0.1: expected a list"),
    "unknown distribution": ('[[group]]\nscenario = "jib-line"\nsamples = 2\n[group.random]\n'
                             '"heading" = { distribution = "gauss", mean = 1, std = 1 }\n',
                             r"random axis 'heading'.*distribution = 'gauss'"),
    "low above high": ('[[group]]\nscenario = "jib-line"\nsamples = 2\n[group.random]\n'
                       '"heading" = { distribution = "uniform", low = 2, high = 1 }\n',
                       r"random axis 'heading' \(uniform\): low = 2.0 must be below high"),
    "negative std": ('[[group]]\nscenario = "jib-line"\nsamples = 2\n[group.random]\n'
                     '"heading" = { distribution = "normal", mean = 1, std = -1 }\n',
                     r"random axis 'heading' \(normal\): std = -1.0 must be > 0"),
    "loguniform at zero": ('[[group]]\nscenario = "jib-line"\nsamples = 2\n[group.random]\n'
                           '"duration" = { distribution = "loguniform", low = 0, high = 1 }\n',
                           r"random axis 'duration' \(loguniform\): low = 0.0 must be > 0"),
    "extra distribution key": ('[[group]]\nscenario = "jib-line"\nsamples = 2\n[group.random]\n'
                               '"heading" = { distribution = "uniform", low = 0, high = 1, mean = 3 }\n',
                               r"random axis 'heading' \(uniform\): unknown entry 'mean'"),
    "no samples": ('[[group]]\nscenario = "jib-line"\n[group.random]\n'
                   '"heading" = { distribution = "uniform", low = 0, high = 1 }\n',
                   r"samples = None: random axes need 'samples'"),
    "unknown scenario": ('[[group]]\nscenario = "jib-lime"\n', r"scenario 'jib-lime'"),
    "unknown study key": ('[study]\nseeed = 1\n[[group]]\nscenario = "jib-line"\n',
                          r"\[study\]: unknown entry 'seeed'"),
    "bad value": ('[[group]]\nscenario = "jib-line"\n[group.grid]\nbackend = ["native", "fortran"]\n',
                  r"grid axis 'backend' = 'fortran': backend = 'fortran': expected one of"),
    "damping alone": ('[[group]]\nscenario = "jib-line"\n[group.grid]\ndamping = [1.0]\n',
                      r"'natural_rate' is missing"),
    "index out of range": ('[[group]]\nscenario = "jib-line"\n[group.grid]\n"R0[2]" = [1.0]\n',
                           r"setting 'R0\[2\]': R0 has 2 elements"),
    "no group": ('[study]\nname = "x"\n', r"no \[\[group\]\]"),
    "unknown perturbation key": ('[[group]]\nscenario = "jib-line"\n[group.grid]\n'
                                 '"plant_perturbation.sidesl1p" = [0.01]\n',
                                 r"grid axis 'plant_perturbation.sidesl1p' = 0.01: plant_perturbation: unknown"),
    "unknown plant parameter": ('[[group]]\nscenario = "jib-line"\n[group.grid]\n"plant_offset.l_11" = [0.01]\n',
                                r"plant_offset.NAME with NAME a parameter of Jib: rho"),
    "twice": ('[[group]]\nscenario = "jib-line"\nsamples = 1\n[group.grid]\nheading = [1.0]\n'
              '[group.random]\nheading = { distribution = "uniform", low = 0, high = 1 }\n',
              r"setting 'heading' is given twice"),
    "duration as text": ('[[group]]\nscenario = "jib-line"\n[group.set]\nduration = "ten"\n',
                         r"duration = 'ten': expected a number, like the scenario's 10.0"),
    "mixed kinds": ('[[group]]\nscenario = "jib-line"\n[group.grid]\n"parameters.rho" = ["1.3", 1.3]\n',
                    r"grid axis 'parameters.rho' = \['1.3', 1.3\] mixes a string and a number; expected values "
                    r"of one kind"),
    "value twice": ('[[group]]\nscenario = "jib-line"\n[group.grid]\nstep_size = [0.1, 0.2, 0.1]\n',
                    r"grid axis 'step_size' lists 0.1 twice"),
    "random step below zero": ('[[group]]\nscenario = "jib-line"\nsamples = 2\n[group.random]\n'
                               'step_size = { distribution = "normal", mean = 1e-3, std = 1e-2 }\n',
                               r"random axis 'step_size' \(normal \(0.001, 0.01\)\) can draw -0.099 \(mean - 10 "
                               r"std\): step_size = -0.099: expected a communication step in s, finite and > 0; "
                               r"clip the draws with low"),
    "uniform reaching zero": ('[[group]]\nscenario = "jib-line"\nsamples = 2\n[group.random]\n'
                              'step_size = { distribution = "uniform", low = 0.0, high = 0.01 }\n',
                              r"random axis 'step_size' \(uniform.*can draw 0.0 \(low\): step_size = 0.0"),
    "time limit": ('[[group]]\nscenario = "jib-line"\n[group.set]\ntime_limit = -1\n',
                   r"time_limit = -1: expected a wall time in s, finite and > 0"),
}


@pytest.mark.parametrize("text, message", BAD_SPECS.values(), ids=BAD_SPECS.keys())
def test_bad_spec_is_refused_naming_the_entry(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(SpecError, match=message):
        load_spec(path)


def test_bad_spec_from_the_command_line_is_a_message_and_runs_nothing(tmp_path, capsys):
    path = write(tmp_path, BAD_SPECS["empty axis"][0])
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--serial", "--quiet"]) == 2
    assert "grid axis 'step_size' is empty" in capsys.readouterr().err
    assert not (out / "cases").exists()


def test_a_clipped_normal_axis_is_accepted_and_draws_within_its_bounds(tmp_path):
    spec = load_spec(write(tmp_path, '[[group]]\nscenario = "jib-line"\nsamples = 200\n[group.random]\n'
                                     'step_size = { distribution = "normal", mean = 1e-3, std = 1e-3, low = 2e-4 }\n'))
    steps = [c.settings["step_size"] for c in expand(spec)]
    assert min(steps) == 2e-4 and max(steps) > 2e-3  # the tail below the bound is set to it


def test_one_value_written_as_text_and_as_a_number_cannot_make_two_cases(tmp_path):
    with pytest.raises(SpecError, match="mixes a string and a number"):
        load_spec(write(tmp_path, '[[group]]\nscenario = "jib-line"\n[group.grid]\nduration = ["2", 2.0]\n'))


@pytest.mark.parametrize("address, message", [
    ("localhost:notaport", r"--scheduler 'localhost:notaport': port 'notaport': expected tcp://HOST:PORT"),
    ("tcp://127.0.0.1:0", r"port '0': expected"),
    ("udp://127.0.0.1:8786", r"expected tcp://HOST:PORT"),
    ("127.0.0.1", r"expected tcp://HOST:PORT"),
], ids=["not a port", "port 0", "protocol", "no port"])
def test_a_bad_scheduler_address_is_one_line_before_anything_is_built(tmp_path, capsys, address, message):
    import re
    path = write(tmp_path, TINY)
    models = tmp_path / "models"
    status = cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler", address,
                       "--models", str(models), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert not models.exists()


def test_a_scheduler_that_does_not_answer_is_refused_before_anything_is_built(tmp_path, capsys):
    import socket
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    models = tmp_path / "models"
    status = cli.main(["sweep", str(write(tmp_path, TINY)), "--out", str(tmp_path / "out"), "--scheduler",
                       f"127.0.0.1:{port}", "--models", str(models), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2 and f"nothing answers at 127.0.0.1:{port}" in err and len(err.strip().splitlines()) == 1
    assert not models.exists()


@pytest.mark.parametrize("arguments, message", [
    (["--workers", "0"], "--workers 0: expected a number of local worker processes >= 1"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "--workers 2 with --scheduler"),
    (["--serial", "--workers", "2"], "--serial runs every case in this process"),
    (["--workers", "two"], None),
], ids=["zero", "with scheduler", "serial with workers", "not a number"])
def test_workers_serial_and_scheduler_options_are_checked(tmp_path, capsys, arguments, message):
    argv = ["sweep", str(write(tmp_path, TINY)), "--out", str(tmp_path / "out"), "--quiet", *arguments]
    if message is None:
        with pytest.raises(SystemExit) as stopped:
            cli.main(argv)
        assert stopped.value.code == 2 and "expected a whole number of workers, got 'two'" in capsys.readouterr().err
        return
    assert cli.main(argv) == 2
    assert message in capsys.readouterr().err


def test_progress_time_left_is_measured_from_the_first_finished_case():
    from cobotfmi.study.progress import StudyProgress
    now = [0.0]
    bar = StudyProgress("x", 10, enabled=False, clock=lambda: now[0])
    now[0] = 100.0  # 100 s of FMU builds and cluster start before the first case is back
    bar.case_finished("converged")
    assert bar.time_left() is None
    now[0] = 102.0  # then one case every 2 s
    bar.case_finished("timed out")
    assert bar.time_left() == 16.0 and bar.timed_out == 1  # 8 cases to go at 0.5 cases/s


def test_fault_setting_needs_the_test_switch(tmp_path, monkeypatch):
    monkeypatch.delenv(study_settings.FAULTS_VARIABLE, raising=False)
    path = write(tmp_path, '[[group]]\nscenario = "jib-line"\n[group.grid]\nfault = ["raise"]\n')
    with pytest.raises(SpecError, match="unknown setting 'fault'"):
        load_spec(path)


# -- cases --------------------------------------------------------------------------------

RANDOM = TINY + """
[[group]]
name = "jib-random"
scenario = "jib-line"
samples = 3
[group.grid]
step_size = [0.1]
[group.random]
heading = { distribution = "normal", mean = 0.785, std = 0.05 }
"parameters.rho" = { distribution = "loguniform", low = 0.5, high = 2.0 }
"R0[0]" = { distribution = "signed_loguniform", low = 1.4, high = 1.6 }
"""


def test_cases_are_the_grid_times_the_samples_with_stable_ids(tmp_path):
    spec = load_spec(write(tmp_path, RANDOM))
    cases = expand(spec)
    assert [len([c for c in cases if c.group == g]) for g in ("jib-line", "jib-random")] == [4, 3]
    assert len({c.case_id for c in cases}) == len(cases)
    again = expand(load_spec(write(tmp_path, RANDOM, "again.toml")))
    assert [(c.case_id, c.settings) for c in cases] == [(c.case_id, c.settings) for c in again]
    rho = [c.settings["parameters.rho"] for c in cases if c.group == "jib-random"]
    assert all(0.5 <= r <= 2.0 for r in rho) and len(set(rho)) == 3
    x = [c.settings["R0[0]"] for c in cases if c.group == "jib-random"]
    assert all(1.4 <= abs(v) <= 1.6 for v in x)


def test_more_samples_keep_the_earlier_cases(tmp_path):
    few = expand(load_spec(write(tmp_path, RANDOM)))
    more = expand(load_spec(write(tmp_path, RANDOM.replace("samples = 3", "samples = 5"), "more.toml")))
    assert {c.case_id for c in few} <= {c.case_id for c in more}


def test_another_seed_gives_other_draws(tmp_path):
    one = expand(load_spec(write(tmp_path, RANDOM)))
    other = expand(load_spec(write(tmp_path, RANDOM.replace("seed = 7", "seed = 8"), "other.toml")))
    draw = [c.settings["heading"] for c in one if c.group == "jib-random"]
    assert draw != [c.settings["heading"] for c in other if c.group == "jib-random"]


# -- settings on scenarios ----------------------------------------------------------------

def test_settings_reach_the_scenario():
    base = resolve_scenario("jib-line")
    scenario = case_scenario(base, {"operator": {"type": "constant", "speed": 1.0}, "operator.speed": 0.5,
                                    "R0[0]": 1.4, "parameters.rho": 1.2, "step_size": 0.1})
    assert scenario.operator == {"type": "constant", "speed": 0.5}
    assert scenario.R0 == [1.4, 0.0] and scenario.parameters == {"rho": 1.2}
    assert base.R0 == [1.5, 0.0] and base.parameters == {"rho": 1.0}  # the base is not changed


def test_damping_and_natural_rate_give_the_poles_of_the_characteristic_polynomial():
    scenario = case_scenario(resolve_scenario("jib-line"), {"damping": 0.6, "natural_rate": 5.0})
    p1, p2 = (complex(p) for p in scenario.poles)
    # lambda^2 + 2 zeta omega lambda + omega^2 = (lambda - p1)(lambda - p2)
    assert abs(-(p1 + p2) - 2 * 0.6 * 5.0) < 1e-12 and abs(p1 * p2 - 25.0) < 1e-12


def test_offset_starts_the_scenario_off_its_path_heading_along_it():
    scenario = case_scenario(resolve_scenario("jib-line"), {"offset": 0.02, "operator.speed": 2.0})
    built = scenario.build()
    reference = built.path.point(built.s_p0)
    assert abs(np.linalg.norm(built.R0 - reference.R) - 0.02) < 1e-12
    assert np.allclose(built.T0, reference.T, atol=1e-12)
    assert scenario.operator == {"type": "constant", "speed": 2.0}


def test_heading_sets_the_initial_direction():
    built = case_scenario(resolve_scenario("jib-line"), {"heading": 0.3}).build()
    assert np.allclose(built.T0, [math.cos(0.3), math.sin(0.3)], atol=1e-12)


def test_poles_are_read_in_every_documented_form():
    assert study_settings.pole_pair(-2.0) == (-2.0, -2.0)
    assert study_settings.pole_pair([-1, -3]) == (-1.0, -3.0)
    assert study_settings.pole_pair([[-1, 1], [-1, -1]]) == (complex(-1, 1), complex(-1, -1))
    assert study_settings.pole_pair(["-1+2j", "-1-2j"]) == (complex(-1, 2), complex(-1, -2))
    with pytest.raises(study_settings.SettingError, match="expected two poles"):
        study_settings.pole_pair([-1, -2, -3])


# -- metrics ------------------------------------------------------------------------------

def test_settle_length_and_verdicts_on_made_up_distances():
    s = np.linspace(0.0, 8.0, 81)
    decaying = 0.01 * np.exp(-s)
    rates = np.zeros((81, 1))
    rates[10, 0] = -0.7
    m = case_metrics(s, decaying, rates, 1e-3)
    first_within = s[np.argmax(decaying <= 1e-3)]
    assert m["settle_length"] == first_within and m["verdict"] == "converged"
    assert m["max_steering_rate"] == 0.7 and m["final_distance"] == decaying[-1]
    assert verdict(s, 0.01 * np.exp(0.5 * s), 1e-3) == "diverged"
    assert verdict(s, np.full(81, 0.005), 1e-3) == "bounded"
    assert case_metrics(s, np.full(81, 0.005), rates, 1e-3)["settle_length"] == math.inf
    assert case_metrics(s, np.full(81, 1e-4), rates, 1e-3)["settle_length"] == 0.0


# -- running, resuming, failing -----------------------------------------------------------

def test_serial_study_rows_streamed_exported_and_resumed(tmp_path, models):
    spec = load_spec(write(tmp_path, TINY))
    out = tmp_path / "out"
    first = run_study(spec, out, serial=True, models=models, progress=False, report=False)
    assert (first.ran, first.skipped, first.failed) == (4, 0, 0)
    table = pq.read_table(out / "results.parquet")
    assert table.num_rows == 4 and set(table.column("verdict").to_pylist()) <= {"converged", "bounded"}
    assert table.column("path_step").to_pylist() == [0.025, 0.05, 0.05, 0.1]  # speed x h
    assert (out / "results.csv").read_text().splitlines()[0].startswith("case_id,index,group")
    parts = sorted((out / "cases").glob("part-*.parquet"))
    assert parts and sum(pq.read_table(p).num_rows for p in parts) == 4
    again = run_study(spec, out, serial=True, models=models, progress=False, report=False)
    assert (again.ran, again.skipped) == (0, 4)
    assert sorted((out / "cases").glob("part-*.parquet")) == parts  # nothing run, nothing written
    assert columns_without_wall_time(again.table) == columns_without_wall_time(first.table)


def test_resume_runs_only_the_new_cases(tmp_path, models):
    out = tmp_path / "out"
    run_study(load_spec(write(tmp_path, TINY)), out, serial=True, models=models, progress=False, report=False)
    bigger = load_spec(write(tmp_path, TINY.replace("[0.05, 0.1]", "[0.05, 0.1, 0.2]"), "bigger.toml"))
    outcome = run_study(bigger, out, serial=True, models=models, progress=False, report=False)
    assert (outcome.ran, outcome.skipped) == (2, 4)
    assert outcome.table.num_rows == 6


FAULTY = TINY + """
[[group]]
name = "faulty"
scenario = "jib-line"
[group.grid]
fault = ["raise", "nan"]
"""


def test_a_case_that_raises_and_one_with_nan_fail_while_the_others_complete(tmp_path, models, monkeypatch):
    monkeypatch.setenv(study_settings.FAULTS_VARIABLE, "1")
    spec = load_spec(write(tmp_path, FAULTY))
    outcome = run_study(spec, tmp_path / "out", serial=True, models=models, progress=False, report=False)
    rows = {r["settings"]: r for r in outcome.table.to_pylist()}
    faulty = [r for r in rows.values() if r["group"] == "faulty"]
    assert [r["verdict"] for r in faulty] == ["failed", "failed"]
    assert "fault injected" in faulty[0]["error"]
    assert "non-finite distance to the path" in faulty[1]["error"]
    assert all(r["verdict"] != "failed" and r["error"] is None for r in rows.values() if r["group"] != "faulty")
    assert outcome.failed == 2


def test_a_case_past_its_time_limit_is_timed_out_and_the_others_finish(tmp_path, models, monkeypatch, capsys):
    monkeypatch.setenv(study_settings.FAULTS_VARIABLE, "1")
    text = TINY + '[[group]]\nname = "hung"\nscenario = "jib-line"\n[group.set]\nfault = "sleep:600"\ntime_limit = 1.0\n'
    spec = load_spec(write(tmp_path, text))
    out = tmp_path / "out"
    outcome = run_study(spec, out, serial=True, models=models, progress=False, report=False)
    rows = outcome.table.to_pylist()
    hung = [r for r in rows if r["group"] == "hung"]
    assert outcome.timed_out == 1 and [r["verdict"] for r in hung] == ["timed out"]
    assert "longer than its time limit of 1 s" in hung[0]["error"] and 1.0 <= hung[0]["wall_time"] < 5.0
    assert all(r["verdict"] in ("converged", "bounded") for r in rows if r["group"] != "hung")
    default = next(r for r in rows if r["group"] != "hung")["time_limit"]
    assert default == study_settings.default_time_limit(2.0) == 120.0
    assert cli.main(["sweep", "--status", str(out)]) == 0
    status = capsys.readouterr().out
    assert "tiny in" in status and ": finished" in status
    assert "cases: 5 of 5 on disk:" in status and "0 failed, 1 timed out" in status


def test_every_row_says_where_when_and_with_what_it_ran(tmp_path, models):
    import json
    from cobotfmi.study.runner import _commit
    spec = load_spec(write(tmp_path, TINY))
    rows = run_study(spec, tmp_path / "out", serial=True, models=models, progress=False, report=False).table.to_pylist()
    import cobotfmi
    for row in rows:
        assert row["spec_hash"] == spec.digest and len(spec.digest) == 16
        assert row["worker"].startswith("serial:") and row["started"] < row["finished"]
        assert row["cobotfmi_version"] == cobotfmi.__version__ and row["cobotfmi_commit"] == _commit()
        guids = json.loads(row["fmu_guids"])
        assert set(guids) == {"Operator.fmu", "JibCobot.fmu", "JibController.fmu"} and all(guids.values())
    assert _commit() == "unknown" or len(_commit().removesuffix("-dirty")) == 40


def test_status_of_a_directory_without_a_study_is_one_line(tmp_path, capsys):
    assert cli.main(["sweep", "--status", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no study there" in err and len(err.strip().splitlines()) == 1


def test_a_second_run_on_the_same_directory_is_refused(tmp_path):
    spec = load_spec(write(tmp_path, TINY))
    with CaseStore(tmp_path / "out", schema(spec)):
        with pytest.raises(Exception, match="being written by another sweep"):
            with CaseStore(tmp_path / "out", schema(spec)):
                pass


def test_sweep_command_writes_tables_and_report(tmp_path, models, capsys):
    spec = write(tmp_path, TINY.replace('"operator.speed" = [0.5, 1.0]', "natural_rate = [1.0, 2.0]\n"
                                        "damping = [1.0]"))
    out = tmp_path / "out"
    status = cli.main(["sweep", str(spec), "--out", str(out), "--serial", "--models", str(models),
                       "--quiet"])
    assert status == 0
    printed = capsys.readouterr().out
    assert "tiny: 4 cases (4 run now, 0 resumed" in printed
    report = (out / "REPORT.md").read_text()
    assert "stability boundary" in report and (out / "figures" / "jib-line-stability.png").is_file()
    assert "| -1, -1 | 1 | outer loop |" in report  # the sampled-data limit of a double pole at -1: 1 m


# -- the report's prediction and the model-error settings ---------------------------------

@pytest.mark.parametrize("poles", [(-1.0, -1.0), (-0.5, -3.0), (complex(-1, 1), complex(-1, -1))],
                         ids=["double", "real", "complex"])
def test_report_limit_is_where_python_controls_sampled_loop_reaches_the_unit_circle(poles):
    from cobotfmi.core.controller import gains_from_poles
    from cobotfmi.design import design_outer_loop, predict_sampled_data, spectral_radius, zoh_stability_limit
    limit = zoh_stability_limit(*gains_from_poles(list(poles)))
    design = design_outer_loop(poles=list(poles), n=1)  # control.c2d, not the closed form
    assert spectral_radius(design, limit * (1 - 1e-6)) < 1.0 < spectral_radius(design, limit * (1 + 1e-6))
    # the report's limit is the analysis's: one scan, one root finder (design.py)
    assert abs(limit - predict_sampled_data(design).stability_limit) <= 1e-12 * limit


def test_double_pole_limit_is_one_over_the_pole():
    from cobotfmi.design import zoh_stability_limit
    # a double pole at -2 (k_p = 4, k_d = 4): the held loop reaches z = -1 at Delta s = 1/2 m
    assert abs(zoh_stability_limit(4.0, 4.0) - 0.5) < 1e-12


def test_the_report_has_no_prediction_of_its_own():
    """study/report.py takes the sampled-data limit from design.py (it had its own scan
    on another grid, and its own brentq)."""
    import inspect
    from cobotfmi.study import report
    source = inspect.getsource(report)
    assert "brentq" not in source and "geomspace" not in source and "zoh_stability_limit" in source


@pytest.mark.skipif("plant_perturbation" not in {f.name for f in __import__("dataclasses").fields(
    __import__("cobotfmi.scenario", fromlist=["Scenario"]).Scenario)}, reason="no plant perturbations")
def test_plant_offset_changes_the_plant_only():
    base = resolve_scenario("scooter-helix")
    scenario = case_scenario(base, {"plant_offset.l_11": 0.02, "plant_perturbation.sideslip": 0.01})
    assert scenario.parameters == base.parameters  # the controller keeps its nominal model
    nominal = dict(zip(*(lambda k: (k.parameter_names, k.parameters))(base.architecture.kinematics({}))))
    assert scenario.plant_perturbation == {"sideslip": 0.01, "parameters": {"l_11": nominal["l_11"] + 0.02}}
    with pytest.raises(study_settings.SettingError, match="plant_offset.NAME with NAME a parameter of Scooter"):
        study_settings.check_name("plant_offset.rho", base)


def test_an_interrupted_study_says_what_is_on_disk_and_resumes(tmp_path, models, monkeypatch, capsys):
    from cobotfmi.study import runner
    real = runner.run_case
    calls = []

    def interrupted_at_the_third(case, models_dirs):
        calls.append(case["case_id"])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(case, models_dirs)

    monkeypatch.setattr(runner, "run_case", interrupted_at_the_third)
    spec = load_spec(write(tmp_path, TINY))
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_study(spec, out, serial=True, models=models, progress=False, report=False)
    message = capsys.readouterr().err
    on_disk = sum(pq.read_table(p).num_rows for p in (out / "cases").glob("part-*.parquet"))
    assert on_disk == 2 and "stopped; 2 of 4 cases (0 failed or timed out) are kept" in message
    monkeypatch.setattr(runner, "run_case", real)
    outcome = run_study(spec, out, serial=True, models=models, progress=False, report=False)
    assert (outcome.ran, outcome.skipped) == (2, 2) and outcome.table.num_rows == 4


def test_tolerated_magnitude_is_where_convergence_first_stops():
    from cobotfmi.study.report import tolerated_magnitude
    values = [0.1, -0.2, 0.3, 0.05, None]
    verdicts = ["converged", "converged", "bounded", "converged", "failed"]
    assert tolerated_magnitude(values, verdicts) == (0.2, 0.3, 3)
    assert tolerated_magnitude([0.1, -0.2], ["converged"] * 2) == (0.2, None, 2)


def test_report_plots_each_model_error_axis_with_its_unit(tmp_path, models):
    text = TINY.replace('"operator.speed" = [0.5, 1.0]', "").replace("[0.05, 0.1]", "[0.1]") + (
        '[[group]]\nname = "off"\nscenario = "jib-line"\n[group.set]\noffset = 0.01\nduration = 2.0\n'
        'step_size = 0.1\n[group.grid]\n"R0[0]" = [0.0, 0.01]\n')
    spec = load_spec(write(tmp_path, text.replace('offset = 0.01\nduration = 2.0\nstep_size', 'step_size')))
    run_study(spec, tmp_path / "out", serial=True, models=models, progress=False)
    report = (tmp_path / "out" / "REPORT.md").read_text()
    assert "## off: R0[0]" in report and (tmp_path / "out" / "figures" / "off-R0_0.png").is_file()
    assert "Tolerated:" in report and "## Worst cases (of 3)" in report


def test_reference_engine_cases_agree_with_the_fmus_to_first_order_in_h(tmp_path, models):
    spec = load_spec(write(tmp_path, TINY.replace('"operator.speed" = [0.5, 1.0]', 'engine = ["fmi", "reference"]')
                           .replace("[0.05, 0.1]", "[0.01]")))
    rows = run_study(spec, tmp_path / "out", serial=True, models=models, progress=False, report=False).table.to_pylist()
    fmi, reference = (next(r for r in rows if r["engine"] == e) for e in ("fmi", "reference"))
    assert reference["backend"] is None and math.isnan(reference["step_size"]) and reference["error"] is None
    # the held steering rates of the co-simulation: a difference of order h x (decay rate) x d
    assert abs(fmi["final_distance"] - reference["final_distance"]) < 0.02 * reference["final_distance"]
    assert abs(fmi["max_steering_rate"] - reference["max_steering_rate"]) < 1e-3 * reference["max_steering_rate"]
