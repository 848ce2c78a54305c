"""A '%' in an FMU log message reaches the host once, on both backends.

The FMI 2.0 logger's message is a printf format (the callback is variadic), so both
backends hand a text on with each '%' doubled, exactly once: a host that formats the
message, as fmpy's logger proxy (which the project's engine installs) and the FMI
Library do, prints the text as it was; a bare ctypes callback sees the format itself.
Runs in a separate process: fmpy's proxy keeps one process-wide logger.
"""

import json
import shutil
import subprocess
import sys

import pytest

from native_fmi_support import native_models  # noqa: F401  (session fixture)

HOST = r'''
import ctypes, json, sys
import fmpy
from fmpy import read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy

fmu, unzip, proxy = sys.argv[1], sys.argv[2], sys.argv[3] == "proxy"
model = read_model_description(fmu)
messages = []
def logger(environment, instance, status, category, message):
    messages.append(message.decode())
callbacks = fmi2CallbackFunctions()
callbacks.logger = fmi2CallbackLoggerTYPE(logger)
callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
if proxy:
    addLoggerProxy(ctypes.byref(callbacks))
slave = FMU2Slave(guid=model.guid, unzipDirectory=fmpy.extract(fmu, unzip),
                  modelIdentifier=model.coSimulation.modelIdentifier, instanceName="percent")
slave.instantiate(callbacks=callbacks, loggingOn=True)
profile = next(v.valueReference for v in model.modelVariables if v.name == "profile")
slave.setupExperiment(startTime=0.0)
slave.setString([profile], ["jog%%%"])
try:
    slave.enterInitializationMode()
    slave.exitInitializationMode()
except Exception:
    pass
slave.freeInstance()
print(json.dumps([m for m in messages if "jog" in m]))
'''


def received(fmu, tmp_path, how):
    process = subprocess.run([sys.executable, "-c", HOST, str(fmu), str(tmp_path / how), how],
                             capture_output=True, text=True, timeout=120)
    assert process.returncode == 0, process.stderr[-2000:]
    return json.loads(process.stdout.splitlines()[-1])


@pytest.mark.parametrize("backend", ["pythonfmu", "native"])
def test_percent_signs_arrive_once(request, tmp_path, backend):
    if backend == "native" and shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the native FMUs cannot be built")
    fmu = request.getfixturevalue("models" if backend == "pythonfmu" else "native_models") / "Operator.fmu"
    formatted = received(fmu, tmp_path, "proxy")
    assert formatted and all("profile = 'jog%%%'" in m for m in formatted), formatted
    raw = received(fmu, tmp_path, "raw")
    assert raw and all("profile = 'jog%%%%%%'" in m for m in raw), raw   # the printf format, once doubled
