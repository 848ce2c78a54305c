"""The native backend of the force-driven cobots (issue 11) against the Python core.

C level (tests/native/native_force_harness.c through ctypes, one library per
architecture): the operator's force profiles and hand model (core/operator.py), the
force-driven plant integrator (core/loop.integrate_force_motion through
ForceCobotComponent) with its energy balance, the turning-rate map, the free-body turn
command, the walls text grammar (core/parameters.parse_walls), the wall geometry and
anticipation (core/walls.py): each to relative 1e-14 or a few ulps (tests/parity.py), with the same
error messages for bad input.

FMU level (the session's native and pythonfmu FMUs): the four force scenarios through the
project's master agree to 1e-9; each role alone agrees with its pythonfmu FMU; bad input
(NaN force, bad walls text, non-positive mass, a hand without waypoints) gives fmi2Error
with a log message; every FMU passes fmpy's validation (test_native_fmus.py compares the
model descriptions).
"""

import math
from pathlib import Path

import numpy as np
import pytest

from cobotfmi.core import walls as W
from cobotfmi.core.components import ForceCobotComponent
from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.force import free_body_turn_rate, task_inertia
from cobotfmi.core.loop import force_substeps_for
from cobotfmi.core.operator import ConstantForce, ForceTable, HandModel
from cobotfmi.core.parameters import format_walls, parse_walls
from native_core_build import NativeError, compiler, project_conftest
from native_force_build import force_library
from parity import RELATIVE, assert_close_ulp, ulp_allowance

_shared = project_conftest()
ARCHITECTURES, random_unit = _shared.ARCHITECTURES, _shared.random_unit

pytestmark = pytest.mark.skipif(compiler() is None,
                                reason="no C compiler (gcc or cc) on PATH: the native runtime "
                                       "cannot be compiled")

#: per-call agreement of a C function with its numpy twin, relative to max(1, |value|)
#: (tests/parity.py): the formulas here are short, but chains of them (the closest point
#: of a spline, the Runge-Kutta substeps of a plant step) carry more than a few ulps
TOLERANCE = RELATIVE
#: the built-in cobots (the cart has the same force code; its maps are tested elsewhere)
COBOTS = ("unicycle", "jib", "scooter")


@pytest.fixture(scope="module", params=COBOTS)
def native(request, tmp_path_factory):
    """(name, architecture, Python kinematics, configuration sampler, C library, C kinematics)."""
    architecture, sampler = ARCHITECTURES[request.param]
    lib = force_library(architecture, tmp_path_factory.mktemp(f"force-{request.param}"))
    return request.param, architecture, architecture.kinematics(), sampler, lib, lib.kinematics()


@pytest.fixture(scope="module")
def unicycle(tmp_path_factory):
    """The unicycle's library: the 2-D parts (walls) and the architecture-free ones."""
    architecture, _ = ARCHITECTURES["unicycle"]
    lib = force_library(architecture, tmp_path_factory.mktemp("force-unicycle"))
    return architecture.kinematics(), lib, lib.kinematics()


def close(a, b, tolerance=TOLERANCE):
    """|a - b| <= tolerance max(1, |a|, |b|), elementwise (equal infinities are equal); the
    largest relative deviation."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    with np.errstate(invalid="ignore"):
        deviation = np.where(same, 0.0, np.abs(a - b) / np.maximum(1.0, np.maximum(np.abs(a), np.abs(b))))
    deviation = float(np.max(np.where(np.isnan(deviation), np.inf, deviation))) if a.size else 0.0
    return deviation <= tolerance, deviation


# -- operator force profiles ------------------------------------------------------------

HAND = {"times": [0.0, 3.0, 6.0, 8.0], "waypoints": [[0.0, 0.0], [1.5, 1.0], [1.5, 1.0], [0.5, 1.5]]}


@pytest.mark.parametrize("limit", [60.0, math.inf], ids=["saturated", "unlimited"])
def test_hand_model_matches_python(unicycle, rng, limit):
    _, lib, _ = unicycle
    python = HandModel(HAND["times"], HAND["waypoints"], 300.0, 30.0, limit)
    c = lib.force_profile("hand", 2, times=HAND["times"], values=HAND["waypoints"], stiffness=300.0,
                          damping=30.0, force_limit=limit)
    for t in np.concatenate([np.linspace(-1.0, 9.0, 401), HAND["times"]]):
        R, R_dot = rng.normal(size=2), rng.normal(size=2)
        x, x_dot = python.target(t)
        cx, cx_dot = c.target(t)
        for got, expected in ((cx, x), (cx_dot, x_dot), (c(t, R, R_dot), python(t, R, R_dot))):
            ok, deviation = close(expected, got)
            assert ok, f"t = {t}: {deviation:.3g}"


def test_hand_target_is_minimum_jerk_with_its_derivative(unicycle):
    """Closed form at the interval's middle (x_k + delta/2, 15/8 delta/span) and the
    derivative by central differences."""
    _, lib, _ = unicycle
    c = lib.force_profile("hand", 2, times=HAND["times"], values=HAND["waypoints"], stiffness=1.0,
                          damping=1.0)
    x, x_dot = c.target(1.5)
    np.testing.assert_allclose(x, [0.75, 0.5], rtol=1e-15)
    np.testing.assert_allclose(x_dot, np.array([1.5, 1.0]) * 15.0 / 8.0 / 3.0, rtol=1e-14)
    for t in (0.4, 2.2, 6.7, 7.9):
        h = 1e-6
        numeric = (c.target(t + h)[0] - c.target(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(c.target(t)[1], numeric, atol=1e-8)


def test_force_table_and_constant_force_match_python(unicycle):
    _, lib, _ = unicycle
    times, forces = [0.0, 1.0, 2.5], [[1.0, -2.0, 0.5], [3.0, 0.0, 0.25], [-1.0, 4.0, 0.0]]
    python, c = ForceTable(times, forces), lib.force_profile("force_table", 3, times=times, values=forces)
    for t in np.linspace(-0.5, 3.0, 141):
        assert_close_ulp(c(t), python(t), what=f"force at t = {t}")
    constant = lib.force_profile("force", 2, force=[5.0, 10.0])
    assert_close_ulp(constant(3.0), ConstantForce([5.0, 10.0])(3.0), what="constant force")


BAD_PROFILES = {
    "one-waypoint": ("hand", {"times": [0.0], "values": [[0.0, 0.0]]}),
    "no-waypoints": ("hand", {"times": [], "values": []}),
    "times-per-waypoint": ("hand", {"times": [0.0, 1.0, 2.0], "values": [[0.0, 0.0], [1.0, 1.0]]}),
    "hand-times-decreasing": ("hand", {"times": [0.0, 2.0, 1.0], "values": [[0, 0], [1, 1], [2, 2]]}),
    "hand-nan-waypoint": ("hand", {"times": [0.0, 1.0], "values": [[0.0, math.nan], [1.0, 1.0]]}),
    "negative-stiffness": ("hand", {"times": [0.0, 1.0], "values": [[0, 0], [1, 1]], "stiffness": -1.0}),
    "zero-force-limit": ("hand", {"times": [0.0, 1.0], "values": [[0, 0], [1, 1]], "force_limit": 0.0}),
    "table-times-equal": ("force_table", {"times": [0.0, 0.0], "values": [[1, 2], [3, 4]]}),
    "table-empty": ("force_table", {"times": [], "values": []}),
    "nan-force": ("force", {"force": [1.0, math.nan]}),
}


@pytest.mark.parametrize("key", sorted(BAD_PROFILES))
def test_bad_force_profiles_give_pythons_message(unicycle, key):
    _, lib, _ = unicycle
    kind, arguments = BAD_PROFILES[key]
    options = {"stiffness": arguments.get("stiffness", 300.0), "damping": 30.0,
               "force_limit": arguments.get("force_limit", math.inf)}
    with pytest.raises(CobotValueError) as python:
        if kind == "hand":
            HandModel(arguments["times"], arguments["values"], **options)
        elif kind == "force_table":
            ForceTable(arguments["times"], arguments["values"])
        else:
            ConstantForce(arguments["force"])
    with pytest.raises(NativeError) as native:
        lib.force_profile(kind, 2, force=arguments.get("force"), times=arguments.get("times", ()),
                          values=arguments.get("values", ()), **options)
    assert str(native.value) == str(python.value)


# -- the force-driven plant ---------------------------------------------------------------


START = {"unicycle": [0.0, 0.0], "jib": [0.8, 0.0], "scooter": [0.0, 0.0, 0.0]}


def test_force_plant_matches_force_cobot_component(native, rng):
    """300 random steps of 10 ms (random steering rates and forces, 20 kg, J = 3 kg m^2,
    b = 2 N s/m, v(0) = 0.4 m/s): R, phi, T, q, u, v, R_dot and the energies."""
    name, architecture, kinematics, _, lib, ckin = native
    M = task_inertia(architecture.maps().TASK_COORDINATES, 20.0, 3.0)
    phi0 = np.full(lib.p, 0.1)
    python = ForceCobotComponent(kinematics, START[name], phi0, M, 2.0, 0.4, 1)
    c = lib.force_plant(ckin, START[name], phi0, M, 2.0, 0.4, 1)
    worst = 0.0
    for _ in range(300):
        rates, F = 0.5 * rng.normal(size=lib.p), 5.0 * rng.normal(size=lib.n)
        python.set_inputs(rates, F)
        python.advance(0.01)
        lib.force_plant_step(c, rates, F, 0.01)
        state = lib.force_plant_state(c)
        for key in ("R", "phi", "T", "R_dot", "q", "u", "v", "kinetic_energy", "work", "dissipation"):
            ok, deviation = close(getattr(python, key), state[key], 10 * TOLERANCE)   # 300 steps on
            worst = max(worst, deviation)
            assert ok, f"{key}: {deviation:.3g}"
    print(f"{name}: largest relative deviation {worst:.2g} over 300 steps")


def test_force_plant_energy_balance(native, rng):
    """E(t) - E(0) = W(t) - D(t) (the energy identity of the spec) to 1e-8 relative."""
    name, architecture, _, _, lib, ckin = native
    M = task_inertia(architecture.maps().TASK_COORDINATES, 50.0, 5.0)
    c = lib.force_plant(ckin, START[name], np.zeros(lib.p), M, 5.0, 0.5, 1)
    E0 = lib.force_plant_state(c)["kinetic_energy"]
    assert E0 == pytest.approx(0.5 * 50.0 * 0.25 if name != "scooter" else E0, rel=1e-15)
    for _ in range(400):
        lib.force_plant_step(c, 0.3 * rng.normal(size=lib.p), 10.0 * rng.normal(size=lib.n), 0.005)
    s = lib.force_plant_state(c)
    scale = max(abs(s["work"]), abs(s["dissipation"]), E0)
    assert abs((s["kinetic_energy"] - E0) - (s["work"] - s["dissipation"])) <= 1e-8 * scale
    assert s["dissipation"] > 0.0


@pytest.mark.parametrize("case", [(0.01, 0.5, 10.0), (0.25, 2.0, 300.0), (1e-4, 0.0, 0.0)],
                         ids=["small", "large", "at-rest"])
def test_force_substeps_match_python(native, case):
    name, architecture, _, _, lib, _ = native
    h, v, size = case
    M = task_inertia(architecture.maps().TASK_COORDINATES, 20.0, 0.5)
    F, rates = np.full(lib.n, size), np.full(lib.p, 1.5)
    assert lib.force_substeps(h, rates, v, F, M) == force_substeps_for(h, rates, v, F, M)


def test_force_plant_refuses_what_python_refuses(native):
    name, architecture, _, _, lib, ckin = native
    M = task_inertia(architecture.maps().TASK_COORDINATES, 20.0, 3.0)
    with pytest.raises(NativeError, match="task inertia M must be > 0"):
        lib.force_plant(ckin, START[name], np.zeros(lib.p), -M, 2.0, 0.0)
    with pytest.raises(NativeError, match="damping must be finite and >= 0"):
        lib.force_plant(ckin, START[name], np.zeros(lib.p), M, -1.0, 0.0)
    c = lib.force_plant(ckin, START[name], np.zeros(lib.p), M, 2.0, 0.0)
    F = np.zeros(lib.n)
    F[0] = math.nan
    with pytest.raises(NativeError, match="operator_force .* must be finite"):
        lib.force_plant_step(c, np.zeros(lib.p), F, 0.01)


# -- free mode: turning rates and the free-body command --------------------------------------


def test_turning_rates_match_python_and_steering_rates(native, rng):
    """turning_rates against Python at relative 1e-14, and the identity of the spec:
    steering_rates(R, T, kN, s_dot) == turning_rates(R, T, s_dot kN, s_dot)."""
    name, _, kinematics, sampler, lib, ckin = native
    for _ in range(200):
        R = sampler(rng)
        phi = rng.uniform(-math.pi, math.pi, lib.p)
        T = kinematics.task_tangent(R, phi).T
        T_dot = rng.normal(size=lib.n)
        s_dot = rng.normal()
        ok, deviation = close(kinematics.turning_rates(R, T, T_dot, s_dot, phi),
                              lib.turning_rates(ckin, R, T, T_dot, s_dot, phi))
        assert ok, f"{name}: {deviation:.3g}"
        kN = T_dot - T * (T @ T_dot)
        ok, deviation = close(lib.steering_rates(ckin, R, T, kN, s_dot, phi),
                              lib.turning_rates(ckin, R, T, s_dot * kN, s_dot, phi), 1e-9)
        assert ok, f"{name}: steering_rates vs turning_rates {deviation:.3g}"


@pytest.mark.parametrize("v", [0.7, -0.3, 0.05, 0.01, 0.0, -0.01], ids=str)
def test_free_body_turn_rate_matches_python(native, rng, v):
    name, _, _, _, lib, _ = native
    for _ in range(20):
        T, F = random_unit(rng, lib.n), rng.normal(size=lib.n)
        M = rng.uniform(1.0, 50.0, lib.n)
        expected, got = free_body_turn_rate(T, v, F, M, 0.7, 0.05), lib.free_body_turn_rate(T, v, F, M, 0.7, 0.05)
        for a, b in zip(expected, got):
            ok, deviation = close(a, b)
            assert ok, deviation


# -- walls -------------------------------------------------------------------------------------

WALLS = {
    "brief": "line point 1 0 direction 0 1 free left | circle center 0 0 radius 0.3 free right | "
             "spline waypoints 0 0; 1 1; 2 0 closed 0 free left",
    "axes": "circle center 1, 2 radius 1e-1 axis1 0 1 axis2 -1 0 free left",
    "closed-spline": "spline waypoints 2 0; 0 2; -2 0; 0 -2 closed 1 free right",
    "numbers": "line point -1.5e-1 +2 direction 1 1 free right|line point 0 0 direction 1 0 free left",
    "blank": "   ",
}

BAD_WALLS = ["wall", "line point 1 0", "line point 1 0 direction 0 1 free up",
             "line point a b direction 0 1 free left", "line point 1 direction 0 1 free left",
             "spline waypoints 0 0; 1 free left", "line point 1 0 point 2 0 direction 0 1 free left",
             "line 1 0", "line point 1 0 direction 0 1 free left foo",
             "line point 1 0 direction 0 1 free left |", "spline waypoints 0 0; 1 1 closed 2 free left",
             "circle center 0 0 radius inf free left", "circle center 0 0 radius 1 2 free left",
             "spline waypoints 0 0; nan 1 free left", "line point 1x 0 direction 0 1 free left"]


@pytest.mark.parametrize("key", sorted(WALLS))
def test_walls_text_parses_as_in_python(unicycle, key):
    _, lib, _ = unicycle
    assert lib.parse_walls(WALLS[key]) == parse_walls(WALLS[key], 2)


def test_walls_text_round_trips_through_format_walls(unicycle):
    _, lib, _ = unicycle
    walls = parse_walls(WALLS["brief"] + " | " + WALLS["axes"], 2)
    assert lib.parse_walls(format_walls(walls)) == walls


@pytest.mark.parametrize("text", BAD_WALLS)
def test_bad_walls_text_gives_pythons_message(unicycle, text):
    _, lib, _ = unicycle
    with pytest.raises(CobotValueError) as python:
        parse_walls(text, 2)
    with pytest.raises(NativeError) as native:
        lib.parse_walls(text)
    assert str(native.value) == str(python.value)


def test_wall_geometry_matches_python(unicycle, rng):
    """Signed distance, closest point and inward normal of every wall; the approach sine,
    the turn direction, kappa_max and the trigger distance at random states."""
    kinematics, lib, ckin = unicycle
    text = WALLS["brief"] + " | " + WALLS["axes"] + " | " + WALLS["closed-spline"]
    python = W.make_walls(parse_walls(text, 2), 2)
    native = lib.walls(text)
    for _ in range(200):
        R = rng.uniform(-3.0, 3.0, 2)
        phi = rng.uniform(-math.pi, math.pi, 1)
        T = kinematics.task_tangent(R, phi).T
        v = rng.normal()
        for j, wall in enumerate(python):
            where, got = wall.locate(R), native.locate(j, R)
            for a, b in ((where.distance, got["distance"]), (where.s, got["s"]), (where.n_in, got["n_in"]),
                         (where.point, got["point"])):
                ok, deviation = close(a, b)
                assert ok, f"wall {j + 1} at {R}: {deviation:.3g}"
            n_in = where.n_in
            # a dot product of unit vectors: exact to the ulp of its terms, 1
            assert_close_ulp(lib.approach_sine(T, v, n_in), W.approach_sine(T, v, n_in), scale=1.0,
                             what="approach sine")
            # N_turn = (n_in - T (T . n_in)) / |...|: the difference cancels as n_in nears
            # +-T, so the ulps of its terms (of 1) grow by 1 / |n_in - T (T . n_in)|
            unnormalised = float(np.hypot(*(n_in - T * float(T @ n_in))))
            amplification = 1.0 / unnormalised if unnormalised >= 1e-12 else 1.0
            assert_close_ulp(lib.turn_direction(T, n_in), W.turn_direction(T, n_in),
                             scale=max(1.0, amplification), what="turn direction")
            for limit in (math.inf, 3.0, 0.4):
                a = W.largest_curvature(kinematics, R, T, phi, v, n_in, limit)
                b = lib.largest_curvature(ckin, R, T, phi, v, n_in, limit)
                assert a == b or close(a, b)[0], (a, b)


@pytest.mark.parametrize("a_s", [-0.3, 0.0, 1e-9, 0.2, 0.99, 1.0, 1.3], ids=str)
@pytest.mark.parametrize("kappa", [math.inf, 0.0, 2.5], ids=str)
def test_trigger_distance_matches_python(unicycle, a_s, kappa):
    _, lib, _ = unicycle
    expected = W.trigger_distance(a_s, kappa, -2.0, 0.7, 0.01)
    got = lib.trigger_distance(a_s, kappa, -2.0, 0.7, 0.01)
    assert got == expected or close(expected, got)[0], (expected, got)


def test_walls_refuse_complex_poles(unicycle):
    _, lib, _ = unicycle
    assert lib.fastest_real_pole((-2.0, -5.0)) == W.fastest_real_pole((-2.0, -5.0)) == -5.0
    with pytest.raises(NativeError, match="two real outer-loop poles"):
        lib.fastest_real_pole((-2 + 1j, -2 - 1j))


# -- FMU level: the native FMUs against the pythonfmu FMUs ------------------------------------

from cobotfmi.cosim import run_system, scenario_system, simulate_fmi  # noqa: E402
from cobotfmi.scenarios import FORCE_SCENARIOS  # noqa: E402
from native_fmi_support import native_models  # noqa: E402,F401  (session fixture)
from native_fmi_support import ERROR, OK, WARNING, drive, errors_in  # noqa: E402

AGREEMENT = 1e-9


@pytest.fixture(scope="module")
def force_runs():
    """(scenario, scheme) -> (native result, pythonfmu result), cached per module."""
    return {}


def runs(force_runs, native_models, models, key, scheme="gauss-seidel"):
    if (key, scheme) not in force_runs:
        scenario = FORCE_SCENARIOS[key]
        if scheme == "gauss-seidel":
            force_runs[key, scheme] = (simulate_fmi(scenario, native_models), simulate_fmi(scenario, models))
        else:
            force_runs[key, scheme] = tuple(
                run_system(scenario_system(scenario, 0.001, 0.01, directory), quiet=True, scheme=scheme,
                           models_dir=directory) for directory in (native_models, models))
    return force_runs[key, scheme]


def assert_agree(native, python, key):
    assert native.columns == python.columns
    assert np.array_equal(native.time, python.time)
    for column in native.columns:
        a, b = np.asarray(native[column], dtype=float), np.asarray(python[column], dtype=float)
        same = (a == b) | (np.isnan(a) & np.isnan(b))   # wall_distance is inf without walls
        with np.errstate(invalid="ignore"):
            deviation = float(np.max(np.where(same, 0.0, np.abs(a - b)))) if a.size else 0.0
        assert deviation <= AGREEMENT, f"{key} {column}: native - pythonfmu = {deviation:.3g}"


@pytest.mark.parametrize("key", sorted(FORCE_SCENARIOS))
def test_force_scenarios_native_agree_with_pythonfmu(force_runs, native_models, models, key):
    """Every column (R, phi, v, R_dot, the energies, steering rates, s_p, mode_active,
    wall_distance, contact_count, ...) over the whole run at 1 ms, Gauss-Seidel."""
    native, python = runs(force_runs, native_models, models, key)
    assert_agree(native, python, key)


@pytest.mark.parametrize("key", ["unicycle-wall", "jib-axis-wall"])
def test_force_scenarios_agree_under_jacobi_stepping(force_runs, native_models, models, key):
    """Jacobi: the controller's outputs after a step are those of the force-driven cobot
    predicted at t + h (its own integrator from the held rates and force)."""
    native, python = runs(force_runs, native_models, models, key, "jacobi")
    assert_agree(native, python, key)


def test_unicycle_wall_contacts_and_releases_once_through_the_native_fmus(force_runs, native_models, models):
    native, _ = runs(force_runs, native_models, models, "unicycle-wall")
    modes = np.asarray(native["mode_active"])
    switches = int(np.count_nonzero(np.diff(modes)))
    assert set(np.unique(modes)) == {1, 2} and switches == 2, f"{switches} mode switches"
    assert native["contact_count"][-1] == 1
    assert float(np.min(native["wall_distance"])) > -1e-3


def test_native_energy_balance_in_the_force_scenarios(force_runs, native_models, models):
    for key in sorted(FORCE_SCENARIOS):
        native, _ = runs(force_runs, native_models, models, key)
        E, W, D = (np.asarray(native[c]) for c in ("kinetic_energy", "work", "dissipation"))
        scale = max(np.abs(W).max(), np.abs(D).max(), np.abs(E).max())
        assert np.abs((E - E[0]) - (W - D)).max() <= 1e-8 * scale, key


# -- each role alone, through fmpy -----------------------------------------------------------

#: start values of a short standalone run per role (1 ms steps, 0.5 s)
STANDALONE = {
    "operator-hand": ("Operator.fmu", {"profile": "hand", "hand_times": "0 0.3", "hand_waypoints": "0 0; 1.5 1",
                                       "hand_force_limit": 60.0, "R[1]": 0.2, "R_dot[2]": -0.1}),
    "operator-force-table": ("Operator.fmu", {"profile": "force_table", "dimension": 3, "table_times": "0 0.2 0.4",
                                              "table_forces": "1 2 3; -1 0 4; 0 0 0"}),
    "unicycle-force": ("UnicycleCobot.fmu", {"drive": "force", "mass": 50.0, "damping": 5.0, "v_start": 0.5,
                                             "R_start[1]": 0.0, "operator_force[2]": 10.0,
                                             "steering_rate[1]": 0.4}),
    "scooter-force": ("ScooterCobot.fmu", {"drive": "force", "mass": 50.0, "rotational_inertia": 5.0,
                                           "v_start": 0.5, "R_start[1]": 0.0, "operator_force[1]": 5.0,
                                           "operator_force[3]": 1.0, "steering_rate[2]": -0.2}),
    "unicycle-force-perturbed": ("UnicycleCobot.fmu", {"drive": "force", "mass": 50.0, "damping": 5.0,
                                                       "v_start": 0.5, "R_start[1]": 0.0,
                                                       "operator_force[2]": 10.0, "sideslip[1]": 0.05,
                                                       "noise_R[1]": 0.001, "noise_phi[1]": 0.002,
                                                       "noise_seed": 3}),
    "unicycle-speed-outputs": ("UnicycleCobot.fmu", {"operator_speed": 0.7, "steering_rate[1]": 0.2}),
    "unicycle-free": ("UnicycleController.fmu", {"mode": "free", "mass": 50.0, "damping": 5.0, "R[1]": 0.1,
                                                 "operator_speed": 0.5, "operator_force[2]": 10.0}),
    "jib-free-slow": ("JibController.fmu", {"mode": "free", "mass": 20.0, "R[1]": 0.8, "phi[1]": 1.0,
                                            "operator_speed": 0.01, "operator_force[1]": -3.0}),
    "unicycle-walls": ("UnicycleController.fmu", {"mode": "walls", "mass": 50.0, "R[1]": 0.95,
                                                  "walls": "line point 1 0 direction 0 1 free left",
                                                  "steering_rate_limit": 3.0, "operator_speed": 0.5,
                                                  "operator_force[1]": 10.0}),
}


def standalone(fmu, start_values):
    from fmpy import read_model_description, simulate_fmu
    outputs = [v.name for v in read_model_description(str(fmu)).modelVariables
               if v.causality == "output" and v.type in ("Real", "Integer")]
    return simulate_fmu(str(fmu), stop_time=0.5, step_size=0.001, output_interval=0.001,
                        start_values=start_values, output=outputs), outputs


@pytest.mark.parametrize("key", sorted(STANDALONE))
def test_each_force_role_alone_agrees_with_its_pythonfmu_fmu(native_models, models, key):
    name, start = STANDALONE[key]
    native, outputs = standalone(native_models / name, start)
    python, _ = standalone(models / name, start)
    assert len(native) == len(python) == 501
    for output in outputs:
        a, b = native[output].astype(float), python[output].astype(float)
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        with np.errstate(invalid="ignore"):
            deviation = float(np.max(np.where(same, 0.0, np.abs(a - b))))
        assert deviation <= AGREEMENT, f"{key} {output}: {deviation:.3g}"


# -- bad input: fmi2Error and a message, nothing lost -------------------------------------------

INITIALIZE = [["instantiate"], ["setup"], ["enter"], ["exit"]]
END = [["terminate"], ["free"]]


def assert_error_naming(report, *fragments):
    assert report["status"] == ERROR, f"{report['action']} returned {report['status']}: {report['log']}"
    messages = errors_in(report)
    for fragment in fragments:
        assert any(fragment in m for m in messages), f"{fragment!r} not in {messages}"


BAD_SETUPS = {
    "plant-mass-negative": ("UnicycleCobot.fmu", {"drive": "force", "mass": -1.0},
                            ["mass must be finite and > 0 kg, got -1.0"]),
    "plant-inertia-zero": ("ScooterCobot.fmu", {"drive": "force", "rotational_inertia": 0.0},
                           ["rotational_inertia must be finite and > 0 kg m^2"]),
    "plant-drive-unknown": ("JibCobot.fmu", {"drive": "push"}, ["drive = 'push'; expected one of ['speed', 'force']"]),
    "controller-mass-zero": ("UnicycleController.fmu", {"mode": "free", "mass": 0.0}, ["mass must be finite and > 0 kg"]),
    "walls-text-missing-field": ("UnicycleController.fmu", {"mode": "walls", "walls": "line point 1 0 free left"},
                                 ["walls: wall 1 (line): missing field(s) ['direction']"]),
    "walls-text-unknown-type": ("JibController.fmu", {"mode": "walls", "walls": "plane center 0 0 free left"},
                                ["walls: wall 1: type 'plane'"]),
    "walls-start-on-wrong-side": ("UnicycleController.fmu",
                                  {"mode": "walls", "R[1]": 2.0, "walls": "line point 1 0 direction 0 1 free left"},
                                  ["on the wrong side of wall 1", "expected > 0"]),
    "walls-complex-poles": ("UnicycleController.fmu",
                            {"mode": "walls", "pole_1_imag": 1.0, "pole_2_imag": -1.0,
                             "walls": "line point 1 0 direction 0 1 free left"}, ["two real outer-loop poles"]),
    "walls-in-three-dimensions": ("ScooterController.fmu",
                                  {"mode": "walls", "walls": "line point 1 0 0 direction 0 1 0 free left"},
                                  ["two-dimensional task space"]),
    "walls-without-walls-mode": ("UnicycleController.fmu",
                                 {"mode": "free", "walls": "line point 1 0 direction 0 1 free left"},
                                 ["walls need mode 'walls'"]),
    "walls-mode-without-walls": ("UnicycleController.fmu", {"mode": "walls", "walls": ""},
                                 ["mode 'walls' needs at least one wall"]),
    "mode-unknown": ("UnicycleController.fmu", {"mode": "drift"}, ["mode = 'drift'"]),
    "hand-without-waypoints": ("Operator.fmu", {"profile": "hand", "hand_times": "", "hand_waypoints": ""},
                               ["hand model needs at least 2 waypoints"]),
    "hand-waypoints-of-another-dimension": ("Operator.fmu", {"profile": "hand", "hand_times": "0 1",
                                                             "hand_waypoints": "0 0 0; 1 1 1"},
                                            ["hand_waypoints: point(s) [1, 2] do not have 2 coordinates"]),
    "force-beyond-dimension": ("Operator.fmu", {"profile": "force", "force[4]": 1.0},
                               ["force: entries beyond dimension = 2 must be 0"]),
}


def python_slave_error(fmu, values):
    """The error the pythonfmu slave of ``fmu`` reports on leaving initialisation with
    these parameter (and input) values, in-process."""
    from cobotfmi.cobots import ARCHITECTURES as BUILT_IN
    from cobotfmi.native.model_description import slave_class
    name = fmu[:-len(".fmu")]
    if name == "Operator":
        cls = slave_class("operator")
    elif name.endswith("Cobot"):
        cls = slave_class("cobot", BUILT_IN[name[:-len("Cobot")]])
    else:
        cls = slave_class("controller", BUILT_IN[name[:-len("Controller")]])
    slave = cls(instance_name="python", resources=None)
    variables = {v.name: v for v in slave.vars.values()}
    for key, value in values.items():
        variable = variables[key]
        if isinstance(value, str):
            slave.set_string([variable.value_reference], [value])
        elif type(variable).__name__ == "Integer":
            slave.set_integer([variable.value_reference], [value])
        else:
            slave.set_real([variable.value_reference], [float(value)])
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave.error_message


@pytest.mark.parametrize("key", sorted(BAD_SETUPS))
def test_bad_force_setup_is_fmi2error_with_the_pythonfmu_message(native_models, tmp_path, key):
    """fmi2Error from fmi2ExitInitializationMode, the message the pythonfmu slave reports
    (and the fragments that name what is wrong), no step from the error phase, fmi2Reset
    recovers."""
    fmu, values, fragments = BAD_SETUPS[key]
    actions = ([["instantiate"], ["setup"]] + [["set", k, v] for k, v in values.items()]
               + [["enter"], ["exit"], ["step", 0.0, 0.001], ["reset"], ["free"]])
    reports = drive(native_models / fmu, tmp_path, actions)
    assert [r["status"] for r in reports[:2 + len(values) + 1]] == [OK] * (3 + len(values))
    expected = python_slave_error(fmu, values)
    assert expected, f"the pythonfmu slave accepted {values}"
    assert_error_naming(reports[3 + len(values)], expected, *fragments)
    assert reports[-3]["status"] == ERROR          # no step from the error phase
    assert reports[-2]["status"] == OK and reports[-1]["status"] == OK   # reset recovers, free


@pytest.mark.parametrize("fmu, setup", [
    ("UnicycleCobot.fmu", [["drive", "force"]]),
    ("UnicycleController.fmu", [["mode", "free"], ["operator_speed", 0.3]]),
], ids=["plant", "controller"])
def test_nan_force_is_refused_and_the_run_goes_on(native_models, tmp_path, fmu, setup):
    actions = ([["instantiate"], ["setup"]] + [["set", *v] for v in setup] + [["enter"], ["exit"]]
               + [["step", 0.0, 0.001], ["set", "operator_force[1]", "nan"], ["get", "operator_force[1]"],
                  ["step", 0.001, 0.001]] + END)
    reports = drive(native_models / fmu, tmp_path, actions)
    k = 2 + len(setup) + 3
    assert_error_naming(reports[k], "'operator_force[1]' = nan", "not a finite number")
    assert reports[k + 1]["value"] == 0.0, "the refused value was stored"
    assert [r["status"] for r in reports[k + 2:]] == [OK] * 3


def test_walls_controller_state_round_trip_in_contact(native_models, tmp_path):
    """An FMU state saved in contact restores the mode machine (mode, wall, contact count,
    the wall law's s_p) exactly: the steps after it repeat bit for bit."""
    setup = [["mode", "walls"], ["mass", 50.0], ["R[1]", 0.99], ["steering_rate_limit", 3.0],
             ["walls", "line point 1 0 direction 0 1 free left"], ["operator_speed", 0.5],
             ["operator_force[2]", 1.0]]
    probe = [["step", None, 0.01], ["get", "mode_active"], ["get", "contact_count"], ["get", "s_p"],
             ["get", "steering_rate[1]"]]
    steps = [[a[0], 0.01 * k if a[1] is None else a[1], *a[2:]] for k in range(3) for a in probe]
    replay = [[a[0], 0.01 * k if a[1] is None else a[1], *a[2:]] for k in range(1, 3) for a in probe]
    actions = ([["instantiate"], ["setup"]] + [["set", *v] for v in setup] + [["enter"], ["exit"]]
               + steps[:5] + [["get_state", "s"]] + steps[5:] + [["set_state", "s"]] + replay + END)
    reports = drive(native_models / "UnicycleController.fmu", tmp_path, actions)
    # the first step starts bounding the command (T . T_p = 0 at the start): fmi2Warning,
    # docs/fmi.md "fmi2Warning"; every other call, the restored steps too, is fmi2OK
    bounding = reports.index(next(r for r in reports if r["action"][0] == "step"))
    assert reports[bounding]["status"] == WARNING, (reports[bounding]["status"], reports[bounding]["log"])
    assert any(status == WARNING and "below the singularity threshold" in text
               for status, text in reports[bounding]["log"]), reports[bounding]["log"]
    others = [r for k, r in enumerate(reports) if k != bounding]
    assert all(r["status"] == OK for r in others), [(r["action"], r["log"]) for r in others if r["status"]]
    values = [r["value"] for r in reports if r["action"][0] == "get"]
    first, second = values[:12], values[12:]   # 4 values per step: 3 steps, then 2 again
    assert first[0] == 2 and first[1] == 1, f"not in contact after the first step: {first[:4]}"
    assert first[4:] == second   # the two steps after the saved state, repeated


def test_force_runtime_frees_everything_and_reads_nothing_invalid(tmp_path):
    """The walls parser, the wall paths, the force profiles and the mode-aware component on
    valid and invalid input under valgrind: no leak, no invalid access."""
    import shutil
    import subprocess
    from native_force_build import compile_force_driver
    driver = compile_force_driver(ARCHITECTURES["unicycle"][0], tmp_path)
    assert subprocess.run([str(driver)], capture_output=True, text=True).returncode == 0
    if shutil.which("valgrind") is None:
        pytest.skip("no valgrind")
    result = subprocess.run(["valgrind", "--error-exitcode=7", "--leak-check=full", "--errors-for-leak-kinds=all",
                             str(driver)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "All heap blocks were freed" in result.stderr


def test_force_plant_state_round_trip(native_models, tmp_path):
    """An FMU state of the force-driven plant (R, phi, w, W, D, the held inputs) saved
    mid-run restores it exactly, also through serialisation."""
    setup = [["drive", "force"], ["mass", 50.0], ["damping", 5.0], ["v_start", 0.5], ["R_start[1]", 0.0],
             ["operator_force[2]", 10.0], ["steering_rate[1]", 0.4]]
    probe = ["v", "R[2]", "kinetic_energy", "work", "dissipation", "path_length"]

    def steps(first, count):
        return [a for k in range(first, first + count)
                for a in [["step", 0.01 * k, 0.01]] + [["get", name] for name in probe]]
    actions = ([["instantiate"], ["setup"]] + [["set", *v] for v in setup] + [["enter"], ["exit"]]
               + steps(0, 2) + [["get_state", "s"], ["serialize", "s", "blob"]] + steps(2, 2)
               + [["set_state", "s"]] + steps(2, 2) + [["deserialize", "blob", "t", None], ["set_state", "t"]]
               + steps(2, 2) + END)
    reports = drive(native_models / "UnicycleCobot.fmu", tmp_path, actions)
    assert all(r["status"] == OK for r in reports), [(r["action"], r["log"]) for r in reports if r["status"]]
    values = [r["value"] for r in reports if r["action"][0] == "get"]
    n = len(probe) * 2
    after, restored, deserialized = values[n:2 * n], values[2 * n:3 * n], values[3 * n:]
    assert after == restored == deserialized
    assert after[3] > 0.0 and after[4] > 0.0   # the push does work as T turns to it; damping loses some


@pytest.mark.skipif(__import__("importlib").util.find_spec("libcosimpy") is None, reason="no libcosimpy")
def test_libcosim_runs_the_native_force_fmus_from_an_ssp(native_models, models, tmp_path):
    """unicycle-wall as SSP of the native FMUs through its first contact in libcosim
    (Jacobi) agrees with the project's engine on the pythonfmu FMUs to 1e-9."""
    from cobotfmi.cosim.scenario_system import recorded
    from cobotfmi.ssp import export_ssp, run_ssp, run_ssp_libcosim
    scenario = FORCE_SCENARIOS["unicycle-wall"]
    record = recorded(scenario, 2)
    native = run_ssp_libcosim(export_ssp(scenario, tmp_path / "native", models_dir=native_models),
                              stop_time=2.0, output_interval=0.01, record=record)
    python = run_ssp(export_ssp(scenario, tmp_path / "python", models_dir=models), "jacobi", stop_time=2.0,
                     output_interval=0.01, record=record)
    assert native.columns == python.columns
    assert np.abs(native.data - python.data).max() < AGREEMENT
    assert native["contact_count"][-1] == 1


@pytest.mark.parametrize("key", ["unicycle-wall", "scooter-free"])
def test_c_host_runs_the_native_force_fmus_like_the_project_master(native_models, tmp_path, key):
    """tests/c_host/host.c (a plain C master, no Python) on a force scenario's native
    FMUs: operator -> controller -> plant wiring, the hand's R, R_dot from the plant; every
    recorded Real column equals the project master's to 1e-12."""
    import shutil
    import subprocess
    import fmpy
    from conftest import ROOT
    from test_c_host import host_configuration
    compiler_path = shutil.which("gcc") or shutil.which("cc")
    host = tmp_path / "host"
    subprocess.run([compiler_path, "-std=c99", "-O2", f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o",
                    str(host), str(ROOT / "tests" / "c_host" / "host.c"), "-ldl"], check=True, capture_output=True)
    description = scenario_system(FORCE_SCENARIOS[key], 0.001, None, native_models)
    text = host_configuration(description, tmp_path)
    master = run_system(description, quiet=True)
    reals = set()
    for line in text.splitlines():   # the host records Real variables only
        if line.startswith("record "):
            column, component, vr = line.split()[1:]
            if _variable_type(tmp_path / component, int(vr)) == "Real":
                reals.add(column)
    lines = [line for line in text.splitlines() if not line.startswith("record ") or line.split()[1] in reals]
    config = tmp_path / "host.cfg"
    config.write_text("\n".join(lines) + "\n")
    environment = {k: v for k, v in __import__("os").environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    process = subprocess.run([str(host), str(config)], capture_output=True, text=True, cwd=tmp_path,
                             env=environment, timeout=300)
    assert process.returncode == 0, process.stdout[-2000:] + process.stderr[-3000:]
    data = np.loadtxt(tmp_path / "host.csv", delimiter=",", skiprows=1, ndmin=2)
    columns = ["time"] + [c for c in master.columns[1:] if c in reals]
    expected = np.column_stack([np.asarray(master[c], dtype=float) for c in columns])
    assert data.shape == expected.shape
    same = (data == expected) | (np.isnan(data) & np.isnan(expected))
    with np.errstate(invalid="ignore"):
        deviation = float(np.max(np.where(same, 0.0, np.abs(data - expected))))
    assert deviation <= 1e-12, f"the C host differs from the project master by {deviation:.3g}"


def _variable_type(unzipped, vr):
    from fmpy import read_model_description
    return next(v.type for v in read_model_description(str(unzipped)).modelVariables if v.valueReference == vr)
