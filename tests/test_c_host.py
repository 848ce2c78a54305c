"""The FMUs in a non-Python host: the minimal C master of ``tests/c_host/host.c``.

The test compiles the host with the system's C compiler against the FMI 2.0 headers
that fmpy ships, extracts the jib-line FMUs, writes the host's configuration (the
parameter values of :func:`cobotfmi.cosim.scenario_system`, the connections and the
recorded variables as value references, in the project engine's component order)
and runs it with the Python shared library preloaded.  Its CSV must equal the
project engine's results: both move the same doubles between the same FMU calls in
the same order, so the expected difference is exactly 0 (asserted to 1e-12).
"""

import os
import shutil
import subprocess
import sysconfig
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

from cobotfmi.cosim import scenario_system
from cobotfmi.cosim import System, run_system
from cobotfmi.scenarios import SCENARIOS

HOST_SOURCE = Path(__file__).parent / "c_host" / "host.c"
FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"
TYPE_CODES = {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B", "String": "S"}
SCENARIO = "jib-line"


def python_shared_library():
    """Path of the running Python's shared library (what a non-Python host must preload)."""
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    path = Path(sysconfig.get_config_var("LIBDIR")) / name
    return path if path.exists() else None




@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """(executable, compiler stderr) of the C host, built with -Wall -Wextra."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler (gcc) on this machine")
    executable = tmp_path_factory.mktemp("c_host") / "host"
    process = subprocess.run(
        [compiler, "-std=c99", "-O2", "-Wall", "-Wextra", f"-I{FMI_HEADERS}", "-o", str(executable),
         str(HOST_SOURCE), "-ldl"], capture_output=True, text=True)
    assert process.returncode == 0, f"compiling {HOST_SOURCE.name} failed:\n{process.stderr}"
    return executable, process.stderr


def host_configuration(description, work):
    """The host's configuration text for a system description; FMUs extracted under ``work``."""
    system = System.from_description(description)
    lines = [f"step_size {description.step_size!r}", f"start_time {description.start_time!r}",
             f"stop_time {description.stop_time!r}", f"record_every {system.record_every}",
             f"csv {work / 'host.csv'}", f"log {work / 'fmu.log'}"]
    variables = {}
    for name in system.order:
        path = system.fmu_paths[name]
        model = read_model_description(str(path))
        variables[name] = {v.name: v for v in model.modelVariables}
        unzipped = fmpy.extract(str(path), str(work / name))
        lines.append(f"component {name} {unzipped} {model.coSimulation.modelIdentifier} {model.guid}")
    for name in system.order:
        for key, value in description.components[name].parameters.items():
            items = ([(f"{key}[{i}]", v) for i, v in enumerate(value, start=1)]
                     if isinstance(value, (list, tuple)) else [(key, value)])
            for scalar, item in items:
                variable = variables[name][scalar]
                code = TYPE_CODES[variable.type]
                text = {"R": lambda v: repr(float(v)), "I": lambda v: str(int(v)),
                        "B": lambda v: "true" if v else "false", "S": str}[code](item)
                lines.append(f"param {name} {code} {variable.valueReference} {text}")
    for connection in system.connections:
        source, _, target = connection.partition(" -> ")
        (a, x), (b, y) = source.split(".", 1), target.split(".", 1)
        lines.append(f"connect {a} {variables[a][x].valueReference} {b} {variables[b][y].valueReference}")
    for column in system.columns[1:]:
        component, variable = system.variables[column].split(".", 1)
        lines.append(f"record {column} {component} {variables[component][variable].valueReference}")
    return "\n".join(lines) + "\n"


def run_host(executable, config, cwd, preload=True):
    environment = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    if preload:
        environment["LD_PRELOAD"] = str(python_shared_library())
    return subprocess.run([str(executable), str(config)], capture_output=True, text=True, cwd=cwd,
                          env=environment, timeout=300)


@pytest.fixture(scope="module")
def host_run(compiled, fmus, tmp_path_factory):
    """The C host's run of jib-line, and the project engine's run of the same system."""
    if python_shared_library() is None:
        pytest.skip("this Python has no shared library (built without --enable-shared)")
    work = tmp_path_factory.mktemp("c_host_run")
    description = scenario_system(SCENARIOS[SCENARIO], 0.001, None, fmus)
    config = work / "host.cfg"
    config.write_text(host_configuration(description, work))
    process = run_host(compiled[0], config, work)
    master = run_system(description, quiet=True)
    return process, work, master, config


def test_host_compiles_without_warnings(compiled):
    assert compiled[1].strip() == "", compiled[1]


def test_host_exits_with_status_0(host_run):
    process = host_run[0]
    assert process.returncode == 0, (
        f"the C host ended with status {process.returncode}; stderr:\n{process.stderr[-3000:]}")


def test_host_prints_nothing_on_stderr(host_run):
    assert host_run[0].stderr == ""


def test_host_terminates_and_frees_every_instance_in_reverse_order(host_run):
    lines = [line for line in host_run[0].stdout.splitlines() if line.startswith("host: fmi2")]
    expected = []
    for name in ("controller", "plant", "operator"):
        expected += [f"host: fmi2Terminate({name}) = 0", f"host: fmi2FreeInstance({name})"]
    assert lines == expected


def test_host_results_match_the_project_master(host_run):
    process, work, master, _ = host_run
    assert process.returncode == 0, process.stderr
    with open(work / "host.csv") as handle:
        header = handle.readline().strip().split(",")
    data = np.loadtxt(work / "host.csv", delimiter=",", skiprows=1, ndmin=2)
    assert header == master.columns
    assert data.shape == master.data.shape
    deviation = np.abs(data - master.data).max()
    assert deviation <= 1e-12, f"the C host differs from the project engine by {deviation:.3g}"


def test_host_writes_no_fmu_errors_to_its_log(host_run):
    log = (host_run[1] / "fmu.log").read_text()
    assert "status=3" not in log and "status=4" not in log, log[-2000:]


def test_host_without_the_python_library_preloaded_fails_to_load_the_fmu(host_run, compiled):
    """Documents the requirement: pythonfmu's binary does not link libpython itself."""
    _, work, _, config = host_run
    other = work / "no-preload.cfg"
    other.write_text(config.read_text().replace(str(work / "host.csv"), str(work / "no-preload.csv"))
                     .replace(str(work / "fmu.log"), str(work / "no-preload.log")))
    process = run_host(compiled[0], other, work, preload=False)
    assert process.returncode == 1
    assert "cannot load" in process.stderr and "undefined symbol: _Py" in process.stderr, process.stderr
