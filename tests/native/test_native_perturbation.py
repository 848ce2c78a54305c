"""The native plant under plant perturbations (issue 12; docs/perturbations.md).

* Through the project's master, jib-line and scooter-helix with each perturbation
  (geometry error, sideslip, sensor noise) agree with the pythonfmu FMUs to 1e-9.
* The sensor noise is the pythonfmu plant's bit for bit, and an FMU state round trip
  (get, serialise, restore) reproduces it.
* Bad perturbation parameters are refused with fmi2Error and a message naming them.
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from cobotfmi.cosim import simulate_fmi
from cobotfmi.scenarios import SCENARIOS
from native_fmi_support import native_models  # noqa: F401  (session fixture)

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_perturbation import (MEASURED, NOISY_JIB, PERTURBATIONS, open_plant,  # noqa: E402
                               read, run_plant)

CASES = [(name, kind) for name in PERTURBATIONS for kind in PERTURBATIONS[name]]
COMPARED = ("R", "phi", "s_p", "steering_rate")
AGREEMENT = 1e-9


@pytest.mark.parametrize("name,kind", CASES, ids=[f"{n}-{k}" for n, k in CASES])
def test_native_agrees_with_pythonfmu_under_each_perturbation(native_models, models, name, kind):
    scenario = dataclasses.replace(SCENARIOS[name], duration=2.0,
                                   plant_perturbation=PERTURBATIONS[name][kind])
    native, python = simulate_fmi(scenario, native_models), simulate_fmi(scenario, models)
    assert len(native) == len(python)
    for column in COMPARED:
        values = (native[column], python[column]) if column == "s_p" else \
            (native.vector(column), python.vector(column))
        deviation = float(np.abs(values[0] - values[1]).max())
        assert deviation < AGREEMENT, f"{column}: {deviation:.3g}"


def test_native_noise_is_the_pythonfmu_noise_bit_for_bit(native_models, models, tmp_path):
    """A plant standing still (no speed, no steering): R and phi are constant, so the
    measured outputs of both backends hold the same noise bit for bit."""
    still = {**NOISY_JIB, "operator_speed": 0.0, "steering_rate[1]": 0.0}
    rows = []
    for directory, label in ((native_models, "native"), (models, "python")):
        slave, variables = open_plant(directory / "JibCobot.fmu", tmp_path / label, still)
        try:
            rows.append(np.vstack([read(slave, variables, MEASURED), run_plant(slave, variables, 200)]))
        finally:
            slave.terminate()
            slave.freeInstance()
    native, python = rows
    assert np.array_equal(native, python)
    assert np.all(native[:, 3:] != native[:, :3])  # every channel is noisy


def test_native_state_round_trip_reproduces_the_noise(native_models, tmp_path):
    slave, variables = open_plant(native_models / "JibCobot.fmu", tmp_path, NOISY_JIB)
    try:
        run_plant(slave, variables, 20)
        state = slave.serializeFMUstate(slave.getFMUstate())
        ahead = run_plant(slave, variables, 30, start=20)
        slave.setFMUstate(slave.deSerializeFMUstate(state))
        assert np.array_equal(run_plant(slave, variables, 30, start=20), ahead)
    finally:
        slave.terminate()
        slave.freeInstance()


@pytest.mark.parametrize("parameters", [{"sideslip[1]": 2.0}, {"noise_R[2]": -1e-3},
                                        {"noise_phi[1]": float("nan")}],
                         ids=["sideslip", "noise_R", "noise_phi"])
def test_native_plant_refuses_bad_perturbation_parameters(native_models, tmp_path, parameters):
    with pytest.raises(FMICallException):
        open_plant(native_models / "JibCobot.fmu", tmp_path, {**NOISY_JIB, **parameters})
