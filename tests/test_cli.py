"""The cobot-fmi command line, driven as a user would."""

import numpy as np
import pytest

from cobotfmi.cli import main
from cobotfmi.results import SimulationResult


def test_run_writes_the_simulated_csv_and_figures(tmp_path, models, fmu_runs):
    """`run` through the FMUs writes what the library simulates, and its figures.
    (Running a scenario declared in a user's file: test_fmus.py.)"""
    assert main(["run", "jib-circle", "--out", str(tmp_path), "--models", str(models),
                 "--quiet"]) == 0
    written = SimulationResult.read_csv(tmp_path / "jib-circle.csv")
    simulated = fmu_runs["jib-circle"]
    assert written.columns == simulated.columns
    assert written.columns[:6] == ["time", "R[1]", "R[2]", "phi[1]", "s_p", "path_distance"]
    np.testing.assert_allclose(written.data, simulated.data, rtol=1e-11, atol=0.0)  # %.12g
    assert written.time[-1] == pytest.approx(10.0)
    for kind in ("plane", "convergence"):
        assert (tmp_path / f"jib-circle-{kind}.png").stat().st_size > 10_000


@pytest.mark.parametrize("command", ["run", "analyze"])
def test_unknown_scenario_is_a_clear_error(command, tmp_path, capsys):
    assert main([command, "jib-spiral", "--out", str(tmp_path)]) == 2
    assert "unknown scenario 'jib-spiral'" in capsys.readouterr().err


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "scooter-helix" in out and "Jib" in out
