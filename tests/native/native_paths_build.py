"""Compile native-paths' runtime C files (paths, parsing, operator) with a test harness
into a shared library in a temporary directory, for the ctypes tests of
test_native_paths.py, test_native_parse.py and test_native_operator.py."""

import ctypes
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUNTIME = ROOT / "fmu_src" / "cobotfmi" / "native" / "runtime"
HARNESS = Path(__file__).resolve().parent / "native_paths_harness.c"

#: The flags the runtime must compile warning-free with (-Werror makes a warning fail).
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off", "-fPIC"]

#: Operator variables, in the order of tests/data/value_references.json.
OPERATOR_REALS = ["speed", "ramp_low", "ramp_high", "ramp_peak_time", "ramp_end_time", "operator_speed"]
OPERATOR_STRINGS = ["profile", "table_times", "table_speeds"]


def compiler():
    """The C compiler (gcc or cc), or skip the test when there is none."""
    found = shutil.which("gcc") or shutil.which("cc")
    if found is None:
        pytest.skip("no C compiler (gcc or cc) on PATH: the native runtime cannot be compiled")
    return found


def operator_config(directory):
    """A config.h for the Operator role, as native-fmi's build generates one."""
    lines = ["#define MODEL_IDENTIFIER Operator", '#define INSTANTIATION_TOKEN "{test}"',
             "#define COBOT_ROLE_OPERATOR 1",
             f"#define NUMBER_OF_REALS {len(OPERATOR_REALS)}", "#define NUMBER_OF_INTEGERS 0",
             "#define NUMBER_OF_BOOLEANS 0", f"#define NUMBER_OF_STRINGS {len(OPERATOR_STRINGS)}"]
    lines += [f"#define VI_{name} {k}" for k, name in enumerate(OPERATOR_REALS)]
    lines += [f"#define VI_{name} {k}" for k, name in enumerate(OPERATOR_STRINGS)]
    path = Path(directory) / "config.h"
    path.write_text("\n".join(lines) + "\n")
    return path


def sources():
    return [RUNTIME / name for name in ("cobot_paths.c", "cobot_parse.c", "cobot_operator.c",
                                        "model_operator.c")] + [HARNESS]


def compile_library(directory):
    """Build libnativepaths.so in ``directory``; returns (ctypes.CDLL, path)."""
    cc = compiler()
    directory = Path(directory)
    operator_config(directory)
    target = directory / "libnativepaths.so"
    command = [cc, *CFLAGS, "-shared", f"-I{directory}", f"-I{RUNTIME}", "-o", str(target),
               *map(str, sources()), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 0 and not result.stderr, f"{' '.join(command)}\n{result.stderr}"
    return ctypes.CDLL(str(target)), target


def compile_driver(directory):
    """Build the harness as a program (its main runs every function once), for valgrind."""
    cc = compiler()
    directory = Path(directory)
    operator_config(directory)
    target = directory / "native_paths_driver"
    command = [cc, *[f for f in CFLAGS if f != "-fPIC"], "-g", "-DHARNESS_MAIN", f"-I{directory}",
               f"-I{RUNTIME}", "-o", str(target), *map(str, sources()), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 0 and not result.stderr, f"{' '.join(command)}\n{result.stderr}"
    return target
