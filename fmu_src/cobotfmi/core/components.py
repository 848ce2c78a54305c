"""Discrete-time co-simulation components, independent of FMI.

What the FMUs wrap (thin adapters in :mod:`cobotfmi.fmi`) and what the benchmark
calls in-process. Each component follows the co-simulation contract: inputs are
set, outputs are read, and ``advance`` moves the state over one communication step
with the inputs held constant.

:class:`SteeringComponent`
    The steering law with its state (s_p, ds_p/ds_T, the orientation of T).
    Inputs phi (rad), R (task units), s_dot; outputs the steering rates (rad/s) and
    diagnostics, which depend directly on the inputs. For Jacobi masters
    :meth:`SteeringComponent.predict_inputs` replaces stale inputs by the cobot's
    predicted state (see ``docs/core.md``).
:class:`CobotComponent`
    The cobot's motion: inputs steering rates and s_dot; state R and phi; outputs
    depend on the state only. Under a plant perturbation (sideslip, sensor noise;
    :mod:`cobotfmi.core.perturbation`) also the measured outputs R_measured,
    phi_measured.
:class:`OperatorComponent`
    Output s_dot(t) of an operator model at the current communication point.
:class:`ForceCobotComponent`
    The force-driven cobot: inputs steering rates and the operator force;
    state R, phi, the energy state w, work and dissipation; outputs from the state.
:class:`ModeSteeringComponent`
    The mode-aware steering law of a force-driven cobot: path, free or walls
    (:mod:`cobotfmi.core.force`, :mod:`cobotfmi.core.walls`).
"""

import math

import numpy as np

from .errors import CobotValueError
from .geometry import as_finite_vector
from .force import (check_creep_stiffness, check_force, check_nonnegative, creep_step,
                    energy_state, free_body_turn_rate, speed_from_energy_state)
from .loop import CobotMotion, force_substeps_for, integrate_force_motion, integrate_motion
from .walls import MODE_FREE, MODE_NAMES, MODE_PATH


class SteeringComponent:
    """The steering law (:class:`~cobotfmi.core.loop.SteeringLaw`) with its state, as a
    co-simulation component.

    Parameters
    ----------
    steering : SteeringLaw
    s_p0, progress_ratio0 : float or None
        Initial state s_p (length unit) and ds_p/ds_T (1); None for the defaults
        (closest point, T . T_p), which are taken from the first inputs.

    Attributes
    ----------
    s_p : float
        Reference path length (length unit).
    progress_ratio : float
        ds_p/ds_T (1), the FMU output ``s_p_prime``.
    z : ndarray or None
        The integral outer loop's state z (z' = dR along the travelled path length;
        task units x length unit), 0 at the start; None for the paper's loop.
    """

    def __init__(self, steering, s_p0=None, progress_ratio0=None):
        self.steering = steering
        self.kinematics = steering.kinematics
        self.path = steering.path_following.path
        self.z = (np.zeros(self.kinematics.task_dimension) if steering.path_following.integral
                  else None)
        self.R = np.zeros(self.kinematics.task_dimension)
        self.phi = np.zeros(self.kinematics.cvt_count)
        self.s_dot = 0.0
        self.s_p = s_p0
        self.progress_ratio = progress_ratio0
        self.T_reference = None
        self._output = None
        self._closest_s = None
        #: what predict_inputs needs: the inputs and held rates of the last step
        self._prediction = None

    # -- inputs ---------------------------------------------------------------------

    def set_inputs(self, R, phi, s_dot):
        """Set all inputs; the outputs are recomputed on demand."""
        self.R = as_finite_vector(R, "controller input R", self.kinematics.task_dimension)
        self.phi = as_finite_vector(phi, "controller input phi", self.kinematics.cvt_count)
        if not math.isfinite(s_dot):
            raise CobotValueError(f"controller input operator_speed must be finite, got {s_dot}")
        self.s_dot = float(s_dot)
        self._output = None
        self._prediction = None

    def inputs_changed(self):
        """Say that the input arrays set before were changed in place (the outputs
        are recomputed on demand)."""
        self._output = None

    def initialize(self):
        """Resolve default initial state from the current inputs (call once)."""
        R = self.kinematics.check_configuration(self.R)
        T = self.kinematics.task_tangent(R, self.phi).T
        self.s_p, self.progress_ratio = self.steering.path_following.initial_state(
            R, T, self.s_p, self.progress_ratio)
        self.T_reference = T
        self._output = None

    # -- outputs --------------------------------------------------------------------

    @property
    def has_output(self):
        """True when the outputs for the current inputs are computed already."""
        return self._output is not None

    @property
    def output(self):
        """The :class:`~cobotfmi.core.loop.SteeringOutput` for the current inputs."""
        if self._output is None:
            self.kinematics.check_configuration(self.R)
            self._output = self.steering.evaluate(self.R, self.phi, self.s_dot, self.s_p,
                                                  self.progress_ratio, self.T_reference, self.z)
        return self._output

    def path_distance(self):
        """Distance from R to the path (m), by a closest-point search."""
        s_guess = self._closest_s if self.path.closest_needs_guess else None
        self._closest_s, distance = self.path.closest(self.R, s_guess)
        return distance

    # -- time -----------------------------------------------------------------------

    def advance(self, h, applied_rates=None):
        """Integrate s_p and ds_p/ds_T over a step of h seconds (s_p'' and s_dot held),
        and the integral loop's z unless the command is limited (conditional
        integration): z += ds (dR + ds dR' / 2) over the travelled ds = |s_dot| h, the
        integral of dR's expansion to first order in s (``docs/integral.md``).

        Parameters
        ----------
        h : float
            Step (s).
        applied_rates : ndarray, optional
            The steering rates the cobot holds over this step (rad/s): the output
            the master last read. Default: the output for the current inputs.
        """
        out = self.output
        ds = self.s_dot * h
        s_p_ddot = out.command.s_p_ddot
        self.s_p += self.progress_ratio * ds + 0.5 * s_p_ddot * ds * ds
        self.progress_ratio += s_p_ddot * ds
        if out.integrating:
            travelled = abs(ds)
            command = out.command
            self.z = self.z + travelled * (command.dR + (0.5 * travelled) * command.dR_prime)
        self.T_reference = out.T
        rates = out.steering_rates if applied_rates is None else applied_rates
        # R and phi may be the master-facing input arrays, written in place: copy them;
        # T and the rates are fresh arrays of this evaluation.
        self._prediction = {"R": self.R.copy(), "phi": self.phi.copy(), "T": out.T,
                            "rates": rates, "s_dot": self.s_dot, "h": h}
        self._output = None

    def predict_inputs(self):
        """Replace the inputs by the cobot's state predicted at the end of the last step.

        The prediction integrates the cobot's motion from the inputs of the last step
        with the steering rates and path speed it held (the plant's own integrator,
        :func:`~cobotfmi.core.loop.integrate_motion`). New inputs, when they arrive,
        replace it. Returns False if there is nothing to predict from.
        """
        p = self._prediction
        if p is None:
            return False
        R, phi, estimate = integrate_motion(self.kinematics, p["R"], p["phi"], p["T"], p["rates"],
                                            p["s_dot"], p["h"])
        self.R, self.phi, self.T_reference = R, phi, estimate.T
        self._prediction = None
        self._output = None
        return True

    # -- state ------------------------------------------------------------------------

    def get_state(self):
        """The whole state as a dictionary (serialised with the FMU state; the key
        ``s_p_prime`` is the FMU variable that holds ``progress_ratio``)."""
        return {"R": self.R.copy(), "phi": self.phi.copy(), "s_dot": self.s_dot, "s_p": self.s_p,
                "s_p_prime": self.progress_ratio,
                "z": None if self.z is None else self.z.copy(),
                "T_reference": None if self.T_reference is None else self.T_reference.copy(),
                "closest_s": self._closest_s,
                "prediction": None if self._prediction is None else dict(self._prediction)}

    def set_state(self, state):
        self.R = np.array(state["R"], dtype=float)
        self.phi = np.array(state["phi"], dtype=float)
        self.s_dot = float(state["s_dot"])
        self.s_p = state["s_p"]
        self.progress_ratio = state["s_p_prime"]
        z = state.get("z")
        if self.z is not None:  # a paper-loop state restores the integral to 0
            self.z = np.zeros_like(self.z) if z is None else np.array(z, dtype=float)
        T = state["T_reference"]
        self.T_reference = None if T is None else np.array(T, dtype=float)
        self._closest_s = state["closest_s"]
        p = state.get("prediction")
        self._prediction = None if p is None else {
            "R": np.array(p["R"], dtype=float), "phi": np.array(p["phi"], dtype=float),
            "T": np.array(p["T"], dtype=float), "rates": np.array(p["rates"], dtype=float),
            "s_dot": float(p["s_dot"]), "h": float(p["h"])}
        self._output = None


class CobotComponent:
    """The cobot's motion (:class:`~cobotfmi.core.loop.CobotMotion`) as a co-simulation
    component (state R, phi).

    Parameters
    ----------
    kinematics : CobotKinematics
    R0, phi0 : array_like
    substeps : int
        Runge-Kutta stages per communication step.
    disturbance : PlantDisturbance, optional
        Sideslip and sensor noise (:meth:`PlantPerturbation.disturbance
        <cobotfmi.core.perturbation.PlantPerturbation.disturbance>`); None: the nominal
        plant, whose R_measured and phi_measured are R and phi.
    """

    def __init__(self, kinematics, R0, phi0, substeps=1, disturbance=None):
        self.kinematics = kinematics
        if disturbance is not None and getattr(disturbance, "creep_stiffness", None) is not None:
            raise CobotValueError("creep_stiffness needs the force-driven plant (drive = "
                                  "\"force\"): the speed-driven plant carries no forces")
        #: the plant-side perturbation (sideslip, sensor noise), or None
        self.disturbance = disturbance
        #: communication steps since the start: the sensor-noise step index
        self.step_index = 0
        self.motion = CobotMotion(kinematics, R0, _realised_start(kinematics, phi0, disturbance),
                                  substeps)
        self.steering_rates = np.zeros(kinematics.cvt_count)
        self.s_dot = 0.0
        self._update_outputs(0.0)

    def set_inputs(self, steering_rates, s_dot):
        self.steering_rates = as_finite_vector(steering_rates, "plant input steering_rate",
                                               self.kinematics.cvt_count)
        if not math.isfinite(s_dot):
            raise CobotValueError(f"plant input operator_speed must be finite, got {s_dot}")
        self.s_dot = float(s_dot)

    def advance(self, h):
        self.motion.step(h, self.steering_rates, self.s_dot)
        self.step_index += 1
        self._update_outputs(self.s_dot)

    def _update_outputs(self, s_dot):
        motion, kin = self.motion, self.kinematics
        self.R = motion.R
        self.phi = motion.phi
        self.T = motion.T
        self.q = kin.joint_coordinates(motion.R)
        #: coupling speeds over the step just completed (coupling units/s)
        self.u = kin.coupling_speeds(motion.R, motion.T, s_dot, motion.phi)
        self.disagreement = motion.disagreement
        _measured_outputs(self)

    def get_state(self):
        return {"R": self.motion.R.copy(), "phi": self.motion.phi.copy(), "T": self.motion.T.copy(),
                "disagreement": self.motion.disagreement, "rates": self.steering_rates.copy(),
                "s_dot": self.s_dot, "u": self.u.copy(), "step_index": self.step_index}

    def set_state(self, state):
        self.motion.R = np.array(state["R"], dtype=float)
        self.motion.phi = np.array(state["phi"], dtype=float)
        self.motion.T = np.array(state["T"], dtype=float)
        self.motion.disagreement = float(state["disagreement"])
        self.steering_rates = np.array(state["rates"], dtype=float)
        self.s_dot = float(state["s_dot"])
        self.step_index = int(state.get("step_index", 0))
        self._update_outputs(0.0)
        self.u = np.array(state["u"], dtype=float)


def _realised_start(kinematics, phi0, disturbance):
    """The plant's initial realised steering angles phi(0) + delta (phi(0) itself
    without a disturbance)."""
    if disturbance is None:
        return phi0
    return disturbance.realised(as_finite_vector(phi0, "initial steering angles phi",
                                                 kinematics.cvt_count))


def _measured_outputs(plant):
    """A plant component's reported phi and measured outputs: its motion runs on the
    realised angles phi + delta, it reports phi, and R_measured, phi_measured carry the
    noise of communication step ``plant.step_index``
    (:class:`~cobotfmi.core.perturbation.PlantDisturbance`); without a disturbance they
    are R and phi."""
    disturbance = plant.disturbance
    if disturbance is None:
        plant.R_measured, plant.phi_measured = plant.R, plant.phi
        return
    plant.phi = disturbance.reported(plant.motion.phi)
    plant.R_measured, plant.phi_measured = disturbance.measure(plant.R, plant.phi,
                                                               plant.step_index)


class OperatorComponent:
    """An operator model s_dot(t) sampled at the communication points."""

    def __init__(self, model, start_time=0.0):
        self.model = model
        self.time = float(start_time)
        self.speed = float(model(self.time))

    def advance(self, h):
        self.time += h
        self.speed = float(self.model(self.time))

    def set_time(self, t):
        self.time = float(t)
        self.speed = float(self.model(self.time))


class ForceCobotComponent:
    """The force-driven cobot as a co-simulation component.

    State R (task units), phi (rad), the energy state w = sqrt(T.M T) v (sqrt(J)), the
    work W of the operator force and the damping loss D (J). Inputs, held over a step:
    steering rates (rad/s) and the operator force F (N, or N m per angle coordinate).
    :meth:`advance` integrates :func:`~cobotfmi.core.loop.integrate_force_motion`;
    the outputs depend on the state only.

    Parameters
    ----------
    kinematics : CobotKinematics
    R0, phi0 : array_like
    M : array_like, shape (n,)
        Diagonal task inertia (kg or kg m^2, :func:`~cobotfmi.core.force.task_inertia`).
    damping : float
        b (N s/m), >= 0.
    v_start : float
        Initial speed along T (length unit/s).
    substeps : int
        The least number of Runge-Kutta steps per communication step.
    disturbance : PlantDisturbance, optional
        Sideslip and sensor noise, as for :class:`CobotComponent`.

    Attributes
    ----------
    R, phi, T, q, u, disagreement, R_measured, phi_measured
        As :class:`CobotComponent` (u: coupling speeds at speed v).
    v : float
        Speed along T (length unit/s).
    R_dot : ndarray
        v T (task units/s).
    kinetic_energy, work, dissipation : float
        E = w^2/2, W, D (J); E - E(0) = W - D.
    creep, lateral_force : ndarray, shape (p,)
        Creep delta_i (rad) held over the last step and the lateral force lambda_i (N)
        it was evaluated from (zeros on a rigid plant).
    creep_dissipation : float
        Heat of the creeping contacts, sum_i C_i alpha_i^2 |u_i| integrated (J): a
        diagnostic, not taken from E (``docs/force.md``, kinematic creep).
    """

    def __init__(self, kinematics, R0, phi0, M, damping=0.0, v_start=0.0, substeps=1,
                 disturbance=None):
        self.kinematics = kinematics
        self.disturbance = disturbance
        self.step_index = 0
        self.motion = CobotMotion(kinematics, R0, _realised_start(kinematics, phi0, disturbance),
                                  substeps)
        self.M = as_finite_vector(M, "task inertia M", kinematics.task_dimension)
        if not np.all(self.M > 0.0):
            raise CobotValueError(f"task inertia M must be > 0 (kg, kg m^2), got {self.M.tolist()}")
        self.damping = check_nonnegative(damping, "damping", "N s/m")
        if not math.isfinite(v_start):
            raise CobotValueError(f"v_start must be finite (m/s), got {v_start}")
        self.w = energy_state(self.motion.T, self.M, float(v_start))
        self.W = 0.0
        self.D = 0.0
        self.creep_stiffness = None if disturbance is None else check_creep_stiffness(
            disturbance.creep_stiffness, kinematics.cvt_count)
        self.creep = np.zeros(kinematics.cvt_count)
        self.lateral_force = np.zeros(kinematics.cvt_count)
        self.creep_dissipation = 0.0
        self.steering_rates = np.zeros(kinematics.cvt_count)
        self.force = np.zeros(kinematics.task_dimension)
        self._update_outputs()

    def set_inputs(self, steering_rates, force):
        self.steering_rates = as_finite_vector(steering_rates, "plant input steering_rate",
                                               self.kinematics.cvt_count)
        self.force = check_force(force, self.kinematics.task_dimension, "plant input operator_force")

    def advance(self, h):
        motion = self.motion
        substeps = force_substeps_for(h, self.steering_rates, self.v, self.force, self.M,
                                      motion.substeps, self.kinematics.maps.LENGTH_UNIT)
        if self.creep_stiffness is None:
            motion.R, motion.phi, self.w, self.W, self.D, estimate = integrate_force_motion(
                self.kinematics, motion.R, motion.phi, motion.T, self.steering_rates, self.force,
                self.M, self.damping, self.w, self.W, self.D, h, substeps)
        else:
            estimate = self._advance_creeping(h, substeps)
        motion.T = estimate.T
        motion.disagreement = estimate.disagreement
        self.step_index += 1
        self._update_outputs()

    def _advance_creeping(self, h, substeps):
        """One step with kinematic creep: delta from the state at the step's start (on the
        previous step's creep: one fixed-point pass per step), held over the step."""
        motion, kin, C = self.motion, self.kinematics, self.creep_stiffness
        creep, lam, start = creep_step(kin, motion.R, motion.phi, motion.T, self.v,
                                       self.steering_rates, self.force, self.M, self.damping,
                                       self.creep, C)
        alpha = np.array([d * cvt.beta_rate(a) for d, cvt, a in
                          zip(creep, kin.cvts, motion.phi + creep)])
        u = kin.coupling_speeds(motion.R, start, self.v, motion.phi + creep)
        self.creep_dissipation += h * float(np.sum(C * alpha * alpha * np.abs(u)))
        R, phi, self.w, self.W, self.D, estimate = integrate_force_motion(
            kin, motion.R, motion.phi + creep, start, self.steering_rates, self.force,
            self.M, self.damping, self.w, self.W, self.D, h, substeps)
        motion.R = R
        motion.phi = phi - creep
        self.creep, self.lateral_force = creep, lam
        return estimate

    def _update_outputs(self):
        motion, kin = self.motion, self.kinematics
        self.R = motion.R
        self.phi = motion.phi
        self.T = motion.T
        self.v = speed_from_energy_state(motion.T, self.M, self.w)
        self.R_dot = self.v * motion.T
        self.kinetic_energy = 0.5 * self.w * self.w
        self.work = self.W
        self.dissipation = self.D
        self.q = kin.joint_coordinates(motion.R)
        self.u = kin.coupling_speeds(motion.R, motion.T, self.v, motion.phi + self.creep)
        self.disagreement = motion.disagreement
        _measured_outputs(self)

    def get_state(self):
        return {"R": self.motion.R.copy(), "phi": self.motion.phi.copy(), "T": self.motion.T.copy(),
                "disagreement": self.motion.disagreement, "rates": self.steering_rates.copy(),
                "force": self.force.copy(), "w": self.w, "W": self.W, "D": self.D,
                "step_index": self.step_index, "creep": self.creep.copy(),
                "lateral_force": self.lateral_force.copy(),
                "creep_dissipation": self.creep_dissipation}

    def set_state(self, state):
        self.motion.R = np.array(state["R"], dtype=float)
        self.motion.phi = np.array(state["phi"], dtype=float)
        self.motion.T = np.array(state["T"], dtype=float)
        self.motion.disagreement = float(state["disagreement"])
        self.steering_rates = np.array(state["rates"], dtype=float)
        self.force = np.array(state["force"], dtype=float)
        self.w, self.W, self.D = float(state["w"]), float(state["W"]), float(state["D"])
        self.step_index = int(state.get("step_index", 0))
        p = self.kinematics.cvt_count
        self.creep = np.array(state.get("creep", np.zeros(p)), dtype=float)
        self.lateral_force = np.array(state.get("lateral_force", np.zeros(p)), dtype=float)
        self.creep_dissipation = float(state.get("creep_dissipation", 0.0))
        self._update_outputs()


class ModeOutput:
    """Result of :attr:`ModeSteeringComponent.output`.

    Attributes
    ----------
    steering_rates : ndarray
        phi_dot (rad/s).
    T : ndarray
        Allowed direction from phi.
    mode_active : int
        0 path, 1 free, 2 contact with a wall.
    wall : int
        Index of the wall in contact (-1 otherwise).
    wall_distance : float
        Signed distance of the nearest wall (m, > 0 free); inf without walls.
    contact_count : int
        Contacts so far, this one included.
    rate_limited : bool
    disagreement : float
    command : ControlCommand or None
        The path-following command in path mode and in contact, None in free mode.
    steering : SteeringOutput, FreeModeOutput
        The law's own output.
    decision : ModeDecision or None
        The wall mode machine's decision (walls mode).
    """

    __slots__ = ("steering_rates", "T", "mode_active", "wall", "wall_distance", "contact_count",
                 "rate_limited", "disagreement", "command", "steering", "decision")

    def __init__(self, steering, mode_active, wall=-1, wall_distance=math.inf, contact_count=0,
                 decision=None):
        self.steering = steering
        self.steering_rates = steering.steering_rates
        self.T = steering.T
        self.rate_limited = steering.rate_limited
        self.disagreement = steering.disagreement
        self.command = getattr(steering, "command", None)
        self.mode_active = mode_active
        self.wall = wall
        self.wall_distance = wall_distance
        self.contact_count = contact_count
        self.decision = decision


class ModeSteeringComponent:
    """The steering law of a force-driven cobot as a co-simulation component: path,
    free or walls mode.

    Inputs R (task units), phi (rad), s_dot = the cobot's speed v (length unit/s) and
    the operator force F (N, N m). Outputs (:class:`ModeOutput`) depend directly on the
    inputs and on the committed mode: in walls mode the mode machine
    (:class:`~cobotfmi.core.walls.WallModes`) decides from the committed mode and the
    current inputs, and :meth:`advance` commits the decision.

    Parameters
    ----------
    kinematics : CobotKinematics
    mode : str
        "path", "free" or "walls".
    free_law : FreeModeLaw
        Free mode (needed for "free" and "walls"; its M and damping also serve
        :meth:`predict_inputs`).
    wall_modes : WallModes, optional
        The walls (mode "walls").
    path_component : SteeringComponent, optional
        The path-following law (mode "path").
    """

    def __init__(self, kinematics, mode, free_law=None, wall_modes=None, path_component=None):
        if mode not in MODE_NAMES:
            raise CobotValueError(f"controller mode = {mode!r}; expected one of {list(MODE_NAMES)}")
        if mode == "path" and path_component is None:
            raise CobotValueError("mode 'path' needs a path-following law (a path)")
        if mode in ("free", "walls") and free_law is None:
            raise CobotValueError(f"mode {mode!r} needs the free-mode law (mass, damping, "
                                  f"caster_speed)")
        if mode == "walls" and wall_modes is None:
            raise CobotValueError("mode 'walls' needs walls")
        self.kinematics = kinematics
        self.mode = mode
        self.free_law = free_law
        self.wall_modes = wall_modes
        self.path_component = path_component
        self.R = np.zeros(kinematics.task_dimension)
        self.phi = np.zeros(kinematics.cvt_count)
        self.s_dot = 0.0
        self.force = np.zeros(kinematics.task_dimension)
        self.T_reference = None
        self._output = None
        self._prediction = None

    # -- inputs ---------------------------------------------------------------------

    def set_inputs(self, R, phi, s_dot, force):
        """Set all inputs; the outputs are recomputed on demand."""
        if self.path_component is not None:
            self.path_component.set_inputs(R, phi, s_dot)
        self.R = as_finite_vector(R, "controller input R", self.kinematics.task_dimension)
        self.phi = as_finite_vector(phi, "controller input phi", self.kinematics.cvt_count)
        if not math.isfinite(s_dot):
            raise CobotValueError(f"controller input operator_speed must be finite, got {s_dot}")
        self.s_dot = float(s_dot)
        self.force = check_force(force, self.kinematics.task_dimension,
                                 "controller input operator_force")
        self._output = None
        self._prediction = None

    def inputs_changed(self):
        """The input arrays were changed in place."""
        if self.path_component is not None:
            self.path_component.inputs_changed()
        self._output = None

    def initialize(self):
        """Resolve the initial state from the current inputs (call once): the
        orientation of T, the path law's start, and in walls mode a check that R is
        strictly on the free side of every wall (CobotValueError otherwise)."""
        R = self.kinematics.check_configuration(self.R)
        if self.path_component is not None:
            self.path_component.initialize()
        if self.wall_modes is not None:
            self.wall_modes.check_start(R)
        self.T_reference = self.kinematics.task_tangent(R, self.phi).T
        self._output = None

    # -- outputs --------------------------------------------------------------------

    @property
    def has_output(self):
        return self._output is not None

    @property
    def output(self):
        """The :class:`ModeOutput` for the current inputs and the committed mode."""
        if self._output is None:
            self.kinematics.check_configuration(self.R)
            self._output = self._evaluate()
        return self._output

    def _evaluate(self):
        if self.mode == "path":
            return ModeOutput(self.path_component.output, MODE_PATH)
        R, phi, v, F = self.R, self.phi, self.s_dot, self.force
        if self.mode == "free":
            return ModeOutput(self.free_law.evaluate(R, phi, v, F, self.T_reference), MODE_FREE)
        modes, law = self.wall_modes, self.free_law
        estimate = self.kinematics.task_tangent(R, phi, self.T_reference)
        T = estimate.T
        decision = modes.decide(R, T, phi, v, F)
        T_dot_free, _ = free_body_turn_rate(T, v, F, law.M, law.damping, law.caster_speed)
        steering = modes.steering(decision, R, phi, v, T, T_dot_free, estimate.disagreement)
        return ModeOutput(steering, decision.mode, decision.wall, decision.wall_distance,
                          decision.contact_count, decision)

    # -- time -----------------------------------------------------------------------

    def advance(self, h, applied_rates=None):
        """Commit the mode of the current output and integrate the wall (or path) law's
        state over a step of h seconds (as :meth:`SteeringComponent.advance`)."""
        out = self.output
        if self.path_component is not None:
            self.path_component.advance(h, applied_rates)
        modes = self.wall_modes
        if modes is not None:  # the wall law has no state to integrate
            modes.commit(out.decision)
            modes.h_last = float(h)
        self.T_reference = out.T
        rates = out.steering_rates if applied_rates is None else applied_rates
        self._prediction = {"R": self.R.copy(), "phi": self.phi.copy(), "T": out.T,
                            "rates": np.array(rates, dtype=float), "s_dot": self.s_dot,
                            "force": self.force.copy(), "h": float(h)}
        self._output = None

    def predict_inputs(self):
        """Replace the inputs by the force-driven cobot's state predicted at the end of
        the last step (Jacobi masters): :func:`~cobotfmi.core.loop.integrate_force_motion`
        from the last inputs with the rates and force held (the force input itself is
        kept). Returns False if there is nothing to predict from."""
        if self.mode == "path" and self.free_law is None:
            return self.path_component.predict_inputs()
        p = self._prediction
        if p is None:
            return False
        law, kin = self.free_law, self.kinematics
        M, b = law.M, law.damping
        w = energy_state(p["T"], M, p["s_dot"])
        substeps = force_substeps_for(p["h"], p["rates"], p["s_dot"], p["force"], M, 1,
                                      kin.maps.LENGTH_UNIT)
        R, phi, w, _, _, estimate = integrate_force_motion(
            kin, p["R"], p["phi"], p["T"], p["rates"], p["force"], M, b, w, 0.0, 0.0, p["h"],
            substeps)
        self.R, self.phi, self.T_reference = R, phi, estimate.T
        self.s_dot = speed_from_energy_state(estimate.T, M, w)
        if self.path_component is not None:
            self.path_component.set_inputs(R, phi, self.s_dot)
            self.path_component.T_reference = estimate.T
        self._prediction = None
        self._output = None
        return True

    # -- state ------------------------------------------------------------------------

    def get_state(self):
        p = self._prediction
        return {"R": self.R.copy(), "phi": self.phi.copy(), "s_dot": self.s_dot,
                "force": self.force.copy(),
                "T_reference": None if self.T_reference is None else self.T_reference.copy(),
                "walls": None if self.wall_modes is None else self.wall_modes.get_state(),
                "path": None if self.path_component is None else self.path_component.get_state(),
                "prediction": None if p is None else {k: (v.copy() if isinstance(v, np.ndarray)
                                                          else v) for k, v in p.items()}}

    def set_state(self, state):
        self.R = np.array(state["R"], dtype=float)
        self.phi = np.array(state["phi"], dtype=float)
        self.s_dot = float(state["s_dot"])
        self.force = np.array(state["force"], dtype=float)
        T = state["T_reference"]
        self.T_reference = None if T is None else np.array(T, dtype=float)
        if self.wall_modes is not None:
            self.wall_modes.set_state(state["walls"])
        if self.path_component is not None:
            self.path_component.set_state(state["path"])
        p = state.get("prediction")
        self._prediction = None if p is None else {
            k: (np.array(v, dtype=float) if k in ("R", "phi", "T", "rates", "force") else float(v))
            for k, v in p.items()}
        self._output = None


class ForceOperatorComponent:
    """An operator force profile F(t, R, R_dot) sampled at the communication points
    (:mod:`cobotfmi.core.operator`). Inputs R and R_dot (the plant's outputs, read by
    the hand model); output ``force`` (N, N m)."""

    def __init__(self, profile, start_time=0.0):
        self.profile = profile
        self.time = float(start_time)
        n = profile.dimension
        self.R = np.zeros(n)
        self.R_dot = np.zeros(n)
        self._force = None

    def set_inputs(self, R, R_dot):
        n = self.profile.dimension
        self.R = as_finite_vector(R, "operator input R", n)
        self.R_dot = as_finite_vector(R_dot, "operator input R_dot", n)
        self._force = None

    @property
    def force(self):
        """F at the current time and inputs (N, or N m per angle coordinate)."""
        if self._force is None:
            self._force = self.profile(self.time, self.R, self.R_dot)
        return self._force

    def advance(self, h):
        self.time += h
        self._force = None

    def set_time(self, t):
        self.time = float(t)
        self._force = None
