"""Paths S_P: unit speed, T_p and kappa_p N_p against finite differences, wrapping,
closest points, and bad definitions."""

import math

import numpy as np
import pytest

from cobotfmi.core.errors import PathDefinitionError
from cobotfmi.core.paths import Circle, Helix, Spline, StraightLine, make_path

WAYPOINTS = [[2.0, 0.0], [1.0, 1.5], [-1.0, 1.5], [-2.0, 0.0], [-1.0, -1.5], [1.0, -1.5]]

PATHS = {
    "line-2d": StraightLine([0.0, 0.0], [1.0, 1.0]),
    "line-4d": StraightLine([1.0, 0.0, -1.0, 2.0], [1.0, 2.0, 0.5, -1.0]),
    "circle-2d": Circle([0.0, 0.0], 1.0),
    "circle-3d-tilted": Circle([1.0, 2.0, 3.0], 0.7, [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
    "helix": Helix([0.0, 0.0, math.pi / 2], 1.0, 1.0),
    "spline-closed": Spline(WAYPOINTS, closed=True),
    "spline-open-3d": Spline([[0, 0, 0], [1, 0.5, 0.2], [2, 0, 0.8], [3, -1, 0.4], [4, 0, 0]]),
}


CLOSED_PATHS = sorted(name for name, path in PATHS.items() if path.closed)


@pytest.fixture(params=sorted(PATHS), ids=sorted(PATHS))
def path(request):
    return PATHS[request.param]


@pytest.fixture(params=CLOSED_PATHS, ids=CLOSED_PATHS)
def closed_path(request):
    return PATHS[request.param]


def samples(path):
    end = path.length if math.isfinite(path.length) else 6.0
    return np.linspace(0.05 * end, 0.95 * end, 23)


def test_unit_speed_tangent_and_curvature_match_finite_differences(path):
    h = 1e-4
    for s in samples(path):
        p = path.point(s)
        Rp, Rm = path.point(s + h).R, path.point(s - h).R
        dR = (Rp - Rm) / (2 * h)
        d2R = (Rp - 2 * p.R + Rm) / h**2
        assert np.linalg.norm(dR) == pytest.approx(1.0, abs=1e-8), "arc-length parameterisation"
        np.testing.assert_allclose(p.T, dR, atol=1e-7)
        # a C2 spline's third derivative jumps at its knots, so the second difference
        # of a sample near a knot is only first-order accurate: 1e-4 relative
        np.testing.assert_allclose(p.kN, d2R, atol=1e-4 * (1 + np.abs(d2R).max()))
        assert np.linalg.norm(p.T) == pytest.approx(1.0, abs=1e-12)
        assert abs(p.T @ p.kN) < 1e-10


def test_closed_paths_wrap(closed_path):
    path = closed_path
    for s in samples(path):
        np.testing.assert_allclose(path.point(s + path.length).R, path.point(s).R, atol=1e-9)
        np.testing.assert_allclose(path.point(s - 2 * path.length).T, path.point(s).T, atol=1e-9)


def test_open_spline_continues_along_its_end_tangents():
    path = PATHS["spline-open-3d"]
    for s_end, offset in ((0.0, -0.5), (path.length, 0.75)):
        end = path.point(s_end)
        beyond = path.point(s_end + offset)
        np.testing.assert_allclose(beyond.R, end.R + offset * end.T, atol=1e-9)
        np.testing.assert_allclose(beyond.T, end.T, atol=1e-9)
        np.testing.assert_allclose(beyond.kN, 0.0)


def test_closest_point_is_a_perpendicular_foot(path, rng):
    for s in samples(path)[::3]:
        p = path.point(s)
        normal = rng.normal(size=p.T.size)
        normal -= p.T * (p.T @ normal)
        normal *= 0.1 / np.linalg.norm(normal)
        s_found, distance = path.closest(p.R + normal)
        q = path.point(s_found)
        assert distance == pytest.approx(0.1, abs=1e-6)
        assert abs((p.R + normal - q.R) @ q.T) < 1e-8


def test_spline_interpolates_its_waypoints():
    spline = PATHS["spline-closed"]
    distances = [spline.closest(np.array(w))[1] for w in WAYPOINTS]
    assert max(distances) < 1e-9


def test_circle_and_line_formulas():
    circle = make_path({"type": "circle", "center": [0, 0], "radius": 2.0})
    p = circle.point(math.pi)  # a quarter turn
    np.testing.assert_allclose(p.R, [0, 2], atol=1e-12)
    np.testing.assert_allclose(p.T, [-1, 0], atol=1e-12)
    np.testing.assert_allclose(p.kN, [0, -0.5], atol=1e-12)
    assert circle.length == pytest.approx(4 * math.pi)


@pytest.mark.parametrize("spec, match", [
    ({"type": "spline", "waypoints": [[0, 0], [1, 1]]}, "at least 3"),
    ({"type": "spline", "waypoints": [[0, 0], [1, 1], [1, 1], [2, 0]]}, "coincide"),
    ({"type": "spline", "waypoints": [[0, 0], [1, float("nan")], [2, 0]]}, "finite"),
    ({"type": "spline", "waypoints": [[0, 0], [1, 1], [0, 0]], "closed": True}, "at least 3"),
    ({"type": "circle", "center": [0, 0], "radius": 0.0}, "radius must be positive"),
    ({"type": "circle", "center": [0, 0], "radius": 1.0, "axis1": [1, 0], "axis2": [2, 0]}, "parallel"),
    ({"type": "line", "point": [0, 0], "direction": [0, 0]}, "non-zero"),
    ({"type": "helix", "center": [0, 0], "radius": 1.0, "rise_per_radian": 1.0}, "dimension >= 3"),
    ({"type": "ellipse"}, "unknown path type"),
    ({"type": "circle", "center": [0, 0]}, "missing"),
], ids=["too-few-waypoints", "repeated-waypoint", "nan-waypoint", "closed-two-points", "zero-radius",
        "parallel-axes", "zero-direction", "flat-helix", "unknown-type", "missing-key"])
def test_bad_paths_are_rejected_with_a_clear_message(spec, match):
    with pytest.raises(PathDefinitionError, match=match):
        make_path(spec)


def test_path_dimension_must_match_task_space():
    with pytest.raises(PathDefinitionError, match="task space has dimension 3"):
        make_path({"type": "circle", "center": [0, 0], "radius": 1.0}, dimension=3)
