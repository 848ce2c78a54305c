"""The one result type: its column schema, its CSV format, its lookups."""

import numpy as np
import pytest

from cobotfmi.cosim import RECORDED
from cobotfmi.results import (FMU_ONLY_VARIABLES, SCENARIO_COLUMNS, CsvWriter, SimulationResult,
                              recorded_variables, renamed_columns, scenario_columns)
from cobotfmi.scenarios import SCENARIOS
from cobotfmi.simulate import simulate_reference


def test_the_reference_simulator_writes_the_schema_columns():
    scenario = SCENARIOS["jib-line"]
    built = scenario.build()
    result = simulate_reference(scenario, output_interval=1.0)
    assert result.columns == scenario_columns(built.kinematics.task_dimension, built.kinematics.cvt_count)
    assert result.columns[:4] == ["time", "R[1]", "R[2]", "phi[1]"]


def test_the_fmu_system_records_the_schema_variables_in_column_order():
    assert RECORDED == recorded_variables()
    assert RECORDED[:len(SCENARIO_COLUMNS)] == [variable for _, variable, _, _ in SCENARIO_COLUMNS]
    assert RECORDED[len(SCENARIO_COLUMNS):] == list(FMU_ONLY_VARIABLES)
    assert renamed_columns() == {"plant.path_length": "s"}


def test_csv_round_trip_is_exact(tmp_path):
    data = np.array([[0.0, 0.1, 1 / 3, -2.5e-17], [0.01, np.pi, 1e300, 7.0]])
    path = SimulationResult(["time", "a", "b[1]", "b[2]"], data, "test").write_csv(tmp_path / "r.csv")
    back = SimulationResult.read_csv(path)
    assert back.columns == ["time", "a", "b[1]", "b[2]"]
    assert np.array_equal(back.data, data)
    assert path.read_text().splitlines()[1] == "0.0,0.1,0.3333333333333333,-2.5e-17"


def test_csv_writer_truncates_to_a_position(tmp_path):
    with CsvWriter(tmp_path / "w.csv", ["time", "x"]) as writer:
        writer.write_rows(np.array([[0.0, 1.0]]))
        position = writer.position()
        writer.write_rows(np.array([[1.0, 2.0]]))
        writer.truncate(position)
    assert (tmp_path / "w.csv").read_text() == "time,x\n0.0,1.0\n"


def test_lookup_by_column_by_qualified_name_and_by_vector():
    result = SimulationResult(["time", "s", "dR[1]", "dR[2]"], np.arange(8.0).reshape(2, 4), "fmi",
                              variables={"s": "plant.path_length", "dR[1]": "controller.dR[1]",
                                         "dR[2]": "controller.dR[2]"})
    assert np.array_equal(result["plant.path_length"], result["s"])
    assert result.vector("dR").shape == (2, 2)
    assert "controller.dR[2]" in result and len(result) == 2
    with pytest.raises(KeyError, match="no column 'x'"):
        result["x"]
