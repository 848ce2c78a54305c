"""Scenarios: a cobot, its initial state, a path, an operator and an outer loop.

A :class:`Scenario` is plain data; :meth:`Scenario.build` turns it into the run-time
objects of the core (kinematics, path, operator model, steering controller,
initial state). The paper's scenarios are in :mod:`cobotfmi.scenarios`.
"""

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .core.components import (CobotComponent, ForceCobotComponent, ForceOperatorComponent,
                              ModeSteeringComponent, OperatorComponent, SteeringComponent)
from .core.errors import CobotValueError
from .core.force import check_nonnegative, check_positive, task_inertia
from .core.geometry import check_unit_tangent
from .core.operator import make_force_profile
from .core.parameters import (WALLS_GRAMMAR, ControllerSettings, free_mode_laws, operator_model,
                              parse_walls, steering_controller)
from .core.perturbation import plant_perturbation

DRIVES = ("speed", "force")
MODES = ("path", "free", "walls")


@dataclass
class Scenario:
    """A closed-loop scenario.

    Parameters
    ----------
    name : str
    architecture : cobotfmi.architecture.Architecture
    R0 : list of float
        Initial configuration (task units).
    path : dict or None
        Path specification for :func:`cobotfmi.core.paths.make_path`; may be None
        unless ``mode`` is "path".
    operator : dict
        Operator specification: for :func:`cobotfmi.core.operator.make_operator` (speed
        drive) or :func:`cobotfmi.core.operator.make_force_profile` (force drive).
    duration : float
        Simulated time (s).
    parameters : dict
        Architecture parameter values (defaults otherwise).
    phi0 : list of float, optional
        Initial steering angles (rad). Without them, ``T0`` decides.
    T0 : list of float, optional
        Initial allowed direction; the steering angles are the ones that give it with
        every CVT rolling forward.
    poles : (float, float) or (float, float, float)
        Outer-loop poles per unit path length (default a double pole at -2); three for
        the integral outer loop.
    outer_loop : str
        "paper" (nu = -k_p dR - k_d dR', the default) or "integral" (with the integral
        state z' = dR, ``docs/integral.md``).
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
        Which paper-style figures to draw ("plane", "error", "task3d", "coupling",
        "walls", "speed").
    drive : str
        "speed" (the operator sets the path speed, the paper's loop) or "force" (the
        operator applies a force; see ``docs/force.md``).
    mass : float
        Payload mass m (kg), force drive.
    rotational_inertia : float
        J (kg m^2) for an angle task coordinate (Scooter's theta), force drive.
    damping : float
        b (N s/m) along the motion, force drive.
    v_start : float
        Initial speed along T(0) (m/s), force drive.
    mode : str
        "path" (follow ``path``), "free" (free mode) or "walls" (free mode with
        virtual walls); force drive for the last two.
    walls : list of dict, or str
        Wall specifications (:class:`cobotfmi.core.walls.Wall`): a path specification
        plus ``free_side`` "left" | "right"; or the Controller FMU's ``walls`` text
        ("line point 1 0 direction 0 1 free left | ...", one string or one per wall);
        mode "walls" only.
    caster_speed : float
        v0 (m/s): below it free mode turns like a caster.
    wall_release_force : float
        F_release (N): contact ends when the force points into the free region by more.
    plant_perturbation : dict or PlantPerturbation, optional
        What the plant does differently from the controller's model:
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
    outer_loop: str = ControllerSettings.outer_loop
    s_p0: float | None = ControllerSettings.s_p0
    s_p_prime0: float | None = ControllerSettings.s_p_prime0
    agreement_gain: float = ControllerSettings.agreement_gain
    steering_rate_limit: float = ControllerSettings.steering_rate_limit
    singularity_threshold: float = ControllerSettings.singularity_threshold
    output_interval: float = 0.01
    description: str = ""
    figures: tuple = ("plane",)
    drive: str = "speed"
    mass: float = 1.0
    rotational_inertia: float = 1.0
    damping: float = 0.0
    v_start: float = 0.0
    mode: str = "path"
    walls: list = field(default_factory=list)
    caster_speed: float = 0.05
    wall_release_force: float = 5.0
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
        if self.drive not in DRIVES:
            raise CobotValueError(f"{self.name}: drive = {self.drive!r}; expected one of {list(DRIVES)}")
        if self.mode not in MODES:
            raise CobotValueError(f"{self.name}: mode = {self.mode!r}; expected one of {list(MODES)}")
        perturbation, plant_kinematics = self._plant(kinematics, R0)
        if self.drive == "speed":
            if perturbation.creep_stiffness is not None:
                raise CobotValueError(f"{self.name}: plant_perturbation creep_stiffness needs "
                                      f"drive = 'force' (creep follows the constraint forces)")
            if self.mode != "path":
                raise CobotValueError(f"{self.name}: mode {self.mode!r} needs drive = 'force' "
                                      f"(free mode and walls follow the operator's force)")
            steering = steering_controller(kinematics, self.controller_settings())
            s_p0, s_p_prime0 = steering.path_following.initial_state(R0, T0, self.s_p0,
                                                                     self.s_p_prime0)
            return BuiltScenario(self, kinematics, steering.path_following.path,
                                 operator_model(self.operator), steering, R0, phi0, T0, s_p0,
                                 s_p_prime0, plant_kinematics=plant_kinematics,
                                 perturbation=perturbation)
        return dataclasses.replace(self._build_force(kinematics, R0, phi0, T0),
                                   plant_kinematics=plant_kinematics, perturbation=perturbation)

    def _plant(self, kinematics, R0):
        """The checked plant perturbation and the plant's kinematics (the controller's
        nominal ones unless the perturbation changes the geometry)."""
        perturbation = plant_perturbation(self.plant_perturbation, kinematics)
        plant_kinematics = kinematics
        if perturbation.parameters:
            plant_kinematics = self.architecture.kinematics(
                {**dict(zip(kinematics.parameter_names, kinematics.parameters)),
                 **perturbation.parameters})
            plant_kinematics.check_configuration(R0)
        return perturbation, plant_kinematics

    def _build_force(self, kinematics, R0, phi0, T0):
        """The run-time objects of a force-driven scenario."""
        name, n = self.name, kinematics.task_dimension
        try:
            task_inertia(kinematics.maps.TASK_COORDINATES, self.mass, self.rotational_inertia)
            damping = check_nonnegative(self.damping, "damping", "N s/m")
            check_positive(self.caster_speed, "caster_speed", "m/s")
            check_positive(self.wall_release_force, "wall_release_force", "N")
            if not math.isfinite(self.v_start):
                raise CobotValueError(f"v_start must be finite (m/s), got {self.v_start}")
            profile = make_force_profile(self.operator, n)
        except CobotValueError as error:
            raise CobotValueError(f"{name}: {error}") from None
        steering = path = None
        s_p0 = s_p_prime0 = None
        if self.mode == "path":
            if self.path is None:
                raise CobotValueError(f"{name}: mode 'path' needs a path")
            steering = steering_controller(kinematics, self.controller_settings())
            path = steering.path_following.path
            s_p0, s_p_prime0 = steering.path_following.initial_state(R0, T0, self.s_p0,
                                                                     self.s_p_prime0)
        if self.outer_loop != "paper" and self.mode != "path":
            raise CobotValueError(f"{name}: outer_loop = {self.outer_loop!r} is for mode 'path'; "
                                  f"mode {self.mode!r} needs outer_loop = 'paper'")
        if self.walls and self.mode != "walls":
            raise CobotValueError(f"{name}: walls are given but mode = {self.mode!r}; expected "
                                  f"mode 'walls' (or no walls)")
        if self.mode == "walls" and not self.walls:
            raise CobotValueError(f"{name}: mode 'walls' needs at least one wall")
        try:
            M, free_law, wall_modes = free_mode_laws(kinematics, self.controller_settings())
            if wall_modes is not None:
                wall_modes.check_start(R0)
        except CobotValueError as error:
            raise type(error)(f"{name}: {error}") from None
        return BuiltScenario(self, kinematics, path, profile, steering, R0, phi0, T0, s_p0,
                             s_p_prime0, drive="force", M=M, damping=damping, free_law=free_law,
                             wall_modes=wall_modes)

    def controller_settings(self):
        """What this scenario tells its controller (the settings the Controller FMU's
        parameters carry, see :mod:`cobotfmi.core.parameters`): the path-following law's,
        and for a force-driven scenario also its mode, inertia and walls."""
        if self.drive != "force":
            return ControllerSettings(path=dict(self.path), poles=tuple(self.poles),
                                      outer_loop=self.outer_loop, s_p0=self.s_p0, s_p_prime0=self.s_p_prime0,
                                      agreement_gain=self.agreement_gain,
                                      steering_rate_limit=self.steering_rate_limit,
                                      singularity_threshold=self.singularity_threshold)
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(ControllerSettings)}
        values["path"] = None if self.path is None else dict(self.path)
        values["poles"] = tuple(self.poles)
        values["walls"] = tuple(self.wall_specifications())
        return ControllerSettings(**values)

    def wall_specifications(self):
        """The walls as a list of specifications (dicts). ``walls`` may hold dicts, or
        the Controller FMU's ``walls`` text (:func:`~cobotfmi.core.parameters.parse_walls`):
        one string for all the walls, or one string per wall, or a mix."""
        dimension = len(self.architecture.task)
        if isinstance(self.walls, str):
            return parse_walls(self.walls, dimension)
        specs = []
        for k, wall in enumerate(self.walls, start=1):
            if isinstance(wall, str):
                specs.extend(parse_walls(wall, dimension))
            elif isinstance(wall, Mapping):
                specs.append(dict(wall))
            else:
                raise CobotValueError(
                    f"wall {k} is a {type(wall).__name__}; expected a dict (a path "
                    f"specification with free_side) or the walls text of the Controller FMU "
                    f"({WALLS_GRAMMAR})")
        return specs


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
    drive: str = "speed"
    #: force drive: the diagonal task inertia (kg, kg m^2), damping (N s/m), the free-mode
    #: law and the wall mode machine (walls mode)
    M: np.ndarray | None = None
    damping: float = 0.0
    free_law: object = None
    wall_modes: object = None
    plant_kinematics: object = None
    perturbation: object = None

    def components(self):
        """Controller, plant and operator co-simulation components, initialised at t = 0
        (what the FMUs wrap; for running the loop in-process without FMI). Under a
        plant perturbation, feed the controller the plant's ``R_measured`` and
        ``phi_measured`` (R and phi themselves without sensor noise)."""
        if self.drive == "force":
            return self._force_components()
        controller = SteeringComponent(self.steering, self.s_p0, self.s_p_prime0)
        plant = CobotComponent(self.plant_kinematics or self.kinematics, self.R0, self.phi0,
                               disturbance=self.perturbation and self.perturbation.disturbance())
        operator = OperatorComponent(self.operator)
        controller.set_inputs(plant.R_measured, plant.phi_measured, operator.speed)
        controller.initialize()
        return controller, plant, operator

    def _force_components(self):
        """Controller (:class:`ModeSteeringComponent`), plant (:class:`ForceCobotComponent`)
        and operator (:class:`ForceOperatorComponent`) of a force-driven scenario."""
        scenario = self.scenario
        plant = ForceCobotComponent(self.plant_kinematics or self.kinematics, self.R0, self.phi0,
                                    self.M, self.damping, scenario.v_start,
                                    disturbance=self.perturbation and self.perturbation.disturbance())
        operator = ForceOperatorComponent(self.operator)
        operator.set_inputs(plant.R, plant.R_dot)
        path_component = None
        if scenario.mode == "path":
            path_component = SteeringComponent(self.steering, self.s_p0, self.s_p_prime0)
        controller = ModeSteeringComponent(self.kinematics, scenario.mode, self.free_law,
                                           self.wall_modes, path_component)
        controller.set_inputs(plant.R_measured, plant.phi_measured, plant.v, operator.force)
        controller.initialize()
        return controller, plant, operator
