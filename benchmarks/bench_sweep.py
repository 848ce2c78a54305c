"""Study throughput: cases per minute serially, on a LocalCluster of 1 and of 2 workers,
per backend, and the scaling efficiency from 1 to 2 workers.

A case is jib-line as the paper runs it (10 s at h = 1 ms, the speed ramp), with the
outer-loop natural rate varied so that no two cases are alike. Each cluster first runs
one warm-up case per worker (process start, imports, FMU unzip and load), which the
figures leave out; "serial" is ``--serial`` (in this process, FMUs already loaded).

    python benchmarks/bench_sweep.py [--cases-native 40] [--cases-pythonfmu 8]

Prints the figures; asserts nothing.
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

from cobotfmi.study import parse_spec  # noqa: E402
from cobotfmi.study.cases import expand  # noqa: E402
from cobotfmi.study.runner import _distributed, _serial, dask_client, prepare_models  # noqa: E402


def spec(backend, count, offset=0):
    rates = [1.5 + 0.01 * (k + offset) for k in range(count)]
    return parse_spec({"study": {"name": f"bench-{backend}", "set": {"backend": backend, "damping": 1.0}},
                       "group": [{"scenario": "jib-line", "grid": {"natural_rate": rates}}]})


def rate_serial(backend, count, models):
    warm = expand(spec(backend, 1, offset=10_000))
    list(_serial(warm, models))
    cases = expand(spec(backend, count))
    started = time.perf_counter()
    rows = [row for _, row in _serial(cases, models)]
    elapsed = time.perf_counter() - started
    assert all(r["verdict"] == "converged" for r in rows), [r["error"] for r in rows]
    return 60.0 * count / elapsed


def rate_cluster(backend, count, models, workers):
    with dask_client(workers) as client:
        warm = expand(spec(backend, workers, offset=10_000))
        list(_distributed(client, warm, models))
        cases = expand(spec(backend, count))
        started = time.perf_counter()
        rows = [row for _, row in _distributed(client, cases, models)]
        elapsed = time.perf_counter() - started
    assert all(r["verdict"] == "converged" for r in rows), [r["error"] for r in rows]
    return 60.0 * count / elapsed


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases-native", type=int, default=40)
    parser.add_argument("--cases-pythonfmu", type=int, default=8)
    parser.add_argument("--models", default=None, help="FMU directory (default: a temporary one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as temporary:
        models_root = Path(args.models or temporary)
        print(f"{'backend':10s} {'cases':>5s} {'serial':>9s} {'1 worker':>9s} {'2 workers':>9s} "
              f"{'efficiency':>10s}   (cases per minute)")
        for backend, count in (("native", args.cases_native), ("pythonfmu", args.cases_pythonfmu)):
            models = prepare_models(expand(spec(backend, 1)), models_root)
            serial = rate_serial(backend, count, models)
            one = rate_cluster(backend, count, models, 1)
            two = rate_cluster(backend, count, models, 2)
            print(f"{backend:10s} {count:5d} {serial:9.1f} {one:9.1f} {two:9.1f} {two / (2 * one):10.2f}",
                  flush=True)


if __name__ == "__main__":
    main()
