"""Scenarios: a cobot, its initial state, a path, an operator and an outer loop.

A :class:`Scenario` is plain data; :meth:`Scenario.build` turns it into the run-time
objects of the core (kinematics, path, operator model, steering controller,
initial state). The paper's scenarios are in :mod:`cobotfmi.scenarios`.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from .core.components import SteeringComponent, OperatorComponent, CobotComponent
from .core.errors import CobotValueError
from .core.geometry import check_unit_tangent
from .core.parameters import ControllerSettings, operator_model, steering_controller
from .core.perturbation import plant_perturbation


@dataclass
class Scenario:
    """A closed-loop scenario.

    Parameters
    ----------
    name : str
    architecture : cobotfmi.architecture.Architecture
    R0 : list of float
        Initial configuration (task units).
    path : dict
        Path specification for :func:`cobotfmi.core.paths.make_path`.
    operator : dict
        Operator specification for :func:`cobotfmi.core.operator.make_operator`.
    duration : float
        Simulated time (s).
    parameters : dict
        Architecture parameter values (defaults otherwise).
    phi0 : list of float, optional
        Initial steering angles (rad). Without them, ``T0`` decides.
    T0 : list of float, optional
        Initial allowed direction; the steering angles are the ones that give it with
        every CVT rolling forward.
    poles : (float, float)
        Outer-loop poles per unit path length (default a double pole at -2).
    s_p0, s_p_prime0 : float, optional
        Initial controller state; defaults: closest path point and T(0) . T_p.
    agreement_gain : float
        Low-level CVT agreement gain (1/m), redundant cobots only.
    steering_rate_limit : float
        rad/s; inf for none.
    singularity_threshold : float
        Smallest |T . T_p| used by the linearising controller.
    output_interval : float
        Sampling interval of results (s).
    description : str
    figures : tuple of str
        Which paper-style figures to draw ("plane", "error", "task3d", "coupling").
    plant_perturbation : dict or PlantPerturbation, optional
        What the plant does differently from the controller's model (issue 12):
        ``{"parameters": {...}, "sideslip": ..., "sensor_noise": {"R", "phi", "seed"}}``,
        see :func:`cobotfmi.core.perturbation.plant_perturbation` and
        ``docs/perturbations.md``. None (default): the nominal plant.
    """

    name: str
    architecture: object
    R0: list
    path: dict
    operator: dict
    duration: float
    parameters: dict = field(default_factory=dict)
    phi0: list | None = None
    T0: list | None = None
    # the controller's settings, with the defaults of core.parameters.ControllerSettings
    poles: tuple = ControllerSettings.poles
    s_p0: float | None = ControllerSettings.s_p0
    s_p_prime0: float | None = ControllerSettings.s_p_prime0
    agreement_gain: float = ControllerSettings.agreement_gain
    steering_rate_limit: float = ControllerSettings.steering_rate_limit
    singularity_threshold: float = ControllerSettings.singularity_threshold
    output_interval: float = 0.01
    description: str = ""
    figures: tuple = ("plane",)
    plant_perturbation: object = None

    def build(self):
        """The run-time objects of this scenario (a :class:`BuiltScenario`)."""
        kinematics = self.architecture.kinematics(self.parameters)
        R0 = kinematics.check_configuration(self.R0)
        if self.phi0 is not None:
            phi0 = np.asarray(self.phi0, dtype=float)
            if phi0.shape != (kinematics.cvt_count,) or not np.all(np.isfinite(phi0)):
                raise CobotValueError(
                    f"{self.name}: phi0 must be {kinematics.cvt_count} finite angles, got {self.phi0}")
        elif self.T0 is not None:
            T0 = check_unit_tangent(self.T0, "T0", kinematics.task_dimension)
            phi0 = kinematics.steering_angles(R0, T0)
        else:
            raise CobotValueError(f"{self.name}: give either phi0 or T0")
        if not (self.duration > 0.0 and math.isfinite(self.duration)):
            raise CobotValueError(f"{self.name}: duration must be positive, got {self.duration}")
        T0 = kinematics.task_tangent(R0, phi0).T
        steering = steering_controller(kinematics, self.controller_settings())
        s_p0, s_p_prime0 = steering.path_following.initial_state(R0, T0, self.s_p0, self.s_p_prime0)
        perturbation = plant_perturbation(self.plant_perturbation, kinematics)
        plant_kinematics = kinematics
        if perturbation.parameters:
            plant_kinematics = self.architecture.kinematics(
                {**dict(zip(kinematics.parameter_names, kinematics.parameters)),
                 **perturbation.parameters})
            plant_kinematics.check_configuration(R0)
        return BuiltScenario(self, kinematics, steering.path_following.path,
                             operator_model(self.operator), steering, R0, phi0, T0, s_p0,
                             s_p_prime0, plant_kinematics, perturbation)

    def controller_settings(self):
        """What this scenario tells its path-following controller (the settings the
        Controller FMU's parameters carry, see :mod:`cobotfmi.core.parameters`)."""
        return ControllerSettings(path=dict(self.path), poles=tuple(self.poles), s_p0=self.s_p0,
                                  s_p_prime0=self.s_p_prime0, agreement_gain=self.agreement_gain,
                                  steering_rate_limit=self.steering_rate_limit,
                                  singularity_threshold=self.singularity_threshold)


@dataclass
class BuiltScenario:
    """The run-time objects of a scenario.

    ``kinematics`` is the controller's (nominal) model; ``plant_kinematics`` the
    plant's (other parameter values under a geometry error, else the same object) and
    ``perturbation`` the checked :class:`~cobotfmi.core.perturbation.PlantPerturbation`.
    """

    scenario: Scenario
    kinematics: object
    path: object
    operator: object
    steering: object
    R0: np.ndarray
    phi0: np.ndarray
    T0: np.ndarray
    s_p0: float
    s_p_prime0: float
    plant_kinematics: object = None
    perturbation: object = None

    def components(self):
        """Controller, plant and operator co-simulation components, initialised at t = 0
        (what the FMUs wrap; for running the loop in-process without FMI). Under a
        plant perturbation, feed the controller the plant's ``R_measured`` and
        ``phi_measured`` (R and phi themselves without sensor noise)."""
        controller = SteeringComponent(self.steering, self.s_p0, self.s_p_prime0)
        plant = CobotComponent(self.plant_kinematics or self.kinematics, self.R0, self.phi0,
                               disturbance=self.perturbation and self.perturbation.disturbance())
        operator = OperatorComponent(self.operator)
        controller.set_inputs(plant.R_measured, plant.phi_measured, operator.speed)
        controller.initialize()
        return controller, plant, operator
