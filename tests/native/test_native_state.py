"""FMU state and instance life cycle of the native FMUs.

The life-cycle and state tests of the pythonfmu FMUs (tests/test_fmu_state.py:
rollback and serialisation round trips bit for bit, restoring into fresh, initialised
and differently parametrised instances, interleaved instances, fmi2Reset, new
instances after fmi2FreeInstance) run here unchanged on the native FMUs: this module
binds their ``fmus`` fixture to the native session build. Then what only a native FMU
promises: the state covers the whole FMU (phase, time, every variable, the model's
own state), fmi2GetFMUstate into an existing state reuses it, and deserialisation
rejects bytes of another FMU, of another format version, truncated or corrupted,
with fmi2Error (in a subprocess, native_harness.py).
"""

from pathlib import Path

import pytest

from cobotfmi.cosim import Engine, SimulationError

import test_fmu_state as python_state
from native_fmi_support import native_models  # noqa: F401  (session fixture)
from native_fmi_support import ERROR, OK, drive, errors_in
from test_fmu_state import (FMU_NAMES, description, rows_after, run,  # noqa: F401  (fixture)
                            test_every_fmu_declares_fmu_state_support,
                            test_interleaved_instances_of_the_same_fmus_match_separate_runs,
                            test_interleaved_scenarios_of_different_cobots_do_not_interfere,
                            test_new_instances_after_free_give_identical_results,
                            test_reset_then_rerun_gives_identical_results,
                            test_rollback_repeats_the_same_steps_bit_for_bit,
                            test_scenarios_run_one_after_another_do_not_interfere,
                            test_serialize_deserialize_round_trip_repeats_the_same_steps,
                            test_state_restored_into_other_instances_continues_identically,
                            test_stepping_one_step_at_a_time_reproduces_one_run)

assert python_state.FMU_NAMES == FMU_NAMES


@pytest.fixture
def fmus(native_models):
    """The native session build, for the tests imported from tests/test_fmu_state.py."""
    return native_models


def test_restoring_a_state_saved_before_an_error_clears_the_error(fmus):
    """An invalid parameter put the controller into the error phase; the state saved
    by another system's controller before brings it back, and the run goes on."""
    import numpy as np
    system_description = description(fmus, "jib-line", 1.0)
    with Engine(system_description, instance_prefix="good.") as good:
        good.initialize().step(100)
        state = good.get_state()
        serialized = good.serialize_state(state)
        good.free_state(state)
        expected = rows_after(good, 50)
    with Engine(system_description, instance_prefix="bad.") as bad:
        bad.instantiate()
        controller = bad.instance("controller")
        controller.fmu.setString([controller.component.variables["path_type"].valueReference], ["ellipse"])
        with pytest.raises(SimulationError) as raised:
            bad.initialize()
        assert raised.value.status == ERROR
        restored = bad.deserialize_state(serialized)
        bad.set_state(restored)
        bad.free_state(restored)
        assert np.array_equal(rows_after(bad, 50), expected)


def state_actions(fmu_steps=3):
    steps = [["step", 0.001 * k, 0.001] for k in range(fmu_steps)]
    return [["instantiate"], ["setup"], ["enter"], ["exit"], *steps]


def test_get_fmu_state_into_an_existing_state_reuses_it(native_models, tmp_path):
    actions = state_actions() + [["get_state", "a"], ["step", 0.003, 0.001], ["get", "R[1]"],
                                 ["get_state", "a"], ["step", 0.004, 0.001], ["set_state", "a"],
                                 ["get", "R[1]"], ["last_successful_time"], ["step", 0.004, 0.001],
                                 ["free_state", "a"], ["terminate"], ["free"]]
    reports = drive(native_models / "JibCobot.fmu", tmp_path, actions)
    assert all(r["status"] == OK for r in reports), [(r["action"], r["status"]) for r in reports]
    assert reports[7]["value"] == {"reused": False} and reports[10]["value"] == {"reused": True}
    assert reports[13]["value"] == reports[9]["value"]
    assert reports[14]["value"] == pytest.approx(0.004)


def test_state_restores_the_phase(native_models, tmp_path):
    """A state got before initialisation brings an initialised instance back there."""
    actions = [["instantiate"], ["get_state", "fresh"], ["setup"], ["enter"], ["exit"],
               ["step", 0.0, 0.001], ["set_state", "fresh"], ["step", 0.0, 0.001], ["setup"], ["enter"],
               ["exit"], ["step", 0.0, 0.001], ["free_state", "fresh"], ["terminate"], ["free"]]
    reports = drive(native_models / "Operator.fmu", tmp_path, actions)
    assert [r["status"] for r in reports] == [OK] * 7 + [ERROR] + [OK] * 7
    assert any("phase 'instantiated'" in m for m in errors_in(reports[7]))


def serialized_blob(native_models, tmp_path, name):
    """A serialised state of ``name`` after three steps, written to a file."""
    path = tmp_path / f"{name}.state"
    drive(native_models / name, tmp_path, state_actions() + [["get_state", "a"], ["serialize", "a", "b"],
                                                             ["save_blob", "b", str(path)], ["free"]])
    return path


MUTATIONS = {
    "intact": (None, None),
    "truncated-by-one": ("truncate", -1),
    "truncated-to-the-header": ("truncate", 40),
    "empty": ("truncate", 0),
    "other-version": ("byte", 8, 99),
    "other-byte-order": ("byte", 12, 9),
    "flipped-value-byte": ("byte", -30, 0x55),
}


@pytest.mark.parametrize("case", sorted(MUTATIONS))
def test_deserialization_rejects_bytes_that_are_not_this_fmus_state(native_models, tmp_path, case):
    blob = serialized_blob(native_models, tmp_path, "JibController.fmu")
    size = blob.stat().st_size
    mutation = MUTATIONS[case]
    if mutation[0] == "truncate":
        mutation = ["truncate", mutation[1] % size if mutation[1] < 0 else mutation[1]]
    elif mutation[0] == "byte":
        mutation = ["byte", mutation[1] % size, mutation[2]]
    else:
        mutation = None
    actions = [["instantiate"], ["load_blob", str(blob), "b"], ["deserialize", "b", "s", mutation]]
    if mutation is None:
        actions += [["set_state", "s"], ["step", 0.003, 0.001], ["get", "s_p"]]
    reports = drive(native_models / "JibController.fmu", tmp_path, actions + [["free"]])
    if mutation is None:
        assert [r["status"] for r in reports] == [OK] * 7
        return
    assert reports[2]["status"] == ERROR
    expected = {"other-version": "format version 99", "other-byte-order": "byte order"}.get(
        case, "truncated or corrupt" if case != "empty" else "not a serialised FMU state")
    assert any(expected in m for m in errors_in(reports[2])), reports[2]["log"]


def test_deserialization_rejects_the_state_of_another_fmu(native_models, tmp_path):
    blob = serialized_blob(native_models, tmp_path, "JibCobot.fmu")
    actions = [["instantiate"], ["load_blob", str(blob), "b"], ["deserialize", "b", "s"], ["free"]]
    reports = drive(native_models / "JibController.fmu", tmp_path, actions)
    assert reports[2]["status"] == ERROR
    assert any("belongs to the FMU with GUID" in m for m in errors_in(reports[2])), reports[2]["log"]



LAYER_DRIVER = Path(__file__).with_name("native_fmi_layer_driver.c")


@pytest.mark.parametrize("name, string", [("Operator.fmu", ("profile", "ramp")),
                                          ("JibController.fmu", ("path_type", "circle")),
                                          ("ScooterCobot.fmu", None)],
                         ids=["Operator", "JibController", "ScooterCobot"])
def test_fmi_layer_is_memory_clean_under_valgrind(native_models, tmp_path, name, string):
    """Every truncation and every one-byte corruption of a serialised state is rejected,
    and valgrind finds no invalid access and no leak on these paths."""
    import shutil
    import subprocess
    import fmpy
    from fmpy import read_model_description
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None or shutil.which("valgrind") is None:
        pytest.skip("needs gcc and valgrind")
    driver = tmp_path / "driver"
    subprocess.run([compiler, "-std=c99", "-g", "-O1", f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o",
                    str(driver), str(LAYER_DRIVER), "-ldl", "-lm"], check=True, capture_output=True)
    model = read_model_description(str(native_models / name))
    unzipped = Path(fmpy.extract(str(native_models / name), str(tmp_path / "fmu")))
    library = unzipped / "binaries" / "linux64" / f"{model.coSimulation.modelIdentifier}.so"
    variables = {v.name: v for v in model.modelVariables}
    vr, value = ("-", "") if string is None else (str(variables[string[0]].valueReference), string[1])
    process = subprocess.run(["valgrind", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                              "--error-exitcode=99", "-q", str(driver), str(library), model.guid, vr, value],
                             capture_output=True, text=True, timeout=600)
    assert process.returncode == 0, process.stdout + process.stderr[-4000:]
    accepted, rejected = map(int, process.stdout.split()[1::2])
    assert accepted == 0 and rejected > 200, process.stdout
