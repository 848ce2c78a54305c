"""Native-FMU measurements for benchmarks/bench_cosim.py (which runs them in the same
run as the pythonfmu FMUs and prints them; this module has no main).

* :func:`host_step_time`: microseconds per step of the native FMUs in
  tests/c_host/host.c (a C master, as a Modelica or system tool loads FMUs): the
  difference between a whole run and a one-step run of the host, divided by the steps
  in between, in the host's CPU time (the host writes its CSV at the end only);
* :func:`do_step_time`: one FMU alone (the jib controller, the jib plant) in a C loop fed
  the inputs of a recorded native run, fmi2GetReal + fmi2DoStep + fmi2SetReal per step,
  fmi2DoStep timed on its own with clock_gettime;
* :func:`ctypes_call_cost` and :func:`calls_per_step`: where the project's master spends
  its time (its FMI calls per step, the cost of one ctypes call into a native FMU).

Goals of the native backend: >= 100 x real time through the master, >= 1000 x through the C host, the
jib controller's fmi2DoStep < 1 us.
"""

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


def child_cpu_time():
    """User + system CPU seconds of this process's finished children so far."""
    import resource
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def host_step_time(host, description, work, repeat=3):
    """Seconds per step of the C host: (whole run - one-step run) / (steps - 1), in CPU
    time of the host process (user + system: a single-threaded host on an otherwise idle
    machine takes as much wall time; on a shared machine the wall time also counts the
    time the host waits for a core), each the best of 5 x `repeat` runs, the one-step
    and the whole runs taking turns (a run takes 2-30 ms)."""
    import dataclasses
    sys.path.insert(0, str(ROOT / "tests"))
    from test_c_host import host_configuration
    configs, times = {}, {}
    for label, stop in (("one", description.step_size), ("all", description.stop_time)):
        run = dataclasses.replace(description, stop_time=stop, output_interval=description.stop_time)
        directory = work / f"host-{label}"
        directory.mkdir(exist_ok=True)
        configs[label] = directory / "host.cfg"
        configs[label].write_text(host_configuration(run, directory))
        times[label] = float("inf")
    for _ in range(5 * repeat):
        for label, config in configs.items():
            started = child_cpu_time()
            subprocess.run([str(host), str(config)], check=True, capture_output=True, cwd=config.parent)
            times[label] = min(times[label], child_cpu_time() - started)
    steps = round(description.stop_time / description.step_size)
    return (times["all"] - times["one"]) / (steps - 1)


def parameter_lines(description, component):
    from fmpy import read_model_description
    from cobotfmi.cosim import System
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
    from cobotfmi.cosim import System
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


def best_call_time(function, args, calls=200000, batches=10):
    """Seconds per call of function(*args), the best batch (the machine is shared)."""
    best = float("inf")
    for _ in range(batches):
        started = time.perf_counter()
        for _ in range(calls // batches):
            function(*args)
        best = min(best, (time.perf_counter() - started) / (calls // batches))
    return best


def ctypes_call_cost(native_models, null_function):
    """(s per ctypes call of a C function that returns at once, s per fmi2GetReal of one
    value of a native FMU): both made as the engine makes its calls
    (cobotfmi.cosim.instance.fmi_function: unprototyped, ready-made ctypes arguments)."""
    import fmpy
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    from cobotfmi.cosim.instance import fmi_function
    path = native_models / "Operator.fmu"
    model = read_model_description(str(path))
    with tempfile.TemporaryDirectory() as tmp:
        fmu = FMU2Slave(guid=model.guid, unzipDirectory=fmpy.extract(str(path), tmp),
                        modelIdentifier="Operator", instanceName="bench")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        vr, value = (ctypes.c_uint * 1)(8), (ctypes.c_double * 1)()
        args = (ctypes.c_void_p(fmu.component), vr, ctypes.c_size_t(1), value)
        costs = (best_call_time(null_function, args),
                 best_call_time(fmi_function(fmu, "fmi2GetReal"), args))
        fmu.fmi2FreeInstance(fmu.component)
    return costs


def calls_per_step(engine):
    """FMI calls (ctypes) the engine makes per communication step, recording aside."""
    return len(engine.step_exchange) + len(engine.steppers)


def build_c_tools(directory):
    """(C host, single-FMU fmi2DoStep loop) executables compiled into `directory`."""
    import fmpy
    include = Path(fmpy.__file__).parent / "c-code"
    (Path(directory) / "bench.c").write_text(DOSTEP_BENCH)
    return (compile_c(HOST, Path(directory) / "host", include),
            compile_c(Path(directory) / "bench.c", Path(directory) / "bench", include))
