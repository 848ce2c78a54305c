#!/usr/bin/env python
"""Benchmark: the native FMUs against the pythonfmu FMUs, in one run.

For each paper scenario at a 1 ms communication step:

* master: microseconds per communication step of the project's master (fmpy, ctypes)
  stepping the Operator, Cobot and Controller FMUs, native and pythonfmu, recording
  every 10 ms, and the speed-up and multiple of real time;
* C host: microseconds per step of the native FMUs in tests/c_host/host.c (a C
  master, as a Modelica or system tool loads FMUs): the difference between a whole
  run and a one-step run of the host, divided by the steps in between;
* where the master's time goes: its FMI calls per step (ctypes) and the cost of one
  such call into a native FMU (fmi2GetReal of one value), against the time the FMUs
  themselves spend (the C host's figure);

and for the jib the controller's (and the plant's) fmi2DoStep alone: a C loop feeding
the FMU the inputs of the native jib-line run (controller: R, phi, s_dot; plant:
steering rate, s_dot per step), timing each fmi2DoStep with clock_gettime. Goals (issue 9): >= 100 x real time through the
master, >= 1000 x through the C host, the jib controller's fmi2DoStep < 1 us.

    python benchmarks/bench_native.py [--pythonfmu-models DIR] [--native-models DIR]
                                      [--repeat N] [SCENARIO ...]
"""

import argparse
import ctypes
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HOST = ROOT / "tests" / "c_host" / "host.c"

DOSTEP_BENCH = r"""
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) { (void)e; (void)n; (void)s; (void)c; (void)m; }

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

/* usage: bench LIBRARY GUID PARAMS INPUTS H
   PARAMS: lines "R|B|S vr value"; INPUTS: binary doubles, per step n_in values, the
   first line of the file "n_in vr_1 ... vr_n_in vr_out". */
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
#define F(name) fmi2##name##TYPE *name = (fmi2##name##TYPE *)dlsym(lib, "fmi2" #name)
    F(Instantiate); F(SetupExperiment); F(EnterInitializationMode); F(ExitInitializationMode);
    F(SetReal); F(SetBoolean); F(SetString); F(GetReal); F(DoStep); F(FreeInstance);
    fmi2Component c = Instantiate("bench", fmi2CoSimulation, argv[2], NULL, &cb, 0, 0);
    if (!c) return 1;
    SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0);
    FILE *p = fopen(argv[3], "r");
    char kind; unsigned vr; char text[8192];
    while (fscanf(p, " %c %u %8191[^\n]", &kind, &vr, text) == 3) {
        if (kind == 'R') { double x = atof(text); SetReal(c, &vr, 1, &x); }
        else if (kind == 'B') { fmi2Boolean b = text[0] == 't'; SetBoolean(c, &vr, 1, &b); }
        else { fmi2String s = text; SetString(c, &vr, 1, &s); }
    }
    fclose(p);
    FILE *in = fopen(argv[4], "rb");
    int n_in; fmi2ValueReference vrs[16], out;
    if (fread(&n_in, sizeof n_in, 1, in) != 1) return 1;
    if (fread(vrs, sizeof vrs[0], n_in, in) != (size_t)n_in || fread(&out, sizeof out, 1, in) != 1) return 1;
    double h = atof(argv[5]), row[16], rate, stepping = 0.0, total = 0.0;
    long steps = 0;
    if (fread(row, sizeof(double), n_in, in) != (size_t)n_in) return 1;
    SetReal(c, vrs, n_in, row);
    EnterInitializationMode(c);
    ExitInitializationMode(c);
    double began = now();
    while (fread(row, sizeof(double), n_in, in) == (size_t)n_in) {
        GetReal(c, &out, 1, &rate);
        double t0 = now();
        if (DoStep(c, steps * h, h, fmi2True) != fmi2OK) return 1;
        stepping += now() - t0;
        SetReal(c, vrs, n_in, row);
        steps++;
    }
    total = now() - began;
    printf("%ld %.9g %.9g\n", steps, stepping / steps, total / steps);
    FreeInstance(c);
    dlclose(lib);
    return 0;
}
"""


def compile_c(source, output, include, extra=()):
    compiler = shutil.which("gcc") or shutil.which("cc")
    subprocess.run([compiler, "-std=c99", "-O2", f"-I{include}", "-o", str(output), str(source),
                    *extra, "-ldl"], check=True, capture_output=True, text=True)
    return output


def host_step_time(host, description, work):
    """Seconds per step of the C host: (whole run - one-step run) / (steps - 1)."""
    import dataclasses
    sys.path.insert(0, str(ROOT / "tests"))
    from test_c_host import host_configuration
    times = {}
    for label, stop in (("one", description.step_size), ("all", description.stop_time)):
        run = dataclasses.replace(description, stop_time=stop, output_interval=description.stop_time)
        directory = work / f"host-{label}"
        directory.mkdir(exist_ok=True)
        config = directory / "host.cfg"
        config.write_text(host_configuration(run, directory))
        started = time.perf_counter()
        subprocess.run([str(host), str(config)], check=True, capture_output=True, cwd=directory)
        times[label] = time.perf_counter() - started
    steps = round(description.stop_time / description.step_size)
    return (times["all"] - times["one"]) / (steps - 1)


def parameter_lines(description, component):
    from fmpy import read_model_description
    from cobotfmi.master import System
    spec = description.components[component]
    path = System.from_description(description).fmu_paths[component]
    variables = {v.name: v for v in read_model_description(str(path)).modelVariables}
    lines = []
    for key, value in spec.parameters.items():
        items = ([(f"{key}[{i}]", v) for i, v in enumerate(value, start=1)]
                 if isinstance(value, (list, tuple)) else [(key, value)])
        for name, item in items:
            v = variables[name]
            code = {"Real": "R", "Boolean": "B", "String": "S"}[v.type]
            text = {"R": repr, "B": lambda b: "true" if b else "false", "S": str}[code](
                float(item) if code == "R" else item)
            lines.append(f"{code} {v.valueReference} {text}")
    return "\n".join(lines) + "\n", variables


#: per role: the inputs fed from the recorded run, and the output read before each step
BENCH_INPUTS = {"controller": (("R[", "phi["), "steering_rate[1]"),
                "plant": (("steering_rate[",), "R[1]")}


def do_step_time(bench, description, result, work, component):
    """(steps, s per fmi2DoStep, s per step of the loop) of one FMU alone, fed the
    inputs the recorded native run gave it."""
    import fmpy
    from fmpy import read_model_description
    from cobotfmi.master import System
    params, variables = parameter_lines(description, component)
    (work / f"{component}-params.txt").write_text(params)
    prefixes, output = BENCH_INPUTS[component]
    names = sorted(n for n in variables if n.startswith(prefixes) and variables[n].causality == "input")
    names.append("operator_speed")
    data = np.column_stack([result[n] for n in names])
    header = np.array([len(names)], dtype=np.int32).tobytes()
    header += np.array([variables[n].valueReference for n in names] +
                       [variables[output].valueReference], dtype=np.uint32).tobytes()
    (work / f"{component}-inputs.bin").write_bytes(header + data.astype(np.float64).tobytes())
    fmu = System.from_description(description).fmu_paths[component]
    model = read_model_description(str(fmu))
    unzipped = Path(fmpy.extract(str(fmu), str(work / component)))
    library = unzipped / "binaries" / "linux64" / f"{model.coSimulation.modelIdentifier}.so"
    output = subprocess.run([str(bench), str(library), model.guid, str(work / f"{component}-params.txt"),
                             str(work / f"{component}-inputs.bin"), repr(description.step_size)],
                            check=True, capture_output=True, text=True).stdout.split()
    return int(output[0]), float(output[1]), float(output[2])


def ctypes_call_cost(native_models, repeat=200000):
    """Seconds per ctypes call of fmi2GetReal (one value) into a native FMU."""
    import fmpy
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    path = native_models / "Operator.fmu"
    model = read_model_description(str(path))
    with tempfile.TemporaryDirectory() as tmp:
        fmu = FMU2Slave(guid=model.guid, unzipDirectory=fmpy.extract(str(path), tmp),
                        modelIdentifier="Operator", instanceName="bench")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        function = fmu.dll.fmi2GetReal
        vr, value = (ctypes.c_uint * 1)(8), (ctypes.c_double * 1)()
        args = (fmu.component, vr, 1, value)
        started = time.perf_counter()
        for _ in range(repeat):
            function(*args)
        cost = (time.perf_counter() - started) / repeat
        fmu.fmi2FreeInstance(fmu.component)
    return cost


def master_connections(description):
    """(components, connections) of a system: each connection moves one value per step."""
    from cobotfmi.master import System
    system = System.from_description(description)
    return len(system.order), len(system.connections)


def main(argv=None):
    from cobotfmi.cosim import scenario_system, simulate_fmi
    from cobotfmi.fmi.build import build_all
    from cobotfmi.native import build_native_all
    from cobotfmi.scenarios import PAPER_SCENARIOS, SCENARIOS
    import fmpy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(PAPER_SCENARIOS))
    parser.add_argument("--pythonfmu-models", help="built pythonfmu FMUs (default: build into a tmp dir)")
    parser.add_argument("--native-models", help="built native FMUs (default: build into a tmp dir)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N runs (default 3)")
    parser.add_argument("--step", type=float, default=0.001, help="communication step in s")
    args = parser.parse_args(argv)
    h = args.step
    with tempfile.TemporaryDirectory(prefix="cobotfmi-bench-") as tmp:
        tmp = Path(tmp)
        python_models = Path(args.pythonfmu_models or tmp / "pythonfmu")
        native_models = Path(args.native_models or tmp / "native")
        if not args.pythonfmu_models:
            build_all(python_models, progress=None)
        if not args.native_models:
            build_native_all(native_models, progress=None)
        include = Path(fmpy.__file__).parent / "c-code"
        host = compile_c(HOST, tmp / "host", include)
        (tmp / "bench.c").write_text(DOSTEP_BENCH)
        bench = compile_c(tmp / "bench.c", tmp / "bench", include)
        rows, jib = [], None
        for name in args.scenarios:
            scenario = SCENARIOS[name]
            steps = round(scenario.duration / h)
            runs = {}
            for label, models in (("native", native_models), ("pythonfmu", python_models)):
                best = None
                for _ in range(args.repeat):
                    result = simulate_fmi(scenario, models, step_size=h)
                    cost = result.master.stepping_wall_time / steps
                    best = cost if best is None else min(best, cost)
                runs[label] = (best, result)
            description = scenario_system(scenario, h, None, native_models)
            work = tmp / name
            work.mkdir()
            c_host = min(host_step_time(host, description, work) for _ in range(args.repeat))
            rows.append((name, runs["native"][0], runs["pythonfmu"][0], c_host))
            if jib is None and scenario.architecture.name == "Jib":
                every = scenario_system(scenario, h, h, native_models)
                full = simulate_fmi(scenario, native_models, step_size=h, output_interval=h)
                jib = {role: min((do_step_time(bench, every, full, work, role)
                                  for _ in range(args.repeat)), key=lambda r: r[1])
                       for role in ("controller", "plant")}
        call = ctypes_call_cost(native_models)
        calls = master_connections(scenario_system(SCENARIOS[args.scenarios[0]], h, None, native_models))
    print(f"communication step {h * 1e3:g} ms, best of {args.repeat}, {sys.platform}, "
          f"Python {sys.version.split()[0]}")
    print(f"{'scenario':16s} {'native us/step':>15s} {'pythonfmu':>10s} {'speed-up':>9s} "
          f"{'x real time':>12s} {'C host us':>10s} {'C host x real':>14s}")
    for name, native, python, c_host in rows:
        print(f"{name:16s} {native * 1e6:15.2f} {python * 1e6:10.1f} {python / native:9.1f} "
              f"{h / native:12.0f} {c_host * 1e6:10.2f} {h / c_host:14.0f}")
    for role, (steps, stepping, loop) in (jib or {}).items():
        print(f"jib {role} alone, {steps} steps of jib-line: fmi2DoStep {stepping * 1e9:.0f} ns, "
              f"fmi2GetReal + fmi2DoStep + fmi2SetReal {loop * 1e9:.0f} ns per step")
    print(f"master: one ctypes call into a native FMU (fmi2GetReal, 1 value) {call * 1e9:.0f} ns; "
          f"{args.scenarios[0]}: {calls[0]} fmi2DoStep and {calls[1]} connections per step; "
          "master minus C host per step: " + ", ".join(
              f"{name} {(native - c_host) * 1e6:.1f} us" for name, native, _, c_host in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
