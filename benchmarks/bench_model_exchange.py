#!/usr/bin/env python
"""Benchmark: the closed loop of model-exchange FMUs in the project's engine.

For each scenario (default jib-line, jib-circle, scooter-helix): the native Operator,
Cobot and Controller FMUs as model exchange (``kind = "me"``), their states integrated
together by one scipy DOP853 (relative tolerance 1e-10, absolute 1e-12), against the
same native FMUs as co-simulation at a 1 ms step: wall time of the whole run (best of
``--repeat``), as a multiple of real time, the right-hand-side evaluations, and the
largest distance in R from the reference simulator. Goal: the all-ME jib-line faster
than real time.

    python benchmarks/bench_model_exchange.py [--native-models DIR] [--repeat N] [SCENARIO ...]
"""

import argparse
import tempfile
import time

import numpy as np


def main():
    from cobotfmi.cosim import simulate_fmi
    from cobotfmi.native import build_native_all
    from cobotfmi.scenarios import SCENARIOS
    from cobotfmi.simulate import simulate_reference

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=["jib-line", "jib-circle", "scooter-helix"])
    parser.add_argument("--native-models", help="directory of built native FMUs (default: build them)")
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
    models = args.native_models
    if models is None:
        models = tempfile.mkdtemp(prefix="bench-me-")
        architectures = {SCENARIOS[k].architecture.name: SCENARIOS[k].architecture for k in args.scenarios}
        build_native_all(models, list(architectures.values()), progress=None)
    print("| scenario | duration | ME wall (best) | ME x real time | RHS evaluations | "
          "ME max |R - R_ref| | CS 1 ms wall (best) | CS max |R - R_ref| |")
    print("|---|---|---|---|---|---|---|---|")
    for key in args.scenarios:
        scenario = SCENARIOS[key]
        reference = simulate_reference(scenario)
        n = scenario.architecture.maps().TASK_DIMENSION
        rows = {}
        for kind in ("me", "cs"):
            best, result = np.inf, None
            for _ in range(args.repeat):
                started = time.perf_counter()
                result = simulate_fmi(scenario, models_dir=models, kind=kind)
                best = min(best, time.perf_counter() - started)
            error = max(float(np.max(np.abs(result[f"R[{k}]"] - reference[f"R[{k}]"])))
                        for k in range(1, n + 1))
            rows[kind] = (best, error, getattr(result, "evaluations", None))
        me, cs = rows["me"], rows["cs"]
        print(f"| {key} | {scenario.duration:g} s | {me[0]:.2f} s | {scenario.duration / me[0]:.1f} | "
              f"{me[2]} | {me[1]:.1e} m | {cs[0]:.2f} s | {cs[1]:.1e} m |")


if __name__ == "__main__":
    main()
