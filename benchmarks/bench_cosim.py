#!/usr/bin/env python
"""Benchmark: wall time per communication step of the paper's scenarios.

For each paper scenario, at a 1 ms communication step:

* co-simulation: the Operator, Cobot and Controller FMUs stepped by the project's engine
  (cobotfmi.cosim on fmpy + pythonfmu), recording every 10 ms;
* engine: the engine's own cost per step, the same system stepped with every FMI call
  replaced by a C function that returns fmi2OK at once (what remains when the FMUs
  cost nothing, e.g. native FMUs);
* in-process: the same controller and plant code (cobotfmi.core.components) called
  directly, without FMI, with the same stepping scheme;
* reference: the scipy reference simulator's whole run divided by the same number of
  1 ms steps;

and the co-simulation's speed as a multiple of real time and FMI's share of its cost.
The goals of the project: >= 20x real time at 1 ms, FMI adding <= 30 % to in-process,
the engine's own cost < 10 us per step for three FMUs.

    python benchmarks/bench_cosim.py [--models DIR] [--repeat N] [SCENARIO ...]
"""

import argparse
import ctypes
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cobotfmi.cosim import Engine, scenario_system, simulate_fmi
from cobotfmi.results import renamed_columns
from cobotfmi.fmi.build import build_all
from cobotfmi.scenarios import PAPER_SCENARIOS, SCENARIOS
from cobotfmi.simulate import simulate_reference


def in_process_step_time(scenario, h):
    """Seconds per step of the controller + plant + operator components called directly."""
    built = scenario.build()
    controller, plant, operator = built.components()
    steps = round(scenario.duration / h)
    started = time.perf_counter()
    for _ in range(steps):
        controller.set_inputs(plant.R, plant.phi, operator.speed)
        plant.set_inputs(controller.output.steering_rates, operator.speed)
        controller.advance(h)
        plant.advance(h)
        operator.advance(h)
    return (time.perf_counter() - started) / steps


def null_fmi_function(directory):
    """A C function ``int f() { return 0; }`` (fmi2OK), compiled with gcc into `directory`."""
    source, library = Path(directory) / "null_fmi.c", Path(directory) / "null_fmi.so"
    source.write_text("int cobotfmi_null_fmi(void) { return 0; }\n")
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(library), str(source)], check=True)
    function = ctypes.CDLL(str(library)).cobotfmi_null_fmi
    function.restype = ctypes.c_int
    return function


def engine_step_time(scenario, models, h, null_function, chunk=500):
    """Seconds per step of the engine alone: its plan run with every FMI call a no-op.

    The best over chunks of `chunk` steps, which filters out the other load of the machine.
    """
    system = scenario_system(scenario, h, None, models)
    with Engine(system, quiet=True, column_names=renamed_columns()) as engine:
        engine.initialize()
        engine.replace_fmi_functions(null_function)
        best = float("inf")
        while engine.n_steps - engine.k >= chunk:
            before = engine.stepping_wall_time
            engine.step(chunk)
            best = min(best, (engine.stepping_wall_time - before) / chunk)
        return best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(PAPER_SCENARIOS))
    parser.add_argument("--models", help="directory with built FMUs (default: build into a tmp dir)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N runs (default 3)")
    parser.add_argument("--step", type=float, default=0.001, help="communication step in s")
    args = parser.parse_args(argv)
    h = args.step
    with tempfile.TemporaryDirectory() as tmp:
        models = Path(args.models) if args.models else Path(tmp)
        if not args.models:
            build_all(models, progress=None)
        rows = []
        null_function = null_fmi_function(tmp)
        for name in args.scenarios:
            scenario = SCENARIOS[name]
            steps = round(scenario.duration / h)
            cosim = min(simulate_fmi(scenario, models, step_size=h).stepping_wall_time / steps
                        for _ in range(args.repeat))
            direct = min(in_process_step_time(scenario, h) for _ in range(args.repeat))
            reference = min(simulate_reference(scenario).wall_time / steps for _ in range(args.repeat))
            engine = min(engine_step_time(scenario, models, h, null_function) for _ in range(args.repeat))
            rows.append((name, cosim, direct, reference, h / cosim, cosim / direct - 1.0, engine))
    print(f"communication step {h * 1e3:g} ms, best of {args.repeat}, {sys.platform}, "
          f"Python {sys.version.split()[0]}")
    print(f"{'scenario':16s} {'co-sim us/step':>15s} {'in-process':>11s} {'reference':>10s} "
          f"{'x real time':>12s} {'FMI adds':>9s} {'engine us/step':>15s}")
    for name, cosim, direct, reference, realtime, overhead, engine in rows:
        print(f"{name:16s} {cosim * 1e6:15.1f} {direct * 1e6:11.1f} {reference * 1e6:10.1f} "
              f"{realtime:12.1f} {overhead * 100:8.0f}% {engine * 1e6:15.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
