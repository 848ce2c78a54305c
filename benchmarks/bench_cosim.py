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

In the same run, the native C FMUs of the same scenario (measurement code in
bench_native.py): us per step through the project's engine (whole run, and its best
chunk of 500 steps like the engine column) and through the C host (tests/c_host/host.c;
its CPU time, which on a shared machine does not count the waits for a core), each as a
multiple of real time and as a speed-up over the pythonfmu FMUs in the engine; for the
jib the controller's and the plant's fmi2DoStep alone; and where the engine's time with
native FMUs goes per step: its own Python with ctypes calls (the engine column for the
native system), of which ctypes calls (calls per step x the cost of one ctypes call), against
the FMUs' own time (the C host's figure). Goals of the native backend: >= 100x real time through the
engine, >= 1000x through the C host, the jib controller's fmi2DoStep < 1 us.

    python benchmarks/bench_cosim.py [--models DIR] [--native-models DIR] [--repeat N]
                                     [--no-native] [SCENARIO ...]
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_native  # noqa: E402  (the native measurements, next to this script)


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


def engine_step_time(scenario, models, h, null_function=None, chunk=500):
    """Seconds per step of the engine alone: its plan run with every FMI call a no-op
    (`null_function`; None: the real FMI calls, i.e. the whole co-simulation).

    The best over chunks of `chunk` steps, which filters out the other load of the machine.
    """
    system = scenario_system(scenario, h, None, models)
    with Engine(system, quiet=True, column_names=renamed_columns()) as engine:
        engine.initialize()
        if null_function is not None:
            engine.replace_fmi_functions(null_function)
        best = float("inf")
        while engine.n_steps - engine.k >= chunk:
            before = engine.stepping_wall_time
            engine.step(chunk)
            best = min(best, (engine.stepping_wall_time - before) / chunk)
        return best


def native_rows(names, native_models, h, repeat, null_function, work):
    """Per scenario (engine s/step, C host s/step, engine-only s/step, FMI calls/step,
    engine s/step in its best chunk of 500 steps) of the native FMUs; the jib's
    single-FMU fmi2DoStep figures; (s per ctypes call, s per fmi2GetReal call)."""
    from cobotfmi.cosim import Engine
    host, bench = bench_native.build_c_tools(work)
    rows, jib = {}, None
    for name in names:
        scenario = SCENARIOS[name]
        steps = round(scenario.duration / h)
        engine = min(simulate_fmi(scenario, native_models, step_size=h).stepping_wall_time / steps
                     for _ in range(repeat))
        description = scenario_system(scenario, h, None, native_models)
        directory = Path(work) / name
        directory.mkdir()
        c_host = bench_native.host_step_time(host, description, directory, repeat)
        own = min(engine_step_time(scenario, native_models, h, null_function) for _ in range(repeat))
        chunked = min(engine_step_time(scenario, native_models, h) for _ in range(repeat))
        with Engine(description, quiet=True, column_names=renamed_columns()) as counted:
            counted.initialize()
            calls = bench_native.calls_per_step(counted)
        rows[name] = (engine, c_host, own, calls, chunked)
        if jib is None and scenario.architecture.name == "Jib":
            every = scenario_system(scenario, h, h, native_models)
            full = simulate_fmi(scenario, native_models, step_size=h, output_interval=h)
            jib = {role: min((bench_native.do_step_time(bench, every, full, directory, role)
                              for _ in range(repeat)), key=lambda r: r[1])
                   for role in ("controller", "plant")}
    return rows, jib, bench_native.ctypes_call_cost(native_models, null_function)


def print_native(rows, python_rows, jib, call, h):
    """The native table, the jib's fmi2DoStep alone and the engine's split per step."""
    print(f"{'native':16s} {'engine us/step':>15s} {'x real time':>12s} {'speed-up':>9s} "
          f"{'best 500 us':>12s} {'x real':>7s} {'C host us':>10s} {'C host x real':>14s} "
          f"{'speed-up':>9s}")
    for name, (engine, c_host, _, _, chunked) in rows.items():
        print(f"{name:16s} {engine * 1e6:15.2f} {h / engine:12.0f} {python_rows[name] / engine:9.1f} "
              f"{chunked * 1e6:12.2f} {h / chunked:7.0f} {c_host * 1e6:10.2f} {h / c_host:14.0f} "
              f"{python_rows[name] / c_host:9.0f}")
    for role, (steps, stepping, loop) in (jib or {}).items():
        print(f"jib {role} alone, {steps} steps of jib-line: fmi2DoStep {stepping * 1e9:.0f} ns, "
              f"fmi2GetReal + fmi2DoStep + fmi2SetReal {loop * 1e9:.0f} ns per step")
    call, get_real = call
    print(f"engine with native FMUs, per step: one ctypes call {call * 1e9:.0f} ns (a C function "
          f"that returns at once; fmi2GetReal of 1 value of a native FMU {get_real * 1e9:.0f} ns)")
    for name, (engine, c_host, own, calls, chunked) in rows.items():
        print(f"  {name:16s} engine's own Python + ctypes {own * 1e6:5.2f} us (of which {calls} "
              f"FMI calls ~ {calls * call * 1e6:4.2f} us), FMUs (C host) {c_host * 1e6:5.2f} us, "
              f"sum {(own + c_host) * 1e6:5.2f} us; measured: best 500 steps "
              f"{chunked * 1e6:5.2f} us, whole run {engine * 1e6:5.2f} us")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(PAPER_SCENARIOS))
    parser.add_argument("--models", help="directory with built FMUs (default: build into a tmp dir)")
    parser.add_argument("--native-models", help="directory with built native FMUs (default: build "
                        "into a tmp dir)")
    parser.add_argument("--no-native", action="store_true", help="only the pythonfmu FMUs")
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
        native = None
        if not args.no_native:
            from cobotfmi.native import build_native_all
            native_models = Path(args.native_models) if args.native_models else Path(tmp) / "native"
            if not args.native_models:
                build_native_all(native_models, progress=None)
            work = Path(tmp) / "native-work"
            work.mkdir()
            native = native_rows(args.scenarios, native_models, h, args.repeat, null_function, work)
    print(f"communication step {h * 1e3:g} ms, best of {args.repeat}, {sys.platform}, "
          f"Python {sys.version.split()[0]}")
    print(f"{'scenario':16s} {'co-sim us/step':>15s} {'in-process':>11s} {'reference':>10s} "
          f"{'x real time':>12s} {'FMI adds':>9s} {'engine us/step':>15s}")
    for name, cosim, direct, reference, realtime, overhead, engine in rows:
        print(f"{name:16s} {cosim * 1e6:15.1f} {direct * 1e6:11.1f} {reference * 1e6:10.1f} "
              f"{realtime:12.1f} {overhead * 100:8.0f}% {engine * 1e6:15.2f}")
    if native is not None:
        print_native(native[0], {row[0]: row[1] for row in rows}, native[1], native[2], h)
    return 0


if __name__ == "__main__":
    sys.exit(main())
