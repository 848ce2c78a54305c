"""The command line starts at once: ``cobot-fmi --help`` and ``cobot-fmi list`` load
none of the heavy packages (checked through ``sys.modules`` in a fresh interpreter, not
by timing: the time is measured in benchmarks/bench_cli_startup.py), and a Ctrl-C while
a command is still importing what it needs ends with exit status 130 and one line."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Packages (and project modules) that neither ``--help`` nor ``list`` needs.
HEAVY = ("scipy", "control", "matplotlib", "fmpy", "dask", "distributed", "pyarrow", "pandas",
         "pythonfmu", "cobotfmi.analysis", "cobotfmi.design", "cobotfmi.plots", "cobotfmi.cosim.engine",
         "cobotfmi.study", "cobotfmi.simulate")

_PROBE = """
import contextlib, io, json, sys
stage = sys.argv[1]
import cobotfmi.cli as cli
if stage != "import":
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            cli.main([stage])
        except SystemExit:
            pass
print(json.dumps(sorted(sys.modules)))
"""


def _environment():
    environment = dict(os.environ)
    environment["PYTHONPATH"] = os.pathsep.join([str(ROOT / "fmu_src"), environment.get("PYTHONPATH", "")])
    return environment


def loaded_modules(stage):
    """The modules a fresh interpreter holds after importing cobotfmi.cli and running ``stage``."""
    process = subprocess.run([sys.executable, "-c", _PROBE, stage], capture_output=True, text=True,
                             env=_environment(), timeout=300)
    assert process.returncode == 0, process.stderr
    return json.loads(process.stdout.splitlines()[-1])


def heavy_in(modules, heavy=HEAVY):
    return sorted({name for name in modules for package in heavy
                   if name == package or name.startswith(package + ".")})


def test_importing_the_cli_loads_no_library():
    """``import cobotfmi.cli`` loads neither numpy nor sympy, let alone the heavy ones."""
    modules = loaded_modules("import")
    assert heavy_in(modules, HEAVY + ("numpy", "sympy")) == []


def test_help_loads_no_library():
    modules = loaded_modules("--help")
    assert heavy_in(modules, HEAVY + ("numpy", "sympy")) == []


def test_list_loads_none_of_the_heavy_packages():
    """``list`` needs the declared cobots (sympy, numpy) and nothing of the engine or the
    analysis."""
    modules = loaded_modules("list")
    assert "cobotfmi.scenarios" in modules  # it did list them
    assert heavy_in(modules) == []


def test_ctrl_c_during_start_up_exits_130_with_one_line(tmp_path):
    """SIGINT while ``run`` is still importing what it needs (the signal is sent once
    numpy is in; sympy, fmpy, scipy and the reference simulator are still to come): exit
    status 130, one line on stderr, no traceback."""
    command = [sys.executable, "-X", "importtime", "-m", "cobotfmi.cli", "run", "jib-line",
               "--engine", "reference", "--no-figures", "--quiet", "--out", str(tmp_path)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=_environment(), cwd=tmp_path)
    lines = []
    deadline = time.monotonic() + 240
    try:
        for line in process.stderr:  # -X importtime: one line as each import finishes
            lines.append(line)
            if line.rsplit("|", 1)[-1].strip() == "numpy" or time.monotonic() > deadline:
                break
        process.send_signal(signal.SIGINT)
        _, rest = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    lines.extend(rest.splitlines(keepends=True))
    messages = [line.rstrip("\n") for line in lines if not line.startswith("import time:")]
    imported = {line.rsplit("|", 1)[-1].strip() for line in lines if line.startswith("import time:")}
    assert "cobotfmi.simulate" not in imported, "the signal came after start-up: the test proves nothing"
    assert process.returncode == 130, (process.returncode, messages)
    assert messages == ["cobot-fmi: run: interrupted by SIGINT"], messages
