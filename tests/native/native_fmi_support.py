"""Helpers shared by the native-FMU tests (tests/native/test_native_*.py of native-fmi)."""

import json
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CART_FILE = ROOT / "examples" / "two_wheel_cart.py"
HARNESS = Path(__file__).with_name("native_harness.py")

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3

#: Every native FMU file name of the session build (tests/native/conftest.py).
NATIVE_FMUS = ["Operator.fmu", "JibCobot.fmu", "JibController.fmu", "ScooterCobot.fmu",
               "ScooterController.fmu", "UnicycleCobot.fmu", "UnicycleController.fmu",
               "TwoWheelCartCobot.fmu", "TwoWheelCartController.fmu"]


def load_cart():
    """(architecture, module) of the example cart."""
    from cobotfmi.architecture import load_architecture
    return load_architecture(CART_FILE)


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
