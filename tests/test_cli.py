"""The cobot-fmi command line, driven as a user would."""

import csv

import pytest

from cobotfmi.cli import main

from conftest import EXAMPLES


def test_run_writes_csv_with_the_promised_columns_and_figures(tmp_path):
    assert main(["run", "jib-circle", "--out", str(tmp_path)]) == 0
    with (tmp_path / "jib-circle.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0][:6] == ["time", "R[1]", "R[2]", "phi[1]", "s_p", "path_distance"]
    assert float(rows[1][0]) == 0.0 and float(rows[-1][0]) == pytest.approx(10.0)
    assert float(rows[-1][5]) < 1e-6
    for kind in ("plane", "convergence"):
        assert (tmp_path / f"jib-circle-{kind}.png").stat().st_size > 10_000


def test_run_a_scenario_declared_in_a_users_file(tmp_path):
    spec = f"{EXAMPLES / 'two_wheel_cart.py'}:cart-circle"
    assert main(["run", spec, "--out", str(tmp_path), "--no-figures"]) == 0
    header = (tmp_path / "cart-circle.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == ["time", "R[1]", "R[2]", "R[3]", "phi[1]", "phi[2]", "s_p", "path_distance"]


def test_unknown_scenario_is_a_clear_error(tmp_path, capsys):
    assert main(["run", "jib-spiral", "--out", str(tmp_path)]) == 2
    assert "unknown scenario 'jib-spiral'" in capsys.readouterr().err


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "scooter-helix" in out and "Jib" in out
