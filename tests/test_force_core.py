"""Force-driven cobots (issue 11), the numpy core: operator forces and the hand model,
turning_rates, task inertia, the free-mode command and the force integrator."""

import math

import numpy as np
import pytest

from conftest import random_motion, random_unit
from cobotfmi.cobots import JIB, SCOOTER, UNICYCLE
from cobotfmi.core.components import ForceCobotComponent
from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.force import (FreeModeLaw, energy_state, free_body_turn_rate,
                                 speed_from_energy_state, task_inertia)
from cobotfmi.core.loop import integrate_force_motion
from cobotfmi.core.operator import (ConstantForce, ForceTable, HandModel, make_force_profile,
                                    minimum_jerk)


# -- operator force profiles ------------------------------------------------------------

def test_constant_force_is_constant_and_a_copy():
    profile = ConstantForce([1.0, -2.0])
    F = profile(3.0)
    F[0] = 99.0
    assert profile(7.0).tolist() == [1.0, -2.0]


def test_force_table_interpolates_and_holds():
    table = ForceTable([0.0, 2.0], [[0.0, 4.0], [2.0, 0.0]])
    assert table(-1.0).tolist() == [0.0, 4.0]
    assert np.allclose(table(0.5), [0.5, 3.0], rtol=0, atol=1e-15)
    assert table(5.0).tolist() == [2.0, 0.0]


def test_minimum_jerk_derivative_by_finite_differences():
    for tau in (0.1, 0.37, 0.5, 0.9):
        eps = 1e-6
        numeric = (minimum_jerk(tau + eps)[0] - minimum_jerk(tau - eps)[0]) / (2 * eps)
        assert minimum_jerk(tau)[1] == pytest.approx(numeric, rel=1e-8)
    assert minimum_jerk(0.0) == (0.0, 0.0)
    assert minimum_jerk(1.0) == (1.0, 0.0)


def test_hand_target_rate_by_finite_differences():
    hand = HandModel([0.0, 3.0, 6.0, 8.0], [[0, 0], [1.5, 1.0], [1.5, 1.0], [0.5, 1.5]])
    for t in (0.4, 2.9, 6.5, 7.3):
        eps = 1e-6
        numeric = (hand.target(t + eps)[0] - hand.target(t - eps)[0]) / (2 * eps)
        assert np.allclose(hand.target(t)[1], numeric, rtol=0, atol=1e-7)
    assert hand.target(-1.0)[0].tolist() == [0.0, 0.0]
    assert hand.target(4.0)[0].tolist() == [1.5, 1.0]
    assert hand.target(9.0)[0].tolist() == [0.5, 1.5]
    assert np.all(hand.target(9.0)[1] == 0.0)


def test_hand_force_is_the_impedance_and_saturates():
    hand = HandModel([0.0, 1.0], [[1.0, 0.0], [1.0, 0.0]], stiffness=10.0, damping=2.0,
                     force_limit=5.0)
    F = hand(0.5, np.array([0.8, 0.0]), np.array([0.1, 0.0]))
    assert np.allclose(F, [10 * 0.2 - 2 * 0.1, 0.0], rtol=0, atol=1e-14)
    F = hand(0.5, np.array([-10.0, 0.0]), np.zeros(2))
    assert np.linalg.norm(F) == pytest.approx(5.0, rel=1e-15)
    assert F[0] > 0.0


@pytest.mark.parametrize("spec, match", [
    ({"type": "hand", "times": [0.0, 1.0]}, "waypoints"),
    ({"type": "hand", "times": [0.0], "waypoints": [[0.0, 0.0]]}, "at least 2 waypoints"),
    ({"type": "hand", "times": [1.0, 0.0], "waypoints": [[0, 0], [1, 1]]}, "strictly increasing"),
    ({"type": "force", "force": [float("nan"), 0.0]}, "finite"),
    ({"type": "force_table", "times": [0.0, 1.0], "forces": [[0.0, 1.0]]}, "k times"),
    ({"type": "hand", "times": [0, 1], "waypoints": [[0, 0], [1, 1]], "force_limit": 0.0},
     "force_limit"),
    ({"type": "push"}, "unknown operator force profile"),
], ids=["hand-no-waypoints", "hand-one-waypoint", "hand-times", "nan-force", "table-shape",
        "hand-limit", "unknown"])
def test_bad_force_profiles_are_refused(spec, match):
    with pytest.raises(CobotValueError, match=match):
        make_force_profile(spec)


def test_force_profile_dimension_is_checked():
    with pytest.raises(CobotValueError, match="dimension 3"):
        make_force_profile({"type": "force", "force": [1.0, 2.0]}, dimension=3)


# -- turning_rates ---------------------------------------------------------------------

def test_turning_rates_equal_steering_rates(cobot, rng):
    _, _, kin, sample = cobot
    for _ in range(5):
        R = sample(rng)
        T, kN = random_motion(rng, kin.task_dimension)
        phi = kin.steering_angles(R, T)
        for s_dot in (0.8, -1.7):
            expected = kin.steering_rates(R, T, kN, s_dot, phi)
            got = kin.turning_rates(R, T, s_dot * kN, s_dot, phi)
            assert np.allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_turning_rates_turn_T_as_commanded_by_finite_differences(cobot, rng):
    """dT/dt of the forward tangent map under phi' = turning_rates(T_dot) is T_dot, at
    s_dot = 0 too (where steering_rates cannot express it)."""
    _, _, kin, sample = cobot
    R = sample(rng)
    T, T_dot = random_motion(rng, kin.task_dimension)
    phi = kin.steering_angles(R, T)
    for s_dot in (0.0, 0.6):
        rates = kin.turning_rates(R, T, T_dot, s_dot, phi)
        eps = 1e-6
        ahead = kin.task_tangent(R + eps * s_dot * T, phi + eps * rates, T).T
        behind = kin.task_tangent(R - eps * s_dot * T, phi - eps * rates, T).T
        assert np.allclose((ahead - behind) / (2 * eps), T_dot, rtol=0, atol=1e-6)


# -- task inertia and the free-body command -----------------------------------------------

def test_task_inertia_of_each_cobot():
    assert task_inertia(UNICYCLE.kinematics().maps.TASK_COORDINATES, 50.0).tolist() == [50.0, 50.0]
    assert task_inertia(JIB.kinematics().maps.TASK_COORDINATES, 20.0).tolist() == [20.0, 20.0]
    assert task_inertia(SCOOTER.kinematics().maps.TASK_COORDINATES, 50.0, 5.0).tolist() == \
        [50.0, 50.0, 5.0]


@pytest.mark.parametrize("mass, J, match", [(0.0, 5.0, "mass"), (-1.0, 5.0, "mass"),
                                            (float("nan"), 5.0, "mass"), (50.0, None, "rotational"),
                                            (50.0, 0.0, "rotational")],
                         ids=["zero-mass", "negative-mass", "nan-mass", "no-J", "zero-J"])
def test_bad_inertia_is_refused(mass, J, match):
    with pytest.raises(CobotValueError, match=match):
        task_inertia(SCOOTER.kinematics().maps.TASK_COORDINATES, mass, J)


def test_free_body_command_gives_the_free_body_acceleration(rng):
    """R'' = v' T + v T' with v' = T.a (the energy balance) is a = M^-1 (F - b v T)."""
    M = np.array([50.0, 50.0, 5.0])
    for v in (0.3, -0.7):
        T = random_unit(rng, 3)
        F = rng.normal(size=3) * 10
        T_dot, a = free_body_turn_rate(T, v, F, M, 2.0, 0.05)
        assert abs(T_dot @ T) < 1e-14
        assert np.allclose(a, (F - 2.0 * v * T) / M, rtol=1e-15, atol=0)
        assert np.allclose(float(T @ a) * T + v * T_dot, a, rtol=0, atol=1e-14)


def test_caster_regularisation_is_continuous_at_v0(rng):
    M = np.array([20.0, 20.0])
    T = random_unit(rng, 2)
    F = np.array([3.0, -4.0])
    for v0 in (0.05, -0.05):
        inside = free_body_turn_rate(T, v0 * (1 - 1e-12), F, M, 0.0, 0.05)[0]
        outside = free_body_turn_rate(T, v0 * (1 + 1e-12), F, M, 0.0, 0.05)[0]
        assert np.allclose(inside, outside, rtol=1e-9, atol=0)
    at_rest = free_body_turn_rate(T, 0.0, F, M, 0.0, 0.05)[0]
    a_perp = F / M - T * float(T @ (F / M))
    assert np.allclose(at_rest, a_perp / 0.05, rtol=1e-15, atol=0)


def test_energy_state_round_trip(rng):
    M = np.array([50.0, 50.0, 5.0])
    T = random_unit(rng, 3)
    w = energy_state(T, M, -0.4)
    assert 0.5 * w * w == pytest.approx(0.5 * float(T @ (M * T)) * 0.16, rel=1e-14)
    assert speed_from_energy_state(T, M, w) == pytest.approx(-0.4, rel=1e-15)


# -- the force integrator -----------------------------------------------------------------

def test_straight_push_matches_the_closed_form():
    """A unicycle held straight (no steering) under a force along T: m v' = F - b v,
    v = F/b + (v0 - F/b) e^{-b t/m}."""
    kin = UNICYCLE.kinematics()
    M, b, F, m = np.array([50.0, 50.0]), 5.0, np.array([10.0, 3.0]), 50.0
    R, phi, T = np.zeros(2), np.zeros(1), np.array([1.0, 0.0])
    w = energy_state(T, M, 0.5)
    R, phi, w, W, D, est = integrate_force_motion(kin, R, phi, T, np.zeros(1), F, M, b, w, 0.0,
                                                  0.0, 2.0, 400)
    v_inf = 10.0 / b
    v = v_inf + (0.5 - v_inf) * math.exp(-b * 2.0 / m)
    x = v_inf * 2.0 + (0.5 - v_inf) * (m / b) * (1 - math.exp(-b * 2.0 / m))
    assert speed_from_energy_state(est.T, M, w) == pytest.approx(v, rel=1e-12)
    assert R[0] == pytest.approx(x, rel=1e-12)
    assert 0.5 * w * w - 0.5 * m * 0.25 == pytest.approx(W - D, rel=1e-12)


def test_force_component_free_body_through_free_mode_law():
    """Free mode at 1 ms through the discrete components reproduces the closed form of
    M R'' = F - b R' (unicycle-free) to 1e-3 m."""
    kin = UNICYCLE.kinematics()
    M, b, F = np.array([50.0, 50.0]), 5.0, np.array([0.0, 10.0])
    law = FreeModeLaw(kin, M, b, 0.05)
    plant = ForceCobotComponent(kin, [0.0, 0.0], [0.0], M, b, 0.5)
    h, T_ref = 1e-3, None
    for _ in range(6000):
        out = law.evaluate(plant.R, plant.phi, plant.v, F, T_ref)
        T_ref = out.T
        plant.set_inputs(out.steering_rates, F)
        plant.advance(h)
    t = 6.0
    V0, Vinf = np.array([0.5, 0.0]), F / b
    R = Vinf * t + (V0 - Vinf) * (50.0 / b) * (1 - math.exp(-b * t / 50.0))
    assert np.max(np.abs(plant.R - R)) < 1e-3
    E0 = 0.5 * 50.0 * 0.25
    assert plant.kinetic_energy - E0 == pytest.approx(plant.work - plant.dissipation, rel=1e-6)


def test_force_component_state_round_trip():
    kin = SCOOTER.kinematics()
    M = np.array([50.0, 50.0, 5.0])
    plant = ForceCobotComponent(kin, [0.0, 0.0, 0.0], [0.0] * 3, M, 0.0, 0.5)
    plant.set_inputs([0.1, 0.2, 0.3], [5.0, 10.0, 1.0])
    plant.advance(0.01)
    state = plant.get_state()
    plant.advance(0.01)
    after = plant.R.copy(), plant.v
    plant.set_state(state)
    plant.advance(0.01)
    assert plant.R.tolist() == after[0].tolist() and plant.v == after[1]


def test_force_component_refuses_nan_force():
    plant = ForceCobotComponent(UNICYCLE.kinematics(), [0.0, 0.0], [0.0], [50.0, 50.0])
    with pytest.raises(CobotValueError, match="operator_force"):
        plant.set_inputs([0.0], [float("nan"), 0.0])


def test_force_integrator_is_fourth_order():
    """Halving the substep divides the error of a steered, pushed Scooter step by ~16."""
    kin = SCOOTER.kinematics()
    M, F, b = np.array([50.0, 50.0, 5.0]), np.array([5.0, 10.0, 1.0]), 1.5
    R0, phi0 = np.zeros(3), np.array([0.0, 0.3, -0.2])
    T0 = kin.task_tangent(R0, phi0).T
    rates = np.array([0.8, -0.5, 0.6])

    def run(substeps):
        R, phi, w, W, D, _ = integrate_force_motion(kin, R0, phi0, T0, rates, F, M, b,
                                                    energy_state(T0, M, 0.7), 0.0, 0.0, 0.4,
                                                    substeps)
        return np.concatenate([R, [w, W, D]])
    exact = run(256)
    errors = [np.max(np.abs(run(k) - exact)) for k in (4, 8)]
    assert 12.0 < errors[0] / errors[1] < 20.0
