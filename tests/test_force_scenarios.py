"""The force-driven scenarios of issue 11 on the reference engine and through the
discrete components: the free body's closed form, the energy balance, the walls (no
crossing, one release without chatter, the jib kept off its axis), and bad input."""

import dataclasses

import numpy as np
import pytest

from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.walls import MODE_CONTACT, MODE_FREE
from cobotfmi.scenarios import FORCE_SCENARIOS, get_scenario
from cobotfmi.simulate import simulate_components, simulate_reference

FORCE_NAMES = sorted(FORCE_SCENARIOS)


@pytest.fixture(scope="module")
def reference():
    cache = {}

    def run(name):
        if name not in cache:
            cache[name] = simulate_reference(FORCE_SCENARIOS[name])
        return cache[name]
    return run


@pytest.fixture(scope="module")
def discrete():
    cache = {}

    def run(name):
        if name not in cache:
            cache[name] = simulate_components(FORCE_SCENARIOS[name], 1e-3)
        return cache[name]
    return run


def free_body(scenario, t):
    """R(t) of M R'' = F - b R' for a constant force from R0 with R'(0) = v_start T0."""
    M = scenario.build().M
    R0 = np.array(scenario.R0, dtype=float)
    V0 = scenario.v_start * np.array(scenario.T0, dtype=float)
    F, b = np.array(scenario.operator["force"], dtype=float), scenario.damping
    t = np.asarray(t)[:, None]
    if b == 0.0:
        return R0 + V0 * t + 0.5 * (F / M) * t * t
    tau = M / b
    return R0 + (F / b) * t + (V0 - F / b) * tau * (1.0 - np.exp(-t / tau))


def test_force_scenarios_are_registered_apart():
    assert FORCE_NAMES == ["jib-axis-wall", "scooter-free", "unicycle-free", "unicycle-wall"]
    assert get_scenario("unicycle-wall") is FORCE_SCENARIOS["unicycle-wall"]


@pytest.mark.parametrize("name", ["unicycle-free", "scooter-free"])
def test_free_mode_is_the_free_body_on_the_reference_engine(name, reference):
    result = reference(name)
    expected = free_body(FORCE_SCENARIOS[name], result.time)
    assert np.max(np.abs(result.vector("R") - expected)) < 1e-6
    assert np.all(result["mode_active"] == MODE_FREE)


@pytest.mark.parametrize("name", ["unicycle-free", "scooter-free"])
def test_free_mode_is_the_free_body_through_the_components(name, discrete):
    result = discrete(name)
    expected = free_body(FORCE_SCENARIOS[name], result.time)
    assert np.max(np.abs(result.vector("R") - expected)) < 1e-3


@pytest.mark.parametrize("name", FORCE_NAMES)
def test_energy_balance_on_the_reference_engine(name, reference):
    """E(t) - E(0) = W(t) - D(t), relative to the largest energy involved."""
    result = reference(name)
    E, W, D = result["kinetic_energy"], result["work"], result["dissipation"]
    scale = max(np.max(E), np.max(np.abs(W)), np.max(D))
    assert scale > 1.0
    assert np.max(np.abs(E - E[0] - (W - D))) <= 1e-8 * scale


def test_unicycle_wall_no_crossing_and_one_release(reference, discrete):
    for result in (reference("unicycle-wall"), discrete("unicycle-wall")):
        assert -np.min(result["wall_distance"]) <= 1e-3
        # one contact, one release, nothing else (no chatter)
        assert [mode for _, mode, _ in result.mode_switches] == [MODE_CONTACT, MODE_FREE]
        assert result["contact_count"][-1] == 1
        release = result.mode_switches[1][0]
        assert 6.0 < release < 8.0  # once the hand pulls back into the free region
        mode = result["mode_active"]
        assert np.count_nonzero(np.diff(mode)) == 2


def test_unicycle_wall_slides_along_the_wall(reference):
    """In contact the cobot slides along the wall (up past the hand target's height and
    back: the hand's impedance is lightly damped), close to it once settled."""
    result = reference("unicycle-wall")
    contact = result["mode_active"] == MODE_CONTACT
    R = result.vector("R")[contact]
    assert np.max(R[:, 1]) > 1.5
    settled = contact & (result.time > 2.5)
    assert np.all(result["wall_distance"][settled] < 0.05)
    assert np.all(result["wall_distance"][settled] > 0.0)


def test_jib_axis_wall_keeps_the_jib_off_its_axis(reference, discrete):
    for result in (reference("jib-axis-wall"), discrete("jib-axis-wall")):
        r = np.linalg.norm(result.vector("R"), axis=1)
        assert np.min(r) >= 0.3 - 1e-3
        assert result["contact_count"][-1] >= 1
        # it ends near the hand's final target on the other side of the axis
        assert np.linalg.norm(result.vector("R")[-1] - [-0.8, 0.1]) < 0.05


# -- bad input -------------------------------------------------------------------------------

def _with(name, **changes):
    return dataclasses.replace(FORCE_SCENARIOS[name], **changes)


@pytest.mark.parametrize("changes, match", [
    ({"R0": [1.2, 0.0]}, "wrong side of wall 1"),
    ({"mass": 0.0}, "mass must be finite and > 0 kg"),
    ({"mass": -5.0}, "mass must be finite and > 0 kg"),
    ({"operator": {"type": "hand", "times": [0.0, 3.0], "stiffness": 300.0}}, "no waypoints"),
    ({"operator": {"type": "force", "force": [float("nan"), 1.0]}}, "finite"),
    ({"damping": -1.0}, "damping"),
    ({"caster_speed": 0.0}, "caster_speed"),
    ({"wall_release_force": 0.0}, "wall_release_force"),
    ({"poles": (complex(-2, 1), complex(-2, -1))}, "real outer-loop poles"),
    ({"walls": []}, "at least one wall"),
    ({"walls": [{"type": "line", "point": [1, 0], "direction": [0, 1], "free_side": "up"}]},
     "free_side"),
    ({"mode": "free"}, "walls are given"),
    ({"drive": "pedal"}, "drive"),
    ({"v_start": float("inf")}, "v_start"),
], ids=["wrong-side", "zero-mass", "negative-mass", "hand-no-waypoints", "nan-force",
        "negative-damping", "zero-caster", "zero-release", "complex-poles", "no-walls",
        "bad-side", "walls-not-walls-mode", "drive", "inf-v-start"])
def test_bad_force_scenarios_are_refused(changes, match):
    with pytest.raises(CobotValueError, match=match) as error:
        _with("unicycle-wall", **changes).build()
    assert "unicycle-wall" in str(error.value)


def test_walls_are_refused_for_the_scooter():
    with pytest.raises(CobotValueError, match="two-dimensional"):
        _with("scooter-free", mode="walls", walls=[{"type": "line", "point": [1, 0, 0],
                                                    "direction": [0, 1, 0],
                                                    "free_side": "left"}]).build()


def test_scooter_needs_its_rotational_inertia():
    with pytest.raises(CobotValueError, match="rotational_inertia"):
        _with("scooter-free", rotational_inertia=0.0).build()


def test_speed_drive_refuses_free_mode():
    scenario = dataclasses.replace(get_scenario("jib-line"), mode="free")
    with pytest.raises(CobotValueError, match="needs drive = 'force'"):
        scenario.build()


def test_force_figures_are_drawn(reference, tmp_path):
    from cobotfmi.plots import scenario_figures
    scenario = FORCE_SCENARIOS["unicycle-wall"]
    paths = scenario_figures(scenario.build(), reference("unicycle-wall"), tmp_path)
    assert [p.name for p in paths] == ["unicycle-wall-walls.png", "unicycle-wall-speed.png"]
    assert all(p.stat().st_size > 10000 for p in paths)


def test_force_driven_path_following():
    """Mode "path" under force drive: the path law steers, the operator's force sets the
    speed; the reference engine and the components agree, and energy balances."""
    scenario = dataclasses.replace(FORCE_SCENARIOS["unicycle-free"], mode="path", name="force-line",
                     path={"type": "line", "point": [0.0, 0.5], "direction": [1.0, 0.0]},
                     operator={"type": "force", "force": [8.0, 2.0]}, duration=4.0)
    reference = simulate_reference(scenario)
    discrete = simulate_components(scenario, 1e-3)
    assert np.all(reference["mode_active"] == 0) and np.all(discrete["mode_active"] == 0)
    assert np.max(np.abs(reference.vector("R") - discrete.vector("R"))) < 2e-3
    E, W, D = reference["kinetic_energy"], reference["work"], reference["dissipation"]
    assert np.max(np.abs(E - E[0] - (W - D))) <= 1e-8 * np.max(np.abs(W))
    # converged onto the line y = 0.5 m
    assert abs(reference.vector("R")[-1, 1] - 0.5) < 0.02
