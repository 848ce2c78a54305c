"""The native FMUs: drop-in for the pythonfmu ones, self-contained, and right.

* Their modelDescription.xml equals the pythonfmu FMU's except for what must differ.
* Every one passes fmpy's validation, ships its sources (which fmpy's CMake build
  compiles), and its binary links only libc and libm and exports only fmi2*.
* Through the project's master, on every built-in scenario and the cart example, R,
  phi, s_p and the steering rates agree with the pythonfmu FMUs' to 1e-9 over the
  whole run, and stay within the project's 1e-3 of the reference simulator.
* They run in fmpy's simulate_fmu, in libcosim (an exported SSP) and in the C host of
  tests/c_host without any Python library on the search path.
"""

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cobotfmi.cobots import ARCHITECTURES
from cobotfmi.native.model_description import with_model_exchange
from cobotfmi.cosim import RECORDED, run_system, scenario_system, simulate_fmi
from cobotfmi.scenarios import PAPER_SCENARIOS, SCENARIOS
from cobotfmi.simulate import simulate_reference
from native_fmi_support import native_models  # noqa: F401  (session fixture)
from native_fmi_support import CART_FILE, NATIVE_FMUS, ROOT, load_cart

CART, CART_MODULE = load_cart()
#: FMU file name -> its architecture (the Cobot and Controller FMUs)
ARCHITECTURE_OF = {f"{a.name}{role}.fmu": a for a in [*ARCHITECTURES.values(), CART]
                   for role in ("Cobot", "Controller")}
#: every built-in scenario and the cart example's
ALL_SCENARIOS = {**SCENARIOS, **{f"cart:{k}": v for k, v in CART_MODULE.SCENARIOS.items()}}
#: the columns that must agree with the pythonfmu FMUs' to 1e-9
COMPARED = ("R", "phi", "s_p", "steering_rate")
AGREEMENT = 1e-9
BOUND = 1e-3  # the project's correctness bound at h = 1 ms, as tests/test_fmus.py

#: modelDescription attributes that may (must) differ from the pythonfmu FMU's
DIFFERING_ROOT_ATTRIBUTES = ("guid", "generationTool", "generationDateAndTime")
NATIVE_COSIMULATION = {"needsExecutionTool": "false", "canBeInstantiatedOnlyOncePerProcess": "false"}


def canonical(element, ignore=()):
    """(tag, attributes, text, children) of an XML tree, attributes in ``ignore`` dropped."""
    attributes = tuple(sorted((k, v) for k, v in element.attrib.items() if k not in ignore))
    return (element.tag, attributes, (element.text or "").strip(),
            tuple(canonical(child) for child in element))


def description_root(fmu):
    with zipfile.ZipFile(fmu) as archive:
        return ET.fromstring(archive.read("modelDescription.xml"))


# -- the FMU files -----------------------------------------------------------------------


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_native_fmu_passes_fmpy_validation(native_models, name):
    assert validate_fmu(str(native_models / name)) == []


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_model_description_differs_from_the_pythonfmu_one_only_where_it_must(native_models, models, name):
    native, python = description_root(native_models / name), description_root(models / name)
    native_cosim, python_cosim = native.find("CoSimulation"), python.find("CoSimulation")
    for attribute, value in NATIVE_COSIMULATION.items():
        assert native_cosim.get(attribute) == value, attribute
    assert native.get("guid") != python.get("guid")
    assert "native" in native.get("generationTool")
    if native.find("ModelExchange") is not None:   # the pythonfmu one's, with model exchange added
        role = "operator" if name == "Operator.fmu" else "cobot" if name.endswith("Cobot.fmu") else "controller"
        python = with_model_exchange(python, role, ARCHITECTURE_OF.get(name))
    for root in (native, python):
        for kind in ("CoSimulation", "ModelExchange"):
            element = root.find(kind)
            if element is None:
                continue
            element.attrib.update(NATIVE_COSIMULATION)
            for files in element.findall("SourceFiles"):
                element.remove(files)
    assert canonical(native, DIFFERING_ROOT_ATTRIBUTES) == canonical(python, DIFFERING_ROOT_ATTRIBUTES)


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_sources_are_shipped_and_listed(native_models, name):
    root = description_root(native_models / name)
    listed = [f.get("name") for f in root.findall("CoSimulation/SourceFiles/File")]
    with zipfile.ZipFile(native_models / name) as archive:
        shipped = {n[len("sources/"):] for n in archive.namelist() if n.startswith("sources/")}
        names = set(archive.namelist())
    assert listed and set(listed) <= shipped
    assert {"fmi2_functions.c", "model.h", "config.h", "model_variables.h", "fmi2Functions.h"} <= shipped
    assert f"binaries/linux64/{name[:-4]}.so" in names
    assert "documentation/index.html" in names
    assert not [n for n in names if n.endswith(".py")], "a native FMU ships Python files"


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_documentation_says_how_to_rebuild(native_models, name):
    with zipfile.ZipFile(native_models / name) as archive:
        text = archive.read("documentation/index.html").decode()
    assert "build_platform_binary" in text and "-std=c99" in text and "libm" in text


def extracted_binary(native_models, name, tmp_path):
    directory = Path(fmpy.extract(str(native_models / name), str(tmp_path / name[:-4])))
    return directory / "binaries" / "linux64" / f"{name[:-4]}.so"


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_binary_needs_only_libc_and_libm(native_models, name, tmp_path):
    if shutil.which("ldd") is None:
        pytest.skip("no ldd")
    output = subprocess.run(["ldd", str(extracted_binary(native_models, name, tmp_path))],
                            capture_output=True, text=True, check=True).stdout
    libraries = {line.split()[0] for line in output.splitlines() if line.strip()}
    allowed = re.compile(r"^(linux-vdso\.so\.1|libc\.so\.6|libm\.so\.6|/lib64/ld-linux-x86-64\.so\.2)$")
    assert libraries and all(allowed.match(lib) for lib in libraries), output
    assert "python" not in output


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_binary_exports_only_the_fmi2_functions(native_models, name, tmp_path):
    if shutil.which("nm") is None:
        pytest.skip("no nm")
    output = subprocess.run(["nm", "-D", "--defined-only", str(extracted_binary(native_models, name, tmp_path))],
                            capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in output.splitlines() if line.split()[1] in "TDBR"}
    assert exported and all(symbol.startswith("fmi2") for symbol in exported), sorted(exported)
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2SerializeFMUstate"} <= exported


# -- standalone, and rebuilt from its sources ----------------------------------------------


#: a short standalone run per role: start values, and what to compare
STANDALONE = {
    "Operator.fmu": {"profile": "ramp"},
    "JibCobot.fmu": {"steering_rate[1]": 0.3, "operator_speed": 1.0},
    "ScooterCobot.fmu": {"steering_rate[2]": -0.2, "operator_speed": 0.5, "substeps": 3},
    "JibController.fmu": {"path_type": "circle", "R[1]": 1.5, "operator_speed": 1.0},
    "UnicycleController.fmu": {"path_type": "spline", "path_waypoints": "2 0; 0 2; -2 0; 0 -2",
                               "path_closed": True, "R[1]": 2.5, "operator_speed": 1.0},
}


def standalone(fmu, start_values, **options):
    outputs = [v.name for v in read_model_description(str(fmu)).modelVariables
               if v.causality == "output" and v.type == "Real"]
    result = simulate_fmu(str(fmu), stop_time=0.5, step_size=0.001, output_interval=0.001,
                          start_values=start_values, output=outputs, **options)
    return result, outputs


@pytest.mark.parametrize("name", sorted(STANDALONE))
def test_fmpy_simulate_fmu_runs_it_standalone_like_the_pythonfmu_fmu(native_models, models, name):
    native, outputs = standalone(native_models / name, STANDALONE[name])
    python, _ = standalone(models / name, STANDALONE[name])
    assert len(native) == len(python) == 501
    for output in outputs:
        same = native[output] == python[output]  # equal infinities too (wall_distance without walls)
        deviation = np.abs(np.where(same, 0.0, native[output] - python[output])).max()
        assert deviation <= AGREEMENT, f"{name} {output}: {deviation:.3g}"


@pytest.mark.parametrize("name", ["Operator.fmu", "JibController.fmu", "ScooterCobot.fmu"])
def test_fmpy_cmake_build_of_the_sources_gives_a_working_binary(native_models, name, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("no cmake")
    from fmpy.build import build_platform_binary
    directory = Path(fmpy.extract(str(native_models / name), str(tmp_path / "unzipped")))
    binary = directory / "binaries" / "linux64" / f"{name[:-4]}.so"
    shipped = binary.read_bytes()
    binary.unlink()
    build_dir = tmp_path / "build"
    build_dir.mkdir()
    build_platform_binary(directory, build_dir)
    assert binary.is_file() and binary.read_bytes() != shipped
    rebuilt = tmp_path / name
    shutil.make_archive(str(rebuilt), "zip", directory)
    Path(f"{rebuilt}.zip").rename(rebuilt)
    start = STANDALONE.get(name, {})
    assert np.array_equal(np.array(standalone(rebuilt, start)[0].tolist()),
                          np.array(standalone(native_models / name, start)[0].tolist()))


# -- through the project's master ------------------------------------------------------------


@pytest.fixture(scope="module")
def master_runs(native_models, models):
    """Scenario -> (native result, pythonfmu result), the project's master at 1 ms."""
    return {}


def runs_of(master_runs, native_models, models, key):
    if key not in master_runs:
        scenario = ALL_SCENARIOS[key]
        master_runs[key] = (simulate_fmi(scenario, native_models), simulate_fmi(scenario, models))
    return master_runs[key]


@pytest.mark.parametrize("key", sorted(ALL_SCENARIOS))
def test_native_fmus_agree_with_the_pythonfmu_fmus_over_the_whole_run(master_runs, native_models, models, key):
    native, python = runs_of(master_runs, native_models, models, key)
    assert native.columns == python.columns
    assert np.array_equal(native.time, python.time)
    for base in COMPARED:
        columns = [c for c in native.columns if c == base or c.startswith(f"{base}[")]
        assert columns, base
        for column in columns:
            deviation = float(np.abs(native[column] - python[column]).max())
            assert deviation <= AGREEMENT, f"{key} {column}: native - pythonfmu = {deviation:.3g}"


@pytest.mark.parametrize("key", PAPER_SCENARIOS)
def test_native_fmus_stay_within_a_millimetre_of_the_reference(master_runs, native_models, models, key):
    native, _ = runs_of(master_runs, native_models, models, key)
    reference = simulate_reference(SCENARIOS[key])
    np.testing.assert_allclose(native.time, reference.time, atol=1e-9)
    deviation = np.abs(native.vector("R") - reference.vector("R")).max()
    assert deviation < BOUND, f"{key}: {deviation:.3g}"


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel"])
def test_reading_outputs_does_not_change_the_run(native_models, scheme):
    """Recording every step reads the controller's diagnostics (R_p, dR, ...) after its
    inputs are set, recording every 10 ms only then; the cobot's motion must be the same:
    the steering rates the plant holds are the ones the master read, as in the pythonfmu
    controller, not the last ones the controller computed."""
    scenario = SCENARIOS["jib-line"]
    every_step, sampled = (run_system(scenario_system(scenario, 0.001, interval, native_models),
                                      quiet=True, scheme=scheme) for interval in (0.001, 0.01))
    rows = np.searchsorted(every_step.time, sampled.time - 1e-12)
    for column in ("R[1]", "R[2]", "phi[1]", "steering_rate[1]", "s_p"):
        assert np.array_equal(every_step[column][rows], sampled[column]), column


# -- libcosim, through an exported SSP ------------------------------------------------------


@pytest.mark.skipif(__import__("importlib").util.find_spec("libcosimpy") is None, reason="no libcosimpy")
@pytest.mark.parametrize("key", PAPER_SCENARIOS)
def test_libcosim_runs_the_native_fmus_from_an_ssp(native_models, tmp_path, key):
    from cobotfmi.ssp import run_ssp, run_ssp_libcosim, write_ssp
    description = scenario_system(SCENARIOS[key], 0.001, 0.01, native_models)
    ssp = write_ssp(description, tmp_path / f"{key}-native.ssp", native_models)
    result = run_ssp_libcosim(ssp, output_interval=0.01, record=RECORDED)
    loop = run_ssp(ssp, "jacobi", output_interval=0.01, record=RECORDED)
    assert result.columns == loop.columns and np.array_equal(result.time, loop.time)
    deviation = max(float(np.abs(result[c] - loop[c]).max()) for c in result.columns if c != "time")
    assert deviation < AGREEMENT, f"libcosim differs from the Jacobi loop by {deviation:.3g}"
    reference = simulate_reference(SCENARIOS[key])
    assert np.abs(result.vector("R") - reference.vector("R")).max() < BOUND


# -- the C host, with no Python to be found -----------------------------------------------------


PROBE = r"""
#include <dlfcn.h>
#include <stdio.h>
int main(int argc, char **argv) {
    for (int i = 1; i < argc; i++) {
        if (dlopen(argv[i], RTLD_NOW) != NULL) { printf("found %s\n", argv[i]); return 1; }
    }
    return 0;
}
"""

#: where a loader or a Python installation keeps a libpython
LIBRARY_DIRECTORIES = ("/lib", "/lib64", "/usr/lib", "/usr/lib64", "/lib/x86_64-linux-gnu",
                       "/usr/lib/x86_64-linux-gnu", "/usr/local/lib", "/usr/local/lib64")


def python_libraries():
    """(every libpython file on this machine's library directories and the running
    Python's LIBDIR, resolved; the names a host could dlopen)."""
    import glob
    import sysconfig
    directories = set(LIBRARY_DIRECTORIES) | {sysconfig.get_config_var("LIBDIR") or "/"}
    files = {os.path.realpath(p) for d in directories for p in glob.glob(f"{d}/libpython*.so*")}
    names = {sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY"),
             f"libpython{sys.version_info.major}.{sys.version_info.minor}.so",
             f"libpython{sys.version_info.major}.so"} | {os.path.basename(p) for p in files}
    return sorted(f for f in files if os.path.isfile(f)), sorted(n for n in names if n)


def without_python(command, probe):
    """``command`` in a private mount namespace where every libpython is /dev/null, after
    ``probe`` proved there that none of their names can be dlopen'ed; environment without
    LD_PRELOAD, LD_LIBRARY_PATH, PYTHONPATH, PYTHONHOME."""
    import shlex
    files, names = python_libraries()
    hide = "".join(f"mount --bind /dev/null {shlex.quote(f)} && " for f in files)
    script = (f"{hide}{shlex.quote(str(probe))} {' '.join(shlex.quote(n) for n in names)} && "
              f"exec {' '.join(shlex.quote(str(c)) for c in command)}")
    return ["unshare", "--mount", "--propagation", "private", "sh", "-c", script]


def python_free_environment():
    drop = ("LD_PRELOAD", "LD_LIBRARY_PATH", "PYTHONPATH", "PYTHONHOME")
    environment = {k: v for k, v in os.environ.items() if k not in drop}
    environment["PATH"] = "/usr/bin:/bin"
    return environment


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    """(host, probe) compiled; skips where no private mount namespace can be made."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler")
    if shutil.which("unshare") is None or subprocess.run(
            ["unshare", "--mount", "true"], capture_output=True).returncode != 0:
        pytest.skip("cannot make a mount namespace (unshare --mount) to hide libpython")
    work = tmp_path_factory.mktemp("native_c_host")
    headers = Path(fmpy.__file__).parent / "c-code"
    host, probe = work / "host", work / "probe"
    (work / "probe.c").write_text(PROBE)
    for output, source in ((host, ROOT / "tests" / "c_host" / "host.c"), (probe, work / "probe.c")):
        subprocess.run([compiler, "-std=c99", "-O2", f"-I{headers}", "-o", str(output), str(source), "-ldl"],
                       check=True, capture_output=True)
    return host, probe


def test_the_probe_finds_libpython_outside_the_namespace(c_host):
    """The probe can fail: without the namespace it finds this machine's libpython."""
    files, names = python_libraries()
    if not files:
        pytest.skip("this machine has no libpython to hide")
    found = subprocess.run([str(c_host[1]), *names], capture_output=True, text=True,
                           env={**os.environ, "LD_LIBRARY_PATH": os.path.dirname(files[0])})
    assert found.returncode == 1 and "found libpython" in found.stdout


@pytest.mark.parametrize("key", ["jib-line", "scooter-helix", "unicycle-spline"])
def test_c_host_runs_the_native_fmus_where_no_libpython_can_be_found(native_models, c_host, tmp_path, key):
    from cobotfmi.cosim import run_system
    from test_c_host import host_configuration
    host, probe = c_host
    description = scenario_system(SCENARIOS[key], 0.001, None, native_models)
    config = tmp_path / "host.cfg"
    config.write_text(host_configuration(description, tmp_path))
    process = subprocess.run(without_python([host, config], probe), capture_output=True, text=True,
                             cwd=tmp_path, env=python_free_environment(), timeout=300)
    assert "found libpython" not in process.stdout, "the namespace did not hide every libpython"
    assert process.returncode == 0, process.stdout[-2000:] + process.stderr[-3000:]
    assert process.stderr == ""
    master = run_system(description, quiet=True)
    data = np.loadtxt(tmp_path / "host.csv", delimiter=",", skiprows=1, ndmin=2)
    assert data.shape == master.data.shape
    deviation = np.abs(data - master.data).max()
    assert deviation <= 1e-12, f"the C host differs from the project master by {deviation:.3g}"


# -- the command line ----------------------------------------------------------------------------


def cli(*args, cwd, env=None):
    return subprocess.run([sys.executable, "-m", "cobotfmi.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=900)


def test_cart_declared_in_a_file_is_built_natively_by_path_and_runs(tmp_path):
    models = tmp_path / "native"
    scenario = next(iter(CART_MODULE.SCENARIOS))
    process = cli("run", f"{CART_FILE}:{scenario}", "--backend", "native", "--models", str(models),
                  "--out", str(tmp_path / "results"), "--no-figures", "--quiet", cwd=tmp_path)
    assert process.returncode == 0, process.stderr[-3000:]
    assert sorted(p.name for p in models.iterdir()) == ["Operator.fmu", "TwoWheelCartCobot.fmu",
                                                         "TwoWheelCartController.fmu"]
    assert "fmi engine" in process.stdout
    data = np.genfromtxt(tmp_path / "results" / f"{scenario}.csv", delimiter=",", names=True)
    assert data["path_distance"][-1] < 1e-3
    stamps = {p.name: p.stat().st_mtime_ns for p in models.iterdir()}
    again = cli("run", f"{CART_FILE}:{scenario}", "--backend", "native", "--models", str(models),
                "--out", str(tmp_path / "results"), "--no-figures", "--quiet", cwd=tmp_path)
    assert again.returncode == 0 and "built" not in again.stderr
    assert stamps == {p.name: p.stat().st_mtime_ns for p in models.iterdir()}, "current FMUs rebuilt"


def test_stale_native_fmu_is_rebuilt(native_models, tmp_path):
    from cobotfmi.cobots import JIB
    from cobotfmi.native import ensure_native_fmus, native_fmu_is_current
    for name in ("Operator.fmu", "JibCobot.fmu", "JibController.fmu"):
        shutil.copy(native_models / name, tmp_path / name)
    assert native_fmu_is_current(tmp_path / "JibCobot.fmu", "cobot", JIB)
    with zipfile.ZipFile(native_models / "JibCobot.fmu") as source, \
            zipfile.ZipFile(tmp_path / "JibCobot.fmu", "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb'guid="[^"]+"', b'guid="{0-stale}"', data)
            target.writestr(item, data)
    assert not native_fmu_is_current(tmp_path / "JibCobot.fmu", "cobot", JIB)
    built = ensure_native_fmus([JIB], tmp_path)
    assert [p.name for p in built] == ["JibCobot.fmu"]
    assert native_fmu_is_current(tmp_path / "JibCobot.fmu", "cobot", JIB)


def test_build_without_a_c_compiler_says_so(tmp_path):
    environment = {**os.environ, "PATH": str(tmp_path), "CC": ""}
    process = subprocess.run([sys.executable, "-m", "cobotfmi.cli", "build", "--backend", "native", "--out",
                              str(tmp_path / "out")], capture_output=True, text=True, env=environment,
                             timeout=300)
    assert process.returncode == 2
    assert "no C compiler found" in process.stderr and "install gcc" in process.stderr, process.stderr
    assert "Traceback" not in process.stderr


def test_build_and_run_choose_the_native_backend_and_its_directory(monkeypatch, tmp_path):
    """``build --backend native`` and ``python build.py --backend native`` go to the native
    build, into models/native by default; ``run --backend native`` ensures native FMUs."""
    import cobotfmi.native
    from cobotfmi.cli import main
    calls = []
    monkeypatch.setattr(cobotfmi.native, "build_native_all",
                        lambda out, architectures, progress=None, platforms="host":
                        calls.append((out, architectures, platforms)) or [])
    monkeypatch.chdir(tmp_path)
    assert main(["build", "--backend", "native"]) == 0
    assert main(["build", "--backend", "native", "--out", "elsewhere", "--architecture", str(CART_FILE)]) == 0
    assert [out for out, _, _ in calls] == ["models/native", "elsewhere"]
    assert [platforms for _, _, platforms in calls] == ["host", "host"]
    assert "TwoWheelCart" in [a.name for a in calls[1][1]]
    script = subprocess.run([sys.executable, str(ROOT / "build.py"), "--help"], capture_output=True, text=True)
    assert "--backend {pythonfmu,native}" in script.stdout
    ensured = []
    monkeypatch.setattr("cobotfmi.backends.ensure_native_fmus",
                        lambda architectures, out, progress=None: ensured.append((list(architectures), out)))
    monkeypatch.setattr("cobotfmi.cosim.simulate_fmi", lambda *a, **k: (_ for _ in ()).throw(
        FileNotFoundError("stop here")))
    assert main(["run", "jib-line", "--backend", "native", "--no-figures"]) == 2
    assert [(a[0].name, out) for a, out in ensured] == [("Jib", "models/native")]
