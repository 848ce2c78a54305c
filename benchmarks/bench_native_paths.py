#!/usr/bin/env python
"""Benchmark: the native paths (native/runtime/cobot_paths.c) against core/paths.py.

For every path type (2-D line, circle, open and closed spline; 3-D helix): ns per
path point R_p, T_p, kappa_p N_p and per closest-point search (with the previous result
as guess, as the controller's path_distance does for a helix, and without), in C (a loop
in C, one ctypes call) and in Python; and the time to build a spline (tabulation).

    python benchmarks/bench_native_paths.py [--calls N]
"""

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "native"))

from cobotfmi.core.paths import make_path  # noqa: E402
from native_paths_build import NativePath, compile_library, declare, doubles  # noqa: E402

WAYPOINTS = [[0.0, 0.0], [2.0, 0.3], [2.5, 2.0], [0.0, 2.2], [-1.0, 1.0]]
PATHS = {
    "line": ({"type": "line", "point": [1.0, 2.0], "direction": [3.0, -1.0]}, [0.4, 0.1]),
    "circle": ({"type": "circle", "center": [0.0, 0.0], "radius": 1.5}, [1.0, 0.9]),
    "helix (3-D)": ({"type": "helix", "center": [0.0, 0.0, 0.0], "radius": 1.0, "rise_per_radian": 0.2},
                    [0.9, 0.3, 0.5]),
    "spline, open": ({"type": "spline", "waypoints": WAYPOINTS}, [1.0, 1.0]),
    "spline, closed": ({"type": "spline", "waypoints": WAYPOINTS, "closed": True}, [1.0, 1.0]),
}


def per_call(function, calls):
    started = time.perf_counter()
    function()
    return (time.perf_counter() - started) / calls * 1e9


def python_points(path, calls, ds):
    for k in range(calls):
        path.point(ds * k)


def python_closest(path, R, calls, with_guess):
    s = 0.0
    for _ in range(calls):
        s, _ = path.closest(R, s if with_guess else None)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000, help="calls per Python measurement")
    args = parser.parse_args(argv)
    import numpy as np
    lib, _ = compile_library(tempfile.mkdtemp(prefix="bench_native_paths_"))
    declare(lib)
    c_calls = args.calls * 50
    print(f"{'path':16s} {'point C':>9s} {'point Py':>9s} {'ratio':>6s} | {'closest C':>10s} {'closest Py':>10s}"
          f" {'ratio':>6s} | {'no guess C':>10s} {'no guess Py':>11s} {'ratio':>6s}   (ns per call)")
    for name, (spec, R) in PATHS.items():
        n = len(R)
        python, native = make_path(spec, n), NativePath(lib, spec, n)
        R_c, R_py = doubles(R), np.array(R)
        span = python.length if math.isfinite(python.length) else 10.0  # s over [0, span)
        point_c = per_call(lambda: lib.harness_repeat_points(native.handle, 0.0, span / c_calls, c_calls),
                           c_calls)
        point_py = per_call(lambda: python_points(python, args.calls, span / args.calls), args.calls)
        rows = [point_c, point_py]
        for with_guess in (1, 0):
            calls_c = c_calls if with_guess else c_calls // 20
            calls_py = args.calls if with_guess else args.calls // 20
            rows.append(per_call(lambda: lib.harness_repeat_closest(native.handle, R_c, calls_c, with_guess),
                                 calls_c))
            rows.append(per_call(lambda: python_closest(python, R_py, calls_py, with_guess), calls_py))
        print(f"{name:16s} {rows[0]:9.0f} {rows[1]:9.0f} {rows[1] / rows[0]:6.0f} | {rows[2]:10.0f} "
              f"{rows[3]:10.0f} {rows[3] / rows[2]:6.0f} | {rows[4]:10.0f} {rows[5]:11.0f} "
              f"{rows[5] / rows[4]:6.0f}")
    spec = PATHS["spline, closed"][0]
    build_c = per_call(lambda: [NativePath(lib, spec, 2) for _ in range(200)], 200) / 1e3
    build_py = per_call(lambda: [make_path(spec, 2) for _ in range(20)], 20) / 1e3
    print(f"building the closed 5-waypoint spline: C {build_c:.0f} us (incl. ctypes set-up), "
          f"Python {build_py:.0f} us")


if __name__ == "__main__":
    main()
