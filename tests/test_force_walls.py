"""Virtual walls (issue 11): the signed distance, kappa_max, the trigger distance, the
mode machine's hysteresis, the post-contact decay against the designed poles, the
largest crossing, and the mode-aware steering component."""

import dataclasses
import math

import numpy as np
import pytest

from cobotfmi.cobots import JIB, SCOOTER, UNICYCLE
from cobotfmi.core.components import ModeSteeringComponent
from cobotfmi.core.errors import CobotValueError, ControllerDesignError
from cobotfmi.core.walls import (MODE_CONTACT, MODE_FREE, Wall, WallModes, approach_sine,
                                 fastest_real_pole, largest_curvature, trigger_distance,
                                 turn_distance)
from cobotfmi.scenarios import FORCE_SCENARIOS
from cobotfmi.simulate import simulate_components, simulate_reference

LINE = {"type": "line", "point": [1.0, 0.0], "direction": [0.0, 1.0], "free_side": "left"}
CIRCLE = {"type": "circle", "center": [0.0, 0.0], "radius": 0.3, "free_side": "right"}
#: clockwise, so its left is the outside
SPLINE = {"type": "spline", "waypoints": [[0, 0], [1, 1], [2, 0], [1, -1.2]], "closed": True,
          "free_side": "left"}


# -- geometry -----------------------------------------------------------------------------

@pytest.mark.parametrize("spec, R, inside", [(LINE, [0.2, 0.5], True), (LINE, [1.3, -0.2], False),
                                             (CIRCLE, [0.5, 0.4], True), (CIRCLE, [0.1, 0.05], False),
                                             (SPLINE, [3.0, 0.5], True), (SPLINE, [1.5, 0.3], False)],
                         ids=["line-free", "line-beyond", "circle-free", "circle-inside",
                              "spline-outside", "spline-inside"])
def test_signed_distance_gradient_is_the_inward_normal(spec, R, inside):
    wall = Wall(spec)
    R = np.array(R, dtype=float)
    where = wall.locate(R)
    assert (where.distance > 0.0) == inside
    assert abs(where.distance) == pytest.approx(wall.path.closest(R)[1], rel=1e-12)
    eps = 1e-6
    gradient = [(wall.locate(R + eps * e).distance - wall.locate(R - eps * e).distance) / (2 * eps)
                for e in np.eye(2)]
    assert np.allclose(gradient, where.n_in, rtol=0, atol=1e-7)


def test_walls_need_a_planar_task_space():
    with pytest.raises(CobotValueError, match="two-dimensional"):
        Wall(LINE, dimension=3)
    with pytest.raises(CobotValueError, match="dimension 3"):
        WallModes(SCOOTER.kinematics(), [])


def test_bad_free_side_is_refused():
    with pytest.raises(CobotValueError, match="free_side"):
        Wall({**LINE, "free_side": "outside"})


def test_walls_need_real_poles():
    assert fastest_real_pole((-2.0, -5.0)) == -5.0
    with pytest.raises(ControllerDesignError, match="real"):
        fastest_real_pole((complex(-2, 1), complex(-2, -1)))


# -- anticipation ---------------------------------------------------------------------

def test_kappa_max_of_the_unicycle_is_L_over_v(rng):
    kin = UNICYCLE.kinematics()
    for v in (0.4, -1.3):
        T = np.array([0.6, 0.8])
        phi = kin.steering_angles(np.zeros(2), T)
        kappa = largest_curvature(kin, np.zeros(2), T, phi, v, np.array([-1.0, 0.0]), 3.0)
        assert kappa == pytest.approx(3.0 / abs(v), rel=1e-12)
    assert largest_curvature(kin, np.zeros(2), T, phi, 1.0, np.array([-1.0, 0.0]), math.inf) == math.inf


def test_kappa_max_saturates_the_limit_on_the_jib(rng):
    """r0 + kappa_max r1 reaches the limit exactly, and a little more exceeds it."""
    kin = JIB.kinematics()
    R, T, v, L = np.array([0.5, 0.2]), np.array([-0.8, 0.6]), 0.7, 2.0
    phi = kin.steering_angles(R, T)
    n_in = R / np.linalg.norm(R)
    kappa = largest_curvature(kin, R, T, phi, v, n_in, L)
    N = n_in - T * (T @ n_in)
    N /= np.linalg.norm(N)
    assert np.max(np.abs(kin.turning_rates(R, T, v * kappa * N, v, phi))) == pytest.approx(L, rel=1e-12)
    assert np.max(np.abs(kin.turning_rates(R, T, v * kappa * 1.01 * N, v, phi))) > L


def test_trigger_distance_formula():
    a_s, kappa, p, v, h = 0.6, 2.0, -4.0, 1.2, 0.01
    expected = max(a_s / 4.0, (1 - 0.8) / kappa) + v * h * a_s
    assert trigger_distance(a_s, kappa, p, v, h) == pytest.approx(expected, rel=1e-14)
    assert trigger_distance(-0.3, kappa, p, v, h) == 0.0  # moving away
    assert trigger_distance(1e-9, kappa, p, v, 0.0) == pytest.approx(1e-9 / 4.0, rel=1e-6)
    assert turn_distance(0.6, 2.0) == pytest.approx(0.1, rel=1e-14)


@pytest.mark.parametrize("poles", [(-2.0, -2.0), (-1.0, -3.0), (-0.5, -6.0)],
                         ids=["double", "distinct", "spread"])
def test_linear_law_crosses_iff_closer_than_a_over_p_fast(poles):
    """The derivation of the trigger's first term: y'' = -k_p y - k_d y', y(0) = d,
    y'(0) = -a crosses 0 iff d < a/|p_fast| (closed-form solution, sampled)."""
    p1, p2 = poles
    a = 0.7
    s = np.linspace(0.0, 40.0, 40001)
    for d in (0.9 * a / abs(p2), 1.1 * a / abs(p2)):
        if p1 == p2:
            y = (d + (-a - p1 * d) * s) * np.exp(p1 * s)
        else:
            A = (-a - p2 * d) / (p1 - p2)
            y = A * np.exp(p1 * s) + (d - A) * np.exp(p2 * s)
        assert (np.min(y) < 0.0) == (d < a / abs(p2))


# -- the mode machine -----------------------------------------------------------------------

def _modes():
    kin = UNICYCLE.kinematics()
    return kin, WallModes(kin, [Wall(LINE)], (-2.0, -2.0), release_force=5.0)


def test_hysteresis_of_the_mode_machine():
    kin, modes = _modes()
    R, T = np.array([0.99, 0.0]), np.array([1.0, 0.0])
    phi = kin.steering_angles(R, T)
    assert approach_sine(T, 0.5, modes.walls[0].locate(R).n_in) == 1.0
    # in the band [F_release/2, F_release] nothing changes
    assert modes.decide(R, T, phi, 0.5, np.array([-3.0, 0.0])).mode == MODE_FREE
    entering = modes.decide(R, T, phi, 0.5, np.array([-2.0, 0.0]))
    assert entering.mode == MODE_CONTACT and entering.entered and entering.contact_count == 1
    modes.commit(entering)
    assert modes.decide(R, T, phi, 0.5, np.array([-4.9, 0.0])).mode == MODE_CONTACT
    leaving = modes.decide(R, T, phi, 0.5, np.array([-5.1, 0.0]))
    assert leaving.mode == MODE_FREE and leaving.released and leaving.contact_count == 1
    # moving away from the wall never triggers
    modes.commit(leaving)
    assert modes.decide(R, T, phi, -0.5, np.zeros(2)).mode == MODE_FREE


def test_start_on_the_wrong_side_is_refused():
    _, modes = _modes()
    with pytest.raises(CobotValueError, match="wrong side of wall 1"):
        modes.check_start([1.2, 0.0])


# -- approach, decay, crossing ---------------------------------------------------------------

def approach(speed, angle, poles=(-2.0, -2.0), limit=3.0):
    """The unicycle coasting (F = 0, b = 0) towards the wall x = 1 m (benchmarks/bench_walls.py)."""
    theta = math.radians(angle)
    return dataclasses.replace(
        FORCE_SCENARIOS["unicycle-wall"], name="approach", R0=[0.0, 0.0],
        T0=[math.sin(theta), math.cos(theta)], v_start=speed, damping=0.0,
        operator={"type": "force", "force": [0.0, 0.0]},
        duration=(1.0 / math.sin(theta)) / speed + 2.0, poles=poles, steering_rate_limit=limit,
        output_interval=0.005)


@pytest.mark.parametrize("poles", [(-2.0, -2.0), (-1.0, -3.0)], ids=["double", "distinct"])
def test_post_contact_distance_decays_as_the_poles_predict(poles):
    """At contact (event, d = a_s/|p_fast|) the wall law makes d(s) the solution of
    y'' = -k_p y - k_d y' per unit path length s = v (t - t_c)."""
    speed, theta = 0.25, math.radians(10.0)
    result = simulate_reference(approach(speed, 10.0, poles))
    assert len(result.mode_switches) == 1
    t_c = result.mode_switches[0][0]
    a = math.sin(theta)
    p1, p2 = poles
    d0 = a / abs(p2)
    after = result.time > t_c
    s = speed * (result.time[after] - t_c)
    if p1 == p2:
        y = (d0 + (-a - p1 * d0) * s) * np.exp(p1 * s)
    else:
        A = (-a - p2 * d0) / (p1 - p2)
        y = A * np.exp(p1 * s) + (d0 - A) * np.exp(p2 * s)
    assert np.max(np.abs(result["wall_distance"][after] - y)) < 1e-8 * d0
    assert result["mode_active"][-1] == MODE_CONTACT


@pytest.mark.parametrize("speed, angle", [(1.5, 80.0), (1.0, 50.0), (0.5, 30.0)],
                         ids=["1.5-80", "1.0-50", "0.5-30"])
def test_largest_crossing_is_below_a_millimetre(speed, angle):
    """Where the physical bound without anticipation is centimetres, the crossing with
    anticipation stays below 1 mm, continuously and at a 10 ms communication step."""
    scenario = approach(speed, angle)
    bound = (1.0 - math.cos(math.radians(angle))) * speed / 3.0
    assert bound > 0.02
    for result in (simulate_reference(scenario), simulate_components(scenario, 0.01)):
        assert -np.min(result["wall_distance"]) <= 1e-3
        assert len(result.mode_switches) == 1


# -- the mode-aware steering component -----------------------------------------------------

def test_mode_component_state_round_trip_and_prediction():
    built = FORCE_SCENARIOS["unicycle-wall"].build()
    controller, plant, operator = built.components()
    h = 0.01
    for _ in range(170):  # into contact (at 1.62 s)
        operator.set_inputs(plant.R, plant.R_dot)
        controller.set_inputs(plant.R, plant.phi, plant.v, operator.force)
        out = controller.output
        plant.set_inputs(out.steering_rates, operator.force)
        controller.advance(h)
        plant.advance(h)
        operator.advance(h)
    state = controller.get_state()
    assert state["walls"]["mode"] == MODE_CONTACT
    controller.set_inputs(plant.R, plant.phi, plant.v, operator.force)
    first = controller.output.steering_rates.copy()
    controller.set_state(state)
    controller.set_inputs(plant.R, plant.phi, plant.v, operator.force)
    assert controller.output.steering_rates.tolist() == first.tolist()
    # Jacobi: the predicted inputs are the plant's own integration of the last step
    controller.set_state(state)
    before = plant.get_state()
    assert controller.predict_inputs()
    assert np.allclose(controller.R, plant.R, rtol=0, atol=1e-12)
    plant.set_state(before)


def test_mode_component_refuses_an_unknown_mode():
    kin = UNICYCLE.kinematics()
    with pytest.raises(CobotValueError, match="mode"):
        ModeSteeringComponent(kin, "glide")


# -- walls written as the Controller FMU's text inside a Python scenario -------------------

WALL_TEXT = "line point 1 0 direction 0 1 free left"


@pytest.mark.parametrize("walls", [WALL_TEXT, [WALL_TEXT],
                                   [{"type": "line", "point": [1.0, 0.0], "direction": [0.0, 1.0],
                                     "free_side": "left"}]],
                         ids=["one text", "a list of texts", "dicts"])
def test_walls_as_text_or_dicts_give_the_same_scenario(walls):
    """Before: a text gave "dictionary update sequence element #0 has length 1; 2 is
    required" from deep inside the build."""
    scenario = dataclasses.replace(FORCE_SCENARIOS["unicycle-wall"], walls=walls)
    original = FORCE_SCENARIOS["unicycle-wall"]
    assert scenario.controller_settings() == original.controller_settings()
    built = scenario.build()
    assert [w.describe() for w in built.wall_modes.walls] == \
        [w.describe() for w in original.build().wall_modes.walls]


def test_walls_of_another_kind_are_a_clear_error():
    scenario = dataclasses.replace(FORCE_SCENARIOS["unicycle-wall"], walls=[42])
    with pytest.raises(CobotValueError, match=r"^unicycle-wall: wall 1 is a int; expected a dict .* or "
                                              r"the walls text of the Controller FMU"):
        scenario.build()
    bad = dataclasses.replace(FORCE_SCENARIOS["unicycle-wall"], walls="line point 1 0 free left")
    with pytest.raises(CobotValueError, match=r"^unicycle-wall: walls: wall 1"):
        bad.build()
