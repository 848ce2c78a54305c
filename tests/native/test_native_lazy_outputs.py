"""The native controller's lazy outputs after a step (model_controller.c, OUTPUTS_AFTER_STEP).

fmi2DoStep leaves the outputs of the predicted state (the Jacobi prediction) owed; they
are computed by the first get after the step, or by the next step when nothing was read,
and dropped when new inputs come first. Whatever the master's order of calls, the values
it reads must be those the eager scheme gave: checked here between instances of the same
FMU driven in different orders, bit for bit.
"""

import fmpy
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from native_fmi_support import native_models  # noqa: F401  (session fixture)

H = 0.001
#: a jib controller on a circle, with the inputs its plant would give, and a helix scooter
#: (its closest-point search starts from the last one, which the lazy scheme must keep)
CASES = {
    "JibController.fmu": {"path_type": "circle", "R[1]": 1.5, "operator_speed": 1.0},
    "ScooterController.fmu": {"path_type": "helix", "path_radius": 1.0, "R[1]": 1.1, "R[2]": 0.05,
                              "operator_speed": 0.5},
}


class Controller:
    """One instance of a native controller FMU, initialised from the case's start values."""

    def __init__(self, fmu, unzipped, values, name):
        model = read_model_description(str(fmu))
        self.variables = {v.name: v for v in model.modelVariables}
        self.outputs = [v.valueReference for v in model.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.inputs = {v.name: v.valueReference for v in model.modelVariables if v.causality == "input"}
        self.fmu = FMU2Slave(guid=model.guid, unzipDirectory=unzipped,
                             modelIdentifier=model.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for key, value in values.items():
            vr = [self.variables[key].valueReference]
            if isinstance(value, str):
                self.fmu.setString(vr, [value])
            else:
                self.fmu.setReal(vr, [value])
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def read(self):
        return self.fmu.getReal(self.outputs)

    def step(self):
        self.fmu.doStep(self.t, H)   # fmpy raises on an error status
        self.t += H

    def set_inputs(self, shift):
        names = sorted(self.inputs)
        values = self.fmu.getReal([self.inputs[n] for n in names])
        self.fmu.setReal([self.inputs[n] for n in names], [v + shift for v in values])

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(params=sorted(CASES))
def pair(request, native_models, tmp_path):  # noqa: F811
    fmu = native_models / request.param
    unzipped = fmpy.extract(str(fmu), str(tmp_path / "unzipped"))
    made = [Controller(fmu, unzipped, CASES[request.param], f"c{k}") for k in range(2)]
    yield made
    for c in made:
        c.free()


def test_outputs_after_a_step_are_the_prediction_and_change(pair):
    a, _ = pair
    before = a.read()
    a.step()
    after = a.read()
    assert after != before, "the outputs read after a step did not move to the predicted state"
    assert a.read() == after, "a second get recomputed different outputs"


def test_stepping_without_reads_gives_what_reading_every_step_gives(pair):
    """The prediction computed by fmi2DoStep (nothing read) equals the one a get computes."""
    a, b = pair
    for _ in range(5):
        a.step()
        a.read()
        b.step()
    assert b.read() == a.read()
    a.step()
    b.step()
    assert b.read() == a.read()


def test_new_inputs_after_a_step_replace_the_owed_prediction(pair):
    """Inputs set after a step: the outputs are for them, whether or not the prediction
    was read in between, and so is the next step."""
    a, b = pair
    a.step()
    b.step()
    b.read()   # b computes the prediction, a does not
    a.set_inputs(1e-3)
    b.set_inputs(1e-3)
    assert a.read() == b.read()
    a.step()
    b.step()
    assert a.read() == b.read()


def test_fmu_state_taken_with_the_prediction_owed_restores_it(pair):
    a, b = pair
    a.step()
    state = a.fmu.getFMUState()   # outputs owed: not yet computed
    expected = a.read()
    blob = a.fmu.serializeFMUState(state)
    a.fmu.freeFMUState(state)
    a.step()
    restored = b.fmu.deserializeFMUState(blob)
    b.fmu.setFMUState(restored)
    b.fmu.freeFMUState(restored)
    b.t = H
    assert b.read() == expected
    b.step()
    assert b.read() == a.read()


def test_a_jacobi_loop_through_fmu_states_with_the_prediction_owed(pair):
    """Jacobi: read all outputs, set the inputs, step. Taking and restoring an FMU state
    right after every step (outputs owed) must not change what the master reads."""
    a, b = pair
    for _ in range(4):
        a.step()
        b.step()
        state = b.fmu.getFMUState()
        b.fmu.setFMUState(state)
        b.fmu.freeFMUState(state)
        outputs = a.read()
        assert b.read() == outputs
        a.set_inputs(1e-4)
        b.set_inputs(1e-4)
        assert a.read() != outputs, "after new inputs the outputs are still the prediction's"
        b.read()
