"""The one mapping between scenarios and FMU parameters (cobotfmi.core.parameters).

A scenario flattened into FMU parameters and built back into core objects the way the
FMU slaves do must give the objects of Scenario.build, number for number; and the
parameters of every role survive the trip to settings and back unchanged.
"""

import math

import numpy as np
import pytest

from cobotfmi import cosim
from cobotfmi.core import parameters as mapping
from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.kinematics import CobotKinematics
from cobotfmi.scenarios import SCENARIOS

from conftest import CART_MODULE

ALL = {**SCENARIOS, **CART_MODULE.SCENARIOS}
NAMES = sorted(ALL)


def _fmu_side(scenario):
    """What the three FMUs build from the parameters the master sets (the slaves' route:
    parameters -> settings -> core objects)."""
    built = scenario.build()
    maps = scenario.architecture.maps()
    controller = cosim.controller_parameters(scenario, built)
    plant = mapping.plant_parameters(mapping.architecture_parameters(built.kinematics),
                                     built.R0, built.phi0)
    operator = cosim.operator_parameters(scenario.operator)
    names = built.kinematics.parameter_names
    kinematics = CobotKinematics(maps, {k: controller[k] for k in names})
    settings = mapping.controller_settings(controller, kinematics.task_dimension)
    steering = mapping.steering_controller(kinematics, settings)
    R0, phi0 = mapping.plant_start(plant)
    return built, kinematics, steering, settings, R0, phi0, mapping.operator_model(
        mapping.operator_spec(operator))


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_fmu_parameters_rebuild_the_objects_of_scenario_build(name, rng):
    scenario = ALL[name]
    built, kinematics, steering, settings, R0, phi0, operator = _fmu_side(scenario)
    assert kinematics.parameters == built.kinematics.parameters
    np.testing.assert_array_equal(R0, built.R0)
    np.testing.assert_array_equal(phi0, built.phi0)
    assert (settings.s_p0, settings.s_p_prime0) == (scenario.s_p0, scenario.s_p_prime0)
    # the controller: same path, gains, initial state and outputs at random states
    ours, theirs = steering.path_following, built.steering.path_following
    assert ours.initial_state(R0, built.T0, settings.s_p0, settings.s_p_prime0) == (
        built.s_p0, built.s_p_prime0)
    for s in np.linspace(0.0, 3.0, 7):
        np.testing.assert_array_equal(ours.path.point(s).R, theirs.path.point(s).R)
    for _ in range(5):
        R = R0 + 0.05 * rng.normal(size=R0.shape)
        phi = phi0 + 0.05 * rng.normal(size=phi0.shape)
        s_p, s_p_prime = rng.uniform(0.0, 2.0), rng.uniform(0.5, 1.5)
        a = steering.evaluate(R, phi, 1.0, s_p, s_p_prime, built.T0)
        b = built.steering.evaluate(R, phi, 1.0, s_p, s_p_prime, built.T0)
        np.testing.assert_array_equal(a.steering_rates, b.steering_rates)
        np.testing.assert_array_equal(a.command.dR, b.command.dR)
    assert (steering.agreement_gain, steering.steering_rate_limit) == (
        built.steering.agreement_gain, built.steering.steering_rate_limit)
    times = np.linspace(0.0, scenario.duration, 41)
    assert [operator(t) for t in times] == [built.operator(t) for t in times]


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_parameters_to_settings_to_parameters_is_the_identity(name):
    scenario = ALL[name]
    built = scenario.build()
    names = built.kinematics.parameter_names
    controller = cosim.controller_parameters(scenario, built)
    settings = mapping.controller_settings(controller, built.kinematics.task_dimension)
    again = mapping.controller_parameters({k: controller[k] for k in names}, settings,
                                          mapping.controller_start(controller))
    assert again == controller and list(again) == list(controller)
    operator = cosim.operator_parameters(scenario.operator)
    assert mapping.operator_parameters(mapping.operator_spec(operator)) == operator
    plant = mapping.plant_parameters(mapping.architecture_parameters(built.kinematics),
                                     built.R0, built.phi0)
    R0, phi0 = mapping.plant_start(plant)
    assert mapping.plant_parameters({k: plant[k] for k in names}, R0, phi0) == plant


PATHS = {
    "line": (2, {"type": "line", "point": [0.0, 1.0], "direction": [1.0, 1.0]}),
    "circle": (2, {"type": "circle", "center": [0.0, 0.0], "radius": 2.0, "axis1": [0.0, 1.0],
                   "axis2": [-1.0, 0.0]}),
    "helix": (3, {"type": "helix", "center": [0.0, 0.0, 1.0], "radius": 1.5,
                  "rise_per_radian": 0.3, "axis1": [1.0, 0.0, 0.0], "axis2": [0.0, 1.0, 0.0],
                  "axis3": [0.0, 0.0, 1.0]}),
    "spline": (2, {"type": "spline", "closed": True,
                   "waypoints": [[2.0, 0.0], [0.1, 1.5], [-1.0, 0.3]]}),
}
OPERATORS = {
    "constant": {"type": "constant", "speed": 0.7},
    "paper-ramp": {"type": "ramp"},
    "ramp": {"type": "ramp", "low": 0.1, "high": 1.0, "peak_time": 2.0, "end_time": 5.0},
    "table": {"type": "table", "times": [0.0, 1.0], "speeds": [1.0, 0.5]},
}


@pytest.mark.parametrize("kind", sorted(PATHS), ids=sorted(PATHS))
def test_every_path_type_round_trips(kind):
    dimension, spec = PATHS[kind]
    params = mapping.path_parameters(spec)
    assert mapping.path_spec(params, dimension) == spec
    assert mapping.path_parameters(mapping.path_spec(params, dimension)) == params


@pytest.mark.parametrize("kind", sorted(OPERATORS), ids=sorted(OPERATORS))
def test_every_operator_profile_round_trips(kind):
    spec = OPERATORS[kind]
    params = mapping.operator_parameters(spec)
    assert mapping.operator_spec(params) == spec
    assert mapping.operator_parameters(mapping.operator_spec(params)) == params


def test_complex_poles_and_a_rate_limit_round_trip():
    settings = mapping.ControllerSettings(path={"type": "line", "point": [0.0, 0.0],
                                                "direction": [1.0, 0.0]},
                                          poles=(complex(-1.0, 0.5), complex(-1.0, -0.5)),
                                          s_p0=0.25, s_p_prime0=None, steering_rate_limit=3.0)
    params = mapping.controller_parameters({"rho": 1.0}, settings, (0.25, 0.9))
    assert params["pole_1_imag"] == 0.5 and params["steering_rate_limit"] == 3.0
    assert mapping.controller_settings(params, 2) == settings
    unlimited = mapping.ControllerSettings(path=settings.path)
    params = mapping.controller_parameters({}, unlimited, (0.0, 1.0))
    assert params["steering_rate_limit"] == 0.0
    assert mapping.controller_settings(params, 2).steering_rate_limit == math.inf


@pytest.mark.parametrize("bad, match", [
    ({"type": "zigzag"}, "expected one of"),
    ({"type": "ramp", "slope": 1.0}, "unexpected"),
], ids=["unknown-type", "unknown-ramp-key"])
def test_a_bad_operator_specification_is_named(bad, match):
    with pytest.raises(CobotValueError, match=match):
        mapping.operator_parameters(bad)


def test_spline_waypoints_of_the_wrong_dimension_are_named():
    params = mapping.path_parameters({"type": "spline", "waypoints": [[0, 0, 0], [1, 1, 1]]})
    with pytest.raises(CobotValueError, match="do not have 2 coordinates"):
        mapping.path_spec(params, 2)
