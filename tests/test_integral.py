"""The outer loop with integral action (docs/integral.md): gains, no kick, closed loop
under constant sideslip, decay rates, conditional integration, the reference engine's
convergence and the paper's loop left unchanged."""

import dataclasses
import math

import numpy as np
import pytest

from cobotfmi.cobots import UNICYCLE
from cobotfmi.core.controller import (DEFAULT_POLES, PathFollowingLaw, check_pole_triple,
                                      integral_gains_from_poles)
from cobotfmi.core.errors import ControllerDesignError, CobotValueError
from cobotfmi.core.paths import make_path
from cobotfmi.core.parameters import ControllerSettings, controller_parameters, controller_settings
from cobotfmi.scenario import Scenario
from cobotfmi.scenarios import SCENARIOS

POLE_SETS = {"triple": (-2.0, -2.0, -2.0), "distinct": (-1.0, -2.5, -4.0),
             "complex": ("-1+1.5j", "-1-1.5j", -3.0)}


# -- gains and poles -------------------------------------------------------------------

@pytest.mark.parametrize("poles", POLE_SETS.values(), ids=POLE_SETS.keys())
def test_closed_form_gains_equal_python_control_placement(poles):
    from cobotfmi.design import design_integral_loop
    design = design_integral_loop(poles, n=3)
    closed_form = integral_gains_from_poles(poles)
    np.testing.assert_allclose(design.axis_gain[0], closed_form, rtol=1e-12, atol=1e-12)
    assert design.pole_error < 1e-4
    char = np.poly([complex(p) for p in poles]).real  # lambda^3 + k_d lambda^2 + k_p lambda + k_i
    np.testing.assert_allclose(closed_form, [char[3], char[2], char[1]], rtol=1e-14)


def test_augmented_loop_rejects_a_constant_direction_error_the_paper_loop_passes():
    """eq. (I5): dc gain from the direction error d to dR is 0 with the integral,
    k_d / k_p for the paper's loop."""
    import control
    from cobotfmi.design import design_integral_loop
    assert abs(control.dcgain(design_integral_loop((-2, -2, -2), n=1).closed_loop)) < 1e-12
    k_p, k_d = 4.0, 4.0
    paper = control.ss([[0, 1], [-k_p, -k_d]], [[0], [k_d]], [[1, 0]], [[0]])
    assert control.dcgain(paper) == pytest.approx(k_d / k_p)


@pytest.mark.parametrize("poles, match", [
    ((-2.0, -2.0), "exactly 3 poles"),
    ((-2.0, -2.0, 1.0), "open left half-plane"),
    (("-1+1j", "-1-2j", -2.0), "conjugate pair"),
    (("-1+1j", -1.0, -2.0), "conjugate pair"),
    ((-1.0, math.nan, -2.0), "finite"),
    ("abc", "three numbers"),
], ids=["two", "unstable", "not-conjugate", "lone-complex", "nan", "text"])
def test_bad_pole_triples_are_refused(poles, match):
    with pytest.raises(ControllerDesignError, match=match):
        check_pole_triple(poles)


def test_law_checks_its_outer_loop_and_gains():
    path = make_path({"type": "line", "point": [0.0, 0.0], "direction": [1.0, 0.0]}, 2)
    with pytest.raises(ControllerDesignError, match="outer_loop = 'pid'"):
        PathFollowingLaw(path, outer_loop="pid")
    with pytest.raises(ControllerDesignError, match="exactly 3 poles"):
        PathFollowingLaw(path, poles=(-2.0, -2.0), outer_loop="integral")
    with pytest.raises(ControllerDesignError, match="Hurwitz"):
        PathFollowingLaw(path, gains=(30.0, 4.0, 4.0), outer_loop="integral")
    law = PathFollowingLaw(path, outer_loop="integral")
    assert (law.k_i, law.k_p, law.k_d) == (8.0, 12.0, 6.0)
    assert DEFAULT_POLES["integral"] == (-2.0, -2.0, -2.0)


def test_fmu_parameters_round_trip_and_stay_as_they_were_for_the_paper_loop():
    arch = {"rho": 1.0}
    path = {"type": "line", "point": [0.0, 0.0], "direction": [1.0, 1.0]}
    paper = controller_parameters(arch, ControllerSettings(path=path), (0.0, 1.0))
    assert "outer_loop" not in paper and "pole_3_real" not in paper
    settings = ControllerSettings(path=path, poles=(-1.0, -2.0, -3.0), outer_loop="integral")
    params = controller_parameters(arch, settings, (0.0, 1.0))
    assert params["outer_loop"] == "integral" and params["pole_3_real"] == -3.0
    back = controller_settings(params, 2)
    assert back.outer_loop == "integral" and back.poles == (-1.0, -2.0, -3.0)
    with pytest.raises(CobotValueError, match="outer_loop = 'pi'; expected one of"):
        controller_settings({**params, "outer_loop": "pi"}, 2)


# -- no kick ---------------------------------------------------------------------------

def test_a_cobot_starting_on_its_path_heading_along_it_gets_the_paths_own_curvature():
    path = make_path({"type": "circle", "center": [0.0, 0.0], "radius": 2.0}, 2)
    law = PathFollowingLaw(path, outer_loop="integral")
    ref = path.point(1.3)
    s_p, progress = law.initial_state(ref.R, ref.T)
    command = law.command(ref.R, ref.T, s_p, progress, np.zeros(2))
    np.testing.assert_allclose(command.kN, ref.kN, atol=1e-12)
    assert abs(command.s_p_ddot) < 1e-12


# -- closed loop -----------------------------------------------------------------------

def _unicycle_line(outer_loop, sideslip=0.0, offset=0.0, steering_rate_limit=math.inf,
                   poles=None, duration=12.0):
    """The unicycle on the x axis at 1 m/s, started ``offset`` (m) to its left heading
    along it, its wheel slipping by ``sideslip`` (rad)."""
    return Scenario(
        name="unicycle-line", architecture=UNICYCLE, R0=[0.0, offset], T0=[1.0, 0.0],
        path={"type": "line", "point": [0.0, 0.0], "direction": [1.0, 0.0]},
        operator={"type": "constant", "speed": 1.0}, duration=duration,
        outer_loop=outer_loop, poles=poles or DEFAULT_POLES[outer_loop],
        steering_rate_limit=steering_rate_limit,
        plant_perturbation={"sideslip": sideslip} if sideslip else None)


def _run_components(scenario, h=0.01):
    """In-process closed loop: (s, signed offset y, z[1], limited) at every step."""
    controller, plant, operator = scenario.build().components()
    steps = int(round(scenario.duration / h))
    rows = []
    for k in range(steps + 1):
        controller.set_inputs(plant.R_measured, plant.phi_measured, operator.speed)
        out = controller.output
        z = 0.0 if controller.z is None else float(controller.z[1])
        rows.append((k * h * operator.speed, float(plant.R[1]), z,
                     bool(out.command.limited or out.rate_limited)))
        if k == steps:
            break
        plant.set_inputs(out.steering_rates, operator.speed)
        controller.advance(h)
        plant.advance(h)
        operator.advance(h)
    return [np.array(c) for c in zip(*rows)]


@pytest.mark.parametrize("sideslip", [2e-3, 4e-3])
def test_constant_sideslip_leaves_the_paper_loop_an_offset_and_the_integral_none(sideslip):
    """The wheel slipping by delta turns the plant's direction by delta: the paper's loop
    settles at dR = (k_d / k_p) delta = delta (m per rad, poles -2, -2), the integral
    loop at 0 (docs/integral.md, eq. I5)."""
    _, y_paper, _, _ = _run_components(_unicycle_line("paper", sideslip))
    _, y_integral, z, _ = _run_components(_unicycle_line("integral", sideslip))
    assert y_paper[-1] == pytest.approx(sideslip * 4.0 / 4.0, rel=1e-3)
    # what is left is the hold's: the command held over Delta s = 10 mm lags by half a
    # step, 0.5 Delta s delta (measured 1.0e-5 m at delta = 2 mrad), first order in h
    assert abs(y_integral[-1]) < 0.01 * abs(y_paper[-1])
    # z holds the correction: nu = 0 with dR' = -delta, k_i z = k_d delta - k_p dR
    assert z[-1] == pytest.approx((6.0 * sideslip - 12.0 * y_integral[-1]) / 8.0, rel=1e-4)


def test_fitted_decay_rate_equals_the_slowest_designed_pole():
    """From 1 cm off the path: the tail of the error decays as e^{p_slow s}."""
    s, y, _, _ = _run_components(_unicycle_line("integral", offset=0.01,
                                                 poles=(-1.0, -3.0, -4.0)), h=0.001)
    tail = (s > 4.0) & (s < 10.0)
    rate = np.polyfit(s[tail], np.log(np.abs(y[tail])), 1)[0]
    assert rate == pytest.approx(-1.0, rel=2e-3)


def test_triple_pole_decay_is_fitted_at_the_designed_rate():
    """e^{p s}(c0 + c1 s + c2 s^2) fitted by variable projection gives p = -2."""
    from scipy.optimize import minimize_scalar
    s, y, _, _ = _run_components(_unicycle_line("integral", offset=0.01, duration=8.0), h=0.001)
    below = np.nonzero(np.abs(y) < 1e-6 * abs(y[0]))[0]
    end = int(below[0]) if below.size else len(y)
    s, y = s[:end], y[:end]
    weight = 1.0 / np.maximum(np.abs(y), 1e-3 * abs(y[0]))

    def residual(p):
        basis = np.exp(p * s)[:, None] * np.column_stack([np.ones_like(s), s, s * s])
        c, *_ = np.linalg.lstsq(basis * weight[:, None], y * weight, rcond=None)
        return float(np.sum(((basis @ c - y) * weight) ** 2))
    p = minimize_scalar(residual, bounds=(-10.0, -0.1), method="bounded").x
    assert p == pytest.approx(-2.0, rel=5e-3)


def test_conditional_integration_freezes_z_while_the_command_is_limited():
    """Started 0.5 m off with a steering-rate limit of 0.5 rad/s, the command is clipped
    at first; z does not change over any limited step, and the loop still settles."""
    s, y, z, limited = _run_components(
        _unicycle_line("integral", offset=0.5, steering_rate_limit=0.5, duration=15.0))
    assert limited[:10].all() and not limited[-100:].any()
    steps = np.nonzero(limited[:-1])[0]
    np.testing.assert_array_equal(z[steps + 1], z[steps])
    assert abs(y[-1]) < 1e-5


# -- scenarios, reference engine -------------------------------------------------------

@pytest.mark.parametrize("name", ["jib-line-slip", "scooter-helix-slip"])
def test_slip_scenarios_run_the_integral_loop_and_the_paper_ones_keep_theirs(name):
    scenario = SCENARIOS[name]
    assert scenario.outer_loop == "integral" and scenario.plant_perturbation["sideslip"]
    assert scenario.build().steering.path_following.integral
    for paper in ("jib-line", "jib-circle", "scooter-helix"):
        assert SCENARIOS[paper].outer_loop == "paper"


def test_integral_loop_is_refused_outside_path_mode():
    scenario = dataclasses.replace(SCENARIOS["jib-line-slip"], plant_perturbation=None,
                                   drive="force", mode="free", path=None,
                                   operator={"type": "force", "force": [1.0, 0.0]})
    with pytest.raises(CobotValueError, match="is for mode 'path'"):
        scenario.build()


def test_reference_engine_integrates_z_and_the_components_converge_to_it_at_first_order():
    from cobotfmi.simulate import simulate_reference
    scenario = _unicycle_line("integral", sideslip=3e-3, offset=0.05, duration=6.0)
    reference = simulate_reference(scenario)
    deviations = []
    for h in (0.004, 0.002, 0.001):
        s, y, _, _ = _run_components(scenario, h)
        t = np.arange(len(y)) * h
        deviations.append(np.abs(y - np.interp(t, reference.time, reference["R[2]"])).max())
    orders = np.log2(np.array(deviations[:-1]) / np.array(deviations[1:]))
    assert np.all((orders > 0.85) & (orders < 1.15)), (deviations, orders)
    assert abs(reference["R[2]"][-1]) < 1e-4  # the integral has removed the slip's offset


def test_paper_loop_runs_the_arithmetic_it_always_ran():
    """nu = -k_p dR - k_d dR' exactly as before the integral loop existed: the command
    of the paper's law equals that formula to the last bit on this machine and ignores z."""
    path = make_path({"type": "circle", "center": [0.0, 0.0], "radius": 1.0}, 2)
    law = PathFollowingLaw(path)
    R, T = np.array([1.2, 0.3]), np.array([0.6, 0.8])
    command = law.command(R, T, 0.4, 0.9)
    with_z = law.command(R, T, 0.4, 0.9, np.array([5.0, -7.0]))
    np.testing.assert_array_equal(command.kN, with_z.kN)
    ref = path.point(0.4)
    nu = -4.0 * (R - ref.R) - 4.0 * (T - ref.T * 0.9)
    from cobotfmi.core.controller import linearizing_input
    kN, s_p_ddot, _, _ = linearizing_input(T, ref.T, ref.kN, 0.9, nu)
    np.testing.assert_array_equal(command.kN, kN)
    assert command.s_p_ddot == s_p_ddot


# -- python-control design against the co-simulated loop (FMUs) ------------------------

def test_analysis_confirms_the_predicted_zoh_limit_and_the_decay_rate(models):
    """The bisection brackets the sampled-data limit within 20 % of the prediction (the
    ZOH model holds nu, the FMUs hold steering rates: measured 0.894 - 0.900 on this
    machine) and the fitted decay rate is the designed -2 1/m."""
    from cobotfmi.analysis.integral import analyze_integral_loop
    analysis = analyze_integral_loop(SCENARIOS["jib-line-slip"], models, bisections=3)
    lo, hi = analysis.measured_boundary
    assert 0.8 * analysis.predicted_limit < lo < hi < 1.0 * analysis.predicted_limit
    assert analysis.fitted_rate == pytest.approx(-2.0, rel=1e-2)
    assert analysis.gain_error < 1e-12
    assert any("stability limit" in line for line in analysis.lines())


def test_component_state_carries_z():
    """get_state / set_state restore the integral state: the run after a restore repeats."""
    scenario = _unicycle_line("integral", sideslip=3e-3, offset=0.02, duration=2.0)
    controller, plant, operator = scenario.build().components()
    h = 0.01

    def step():
        controller.set_inputs(plant.R, plant.phi, operator.speed)
        out = controller.output
        plant.set_inputs(out.steering_rates, operator.speed)
        controller.advance(h)
        plant.advance(h)
    for _ in range(50):
        step()
    saved = controller.get_state(), plant.get_state()
    for _ in range(20):
        step()
    first = controller.z.copy()
    controller.set_state(saved[0])
    plant.set_state(saved[1])
    for _ in range(20):
        step()
    assert np.any(first != 0.0)
    np.testing.assert_array_equal(controller.z, first)
