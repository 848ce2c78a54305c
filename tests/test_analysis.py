"""Outer-loop design and verification with python-control (issue 4).

python-control is the authority for the design: the closed form that runs inside the
controller FMUs (gains_from_poles) must give the same K. Then the simulated cobots
(reference simulator and FMU co-simulation) must follow the linear design, and the
sampled-data prediction must agree with co-simulations at large steps.

Tolerances, and why:

* placed poles: 1e-9 relative for distinct poles; 1e-6 for a double pole per axis,
  whose Jordan block an eigensolver resolves only to ~sqrt(eps); characteristic
  polynomials to 1e-12.
* K against gains_from_poles: 1e-12 relative (both are exact formulas in floating
  point; measured <= 2e-13).
* reference simulator (DOP853, rtol 1e-10) against the linear prediction: 1e-7 m
  (measured <= 1e-8 m for initial errors of 0.5-1.06 m); fitted decay rate 1e-5
  relative (measured <= 4e-7).
* FMU co-simulation at h = 1 ms: the controller's output is held for Delta s = 0.5-
  2.5 mm, which moves the sampled poles by the ZOH-predicted pole shift at the run's
  largest Delta s (3.3 % at 1 mm, 5.4 % at 2.5 mm); the fitted decay rate must lie
  within that. The deviation from the continuous prediction is first order in h
  (measured 1.5e-4 to 3.6e-4 m, halving with h); allowed 1e-3 m.
* stability boundary: |dR| decays at 0.7 x and grows at 1.4 x the predicted largest
  Delta s (near the path, constant speed); the measured spectral radius at 0.7 x is
  within 0.05 of the prediction (measured <= 0.03); for Scooter, whose limit is set by
  the wheel-agreement loop (z = 1 - g Delta s), the measured growth of the wheel
  disagreement at 1.4 x is within 5 % of |z| (measured 1 %).
* 10 % pole-shift boundary: at 0.7 x the predicted limit the measured shift is below
  10 %, and at 0.7 x and 1.3 x the measured mapped poles are within 6 % of |p| of the
  predicted ones (measured <= 3.8 %, largest for jib-circle, where the measured shift
  is smaller than predicted).
"""

import dataclasses
import math

import control
import numpy as np
import pytest

from cobotfmi import analysis, design
from cobotfmi.cli import main
from cobotfmi.core.controller import gains_from_poles
from cobotfmi.core.errors import CobotValueError, ControllerDesignError
from cobotfmi.linear import predicted_error
from cobotfmi.scenarios import PAPER_SCENARIOS, SCENARIOS
from cobotfmi.simulate import simulate_reference

POLE_SETS = {
    "double": (-2.0, -2.0),
    "distinct-real": (-1.0, -3.0),
    "fast-slow": (-0.5, -20.0),
    "complex": (complex(-1.0, 2.0), complex(-1.0, -2.0)),
    "lightly-damped": (complex(-0.2, 3.0), complex(-0.2, -3.0)),
}


# -- design -------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("name", sorted(POLE_SETS))
def test_placed_poles_equal_the_desired_ones(name, n):
    poles = POLE_SETS[name]
    methods = ["acker"] + ([] if name == "double" else ["place"])
    for method in methods:
        d = design.design_outer_loop(poles=poles, n=n, method=method)
        placed = control.poles(d.closed_loop)
        assert placed.shape == (2 * n,)
        tolerance = 1e-6 if name == "double" else 1e-9
        assert design.relative_pole_errors(placed, list(poles) * n).max() < tolerance
        char = np.poly(d.closed_loop.A)
        want = np.poly(np.array(list(poles) * n))
        assert np.allclose(char.real, want.real, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        assert d.K.shape == (n, 2 * n)
        assert np.allclose(d.K, np.kron([[d.k_p, d.k_d]], np.eye(n)), rtol=0, atol=1e-12 * d.k_p)


def test_python_control_gain_equals_gains_from_poles_for_many_pole_sets():
    rng = np.random.default_rng(4)
    worst = 0.0
    for trial in range(150):
        n = int(rng.integers(1, 5))
        if trial % 3 == 0:
            sigma, omega = -rng.uniform(0.05, 30.0), rng.uniform(0.01, 30.0)
            poles = [complex(sigma, omega), complex(sigma, -omega)]
        elif trial % 3 == 1:
            poles = list(-rng.uniform(0.05, 30.0, 2))
        else:
            p = -rng.uniform(0.05, 30.0)
            poles = [p, p]
        k_p, k_d = gains_from_poles(poles)
        closed_form = np.kron([[k_p, k_d]], np.eye(n))
        for method in ("acker", "place"):
            if method == "place" and trial % 3 == 2:
                continue
            d = design.design_outer_loop(poles=poles, n=n, method=method)
            error = np.abs(d.K - closed_form).max() / max(1.0, np.abs(closed_form).max())
            worst = max(worst, error)
            assert error < 1e-12, (poles, n, method, d.K, closed_form)
    assert worst < 1e-12


def test_damping_and_natural_rate_give_the_matching_poles():
    d = design.design_outer_loop(damping=0.5, natural_rate=2.0, n=3)
    assert d.k_p == pytest.approx(4.0, rel=1e-14) and d.k_d == pytest.approx(2.0, rel=1e-14)
    assert d.structure == "complex"
    assert design.design_outer_loop(damping=1.0, natural_rate=2.0).poles == (-2.0, -2.0)
    over = design.design_outer_loop(damping=1.25, natural_rate=2.0)
    assert over.structure == "real"
    assert over.k_d == pytest.approx(5.0) and over.k_p == pytest.approx(4.0)


@pytest.mark.parametrize("kwargs, message", [
    (dict(poles=[1.0, -2.0]), "open left half-plane"),
    (dict(poles=[0.0, -2.0]), "open left half-plane"),
    (dict(poles=[complex(-1, 1), complex(-1, 2)]), "conjugate pair"),
    (dict(poles=[complex(-1, 1), -1.0]), "conjugate pair"),
    (dict(poles=[-1.0, -2.0, -3.0]), "exactly 2 poles"),
    (dict(poles=[-1.0, math.nan]), "finite"),
    (dict(poles="-2,-2"), "two numbers"),
    (dict(poles=[-2, -2], damping=1.0, natural_rate=2.0), "not both"),
    (dict(), "give the desired poles"),
    (dict(damping=0.7), "go together"),
    (dict(damping=0.0, natural_rate=2.0), "damping ratio must be finite and > 0"),
    (dict(damping=0.7, natural_rate=-1.0), "natural_rate must be finite and > 0"),
    (dict(poles=[-2, -2], n=0), "positive integer"),
    (dict(poles=[-2, -2], method="place"), "use method='acker'"),
    (dict(poles=[-2, -1], method="lqr"), "'acker' or 'place'"),
])
def test_bad_design_input_is_a_clear_error(kwargs, message):
    with pytest.raises(ControllerDesignError, match=message):
        design.design_outer_loop(**kwargs)


def test_linear_response_of_python_control_equals_the_closed_form():
    d = design.design_outer_loop(poles=[-2, -2], n=2)
    dR0, v0 = np.array([0.3, -0.4]), np.array([0.5, 0.1])
    uniform = np.linspace(0.0, 6.0, 601)
    nonuniform = np.sort(np.concatenate([[0.0], np.random.default_rng(1).uniform(0, 6, 400)]))
    for s in (uniform, nonuniform):
        got = analysis.linear_error_response(d, s, dR0, v0)
        assert np.abs(got - predicted_error(s, dR0, v0, d.k_p, d.k_d)).max() < 1e-11


# -- sampled data: predictions ------------------------------------------------------------


def test_zoh_transition_is_what_control_c2d_gives():
    for step in (1e-3, 0.05, 0.7):
        discrete = control.c2d(design.double_integrator_chain(1), step, "zoh")
        Phi, Gamma = design.zoh_transition(step)
        assert np.allclose(discrete.A, Phi, atol=1e-14)
        assert np.allclose(discrete.B, Gamma, atol=1e-14)


@pytest.mark.parametrize("name", sorted(POLE_SETS))
def test_stability_limit_is_the_jury_bound(name):
    d = design.design_outer_loop(poles=POLE_SETS[name])
    prediction = design.predict_sampled_data(d, agreement_gain=10.0)
    jury = min(2.0 / d.k_d, 2.0 * d.k_d / d.k_p)  # Jury's test of z^2 + a1 z + a0
    assert prediction.stability_limit == pytest.approx(jury, rel=1e-9)
    assert design.spectral_radius(d, 0.999 * jury) < 1.0 < design.spectral_radius(d, 1.001 * jury)
    assert prediction.agreement_limit == pytest.approx(0.2, rel=1e-9)
    limit = prediction.shift_limit
    assert design.pole_shift(d, limit) == pytest.approx(0.1, rel=1e-6)
    assert design.pole_shift(d, 0.99 * limit) < 0.1


def test_discrete_poles_of_the_paper_design():
    d = design.design_outer_loop(poles=[-2, -2], n=3)
    prediction = design.predict_sampled_data(d)
    assert prediction.stability_limit == pytest.approx(0.5, rel=1e-9)
    assert prediction.agreement_limit == math.inf and prediction.governing_loop == "outer loop"
    # a double pole splits like sqrt(Delta s): already 3 % at 1 mm, 10 % at 7.6 mm
    assert design.pole_shift(d, 1e-3) == pytest.approx(0.0332, abs=5e-4)
    assert prediction.shift_limit == pytest.approx(0.00757, rel=1e-3)
    # the whole n-axis chain has the per-axis pair n times
    z = np.linalg.eigvals(design.sampled_closed_loop(d, 0.1).A)
    assert design.relative_pole_errors(z, list(design.sampled_poles(d, 0.1)) * 3).max() < 1e-6


# -- simulated cobots against the linear design -------------------------------------------


@pytest.fixture(scope="module", params=PAPER_SCENARIOS)
def linearization(request, reference_runs, fmu_runs):
    """(design, reference check, FMU check) of a paper scenario, from the session's runs."""
    scenario = SCENARIOS[request.param]
    built = scenario.build()
    d, gain_error = analysis.design_for_scenario(scenario, built)
    assert gain_error < 1e-12
    reference = analysis.check_linearization(built, d, reference_runs[scenario.name])
    fmi = analysis.check_linearization(built, d, fmu_runs[scenario.name], step_size=0.001)
    return d, reference, fmi


def test_decay_rate_fitted_to_the_reference_run_is_the_designed_one(linearization):
    """(The reference run's deviation from the linear prediction is held to 1e-7 m by
    test_scenarios.py::test_error_follows_the_designed_linear_dynamics.)"""
    _, reference, _ = linearization
    assert reference.fit.relative_error < 1e-5
    assert reference.fit.window[1] > 6.0  # the fit spans at least 6 m of path (12 decades)


def test_fmu_cosimulation_follows_the_linear_design_within_the_sampling_effect(linearization):
    d, _, fmi = linearization
    assert fmi.max_deviation < 1e-3
    allowed = design.pole_shift(d, fmi.path_steps[1])
    assert 0.0 < fmi.fit.relative_error < allowed
    assert fmi.fit.window[1] > 6.0


# -- sampled data: co-simulations at large steps --------------------------------------------


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_stability_boundary_on_the_step_agrees_with_cosimulation(models, name):
    scenario = SCENARIOS[name]
    built = scenario.build()
    d, _ = analysis.design_for_scenario(scenario, built)
    agreement = scenario.agreement_gain if built.kinematics.redundant else 0.0
    prediction = design.predict_sampled_data(d, agreement)
    if name == "scooter-helix":  # three wheels: the agreement loop, not the outer loop, limits
        assert prediction.governing_loop == "agreement loop"
        assert prediction.governing_limit == pytest.approx(2.0 / scenario.agreement_gain)
    near = analysis.near_path_scenario(scenario, offset=0.01, built=built)
    stable = analysis.measure_step(near, models, 0.7 * prediction.governing_limit)
    unstable = analysis.measure_step(near, models, 1.4 * prediction.governing_limit)
    assert stable.verdict == "decays", stable.error[::4]
    assert unstable.verdict == "grows", unstable.error[::4]
    predicted = prediction.spectral_radius(stable.path_step)
    assert stable.spectral_radius == pytest.approx(predicted, abs=0.05)
    if prediction.agreement_gain > 0.0:
        # the wheel disagreement grows by |1 - g Delta s| per step, as predicted
        z = design.agreement_pole(prediction.agreement_gain, unstable.path_step)
        assert unstable.agreement_growth == pytest.approx(abs(z), rel=0.05)
        assert stable.agreement_growth is None


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_pole_shift_boundary_agrees_with_cosimulation(models, name):
    scenario = SCENARIOS[name]
    built = scenario.build()
    d, _ = analysis.design_for_scenario(scenario, built)
    limit = design.predict_sampled_data(d).shift_limit
    near = analysis.near_path_scenario(scenario, offset=0.01, built=built)
    runs = {factor: analysis.measure_step(near, models, factor * limit) for factor in (0.7, 1.3)}
    for factor, run in runs.items():
        assert run.verdict == "decays" and run.poles is not None
        predicted = design.mapped_poles(d, run.path_step)
        measured = run.mapped_poles(d)
        assert np.abs(measured - predicted).max() / 2.0 < 0.06, (factor, measured, predicted)
    assert runs[0.7].pole_shift(d) < 0.1
    assert runs[1.3].pole_shift(d) > runs[0.7].pole_shift(d)


def test_near_path_scenario_starts_in_the_linear_regime():
    near = analysis.near_path_scenario(SCENARIOS["scooter-helix"], offset=0.01)
    built = near.build()
    dR0, v0 = analysis.initial_error_state(built)
    assert np.linalg.norm(dR0) == pytest.approx(0.01, rel=1e-9)
    assert np.linalg.norm(v0) < 1e-9 and near.operator == {"type": "constant", "speed": 1.0}
    with pytest.raises(CobotValueError, match="constant-speed operator"):
        analysis.measure_step(SCENARIOS["jib-line"], "models", 0.1)


# -- the analyze command --------------------------------------------------------------------


def test_analyze_cli_builds_missing_fmus_and_writes_the_report(tmp_path, capsys, monkeypatch,
                                                               models):
    import shutil

    from cobotfmi.fmi import build

    built_into = []

    def build_all(directory, progress=None):  # the session's FMUs stand in for a fresh build
        built_into.append(directory)
        shutil.copytree(models, directory, dirs_exist_ok=True)

    monkeypatch.setattr(build, "build_all", build_all)
    fresh, out = tmp_path / "models", tmp_path / "report"
    assert main(["analyze", "jib-circle", "--out", str(out), "--models", str(fresh)]) == 0
    captured = capsys.readouterr()
    assert "FMUs missing" in captured.err and built_into == [fresh]
    report = (out / "jib-circle-analysis.md").read_text()
    for heading in ("## 1. Design", "## 2. Does the nonlinear cobot", "## 3. Sampled data"):
        assert heading in report
    for figure in ("pole-map", "error-decay", "step-stability"):
        png = out / f"jib-circle-{figure}.png"
        assert png.stat().st_size > 20_000 and f"({png.name})" in report
    assert "| reference |" in report and "| fmi, h = 0.001 s |" in report
    assert "decays" in report and "grows" in report
    assert "jib-circle: wrote" in captured.out


def test_scenario_variants_run_with_other_poles():
    """A replaced pole set flows through scenario, FMUs and analysis alike."""
    scenario = dataclasses.replace(SCENARIOS["jib-circle"], poles=(complex(-1.5, 1.0),
                                                                   complex(-1.5, -1.0)))
    built = scenario.build()
    d, gain_error = analysis.design_for_scenario(scenario, built)
    assert gain_error < 1e-12 and d.structure == "complex"
    check = analysis.check_linearization(built, d, simulate_reference(scenario))
    assert check.max_deviation < 1e-7
    assert check.fit.relative_error < 1e-5
