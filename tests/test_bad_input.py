"""Bad input gives a clear error naming what was wrong and what was expected."""

import numpy as np
import pytest

from cobotfmi.cobots import JIB, SCOOTER, get_architecture
from cobotfmi.core.errors import (ArchitectureError, CobotValueError, InvalidTangentError,
                                  SingularConfigurationError)
from cobotfmi.scenario import Scenario
from cobotfmi.scenarios import SCENARIOS


@pytest.mark.parametrize("T, match", [([0.6, 0.6], "unit vector"), ([float("nan"), 1.0], "finite"),
                                      ([1.0, 0.0, 0.0], "2 elements")],
                         ids=["non-unit", "nan", "wrong-size"])
def test_bad_tangents(T, match):
    with pytest.raises(InvalidTangentError, match=match):
        JIB.kinematics().steering_angles(np.array([1.0, 0.0]), T)


def test_jib_on_its_axis_is_singular():
    with pytest.raises(SingularConfigurationError, match=r"r = 0"):
        JIB.kinematics().check_configuration([0.0, 0.0])


def test_scenario_starting_on_the_jib_axis_is_rejected():
    scenario = Scenario(**{**SCENARIOS["jib-line"].__dict__, "R0": [0.0, 0.0]})
    with pytest.raises(SingularConfigurationError, match="boom axis"):
        scenario.build()


def test_nan_configuration():
    with pytest.raises(CobotValueError, match="must be finite"):
        SCOOTER.kinematics().check_configuration([0.0, float("nan"), 0.0])


def test_coincident_scooter_wheels():
    with pytest.raises(ArchitectureError, match="wheels 1 and 2 coincide"):
        SCOOTER.kinematics({"l_21": 0.5, "l_22": 0.0})


def test_unknown_and_out_of_range_parameters():
    with pytest.raises(ArchitectureError, match=r"unknown parameter\(s\) \['radius'\]"):
        JIB.kinematics({"radius": 1.0})
    with pytest.raises(ArchitectureError, match="rho = -1.0 m/rad is outside its range"):
        JIB.kinematics({"rho": -1.0})


def test_unknown_cobot():
    with pytest.raises(ArchitectureError, match="expected one of"):
        get_architecture("tricycle")


def test_scenario_with_wrong_number_of_steering_angles():
    scenario = Scenario(**{**SCENARIOS["scooter-helix"].__dict__, "phi0": [0.0, 0.0]})
    with pytest.raises(CobotValueError, match="phi0 must be 3 finite angles"):
        scenario.build()


def test_scenario_path_of_wrong_dimension():
    scenario = Scenario(**{**SCENARIOS["scooter-helix"].__dict__,
                           "path": {"type": "circle", "center": [0, 0], "radius": 1}})
    with pytest.raises(CobotValueError, match="dimension 3"):
        scenario.build()
