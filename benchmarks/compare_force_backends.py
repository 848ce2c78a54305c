#!/usr/bin/env python
"""How closely the native FMUs follow the pythonfmu FMUs on the force-driven scenarios.

Runs each force-driven scenario through the pythonfmu FMUs and through the native FMUs
(the project's engine, h = 1 ms, Gauss-Seidel, and Jacobi with ``--jacobi``) and prints,
per scenario, the largest |native - pythonfmu| over every recorded column and the
column where it occurs, with the largest difference relative to the column's largest
magnitude. The figure the README quotes is the largest of these.

    python benchmarks/compare_force_backends.py [--models DIR] [--native-models DIR] [--jacobi]

Without a directory the FMUs are built into a temporary one first.
"""

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

from cobotfmi.cobots import ARCHITECTURES  # noqa: E402
from cobotfmi.cosim import run_system, scenario_system  # noqa: E402
from cobotfmi.fmi.build import build_all  # noqa: E402
from cobotfmi.native import build_native_all  # noqa: E402
from cobotfmi.results import renamed_columns  # noqa: E402
from cobotfmi.scenarios import FORCE_SCENARIOS  # noqa: E402


def largest_difference(native, python):
    """(largest absolute difference, its column, largest relative difference)."""
    worst = (0.0, "-", 0.0)
    for column in native.columns:
        a, b = np.asarray(native[column], dtype=float), np.asarray(python[column], dtype=float)
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        with np.errstate(invalid="ignore"):
            difference = float(np.max(np.where(same, 0.0, np.abs(a - b)))) if a.size else 0.0
            scale = float(np.max(np.abs(np.where(np.isfinite(b), b, 0.0)))) if b.size else 0.0
        if difference > worst[0]:
            worst = (difference, column, difference / scale if scale else float("inf"))
    return worst


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path)
    parser.add_argument("--native-models", type=Path)
    parser.add_argument("--jacobi", action="store_true", help="also step the systems Jacobi")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        models, native = args.models, args.native_models
        if models is None:
            models = Path(scratch) / "models"
            build_all(models, list(ARCHITECTURES.values()), progress=None)
        if native is None:
            native = Path(scratch) / "native"
            build_native_all(native, list(ARCHITECTURES.values()), progress=None)
        schemes = ["gauss-seidel"] + (["jacobi"] if args.jacobi else [])
        print(f"{'scenario':16s} {'scheme':13s} {'max |native - pythonfmu|':>25s}  column           relative")
        for name, scenario in FORCE_SCENARIOS.items():
            for scheme in schemes:
                native_result, python_result = (
                    run_system(scenario_system(scenario, 0.001, None, directory), quiet=True, scheme=scheme,
                               models_dir=directory, column_names=renamed_columns())
                    for directory in (native, models))
                difference, column, relative = largest_difference(native_result, python_result)
                print(f"{name:16s} {scheme:13s} {difference:25.3g}  {column:16s} {relative:.3g}")


if __name__ == "__main__":
    main()
