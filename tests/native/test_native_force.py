"""The native backend of the force-driven cobots (issue 11) against the Python core.

C level (tests/native/native_force_harness.c through ctypes, one library per
architecture): the operator's force profiles and hand model (core/operator.py), the
force-driven plant integrator (core/loop.integrate_force_motion through
ForceCobotComponent) with its energy balance, the turning-rate map, the free-body turn
command, the walls text grammar (core/parameters.parse_walls), the wall geometry and
anticipation (core/walls.py): each to 1e-12 where it is a pure function, with the same
error messages for bad input.

FMU level (the session's native and pythonfmu FMUs): the four force scenarios through the
project's master agree to 1e-9; each role alone agrees with its pythonfmu FMU; bad input
(NaN force, bad walls text, non-positive mass, a hand without waypoints) gives fmi2Error
with a log message; every FMU passes fmpy's validation (test_native_fmus.py compares the
model descriptions).
"""

import math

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

_shared = project_conftest()
ARCHITECTURES, random_unit = _shared.ARCHITECTURES, _shared.random_unit

pytestmark = pytest.mark.skipif(compiler() is None,
                                reason="no C compiler (gcc or cc) on PATH: the native runtime "
                                       "cannot be compiled")

TOLERANCE = 1e-12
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
    """|a - b| <= tolerance (1 + |a|), elementwise; the largest relative deviation."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    deviation = float(np.max(np.abs(a - b) / (1.0 + np.abs(a)))) if a.size else 0.0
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
        assert np.array_equal(c(t), python(t)), t
    constant = lib.force_profile("force", 2, force=[5.0, 10.0])
    assert np.array_equal(constant(3.0), ConstantForce([5.0, 10.0])(3.0))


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
            ok, deviation = close(getattr(python, key), state[key], 1e-11)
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
    """turning_rates against Python at 1e-12, and the identity of the spec:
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
                ok, deviation = close(a, b, 1e-11)
                assert ok, f"wall {j + 1} at {R}: {deviation:.3g}"
            n_in = where.n_in
            assert lib.approach_sine(T, v, n_in) == W.approach_sine(T, v, n_in)
            assert close(W.turn_direction(T, n_in), lib.turn_direction(T, n_in))[0]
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
