"""Helpers and the session build shared by the native-FMU tests of native-fmi
(tests/native/test_native_fmus.py, test_native_misuse.py, test_native_state.py).

``native_models`` holds ``Operator.fmu`` and the Cobot and Controller FMUs of every
built-in architecture and of the example cart, built once per test session with
:func:`cobotfmi.native.build_native_all` into a session tmp dir. It is a fixture
here, imported by each test module, rather than in a conftest.py of tests/native/: a
second ``conftest`` module would shadow tests/conftest.py, which tests import by name
(``from conftest import ...``). Importing the fixture into several modules gives one
fixture definition per module; the build itself is made once per run
(tests/shared_builds.py). The pythonfmu FMUs of the same run are tests/conftest.py's
``models``.
"""

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CART_FILE = ROOT / "examples" / "two_wheel_cart.py"
HARNESS = Path(__file__).with_name("native_harness.py")

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3

#: Every native FMU file name of the session build (native_models).
NATIVE_FMUS = ["Operator.fmu", "JibCobot.fmu", "JibController.fmu", "ScooterCobot.fmu",
               "ScooterController.fmu", "UnicycleCobot.fmu", "UnicycleController.fmu",
               "TwoWheelCartCobot.fmu", "TwoWheelCartController.fmu"]


def load_cart():
    """(architecture, module) of the example cart."""
    from cobotfmi.architecture import load_architecture
    return load_architecture(CART_FILE)


@pytest.fixture(scope="session")
def native_models(tmp_path_factory):
    """Every native FMU of the project and of the example cart, built once per test run
    and shared by the run's workers (tests/shared_builds.py)."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the native FMUs cannot be built")
    from cobotfmi.cobots import ARCHITECTURES
    from cobotfmi.native import build_native_all
    from shared_builds import shared_directory
    return shared_directory(tmp_path_factory, "native_models", lambda directory: build_native_all(
        directory, list(ARCHITECTURES.values()) + [load_cart()[0]], progress=None))


def drive(fmu, tmp_path, actions, timeout=120):
    """Run ``actions`` on ``fmu`` in a separate Python process (native_harness.py).

    Returns one report per action ({action, status, value, log}); fails the test with
    the process's output if the process crashed or did not run every action.
    """
    spec = {"fmu": str(fmu), "unzip": str(tmp_path / f"unzipped-{Path(fmu).stem}"),
            "actions": actions}
    process = subprocess.run([sys.executable, str(HARNESS), json.dumps(spec)], capture_output=True,
                             text=True, timeout=timeout)
    reports = [json.loads(line) for line in process.stdout.splitlines() if line.startswith("{")]
    done = [r["action"][0] for r in reports]
    code = process.returncode
    how = f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"
    assert code == 0, f"the host process died ({how}) after {done}; stderr:\n{process.stderr[-2000:]}"
    assert len(reports) == len(actions), f"only {done} of {actions} ran; stderr:\n{process.stderr[-2000:]}"
    return reports


def errors_in(report):
    """The fmi2Error log messages delivered during one action."""
    return [text for status, text in report["log"] if status == ERROR]
