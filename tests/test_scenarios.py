"""Closed-loop convergence of every scenario on the reference simulator.

Feedback linearisation makes the error obey y'' = nu exactly (eq. 40), so the
simulated dR(s) must follow the linear prediction, and with a double pole at -2 per
unit path length the distance to the path must fall by more than 1000 times over
5 units of path length.
"""

import math

import numpy as np
import pytest

from cobotfmi.linear import predicted_error
from cobotfmi.scenarios import SCENARIOS
from cobotfmi.simulate import simulate_reference

from conftest import ALL_SCENARIOS

#: The scenarios of the paper's loop (those of the integral loop start on their paths
#: under sideslip: tests/test_integral.py).
PAPER_LOOP = sorted(name for name, scenario in ALL_SCENARIOS.items()
                    if scenario.outer_loop == "paper")
#: Scenarios of redundant cobots, whose CVTs could disagree.
REDUNDANT = sorted(name for name in PAPER_LOOP if ALL_SCENARIOS[name].build().kinematics.redundant)


@pytest.fixture(params=PAPER_LOOP)
def run(request, reference_runs):
    return ALL_SCENARIOS[request.param], reference_runs[request.param]


def test_distance_falls_1000_times_over_5_units_of_path_length(run):
    scenario, result = run
    s, distance = result["s"], result["path_distance"]
    assert s[-1] > 5.0, "the scenario must travel at least 5 units of path length"
    at_5 = np.interp(5.0, s, distance)
    assert at_5 < distance[0] / 1000.0, f"{scenario.name}: {distance[0]:.3g} -> {at_5:.3g}"
    assert distance[-1] < 1e-6


def test_error_follows_the_designed_linear_dynamics(run):
    scenario, result = run
    built = scenario.build()
    k_p, k_d = built.steering.path_following.k_p, built.steering.path_following.k_d
    dR = result.vector("dR")
    dR_prime0 = built.T0 - built.path.point(built.s_p0).T * built.s_p_prime0
    predicted = predicted_error(result["s"], dR[0], dR_prime0, k_p, k_d)
    # DOP853 at rtol 1e-10: measured <= 9.4e-9 m (jib-line) for |dR(0)| <= 0.76 m
    assert np.linalg.norm(dR - predicted, axis=1).max() < 1e-7


@pytest.mark.parametrize("name", REDUNDANT)
def test_redundant_wheels_keep_agreeing(name, reference_runs):
    assert reference_runs[name]["wheel_disagreement"].max() < 1e-7


def test_singularity_is_never_approached(run):
    scenario, result = run
    assert result["singularity_margin"].min() > 0.3


@pytest.mark.parametrize("name", ["jib-line", "jib-circle"])
def test_jib_starts_as_in_the_paper(name):
    """Figs. 8, 9: the cart at (1.5, 0) heading +y, the CVT rolling forward; s_p(0) and
    s_p'(0) are the project's choices (the paper gives none)."""
    jib = SCENARIOS[name].build()
    np.testing.assert_allclose(jib.R0, [1.5, 0.0])
    np.testing.assert_allclose(jib.T0, [0.0, 1.0], atol=1e-12)
    assert jib.kinematics.coupling_speeds(jib.R0, jib.T0, 1.0, jib.phi0)[0] > 0.0
    expected = {"jib-line": (1.5 / math.sqrt(2), 1 / math.sqrt(2)), "jib-circle": (0.0, 1.0)}[name]
    assert (jib.s_p0, jib.s_p_prime0) == pytest.approx(expected)


def test_scooter_starts_as_in_the_paper():
    """Figs. 10-12: R(0) = (1.5, 0, pi/2), every wheel heading +y (phi_i = pi/2) and
    rolling forward, R_p(0) = (1, 0, pi/2)."""
    scooter = SCENARIOS["scooter-helix"].build()
    np.testing.assert_allclose(scooter.R0, [1.5, 0.0, math.pi / 2])
    np.testing.assert_allclose(scooter.phi0, [math.pi / 2] * 3)
    np.testing.assert_allclose(scooter.T0, [0.0, 1.0, 0.0], atol=1e-12)
    assert np.all(scooter.kinematics.coupling_speeds(scooter.R0, scooter.T0, 1.0, scooter.phi0) > 0.0)
    assert scooter.s_p_prime0 == pytest.approx(1 / math.sqrt(2))
    np.testing.assert_allclose(scooter.path.point(0.0).R, [1.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(scooter.path.point(math.sqrt(2) * 1.0).R,
                               [math.cos(1), math.sin(1), math.pi / 2 + 1])


def test_start_at_the_singularity_is_bounded_reported_and_recovers():
    """Heading exactly perpendicular to the path (det M = -T . T_p = 0): the controller
    bounds the command, says so, and the cobot still turns onto the path."""
    import dataclasses
    scenario = dataclasses.replace(
        SCENARIOS["jib-line"], name="jib-perpendicular",
        path={"type": "line", "point": [0.0, -0.5], "direction": [1.0, 0.0]},
        s_p0=None, s_p_prime0=None, operator={"type": "constant", "speed": 1.0})
    built = scenario.build()
    command = built.steering.path_following.command(built.R0, built.T0, built.s_p0, built.s_p_prime0)
    assert command.limited and abs(command.singularity_margin) < 1e-12
    assert np.all(np.isfinite(command.kN)) and np.all(np.isfinite([command.s_p_ddot]))
    result = simulate_reference(scenario)
    assert np.all(np.isfinite(result.data))
    assert result["singularity_margin"][-1] > 0.99
    assert result["path_distance"][-1] < 1e-6


@pytest.mark.parametrize("operator", [
    {"type": "constant", "speed": -1.0},
    {"type": "table", "times": [0.0, 3.0, 4.0], "speeds": [1.0, 1.0, -1.0]},
], ids=["pushed-backwards", "reversal-at-3.5s"])
@pytest.mark.parametrize("name", ["jib-circle", "scooter-helix"])
def test_operator_pushing_backwards_still_converges(name, operator):
    """The error dynamics live along the direction of motion: pushed backwards (or
    reversing on the way), the cobot still approaches the path. (jib-circle, not
    jib-line: backwards along the line the jib would pass its boom axis, r = 0.)"""
    import dataclasses
    scenario = dataclasses.replace(SCENARIOS[name], operator=operator, duration=10.0)
    result = simulate_reference(scenario)
    assert np.all(np.isfinite(result.data))
    assert result["path_distance"][-1] < 1e-5, result["path_distance"][-1]
