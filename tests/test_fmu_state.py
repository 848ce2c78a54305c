"""FMU state (get/set, serialisation) and instance life cycle of the project's FMUs.

Rollback, serialisation round trips and restoring into other instances must give
bit-identical continuations; several instances of each FMU side by side, fmi2Reset
and new instances after fmi2FreeInstance must not change any result.  Runs use
the engine step by step (:class:`cobotfmi.cosim.Engine`, the scheme of
:func:`cobotfmi.cosim.run_system`) over shortened scenarios.
"""

import dataclasses
import json
import sys

import numpy as np
import pytest
from fmpy import read_model_description

from cobotfmi.cosim import RECORDED, Engine, SimulationError, run_system, scenario_system
from cobotfmi.scenarios import SCENARIOS

FMU_NAMES = ["Operator.fmu", "JibCobot.fmu", "JibController.fmu", "ScooterCobot.fmu",
             "ScooterController.fmu", "UnicycleCobot.fmu", "UnicycleController.fmu"]

#: Shortened runs: (scenario, stop time in s); the state is saved after SAVE_STEPS steps.
RUNS = {"jib-line": ("jib-line", 2.0), "scooter-helix": ("scooter-helix", 1.5)}
SAVE_STEPS = 600
REPEAT_STEPS = 400




def description(fmus, name, stop_time=None):
    """The scenario's system with a shorter stop time, recording every 10 ms."""
    scenario = SCENARIOS[name]
    system = scenario_system(scenario, 0.001, 0.01, fmus)
    if stop_time is not None:
        system = dataclasses.replace(system, stop_time=stop_time)
    return system


@pytest.fixture(params=sorted(RUNS), ids=sorted(RUNS))
def run(request, fmus):
    """A shortened paper scenario's system description."""
    name, stop = RUNS[request.param]
    return description(fmus, name, stop)


def rows_after(system, steps):
    """Step ``system`` and return the rows it recorded meanwhile."""
    first = system.rows
    system.step(steps)
    return system.recorded[first:].copy()


def outputs_now(system):
    """Every output of every component, read now (name -> value)."""
    values = {}
    for inst in system.instances:
        for variable in inst.component.model.modelVariables:
            if variable.causality == "output" and variable.type == "Real":
                values[f"{inst.name}.{variable.name}"] = inst.fmu.getReal([variable.valueReference])[0]
    return values


@pytest.mark.parametrize("name", FMU_NAMES, ids=[n[:-4] for n in FMU_NAMES])
def test_every_fmu_declares_fmu_state_support(fmus, name):
    co_simulation = read_model_description(fmus / name).coSimulation
    assert co_simulation.canGetAndSetFMUstate, f"{name}: canGetAndSetFMUstate is not true"
    assert co_simulation.canSerializeFMUstate, f"{name}: canSerializeFMUstate is not true"


def slave_part(blob):
    """The slave's JSON in a serialised state, after the front library's header (tag of
    16 bytes, uint32 GUID length, GUID, phase, time_known, time: see instantiate_guard.c)."""
    assert blob[:16] == b"cobotfmi-state1\0", blob[:16]
    length = int.from_bytes(blob[16:20], sys.byteorder)
    return blob[20 + length + 16:]


def test_serialized_state_holds_the_whole_internal_state(fmus):
    """The state of each FMU kind holds its dynamic quantities, not only the FMI variables."""
    with Engine(description(fmus, "jib-line", 1.0)) as system:
        system.initialize().step(100)
        state = system.get_state()
        blobs = system.serialize_state(state)["fmus"]
        system.free_state(state)
    internal = {name: json.loads(slave_part(blob).decode())["internal"] for name, blob in blobs.items()}
    controller = internal["controller"]["component"]
    assert {"s_p", "s_p_prime", "T_reference", "R", "phi", "s_dot", "closest_s"} <= set(controller)
    assert {"inputs", "was_limited"} <= set(internal["controller"])
    assert {"R", "phi", "T", "rates", "s_dot", "u"} <= set(internal["plant"]["component"])
    assert internal["operator"]["time"] == pytest.approx(0.1, abs=1e-15)


def test_rollback_repeats_the_same_steps_bit_for_bit(run):
    with Engine(run) as system:
        system.initialize().step(SAVE_STEPS)
        state = system.get_state()
        first = rows_after(system, REPEAT_STEPS)
        system.set_state(state)
        second = rows_after(system, REPEAT_STEPS)
        system.free_state(state)
    assert first.shape == second.shape and first.size
    assert np.array_equal(first, second), f"rollback differs by {np.abs(first - second).max():.3g}"


def test_serialize_deserialize_round_trip_repeats_the_same_steps(run):
    with Engine(run) as system:
        system.initialize().step(SAVE_STEPS)
        state = system.get_state()
        serialized = system.serialize_state(state)
        system.free_state(state)
        first = rows_after(system, REPEAT_STEPS)
        restored = system.deserialize_state(serialized)
        system.set_state(restored)
        second = rows_after(system, REPEAT_STEPS)
        system.free_state(restored)
    assert np.array_equal(first, second), f"round trip differs by {np.abs(first - second).max():.3g}"


@pytest.mark.parametrize("target", ["fresh-instances", "initialized-instances", "other-parameters"])
def test_state_restored_into_other_instances_continues_identically(fmus, run, target):
    """Serialised states of one system's instances, restored into another system's.

    ``fresh-instances``: only instantiated (never initialised);
    ``initialized-instances``: initialised with the same parameters;
    ``other-parameters``: initialised for a different scenario of the same FMUs.
    """
    with Engine(run, instance_prefix="source.") as source:
        source.initialize().step(SAVE_STEPS)
        state = source.get_state()
        serialized = source.serialize_state(state)
        source.free_state(state)
        expected_outputs = outputs_now(source)
        expected = rows_after(source, REPEAT_STEPS)
    other = run
    if target == "other-parameters":
        other_name = "jib-circle" if "Jib" in str(run.components["plant"].fmu) else "unicycle-spline"
        if other_name == "unicycle-spline":  # no other scooter scenario: change the parameters instead
            other = dataclasses.replace(run, components=dict(run.components))
            plant = run.components["plant"]
            other.components["plant"] = dataclasses.replace(
                plant, parameters={**plant.parameters, "R_start": [1.0, 0.5, 0.0]})
        else:
            other = description(fmus, other_name, run.stop_time)
    with Engine(other, instance_prefix="target.") as target_system:
        target_system.instantiate()
        if target != "fresh-instances":
            target_system.initialize().step(5)
        restored = target_system.deserialize_state(serialized)
        target_system.set_state(restored)
        target_system.free_state(restored)
        outputs = outputs_now(target_system)
        actual = rows_after(target_system, REPEAT_STEPS)
    wrong = {k: (outputs[k], v) for k, v in expected_outputs.items() if not outputs[k] == v}
    assert not wrong, f"outputs right after restoring differ: {wrong}"
    assert np.array_equal(expected, actual), (
        f"continuation differs by {np.abs(expected - actual).max():.3g}")


def test_restoring_a_state_saved_before_an_error_clears_the_error(fmus):
    with Engine(description(fmus, "jib-line", 1.0)) as system:
        system.initialize().step(100)
        state = system.get_state()
        plant = system.instance("plant")
        # a steering rate the plant's integrator refuses (too many substeps): an error of the step
        plant.fmu.setReal([plant.component.variables["steering_rate[1]"].valueReference], [1e12])
        with pytest.raises(SimulationError, match="fmi2Error"):
            system.step()
        system.set_state(state)
        system.free_state(state)
        system.step(10)  # no error
        assert system.k == 110


def test_interleaved_instances_of_the_same_fmus_match_separate_runs(fmus):
    """Two JibCobot, two JibController and two Operator instances, stepped alternately."""
    line = description(fmus, "jib-line", 2.0)
    circle = description(fmus, "jib-circle", 2.0)
    alone = {name: run_system(d, quiet=True).data for name, d in (("line", line), ("circle", circle))}
    with Engine(line, instance_prefix="line.") as a, Engine(circle, instance_prefix="circle.") as b:
        a.instantiate()
        b.instantiate()
        a.initialize()
        b.initialize()
        while a.k < a.n_steps:
            a.step()
            b.step()
        together = {"line": a.recorded.copy(), "circle": b.recorded.copy()}
    for name in ("line", "circle"):
        assert np.array_equal(together[name], alone[name]), (
            f"jib-{name} interleaved differs from its run alone by "
            f"{np.abs(together[name] - alone[name]).max():.3g}")


def test_interleaved_scenarios_of_different_cobots_do_not_interfere(fmus):
    jib = description(fmus, "jib-line", 1.0)
    scooter = description(fmus, "scooter-helix", 1.0)
    alone = {"jib": run_system(jib, quiet=True).data, "scooter": run_system(scooter, quiet=True).data}
    with Engine(jib, instance_prefix="jib.") as a, Engine(scooter, instance_prefix="sc.") as b:
        a.initialize()
        b.initialize()
        while a.k < a.n_steps:
            b.step()
            a.step()
        together = {"jib": a.recorded.copy(), "scooter": b.recorded.copy()}
    for name in together:
        assert np.array_equal(together[name], alone[name]), f"{name} differs when interleaved"


def test_reset_then_rerun_gives_identical_results(fmus):
    with Engine(description(fmus, "jib-line", 1.0)) as system:
        system.initialize().run_to_end()
        first = system.recorded.copy()
        system.reset().run_to_end()
        second = system.recorded.copy()
    assert np.array_equal(first, second), f"rerun after fmi2Reset differs by {np.abs(first - second).max():.3g}"


def test_new_instances_after_free_give_identical_results(fmus):
    results = []
    for _ in range(2):
        with Engine(description(fmus, "jib-line", 1.0)) as system:
            system.initialize().run_to_end()
            results.append(system.recorded.copy())
    assert np.array_equal(results[0], results[1])


def test_scenarios_run_one_after_another_do_not_interfere(fmus):
    first = run_system(description(fmus, "jib-line", 1.0), quiet=True).data
    run_system(description(fmus, "scooter-helix", 0.5), quiet=True)
    run_system(description(fmus, "jib-circle", 0.5), quiet=True)
    again = run_system(description(fmus, "jib-line", 1.0), quiet=True).data
    assert np.array_equal(first, again)


def test_stepping_one_step_at_a_time_reproduces_one_run(fmus):
    """The harness itself: the engine stepped one step per call gives run_system's rows, exactly."""
    system = description(fmus, "scooter-helix", 1.0)
    assert system.output_variables == RECORDED
    master = run_system(system, quiet=True)
    with Engine(system) as stepped:
        stepped.initialize()
        while stepped.k < stepped.n_steps:
            stepped.step()
        assert stepped.columns == master.columns
        assert np.array_equal(stepped.recorded, master.data)
