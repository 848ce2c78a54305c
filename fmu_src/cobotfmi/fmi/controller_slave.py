"""The Controller FMU's slave: the path-following controller."""

import math
from types import SimpleNamespace

import numpy as np

from ..core.components import SteeringComponent
from ..core.errors import CobotValueError
from ..core.parameters import (CONTROLLER_OPTIONS, MODE_PARAMETERS, OUTER_LOOP_PARAMETERS,
                               PATH_PARAMETERS, controller_settings, mode_steering,
                               steering_controller)
from ..core.walls import MODE_CONTACT, MODE_PATH
from .architecture_slave import ArchitectureSlave


class ControllerSlave(ArchitectureSlave):
    """Path-following controller (paper section III, Fig. 7 left).

    From the measured steering angles phi and configuration R it forms the allowed
    direction T (forward tangent transformation, eqs. 27-31), the feedback-linearising
    command kappa N, s_p'' (eqs. 34-40) with the outer loop nu = -K [dR; dR'], and the
    steering rates (eqs. 17-19, 22, 26). It integrates s_p and s_p' itself (dynamic
    extension). The steering rates depend directly on all three inputs.

    Modes (parameter mode, docs/force.md): 'path' as above; 'free': the
    cobot moves as the free body M R'' = F - b R' under the operator force
    operator_force[k], the commanded turn of T being a_perp/v with
    a = M^-1 (F - b v T) (a_perp/(sigma v0) below the caster_speed v0), mapped to
    steering rates like the path law's command; 'walls': free, and following a wall
    (the walls text: lines, circles, splines with their free side) with the path law
    from the moment its distance falls to the anticipation distance while moving
    towards it, until the operator pushes back into the free region by more than
    wall_release_force. The speed input operator_speed is then the Cobot's v.
    Outputs mode_active (0 path, 1 free, 2 contact), wall_distance, contact_count.
    """

    fmu_state_attributes = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._register_architecture_parameters()
        self._register_path_parameters()
        self._register_options()
        inputs = self._register_inputs()
        self._register_outputs(*inputs)
        self._register_modes(*inputs)  # after the path interface: its value references stay
        self._register_outer_loop()  # after the modes, for the same reason
        self.component = None
        #: mode "free" or "walls": a ModeSteeringComponent (else a SteeringComponent)
        self.mode_driven = False
        self._was_limited = False
        #: inputs set since the last step (else the outputs are for the predicted state)
        self._fresh = True
        #: the component's outputs are out of date (inputs set, step taken, state restored)
        self._stale = True
        #: the steering rates the master last read: the ones the cobot holds next
        self._delivered = None

    # -- interface --------------------------------------------------------------------

    def _register_path_parameters(self):
        n, length, units = self.MAPS.TASK_DIMENSION, self.MAPS.LENGTH_UNIT, self.task_units
        self.path_type = "line"
        self.add_string("path_type", "parameter", "fixed",
                        "pre-planned path: 'line', 'circle', 'helix' or 'spline'", start="line")
        self.add_real_vector("path_point", "parameter", "fixed", units, "line: a point on the line",
                             start=[0.0] * n)
        self.add_real_vector("path_direction", "parameter", "fixed", units, "line: its direction",
                             start=[1.0] + [0.0] * (n - 1))
        self.add_real_vector("path_center", "parameter", "fixed", units,
                             "circle, helix: the centre (helix: its point at sigma = 0 minus radius e1)",
                             start=[0.0] * n)
        self.path_radius = 1.0
        self.add_real("path_radius", "parameter", "fixed", length, "circle, helix: radius",
                      start=1.0, min=0.0)
        self.path_rise_per_radian = 1.0
        self.add_real("path_rise_per_radian", "parameter", "fixed", f"{length}/rad",
                      "helix: rise along its axis per radian of turn", start=1.0)
        eye = np.eye(n)
        for k in range(1, min(n, 3) + 1):
            self.add_real_vector(f"path_axis{k}", "parameter", "fixed", units,
                                 f"circle, helix: axis e{k} of the path's frame",
                                 start=eye[k - 1].tolist())
        self.path_waypoints = ""
        self.add_string("path_waypoints", "parameter", "fixed",
                        "spline: waypoints 'x y; x y; ...' in task units", start="")
        self.path_closed = False
        self.add_boolean("path_closed", "parameter", "fixed", "spline: closed loop", start=False)

    def _register_options(self):
        length = self.MAPS.LENGTH_UNIT
        for name in ("pole_1_real", "pole_1_imag", "pole_2_real", "pole_2_imag"):
            value = -2.0 if name.endswith("real") else 0.0
            setattr(self, name, value)
            self.add_real(name, "parameter", "fixed", f"1/{length}",
                          f"outer-loop pole {name[5]} ({name[7:]} part) per unit path length",
                          start=value)
        self.add_real("s_p_start", "parameter", "fixed", length,
                      "initial reference path length s_p(0) (used unless s_p_start_closest)",
                      start=0.0)
        self.add_boolean("s_p_start_closest", "parameter", "fixed",
                         "start s_p at the path point closest to R(0)", start=True)
        self.add_real("s_p_prime_start", "parameter", "fixed", "1",
                      "initial d s_p / d s_T (used unless s_p_prime_start_from_tangent)", start=1.0)
        self.add_boolean("s_p_prime_start_from_tangent", "parameter", "fixed",
                         "start with s_p' = T(0) . T_p(s_p(0))", start=True)
        self.add_real("agreement_gain", "parameter", "fixed", f"1/{length}",
                      "redundant cobots: rate at which each CVT is steered towards agreement with "
                      "the consensus allowed direction", start=10.0, min=0.0)
        self.add_real("steering_rate_limit", "parameter", "fixed", "rad/s",
                      "largest commanded |steering rate|; 0 for no limit", start=0.0, min=0.0)
        self.add_real("singularity_threshold", "parameter", "fixed", "1",
                      "smallest |T . T_p| used in M^-1; below it the command is bounded and "
                      "command_limited is true", start=0.05, min=1e-6, max=0.99)

    def _register_inputs(self):
        """The inputs phi, R, s_dot; setters mark the outputs stale (computed on demand).
        Returns the names of the phi inputs, of the R inputs and of all inputs."""
        n, p = self.MAPS.TASK_DIMENSION, len(self.MAPS.CVTS)
        units, cvt_names = self.task_units, self.cvt_names
        self._phi = np.zeros(p)
        self._R = np.array([1.0] + [0.0] * (n - 1))
        self._s_dot = 0.0
        for i in range(p):
            self.add_real(f"phi[{i + 1}]", "input", "continuous", "rad",
                          f"measured steering angle of {cvt_names[i]}", start=0.0,
                          getter=lambda i=i: float(self._phi[i]),
                          setter=lambda v, i=i: self._set_input(self._phi, i, v))
        for k in range(n):
            self.add_real(f"R[{k + 1}]", "input", "continuous", units[k],
                          f"measured configuration {self.task_names[k]}", start=float(self._R[k]),
                          getter=lambda k=k: float(self._R[k]),
                          setter=lambda v, k=k: self._set_input(self._R, k, v))
        self.add_real("operator_speed", "input", "continuous", f"{self.MAPS.LENGTH_UNIT}/s",
                      "path speed s_dot along the allowed direction T", start=0.0,
                      getter=lambda: self._s_dot, setter=self._set_speed)
        phi_in = [f"phi[{i + 1}]" for i in range(p)]
        R_in = [f"R[{k + 1}]" for k in range(n)]
        return phi_in, R_in, phi_in + R_in + ["operator_speed"]

    def _register_outputs(self, phi_in, R_in, inputs):
        n, p, length = self.MAPS.TASK_DIMENSION, len(self.MAPS.CVTS), self.MAPS.LENGTH_UNIT
        units, out = self.task_units, self._out
        for i in range(p):
            self.add_real(f"steering_rate[{i + 1}]", "output", "continuous", "rad/s",
                          f"commanded steering rate of {self.cvt_names[i]}",
                          getter=lambda i=i: self._rate(i), depends_on=inputs)
        for k in range(n):
            self.add_real(f"R_p[{k + 1}]", "output", "continuous", units[k],
                          f"reference point R_p(s_p), {self.task_names[k]}",
                          getter=lambda k=k: float(self._command().R_p[k]), depends_on=())
            self.add_real(f"dR[{k + 1}]", "output", "continuous", units[k],
                          f"configuration error R - R_p, {self.task_names[k]} (eq. 34)",
                          getter=lambda k=k: float(self._command().dR[k]), depends_on=R_in)
            self.add_real(f"T[{k + 1}]", "output", "continuous", "1",
                          f"allowed direction computed from phi, element {k + 1}",
                          getter=lambda k=k: float(out().T[k]), depends_on=phi_in + R_in)
        self.add_real("s_p", "output", "continuous", length, "reference path length s_p",
                      getter=lambda: self._state_value("s_p"), depends_on=())
        self.add_real("s_p_prime", "output", "continuous", "1",
                      "d s_p / d s_T along the signed path length of R_dot = T s_dot "
                      "(s_p' while the operator pushes forward)",
                      getter=lambda: self._state_value("progress_ratio"), depends_on=())
        self.add_real("path_distance", "output", "continuous", length,
                      "distance from R to the closest point of the path",
                      getter=self._path_distance, depends_on=R_in)
        self.add_real("singularity_margin", "output", "continuous", "1",
                      "T . T_p (det M = -T . T_p; the controller is singular at 0)",
                      getter=lambda: float(self._command().singularity_margin), depends_on=phi_in + R_in)
        self.add_boolean("command_limited", "output", "discrete",
                         "true while the command is bounded near the singularity or by the "
                         "steering-rate limit", getter=self._limited, depends_on=inputs)

    def _register_modes(self, phi_in, R_in, inputs):
        """Free mode and walls: parameters, the input operator_force and the
        outputs mode_active, wall_distance, contact_count."""
        length = self.MAPS.LENGTH_UNIT
        self.mode = "path"
        self.add_string("mode", "parameter", "fixed",
                        "'path': follow the path; 'free': move as the free body "
                        "M R'' = F - b R'; 'walls': free, following a wall from contact until "
                        "the operator pushes back into the free region", start="path")
        for name, unit, text, value, low in [
                ("mass", "kg", "free/walls: payload mass m, M_k of each length coordinate",
                 1.0, None),
                ("rotational_inertia", "kg.m2",
                 "free/walls: rotational inertia J, M_k of each angle coordinate", 1.0, None),
                ("damping", f"N.s/{length}", "free/walls: damping b along the motion", 0.0, None),
                ("caster_speed", f"{length}/s", "free/walls: v0, below which the cobot turns "
                 "towards the push at |a_perp|/v0 rad/s (a caster)", 0.05, None),
                ("wall_release_force", "N", "walls: push n_in.F into the free region that "
                 "leaves a wall (contact needs n_in.F < half of it)", 5.0, None)]:
            setattr(self, name, value)
            self.add_real(name, "parameter", "fixed", unit, text, start=value, min=low)
        self.walls = ""
        self.add_string("walls", "parameter", "fixed",
                        "walls: 'line point X Y direction X Y free left|right | circle center X Y "
                        "radius R free left|right | spline waypoints X Y; X Y; ... closed 0|1 "
                        "free left|right' (task units; free side along the wall's direction)",
                        start="")
        force_in = self._register_force_input("free/walls", self._set_input)
        inputs = inputs + force_in
        self.add_integer("mode_active", "output", "discrete",
                         "active mode: 0 path, 1 free, 2 in contact with a wall",
                         getter=self._mode_active, depends_on=inputs)
        self.add_real("wall_distance", "output", "continuous", length,
                      "signed distance d of the nearest wall, > 0 on its free side; 0 where there "
                      "is no wall (modes 'path' and 'free', where contact_count stays 0)",
                      getter=self._wall_distance, depends_on=R_in)
        self.add_integer("contact_count", "output", "discrete",
                         "number of wall contacts so far (the one starting now included)",
                         getter=self._contact_count, depends_on=inputs)
        for name in [f"steering_rate[{i + 1}]" for i in range(len(self.MAPS.CVTS))] + [
                "command_limited"]:
            self.set_dependencies(name, depends_on=inputs)

    def _register_outer_loop(self):
        """The outer loop's choice (paper or integral), the third pole and the integral
        state's output (docs/integral.md)."""
        length = self.MAPS.LENGTH_UNIT
        self.outer_loop = "paper"
        self.add_string("outer_loop", "parameter", "fixed",
                        "'paper': nu = -k_p dR - k_d dR' (poles 1, 2); 'integral': "
                        "nu = -k_i z - k_p dR - k_d dR' with z' = dR (poles 1, 2, 3)",
                        start="paper")
        for name in ("pole_3_real", "pole_3_imag"):
            value = -2.0 if name.endswith("real") else 0.0
            setattr(self, name, value)
            self.add_real(name, "parameter", "fixed", f"1/{length}",
                          f"outer-loop pole 3 ({name[7:]} part) per unit path length "
                          f"(outer_loop 'integral' only)", start=value)
        for k, unit in enumerate(self.task_units):
            self.add_real(f"z[{k + 1}]", "output", "continuous",
                          f"{unit}2" if unit == length else f"{unit}.{length}",
                          f"integral of dR[{k + 1}] along the travelled path length "
                          f"(outer_loop 'integral'; 0 otherwise)",
                          getter=lambda k=k: self._integral_value(k), depends_on=())

    def _integral_value(self, k):
        if self.mode_driven or self.component is None or self.component.z is None:
            return 0.0
        return float(self.component.z[k])

    # -- inputs ---------------------------------------------------------------------

    def _set_input(self, array, index, value):
        array[index] = value
        self._fresh = self._stale = True

    def _set_speed(self, value):
        self._s_dot = float(value)
        self._fresh = self._stale = True

    # -- outputs --------------------------------------------------------------------

    _NO_OUTPUT = None

    def _out(self):
        """The component's outputs for the current inputs; after a step without new
        inputs (Jacobi stepping) those for the inputs predicted at the new time."""
        if self.component is None or self.error_message is not None:
            return self._placeholder()
        c = self.component
        try:
            if self._stale:
                if self._fresh or not c.predict_inputs():
                    if self.mode_driven:
                        c.set_inputs(self._R, self._phi, self._s_dot, self.operator_force)
                    else:
                        c.set_inputs(self._R, self._phi, self._s_dot)
                self._stale = False
            return c.output
        except CobotValueError as error:
            self.report_error(f"{type(self).__name__}: {error}")
            return self._placeholder()

    def _rate(self, i):
        out = self._out()
        self._delivered = out.steering_rates
        return float(out.steering_rates[i])

    def _placeholder(self):
        """Outputs before initialisation or after an error: zeros (R_p at the start)."""
        if self._NO_OUTPUT is None:
            n, p = self.MAPS.TASK_DIMENSION, len(self.MAPS.CVTS)
            command = SimpleNamespace(R_p=np.zeros(n), dR=np.zeros(n), singularity_margin=1.0,
                                      limited=False)
            type(self)._NO_OUTPUT = SimpleNamespace(steering_rates=np.zeros(p), T=np.zeros(n),
                                                     command=command, rate_limited=False,
                                                     mode_active=MODE_PATH, wall=-1,
                                                     wall_distance=0.0, contact_count=0)
        return self._NO_OUTPUT

    def _command(self):
        """The path-following command of the current output; in free mode (no path law
        active) a stand-in: R_p = R, dR = 0, singularity margin 1, not limited."""
        command = self._out().command
        if command is None:
            return SimpleNamespace(R_p=self._R.copy(), dR=np.zeros(self.MAPS.TASK_DIMENSION),
                                   singularity_margin=1.0, limited=False)
        return command

    def _state_value(self, name):
        if self.mode_driven:  # the wall law's state in contact, 0 in free mode
            modes = None if self.component is None else self.component.wall_modes
            if modes is None or modes.mode != MODE_CONTACT:
                return 0.0
            return float(modes.s_p if name == "s_p" else modes.progress_ratio)
        if self.component is None or getattr(self.component, name) is None:
            return 0.0
        return float(getattr(self.component, name))

    def _path_distance(self):
        if self.component is None or self.error_message is not None:
            return 0.0
        if self.mode_driven:  # |d| of the wall in contact, 0 in free mode
            out = self._out()
            if out.mode_active != MODE_CONTACT:
                return 0.0
            return abs(float(out.decision.checks[out.wall].where.distance))
        return float(self.component.path_distance())

    def _mode_value(self, name, path_value):
        if not self.mode_driven:
            return path_value
        return getattr(self._out(), name)

    def _mode_active(self):
        return int(self._mode_value("mode_active", MODE_PATH))

    def _wall_distance(self):
        """d of the nearest wall; 0 without walls (the core's +inf is no FMU output)."""
        distance = float(self._mode_value("wall_distance", 0.0))
        return distance if math.isfinite(distance) else 0.0

    def _contact_count(self):
        return int(self._mode_value("contact_count", 0))

    def _limited(self):
        out = self._out()
        return bool(self._command().limited or out.rate_limited)

    # -- life cycle -------------------------------------------------------------------

    def _build(self):
        """The controller component for the current parameter values, initialised with
        the current inputs."""
        parameters = self.values_of(PATH_PARAMETERS + CONTROLLER_OPTIONS + MODE_PARAMETERS
                                    + OUTER_LOOP_PARAMETERS)
        settings = controller_settings(parameters, self.MAPS.TASK_DIMENSION)
        self.mode_driven = settings.mode != "path"
        if self.mode_driven:
            component = mode_steering(self._kinematics(), settings)
            component.set_inputs(self._R, self._phi, self._s_dot, self.operator_force)
        else:
            steering = steering_controller(self._kinematics(), settings)
            component = SteeringComponent(steering, settings.s_p0, settings.s_p_prime0)
            component.set_inputs(self._R, self._phi, self._s_dot)
        component.initialize()
        self.component = component
        self._stale = False

    def on_exit_initialization_mode(self):
        try:
            self._build()
        except CobotValueError as error:
            self.report_error(f"{type(self).__name__}: invalid set-up: {error}")

    def step(self, current_time, step_size):
        if self.component is None:
            return self.report_error(f"{type(self).__name__}: not initialised")
        out = self._out()
        if self.error_message is not None:
            return False
        command = self._command()
        limited = bool(command.limited)
        if limited != self._was_limited:
            self._was_limited = limited
            if limited:
                self.log_warning(
                    f"t = {current_time:.6g} s: T . T_p = {command.singularity_margin:.3g} is below the "
                    f"singularity threshold {self.singularity_threshold:g}; the command is bounded")
            else:
                self.log_info(f"t = {current_time:.6g} s: the singularity margin has recovered")
        if self.mode_driven:
            self._log_mode_switch(current_time, out)
        self.component.advance(step_size, self._delivered)
        self._fresh = False
        self._stale = True
        return True

    def _log_mode_switch(self, current_time, out):
        decision = out.decision
        if decision is None or not (decision.entered or decision.released):
            return
        if decision.entered:
            check = decision.checks[decision.wall]
            self.log_info(f"t = {current_time:.6g} s: contact {decision.contact_count} with wall "
                          f"{decision.wall + 1} at d = {check.where.distance:.4g} "
                          f"{self.MAPS.LENGTH_UNIT} (trigger distance {check.trigger:.4g})")
        else:
            self.log_info(f"t = {current_time:.6g} s: released from the wall (n_in.F above "
                          f"wall_release_force = {self.wall_release_force:g} N)")

    def get_internal_state(self):
        return {"component": None if self.component is None else self.component.get_state(),
                "was_limited": self._was_limited,
                "inputs": [self._R.copy(), self._phi.copy(), self._s_dot],
                "fresh": self._fresh, "stale": self._stale,
                "delivered": None if self._delivered is None else np.array(self._delivered)}

    def set_internal_state(self, state):
        self._R[:], self._phi[:], self._s_dot = state["inputs"]
        self._was_limited = state["was_limited"]
        self._fresh = bool(state["fresh"])
        delivered = state["delivered"]
        self._delivered = None if delivered is None else np.array(delivered, dtype=float)
        if state["component"] is not None:
            self._build()  # from the restored parameters: path, gains and kinematics may differ
            self.component.set_state(state["component"])
        # whether the outputs still wait for the prediction (or for new inputs): the saved
        # moment's outputs are those of the restored component if they were computed then
        self._stale = bool(state.get("stale", True))
