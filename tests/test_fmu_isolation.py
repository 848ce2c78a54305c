"""The FMUs carry everything they need: they run where only fmpy and numpy are installed.

A virtual environment without pip gets, through a .pth file, a directory that holds
only fmpy (with the packages fmpy itself imports: attrs, lxml), numpy and numpy.libs.
There, a bare fmpy loop (tests/isolated/run_jib_line.py, which imports nothing of this
project) runs jib-line through the FMUs; the result must equal the project's master
bit for bit, and no scipy, sympy, python-control or cobotfmi module may be loaded.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cobotfmi.cosim import scenario_system
from cobotfmi.cosim import run_system
from cobotfmi.scenarios import SCENARIOS

from conftest import ROOT

ALLOWED = ("fmpy", "numpy", "numpy.libs", "attrs", "attr", "lxml")


def _installed_location(name):
    """The directory a top-level package is imported from (or, for a data directory
    such as numpy.libs, where it lies beside numpy), or None."""
    import importlib.util
    if name.endswith(".libs"):
        owner = importlib.util.find_spec(name.split(".")[0])
        candidate = Path(owner.origin).parent.parent / name
        return candidate if candidate.exists() else None
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0])


@pytest.fixture(scope="module")
def bare_python(tmp_path_factory):
    """A Python that can import only fmpy (and its own dependencies) and numpy."""
    root = tmp_path_factory.mktemp("bare")
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root / "venv")], check=True)
    packages = root / "packages"
    packages.mkdir()
    for name in ALLOWED:
        location = _installed_location(name)
        if location is not None:
            (packages / name).symlink_to(location)
    python = root / "venv" / "bin" / "python"
    venv_site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip()
    Path(venv_site, "only_fmpy_and_numpy.pth").write_text(str(packages) + "\n")
    probe = subprocess.run([str(python), "-c", "import scipy"], capture_output=True, text=True, cwd=root)
    assert probe.returncode != 0, "scipy must not be importable in the bare environment"
    return python


def test_jib_line_runs_in_a_python_with_only_fmpy_and_numpy(bare_python, tmp_path, request):
    models = request.getfixturevalue("models")
    scenario = SCENARIOS["jib-line"]
    steps = 2000
    system = scenario_system(scenario, models_dir=models)
    setup = {"step_size": system.step_size, "steps": steps,
             "components": {name: {"fmu": str(models / c.fmu), "parameters": c.parameters}
                            for name, c in system.components.items()}}
    (tmp_path / "setup.json").write_text(json.dumps(setup))
    script = tmp_path / "run_jib_line.py"  # outside the working tree, so that is not on sys.path
    script.write_text((ROOT / "tests" / "isolated" / "run_jib_line.py").read_text())
    completed = subprocess.run(
        [str(bare_python), str(script),
         str(tmp_path / "setup.json"), str(tmp_path / "result.json")],
        capture_output=True, text=True, cwd=tmp_path, timeout=300, env={"PATH": "/usr/bin:/bin"})
    assert completed.returncode == 0, completed.stderr[-3000:]
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["heavy_modules"] == []
    assert not any(str(ROOT) in p for p in result["sys_path"])
    system.stop_time = steps * system.step_size
    reference = run_system(system, quiet=True, models_dir=models)
    np.testing.assert_array_equal(result["R"], [reference["R[1]"][-1], reference["R[2]"][-1]])
