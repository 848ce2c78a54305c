"""The native paths (runtime/cobot_paths.c) against core/paths.py: R_p, T_p, kappa_p N_p
(eqs. 2, 3) at many path lengths, lengths of closed paths, closest points, and the
definition errors with the same messages."""

import math
import zlib

import numpy as np
import pytest

from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.paths import make_path
from cobotfmi.core.parameters import PATH_TYPES
from native_paths_build import NativePath, compile_library, declare
from parity import RELATIVE

#: Per-call agreement of R_p, T_p, kN_p (relative to 1 + |value|, tests/parity.py).
POINT_TOLERANCE = RELATIVE
#: A spline reaches its point at s through the Gauss-Legendre arc-length table and a
#: Newton inversion of it: 1.08e-14 measured with OpenBLAS's Prescott kernel (no FMA).
SPLINE_POINT_TOLERANCE = 10 * RELATIVE
#: Agreement of closest-point path lengths and distances: both sides stop Newton's
#: iteration once a step is below 1e-13, at iterates that may differ by that much.
CLOSEST_TOLERANCE = 1e-10

WAYPOINTS_2D = [[0.0, 0.0], [2.0, 0.3], [2.5, 2.0], [0.0, 2.2], [-1.0, 1.0]]
WAYPOINTS_3D = [[0.0, 0.0, 0.0], [2.0, 0.3, 1.0], [2.5, 2.0, 0.0], [0.0, 2.2, -1.0], [-0.5, 0.7, 0.4]]

PATHS = {
    "line-2d": {"type": "line", "point": [1.0, 2.0], "direction": [3.0, -1.0]},
    "line-3d": {"type": "line", "point": [1.0, -2.0, 0.5], "direction": [0.3, 1.0, -2.0]},
    "circle-2d-default-axes": {"type": "circle", "center": [0.5, -1.0], "radius": 1.7},
    "circle-2d-clockwise": {"type": "circle", "center": [0.0, 0.0], "radius": 2.0,
                            "axis1": [0.0, 1.0], "axis2": [1.0, 0.1]},
    "circle-3d": {"type": "circle", "center": [1.0, 2.0, 0.5], "radius": 1.3,
                  "axis1": [1.0, 0.2, 0.1], "axis2": [0.3, 1.0, 0.2]},
    "helix-3d": {"type": "helix", "center": [1.0, 2.0, 0.5], "radius": 1.3, "rise_per_radian": 0.2,
                 "axis1": [1.0, 0.2, 0.1], "axis2": [0.3, 1.0, 0.2], "axis3": [0.0, 0.1, 1.0]},
    "helix-3d-default-axes": {"type": "helix", "center": [0.0, 0.0, 0.0], "radius": 0.8,
                              "rise_per_radian": -0.35},
    "helix-3d-flat": {"type": "helix", "center": [0.0, 0.0, 1.0], "radius": 0.8, "rise_per_radian": 0.0},
    "helix-4d": {"type": "helix", "center": [0.0, 1.0, 0.0, 2.0], "radius": 1.1, "rise_per_radian": 0.3,
                 "axis1": [1.0, 0.0, 0.0, 0.5], "axis2": [0.0, 1.0, 0.2, 0.0],
                 "axis3": [0.0, 0.0, 1.0, 1.0]},
    "spline-2d-open": {"type": "spline", "waypoints": WAYPOINTS_2D, "closed": False},
    "spline-2d-closed": {"type": "spline", "waypoints": WAYPOINTS_2D, "closed": True},
    "spline-2d-closed-repeated-end": {"type": "spline", "waypoints": WAYPOINTS_2D + [WAYPOINTS_2D[0]],
                                      "closed": True},
    "spline-2d-three-points": {"type": "spline", "waypoints": WAYPOINTS_2D[:3]},
    "spline-2d-closed-three-points": {"type": "spline", "waypoints": WAYPOINTS_2D[:3], "closed": True},
    "spline-2d-large-scale": {"type": "spline", "waypoints": [[0.0, 0.0], [300.0, 10.0], [310.0, 250.0],
                                                              [-40.0, 260.0]]},
    "spline-3d-open": {"type": "spline", "waypoints": WAYPOINTS_3D, "closed": False},
    "spline-3d-closed": {"type": "spline", "waypoints": WAYPOINTS_3D, "closed": True},
}


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    library, _ = compile_library(tmp_path_factory.mktemp("native_paths"))
    return declare(library)


def _dimension(spec):
    if spec["type"] == "spline":
        return len(spec["waypoints"][0])
    return len(spec.get("point", spec.get("center")))


def _pair(lib, name):
    spec = PATHS[name]
    n = _dimension(spec)
    native = NativePath(lib, spec, n)
    assert native.status == 0, native.message
    return make_path(spec, n), native


def _path_lengths(python):
    """s values over two periods (or a stretch of an unbounded path), across its ends and
    across the closing seam of a closed path."""
    span = python.length if math.isfinite(python.length) else 12.0
    values = list(np.linspace(-0.6 * span, 1.6 * span, 1201))
    ends = [0.0, span, 2.0 * span, -span] if math.isfinite(python.length) else [0.0]
    for end in ends:
        values += [end + d for d in (-1e-9, -1e-15, 0.0, 1e-15, 1e-9, 1e-3)]
        values += [math.nextafter(end, -math.inf), math.nextafter(end, math.inf)]
    return [float(s) for s in values]


@pytest.mark.parametrize("name", sorted(PATHS))
def test_point_agrees_with_python(lib, name):
    python, native = _pair(lib, name)
    assert native.closed == python.closed
    if math.isfinite(python.length):
        assert native.length == pytest.approx(python.length, rel=1e-14, abs=0.0)
    else:
        assert math.isinf(native.length)
    worst, tolerance = 0.0, SPLINE_POINT_TOLERANCE if name.startswith("spline") else POINT_TOLERANCE
    for s in _path_lengths(python):
        expected = python.point(s)
        R, T, kN = (np.array(v) for v in native.point(s))
        for got, want in ((R, expected.R), (T, expected.T), (kN, expected.kN)):
            error = float(np.max(np.abs(got - want) / (1.0 + np.abs(want))))
            assert error <= tolerance, f"{error:.3g} at s = {s!r}: native {got}, python {want}"
            worst = max(worst, error)
    # Not vacuous: a wrong s (by 1e-6) would be seen.
    R_shifted, _, _ = native.point(0.3 + 1e-6)
    assert np.max(np.abs(np.array(R_shifted) - python.point(0.3).R)) > 1e-8


def _circular_gap(a, b, period):
    gap = abs(a - b)
    return min(gap, abs(gap - period)) if math.isfinite(period) else gap


def _point_gap(path, s_a, s_b):
    """Distance between the path's points at s_a and s_b (length unit): 0 for the same
    point, also where s is not unique (a closed path, a helix without rise)."""
    return float(np.linalg.norm(path.point(s_a).R - path.point(s_b).R))


@pytest.mark.parametrize("name", sorted(PATHS))
def test_closest_agrees_with_python(lib, name):
    python, native = _pair(lib, name)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    n = python.dimension
    span = python.length if math.isfinite(python.length) else 12.0
    for _ in range(60):
        s_true = float(rng.uniform(-0.2 * span, 1.2 * span))
        point = python.point(s_true)
        normal = rng.normal(size=n)
        normal -= point.T * (point.T @ normal)
        R = point.R + rng.uniform(0.0, 0.3) * normal / max(np.linalg.norm(normal), 1e-12)
        R += rng.normal(scale=0.05, size=n)
        s_py, d_py = python.closest(R)
        s_c, d_c = native.closest(R)
        # the same closest point (a flat helix is a circle whose s is one of many, 2 pi r apart)
        assert _point_gap(python, s_c, s_py) <= CLOSEST_TOLERANCE, (R.tolist(), s_py, s_c)
        assert abs(d_c - d_py) <= CLOSEST_TOLERANCE
        guess = s_py + float(rng.uniform(-0.1, 0.1))
        s_py, d_py = python.closest(R, guess)
        s_c, d_c = native.closest(R, guess)
        assert _circular_gap(s_c, s_py, python.length) <= CLOSEST_TOLERANCE, (R.tolist(), guess, s_py, s_c)
        assert abs(d_c - d_py) <= CLOSEST_TOLERANCE
        if python.closed:
            assert 0.0 <= s_c < python.length


# -- definition errors: same messages as core/paths.py ------------------------------------

NAN = float("nan")

BAD_PATHS = {
    "zero-direction": ({"type": "line", "point": [0.0, 0.0], "direction": [0.0, 0.0]}, 2),
    "line-point-nan": ({"type": "line", "point": [NAN, 0.0], "direction": [1.0, 0.0]}, 2),
    "line-direction-inf": ({"type": "line", "point": [0.0, 0.0], "direction": [math.inf, 0.0]}, 2),
    "circle-radius-zero": ({"type": "circle", "center": [0.0, 0.0], "radius": 0.0}, 2),
    "circle-radius-negative": ({"type": "circle", "center": [0.0, 0.0], "radius": -1.5}, 2),
    "circle-radius-nan": ({"type": "circle", "center": [0.0, 0.0], "radius": NAN}, 2),
    "circle-centre-nan": ({"type": "circle", "center": [0.0, NAN], "radius": 1.0}, 2),
    "circle-first-axis-zero": ({"type": "circle", "center": [0.0, 0.0], "radius": 1.0,
                                "axis1": [0.0, 0.0], "axis2": [0.0, 1.0]}, 2),
    "circle-parallel-axes": ({"type": "circle", "center": [0.0, 0.0, 0.0], "radius": 1.0,
                              "axis1": [1.0, 1.0, 0.0], "axis2": [2.0, 2.0, 0.0]}, 3),
    "circle-axis-inf": ({"type": "circle", "center": [0.0, 0.0], "radius": 1.0,
                         "axis1": [1.0, 0.0], "axis2": [math.inf, 1.0]}, 2),
    "helix-in-2d": ({"type": "helix", "center": [0.0, 0.0], "radius": 1.0, "rise_per_radian": 0.1}, 2),
    "helix-radius-zero": ({"type": "helix", "center": [0.0, 0.0, 0.0], "radius": 0.0,
                           "rise_per_radian": 0.1}, 3),
    "helix-rise-inf": ({"type": "helix", "center": [0.0, 0.0, 0.0], "radius": 1.0,
                        "rise_per_radian": math.inf}, 3),
    "helix-third-axis-in-plane": ({"type": "helix", "center": [0.0, 0.0, 0.0], "radius": 1.0,
                                   "rise_per_radian": 0.1, "axis1": [1.0, 0.0, 0.0],
                                   "axis2": [0.0, 1.0, 0.0], "axis3": [1.0, 1.0, 0.0]}, 3),
    "helix-third-axis-nan": ({"type": "helix", "center": [0.0, 0.0, 0.0], "radius": 1.0,
                              "rise_per_radian": 0.1, "axis1": [1.0, 0.0, 0.0],
                              "axis2": [0.0, 1.0, 0.0], "axis3": [0.0, NAN, 1.0]}, 3),
    "spline-no-waypoints": ({"type": "spline", "waypoints": []}, 2),
    "spline-1d": ({"type": "spline", "waypoints": [[0.0], [1.0], [2.0]]}, 1),
    "spline-two-waypoints": ({"type": "spline", "waypoints": [[0.0, 0.0], [1.0, 0.0]]}, 2),
    "spline-closed-two-plus-return": ({"type": "spline", "closed": True,
                                       "waypoints": [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]}, 2),
    "spline-repeated": ({"type": "spline", "waypoints": [[0.0, 0.0], [1.0, 0.5], [1.0, 0.5], [2.0, 0.0]]}, 2),
    "spline-closed-seam-repeated": ({"type": "spline", "closed": True,
                                     "waypoints": [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0],
                                                   [5e-11, 0.0]]}, 2),
    "spline-nan": ({"type": "spline", "waypoints": [[0.0, 0.0], [1.0, NAN], [2.0, 0.0]]}, 2),
}


@pytest.mark.parametrize("name", sorted(BAD_PATHS))
def test_definition_errors_have_python_messages(lib, name):
    spec, n = BAD_PATHS[name]
    with pytest.raises(CobotValueError) as raised:
        make_path(spec, n)
    native = NativePath(lib, spec, n)
    assert native.status == 1 and native.handle is None
    assert native.message == str(raised.value)


@pytest.mark.parametrize("kind", ["Line", "", "spline "])
def test_unknown_type_names_the_parameter(lib, kind):
    native = NativePath(lib, {"type": kind}, 2)
    assert native.status == 1
    assert native.message == f"path_type = {kind!r}; expected one of {list(PATH_TYPES)}"


def test_message_is_truncated_to_the_buffer(lib):
    import ctypes
    from native_paths_build import PathSpec
    spec = PathSpec(type=b"line", dimension=2)
    spec.point = spec.direction = ctypes.cast((ctypes.c_double * 2)(0.0, 0.0), ctypes.POINTER(ctypes.c_double))
    message = ctypes.create_string_buffer(b"x" * 12)
    handle = ctypes.c_void_p()
    assert lib.cobot_path_create(ctypes.byref(spec), ctypes.byref(handle), message, 8) == 1
    assert message.raw[:8] == b"line di\0" and message.raw[8:] == b"xxxx\0"
    assert not handle.value
