"""Virtual walls that hold at corners and on curves (docs/force.md, "Virtual walls"):
the wall-distance law's closed form on a circle, the clearance filter's disc, the
hand-over at a corner, the documented outcome of a corner no turn can round, no
chatter in contact, and the reference engine's evaluation budget.

The cases are those that failed before: a circle r >= 0.5 m with poles -2 and no rate
limit crossed by 16.8 mm; sliding along x = 1 towards y = 1 crossed y = 1 by 3 m; a
hand pulling beyond the corner of x <= 1, y <= 1 crossed by 2.76 m."""

import dataclasses
import math

import numpy as np
import pytest

from cobotfmi.cobots import UNICYCLE
from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.walls import (CLEARANCE_TOLERANCE, MODE_CONTACT, Wall, WallModes, WallPoint,
                                 contact_turn, corner_turn, turn_side, wall_normal_curvature)
from cobotfmi.scenarios import FORCE_SCENARIOS
from cobotfmi.simulate import simulate_components, simulate_force_reference

BASE = FORCE_SCENARIOS["unicycle-wall"]
HAND = {k: v for k, v in BASE.operator.items() if k not in ("times", "waypoints")}
X1 = {"type": "line", "point": [1.0, 0.0], "direction": [0.0, 1.0], "free_side": "left"}
Y1 = {"type": "line", "point": [0.0, 1.0], "direction": [-1.0, 0.0], "free_side": "left"}


def coasting_onto_a_circle(radius, inside, speed=0.5, poles=(-2.0, -2.0), limit=math.inf):
    """The unicycle coasting (F = 0, b = 0) along +x onto a circular wall about (1, 1),
    passing 0.3 radii from its centre: from outside (free r >= radius) or from inside
    (free r <= radius)."""
    offset = 0.3 * radius
    if inside:
        wall = {"type": "circle", "center": [1.0, 1.0], "radius": radius, "free_side": "left"}
        R0, duration = [1.0, 1.0 - offset], radius / speed + 3.0
    else:
        wall = {"type": "circle", "center": [1.0, 1.0], "radius": radius, "free_side": "right"}
        R0, duration = [0.0, 1.0 - offset], (1.0 - radius) / speed + 3.0
    return dataclasses.replace(
        BASE, name=f"circle-{radius:g}-{'in' if inside else 'out'}", walls=[wall], R0=R0,
        T0=[1.0, 0.0], v_start=speed, damping=0.0, operator={"type": "force", "force": [0.0, 0.0]},
        poles=poles, steering_rate_limit=limit, duration=duration, output_interval=0.005)


def corner_slide(duration=6.0):
    """Sliding along x = 1 towards y = 1: the hand pulls beyond both walls."""
    return dataclasses.replace(
        BASE, name="corner-slide", walls=[X1, Y1], R0=[0.9, 0.0], T0=[0.0, 1.0],
        operator={**HAND, "type": "hand", "times": [0.0, 3.0], "waypoints": [[0.9, 0.0], [1.3, 2.5]]},
        duration=duration, output_interval=0.01)


def corner_head_on(duration=2.6):
    """The hand pulls along the bisector straight into the corner of x <= 1, y <= 1
    (to (2, 2)): at 1.4 m/s and L = 3 rad/s no turn can round it."""
    return dataclasses.replace(
        BASE, name="corner-head-on", walls=[X1, Y1],
        operator={**HAND, "type": "hand", "times": [0.0, 3.0], "waypoints": [[0.0, 0.0], [2.0, 2.0]]},
        duration=duration, output_interval=0.01)


def crossing(result):
    return max(0.0, -float(np.min(result["wall_distance"])))


def sign_flips_in_contact(result):
    """Sign changes of the steering rate (the unicycle's one) between samples in contact."""
    rate = np.diff(result["phi[1]"]) / np.diff(result.time)
    contact = (result["mode_active"][1:] == MODE_CONTACT) & (result["mode_active"][:-1] == MODE_CONTACT)
    signs = np.sign(rate[contact & (np.abs(rate) > 1e-9)])
    return int(np.sum(signs[1:] != signs[:-1]))


# -- closed forms --------------------------------------------------------------------------

def test_wall_normal_curvature_is_the_hessian_of_the_distance():
    """q = m^T H m against a finite difference of d along a straight line, on a circle
    from outside and from inside."""
    for side, R in (("right", np.array([1.9, 0.4])), ("left", np.array([0.6, 0.3]))):
        wall = Wall({"type": "circle", "center": [0.0, 0.0], "radius": 1.2, "free_side": side})
        m = np.array([math.cos(0.7), math.sin(0.7)])
        where = wall.locate(R)
        eps = 1e-4
        second = (wall.locate(R + eps * m).distance - 2 * where.distance
                  + wall.locate(R - eps * m).distance) / eps ** 2
        q = wall_normal_curvature(where.distance, float(m @ where.n_in), where.curvature)
        assert q == pytest.approx(second, rel=1e-6)
        rho = np.linalg.norm(R)
        assert abs(q) == pytest.approx((1.0 - float(m @ (R / rho)) ** 2) / rho, rel=1e-12)


def test_contact_turn_makes_the_distance_obey_the_outer_loop():
    """d'' = beta (N.n_in) + q = -k_p d - k_d d' exactly above the threshold."""
    wall = Wall({"type": "circle", "center": [0.0, 0.0], "radius": 0.5, "free_side": "right"})
    R, T, v, k_p, k_d = np.array([0.7, 0.2]), np.array([-0.8, 0.6]), 0.9, 4.0, 4.0
    where = wall.locate(R)
    N = turn_side(T, where.n_in, None, 0.05)
    T_dot, margin, limited = contact_turn(where, T, v, k_p, k_d, 0.05, N)
    assert not limited and margin == pytest.approx(abs(T[0] * where.n_in[1] - T[1] * where.n_in[0]))
    beta = float(T_dot @ N) / v
    slope = float(T @ where.n_in)
    d2 = beta * float(N @ where.n_in) + wall_normal_curvature(where.distance, slope, where.curvature)
    assert d2 == pytest.approx(-k_p * where.distance - k_d * slope, rel=1e-13)


def test_turn_side_leads_away_from_the_other_wall_head_on():
    T = np.array([0.0, 1.0])  # head-on into y = 1, x = 1 on the right
    N = turn_side(T, np.array([0.0, -1.0]), np.array([-1.0, 0.0]), 0.05)
    assert N.tolist() == [-1.0, 0.0]
    # not head-on: the primary wall's own side
    N = turn_side(np.array([0.6, 0.8]), np.array([0.0, -1.0]), np.array([-1.0, 0.0]), 0.05)
    assert N @ np.array([0.0, -1.0]) > 0.0


def test_corner_turn_aims_at_the_outward_bisector():
    T, v = np.array([math.cos(0.5), math.sin(0.5)]), 1.2
    T_dot = corner_turn(T, v, np.array([-1.0, 0.0]), np.array([0.0, -1.0]), 2.0)
    b = np.array([1.0, 1.0]) / math.sqrt(2.0)
    assert T_dot == pytest.approx(v * 2.0 * (b - T * (T @ b)), rel=1e-14)
    assert corner_turn(T, v, np.array([-1.0, 0.0]), np.array([1.0, 0.0]), 2.0).tolist() == [0.0, 0.0]


def test_clearance_disc_of_a_line_and_a_circle():
    """h = d(C) - rho, C = R + rho N: for a line d - rho (1 - cos), for a circle from
    inside r - |C - c| - rho, the closed forms the docs give."""
    line = Wall(X1)
    R, T = np.array([0.6, 0.0]), np.array([math.sin(0.4), math.cos(0.4)])
    N = turn_side(T, line.locate(R).n_in, None, 0.05)
    rho = 0.3
    h = line.locate(R + rho * N).distance - rho
    assert h == pytest.approx(0.4 - rho * (1.0 - math.cos(0.4)), rel=1e-13)
    circle = Wall({"type": "circle", "center": [0.0, 0.0], "radius": 2.0, "free_side": "left"})
    C = R + rho * N
    assert circle.locate(C).distance - rho == pytest.approx(2.0 - np.linalg.norm(C) - rho, rel=1e-13)


def test_clearance_filter_turns_at_the_limit_at_the_tolerance():
    """At h = -delta the bound is kappa_max exactly; far from the wall it does nothing."""
    kin = UNICYCLE.kinematics()
    modes = WallModes(kin, [Wall(X1)], (-2.0, -2.0), steering_rate_limit=3.0)
    v, T = 1.5, np.array([1.0, 0.0])
    kappa = 3.0 / v
    rho = 1.0 / kappa
    N = np.array([0.0, 1.0])  # the left side; C = R + rho N has d(C) = 1 - R_x, a_C = 1
    R = np.array([1.0 - rho + CLEARANCE_TOLERANCE, 0.0])  # h = d(C) - rho = -delta
    phi = kin.steering_angles(R, T)
    T_dot, guarded = modes.clearance_filter(R, T, phi, v, np.zeros(2), N)
    assert guarded and float(T_dot @ N) / v == pytest.approx(kappa, rel=1e-9)
    far = np.array([-5.0, 0.0])
    assert modes.clearance_filter(far, T, phi, v, np.zeros(2), N) == (pytest.approx(np.zeros(2)), False)


# -- curves ------------------------------------------------------------------------------

@pytest.mark.parametrize("radius, inside", [(0.5, False), (2.0, True)], ids=["outside-0.5", "inside-2"])
def test_distance_on_a_circle_is_the_closed_form_of_the_outer_loop(radius, inside):
    """Triggered at d0 = a_s/|p| (double pole -2, no rate limit), the distance from a
    circular wall is y(s) = d0 exp(p s) per unit travelled length s = v (t - t_c), on
    either side: the wall law arrives tangent and never dips."""
    speed = 0.5
    result = simulate_force_reference(coasting_onto_a_circle(radius, inside, speed))
    assert len(result.mode_switches) == 1 and result.mode_switches[0][1] == MODE_CONTACT
    t_c = result.mode_switches[0][0]
    after = result.time > t_c
    d = result["wall_distance"][after]
    d0 = d[0] * math.exp(2.0 * speed * (result.time[after][0] - t_c))
    y = d0 * np.exp(-2.0 * speed * (result.time[after] - t_c))
    assert np.max(np.abs(d - y)) < 1e-7 * d0
    assert np.min(result["wall_distance"]) > 0.0


def test_circle_with_slow_poles_and_no_rate_limit_holds():
    """r >= 0.5 m, poles -2, no rate limit: crossed by 16.8 mm with the path law on the
    wall; the wall-distance law holds (reference and components at 2 ms)."""
    scenario = coasting_onto_a_circle(0.5, False)
    assert crossing(simulate_force_reference(scenario)) == 0.0
    assert crossing(simulate_components(scenario, 0.002)) == 0.0


@pytest.mark.parametrize("poles, limit", [((-10.0, -10.0), 3.0), ((-2.0, -2.0), 1.0)],
                         ids=["poles-10-L3", "poles-2-L1"])
def test_circle_contact_does_not_chatter(poles, limit):
    """A rate limit and fast poles on r >= 0.25 m (the path law flipped the rate's sign
    4187 times in 10,000 steps): a few sign changes per contact at most, no crossing
    beyond 0.1 mm (reference) and 1 mm (components at 1 ms)."""
    scenario = dataclasses.replace(coasting_onto_a_circle(0.25, False, 0.5, poles, limit),
                                   duration=4.0)
    reference = simulate_force_reference(scenario)
    discrete = simulate_components(scenario, 0.001, output_interval=0.001)
    assert crossing(reference) <= 1e-4 and crossing(discrete) <= 1e-3
    assert sign_flips_in_contact(discrete) <= 4


# -- corners --------------------------------------------------------------------------------

def test_sliding_along_a_wall_rounds_the_corner_ahead():
    """Along x = 1 towards y = 1 with the hand pulling beyond both: the cobot hands over
    to y = 1 before reaching it (one more contact) and crosses neither wall."""
    scenario = corner_slide()
    reference = simulate_force_reference(scenario)
    assert crossing(reference) <= 1e-4
    assert [w for _, _, w in reference.mode_switches][:2] == [0, 1]
    discrete = simulate_components(scenario, 0.002)
    assert crossing(discrete) <= 1e-3
    assert discrete["contact_count"][-1] <= 4


def test_corner_met_head_on_too_fast_goes_through_along_the_bisector():
    """The documented outcome where no turn can round the corner: one contact, no
    hand-over back and forth, and while beyond the walls the direction of motion is the
    corner's outward bisector, so that the way back leads away from both walls."""
    result = simulate_components(corner_head_on(), 0.002)
    assert result["contact_count"][-1] == 1
    beyond = (result["wall_distance"] < 0.0) & (result["mode_active"] == MODE_CONTACT)
    assert beyond.sum() > 10
    T = np.column_stack([result["T[1]"], result["T[2]"]])[beyond]
    angle = np.degrees(np.arccos(np.clip(np.abs(T @ np.array([1.0, 1.0])) / math.sqrt(2.0), -1, 1)))
    assert np.max(angle) < 1.0


def test_corner_of_reports_the_corner_no_turn_can_round():
    """Sliding along x = 1 towards y = 1 (in contact with x = 1): at 1.5 m/s the disc of
    the turn at L = 3 rad/s (rho = 0.5 m) clears neither side, at 0.05 m/s it does; a
    wedge (turning away from one wall leads into the other) is a corner at any speed."""
    kin = UNICYCLE.kinematics()
    modes = WallModes(kin, [Wall(X1), Wall(Y1)], (-2.0, -2.0), steering_rate_limit=3.0)
    modes.mode, modes.wall = MODE_CONTACT, 0
    T, R = np.array([0.0, 1.0]), np.array([0.99, 0.8])
    phi = kin.steering_angles(R, T)
    fast = modes.decide(R, T, phi, 1.5, np.zeros(2))
    assert fast.mode == MODE_CONTACT and fast.wall == 0 and fast.corner == 1
    slow = modes.decide(R, T, phi, 0.05, np.zeros(2))
    assert slow.mode == MODE_CONTACT and slow.corner == -1 and slow.wall == 1  # hand-over
    bisector = np.array([1.0, 1.0]) / math.sqrt(2.0)
    wedge = modes.decide(np.array([0.95, 0.95]), bisector, phi, 0.05, np.zeros(2))
    assert wedge.corner >= 0


# -- the reference engine's budget -----------------------------------------------------------

def test_reference_engine_stops_with_a_message_naming_t():
    with pytest.raises(CobotValueError, match=r"stopped at t = [0-9.e-]+ s: 201 right-hand-side "
                                              r"evaluations, the budget max_evaluations = 200"):
        simulate_force_reference(corner_slide(), max_evaluations=200)


def test_wall_point_carries_curvature_towards_the_free_side():
    inside = Wall({"type": "circle", "center": [0.0, 0.0], "radius": 2.0, "free_side": "left"})
    outside = Wall({"type": "circle", "center": [0.0, 0.0], "radius": 2.0, "free_side": "right"})
    R = np.array([1.0, 0.5])
    assert inside.locate(R).curvature == pytest.approx(0.5, rel=1e-13)
    assert outside.locate(R).curvature == pytest.approx(-0.5, rel=1e-13)
    assert Wall(X1).locate(R).curvature == 0.0
    assert isinstance(Wall(X1).locate(R), WallPoint)
