"""The co-simulation components without FMI: stepping schemes and the controller's
prediction for masters that step all components in parallel (Jacobi)."""

import numpy as np
import pytest

from cobotfmi.scenarios import SCENARIOS
from cobotfmi.simulate import simulate_reference


def co_simulate(scenario, h, scheme, predict=True):
    """Step controller, plant and operator components as a master would.

    ``gauss-seidel``: at t_k set the controller's inputs from the plant, read its
    rates, set the plant's inputs, then step all. ``jacobi``: step all with the
    inputs of t_k, then read every output and exchange; the controller's read after
    its step uses the predicted state unless ``predict`` is False.
    """
    built = scenario.build()
    controller, plant, operator = built.components()
    rates = controller.output.steering_rates
    R = [plant.R.copy()]
    for _ in range(round(scenario.duration / h)):
        if scheme == "gauss-seidel":
            controller.set_inputs(plant.R, plant.phi, operator.speed)
            rates = controller.output.steering_rates
        plant.set_inputs(rates, operator.speed)
        controller.advance(h, rates)
        plant.advance(h)
        operator.advance(h)
        if scheme == "jacobi":
            if not (predict and controller.predict_inputs()):
                controller.set_inputs(controller.R, controller.phi, controller.s_dot)
            rates = controller.output.steering_rates  # what the plant holds next step
            controller.set_inputs(plant.R, plant.phi, operator.speed)  # exchange
        R.append(plant.R.copy())
    return np.array(R)


@pytest.fixture(scope="module")
def reference():
    scenario = SCENARIOS["jib-circle"]
    return scenario, simulate_reference(scenario, output_interval=0.001)


def deviation(R, reference_result):
    return float(np.abs(R - reference_result.vector("R")[:len(R)]).max())


def test_jacobi_with_prediction_is_as_accurate_as_gauss_seidel(reference):
    scenario, ref = reference
    gauss_seidel = deviation(co_simulate(scenario, 0.001, "gauss-seidel"), ref)
    jacobi = deviation(co_simulate(scenario, 0.001, "jacobi"), ref)
    assert gauss_seidel < 1e-3 and jacobi < 1e-3
    assert jacobi < 1.1 * gauss_seidel


def test_jacobi_without_prediction_lags_a_step_and_misses_the_bound(reference):
    scenario, ref = reference
    assert deviation(co_simulate(scenario, 0.001, "jacobi", predict=False), ref) > 5e-3


def test_inputs_changed_in_place_recompute_the_outputs():
    """The FMU adapter writes single inputs into the arrays it set; after
    inputs_changed() the outputs are those of freshly set inputs."""
    controller, plant, operator = SCENARIOS["jib-circle"].build().components()
    R = plant.R.copy()
    controller.set_inputs(R, plant.phi.copy(), operator.speed)
    first = controller.output.steering_rates.copy()
    assert controller.has_output
    R[0] += 0.05
    controller.inputs_changed()
    assert not controller.has_output
    moved = controller.output.steering_rates
    controller.set_inputs(R.copy(), plant.phi.copy(), operator.speed)
    np.testing.assert_array_equal(moved, controller.output.steering_rates)
    assert not np.array_equal(moved, first)
