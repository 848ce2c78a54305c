"""A Controller FMU restored by fmi2SetFMUstate answers as it did when the state was taken.

A Jacobi master steps without setting new inputs: the controller's outputs are then those
for the inputs it predicts at the new time. Whether its outputs still wait for that
prediction, or for inputs the master set, is part of its state: right after
fmi2SetFMUstate its outputs are the ones read when the state was taken, and the steps
after it repeat the steps after the saved moment. Both backends, every controller FMU,
every mode.
"""

import math
import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from native_fmi_support import native_models  # noqa: F401  (session fixture)

CONTROLLERS = ["JibController", "ScooterController", "UnicycleController", "TwoWheelCartController"]
#: the controllers of a two-dimensional task, the only ones with walls
PLANAR = ("JibController", "UnicycleController")
#: per mode, the parameters and inputs set before initialisation (the task's first two
#: coordinates; a length unit of m for every built-in task)
MODES = {
    "path": {"path_type": "circle", "path_radius": 1.5, "R[1]": 1.4, "R[2]": 0.1, "operator_speed": 0.8},
    "free": {"mode": "free", "mass": 20.0, "damping": 2.0, "R[1]": 1.0, "operator_speed": 0.4,
             "operator_force[1]": 3.0, "operator_force[2]": 5.0},
    "walls": {"mode": "walls", "mass": 20.0, "damping": 2.0, "R[1]": 1.0, "operator_speed": 0.4,
              "operator_force[1]": 0.0, "operator_force[2]": 8.0,
              "walls": "line point 0 1.1 direction 1 0 free right"},
}
STEP = 0.01


def open_controller(directory, name, tmp_path, start):
    """An initialised controller FMU of ``directory`` with ``start`` set; (slave, variables)."""
    fmu = directory / f"{name}.fmu"
    description = read_model_description(str(fmu))
    unzipped = extract(str(fmu), str(tmp_path / f"{directory.name}-{name}"))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate()
    variables = {v.name: v for v in description.modelVariables}
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    for key, value in start.items():
        v = variables[key]
        if v.type == "String":
            slave.setString([v.valueReference], [value])
        else:
            slave.setReal([v.valueReference], [value])
    slave.exitInitializationMode()
    return slave, variables


def outputs(slave, variables):
    """Every output, read now, in declaration order (Real, Integer and Boolean)."""
    values = []
    for v in variables.values():
        if v.causality != "output":
            continue
        read = {"Real": slave.getReal, "Integer": slave.getInteger, "Boolean": slave.getBoolean}[v.type]
        values.append(float(read([v.valueReference])[0]))
    return np.array(values)


def steps(slave, variables, first, count):
    """``count`` steps without setting inputs, the outputs read after each."""
    rows = []
    for k in range(first, first + count):
        slave.doStep(currentCommunicationPoint=k * STEP, communicationStepSize=STEP)
        rows.append(outputs(slave, variables))
    return np.array(rows)


def backend_directory(request, backend):
    return request.getfixturevalue("models" if backend == "pythonfmu" else "native_models")


@pytest.mark.parametrize("mode", sorted(MODES))
@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("backend", ["pythonfmu", "native"])
def test_restored_controller_gives_the_outputs_of_the_saved_moment(request, tmp_path, backend, name, mode):
    """Save after steps with predicted inputs, step on, restore: the same outputs at once,
    and the same steps after them (through a serialised state too)."""
    if backend == "native" and shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the native FMUs cannot be built")
    if mode == "walls" and name not in PLANAR:
        pytest.skip("virtual walls need a two-dimensional task space")
    slave, variables = open_controller(backend_directory(request, backend), name, tmp_path, MODES[mode])
    try:
        steps(slave, variables, 0, 5)             # Jacobi: no inputs set, the prediction is used
        state = slave.getFMUstate()
        blob = slave.serializeFMUstate(state)
        saved = outputs(slave, variables)
        ahead = steps(slave, variables, 5, 5)
        assert np.all(np.isfinite(saved) | (saved == math.inf)), saved
        assert not np.array_equal(ahead[-1], saved), "the controller does not move: vacuous"
        for restore in (state, slave.deSerializeFMUstate(blob)):
            slave.setFMUstate(restore)
            restored = outputs(slave, variables)
            names = [v.name for v in variables.values() if v.causality == "output"]
            wrong = {n: (a, b) for n, a, b in zip(names, restored, saved) if not a == b}
            assert not wrong, f"outputs right after the restore differ (restored, saved): {wrong}"
            again = steps(slave, variables, 5, 5)
            assert np.array_equal(again, ahead), f"steps after the restore differ by {np.abs(again - ahead).max():.3g}"
        slave.freeFMUstate(state)
    finally:
        slave.terminate()
        slave.freeInstance()
