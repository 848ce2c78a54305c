"""The project's FMU slaves: cobot plant, path-following controller, operator.

Each is a thin adapter: it registers variables (with units, descriptions, ranges and
dependencies), reads its inputs, calls a component of :mod:`cobotfmi.core.components`
and writes its outputs. A generated slave script binds a class to one architecture by
setting ``MAPS`` (the generated kinematic-maps module). At FMU runtime this module and
everything it imports use only numpy, pythonfmu and the standard library.

Errors in parameters or inputs are reported through the FMI log with status
fmi2Error; the failing ``fmi2DoStep`` (or the next one, for errors found during
initialisation) returns fmi2Discard and the instance stays in the error state
(see :mod:`.slavebase`).
"""

import math

import numpy as np

from ..core.components import CobotComponent, OperatorComponent, SteeringComponent
from ..core.controller import PathFollowingLaw
from ..core.errors import CobotValueError
from ..core.kinematics import CobotKinematics
from ..core.loop import SteeringLaw
from ..core.operator import make_operator
from ..core.paths import make_path
from .slavebase import CobotSlave

PATH_TYPES = ("line", "circle", "helix", "spline")
PROFILES = ("constant", "ramp", "table")


def parse_numbers(text, what):
    """Numbers separated by spaces or commas, e.g. ``"0, 3, 6"``."""
    try:
        values = [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise CobotValueError(f"{what} must be numbers separated by spaces or commas, got {text!r}") from None
    return values


def parse_points(text, dimension, what):
    """Points separated by semicolons, coordinates by spaces or commas:
    ``"2 0; 1 1.5; -1 1.5"``."""
    points = [parse_numbers(part, what) for part in text.split(";") if part.strip()]
    bad = [i + 1 for i, p in enumerate(points) if len(p) != dimension]
    if bad:
        raise CobotValueError(
            f"{what}: point(s) {bad} do not have {dimension} coordinates; expected "
            f"'x y; x y; ...' with {dimension} numbers per point")
    return points


def format_points(points):
    return "; ".join(" ".join(repr(float(x)) for x in p) for p in points)


def format_numbers(values):
    return " ".join(repr(float(x)) for x in values)


class _ArchitectureSlave(CobotSlave):
    """Common parts of the plant and controller slaves of one architecture."""

    #: The generated kinematic-maps module (set by the generated slave script).
    MAPS = None

    def _register_architecture_parameters(self):
        maps = self.MAPS
        self.architecture_parameters = {}
        for name, default, unit, description, low, high in maps.PARAMETERS:
            self.architecture_parameters[name] = float(default)
            self.add_real(name, "parameter", "fixed", unit, description, start=float(default),
                          min=low, max=high,
                          getter=lambda name=name: self.architecture_parameters[name],
                          setter=lambda value, name=name: self.architecture_parameters.__setitem__(
                              name, float(value)))

    def _kinematics(self):
        return CobotKinematics(self.MAPS, dict(self.architecture_parameters))

    @property
    def task_units(self):
        return [unit for _, unit, _ in self.MAPS.TASK_COORDINATES]

    @property
    def task_names(self):
        return [name for name, _, _ in self.MAPS.TASK_COORDINATES]


class CobotPlantSlave(_ArchitectureSlave):
    """Cobot model in steering space (paper Fig. 7, right).

    Integrates the steering angles from the steering rates and the configuration from
    R_dot = T(R, phi) s_dot (eq. 2), by fourth-order Runge-Kutta over each
    communication step with the inputs held constant. No output depends directly on
    an input.
    """

    fmu_state_attributes = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        maps = self.MAPS
        n, N, p = maps.TASK_DIMENSION, maps.JOINT_DIMENSION, len(maps.CVTS)
        task = maps.TASK_COORDINATES
        length = maps.LENGTH_UNIT
        coupling_units = [spec[2] for spec in maps.CVTS]
        cvt_names = [spec[1] for spec in maps.CVTS]
        self._register_architecture_parameters()
        self.add_real_vector("R_start", "parameter", "fixed", self.task_units,
                             [f"initial {d} ({c})" for c, _, d in task], start=[1.0] + [0.0] * (n - 1))
        self.add_real_vector("phi_start", "parameter", "fixed", "rad",
                             [f"initial steering angle of {c}" for c in cvt_names], start=[0.0] * p)
        self.substeps = 1
        self.add_integer("substeps", "parameter", "fixed",
                         "Runge-Kutta steps per communication step", start=1, min=1, max=1000)
        self.add_real_vector("steering_rate", "input", "continuous", "rad/s",
                             [f"steering rate phi_dot of {c}" for c in cvt_names], start=[0.0] * p)
        self.operator_speed = 0.0
        self.add_real("operator_speed", "input", "continuous", f"{length}/s",
                      "path speed s_dot along the allowed direction T, set by the operator", start=0.0)
        self.add_real_vector("R", "output", "continuous", self.task_units,
                             [f"configuration: {d} ({c})" for c, _, d in task], size=n)
        self.add_real_vector("phi", "output", "continuous", "rad",
                             [f"steering angle of {c} (fixed-frame heading for a wheel)" for c in cvt_names],
                             size=p)
        self.add_real_vector("T", "output", "continuous", "1",
                             "allowed direction: unit tangent in task space (eq. 2)", size=n)
        self.add_real_vector("q", "output", "continuous",
                             [unit for _, unit, _ in maps.JOINT_COORDINATES],
                             [f"joint coordinate {c}: {d}" for c, _, d in maps.JOINT_COORDINATES], size=N)
        self.add_real_vector("u", "output", "continuous", [f"{u}/s" for u in coupling_units],
                             [f"coupling-space speed u of {c} over the last step (positive along "
                              f"t(phi))" for c in cvt_names], size=p)
        self.wheel_disagreement = 0.0
        self.add_real("wheel_disagreement", "output", "continuous", "1",
                      "smallest singular value of the stacked CVT constraints (0 when the CVTs "
                      "agree on one allowed direction; always 0 for a non-redundant cobot)")
        self.path_length = 0.0
        self.add_real("path_length", "output", "continuous", length,
                      "path length travelled, integral of |s_dot| dt")
        self.component = None

    def _build(self):
        kin = self._kinematics()
        self.component = CobotComponent(kin, self.R_start, self.phi_start, int(self.substeps))
        self._publish()

    def _publish(self):
        c = self.component
        self.R[:] = c.R
        self.phi[:] = c.phi
        self.T[:] = c.T
        self.q[:] = c.q
        self.u[:] = c.u
        self.wheel_disagreement = float(c.disagreement)

    def on_enter_initialization_mode(self):
        self._try(self._build)

    def on_exit_initialization_mode(self):
        self.path_length = 0.0
        self._try(self._build)

    def _try(self, action):
        try:
            action()
        except CobotValueError as error:
            self.report_error(f"{type(self).__name__}: {error}")

    def step(self, current_time, step_size):
        try:
            self.component.set_inputs(self.steering_rate, self.operator_speed)
            self.component.advance(step_size)
        except CobotValueError as error:
            return self.report_error(f"{type(self).__name__} at t = {current_time:.6g} s: {error}")
        self.path_length += abs(self.operator_speed) * step_size
        self._publish()
        return True

    def get_internal_state(self):
        return {"component": self.component.get_state() if self.component else None}

    def set_internal_state(self, state):
        if state["component"] is not None:
            # rebuild from the parameter values just restored (the instance may have been
            # initialised with others, or not at all), then restore the dynamic state
            self._build()
            self.component.set_state(state["component"])
            self._publish()  # _build() published the start values over the restored outputs


class ControllerSlave(_ArchitectureSlave):
    """Path-following controller (paper section III, Fig. 7 left).

    From the measured steering angles phi and configuration R it forms the allowed
    direction T (forward tangent transformation, eqs. 27-31), the feedback-linearising
    command kappa N, s_p'' (eqs. 34-40) with the outer loop nu = -K [dR; dR'], and the
    steering rates (eqs. 17-19, 22, 26). It integrates s_p and s_p' itself (dynamic
    extension). The steering rates depend directly on all three inputs.
    """

    fmu_state_attributes = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        maps = self.MAPS
        n, p = maps.TASK_DIMENSION, len(maps.CVTS)
        length = maps.LENGTH_UNIT
        units = self.task_units
        cvt_names = [spec[1] for spec in maps.CVTS]
        self._register_architecture_parameters()
        # -- path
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
        for k in (1, 2, 3):
            if k <= n:
                self.add_real_vector(f"path_axis{k}", "parameter", "fixed", units,
                                     f"circle, helix: axis e{k} of the path's frame",
                                     start=eye[k - 1].tolist())
        self.path_waypoints = ""
        self.add_string("path_waypoints", "parameter", "fixed",
                        "spline: waypoints 'x y; x y; ...' in task units", start="")
        self.path_closed = False
        self.add_boolean("path_closed", "parameter", "fixed", "spline: closed loop", start=False)
        # -- outer loop and controller options
        poles = {"pole_1_real": -2.0, "pole_1_imag": 0.0, "pole_2_real": -2.0, "pole_2_imag": 0.0}
        for name, value in poles.items():
            setattr(self, name, value)
            self.add_real(name, "parameter", "fixed", f"1/{length}",
                          f"outer-loop pole {name[5]} ({name[7:]} part) per unit path length",
                          start=value)
        self.s_p_start = 0.0
        self.add_real("s_p_start", "parameter", "fixed", length,
                      "initial reference path length s_p(0) (used unless s_p_start_closest)", start=0.0)
        self.s_p_start_closest = True
        self.add_boolean("s_p_start_closest", "parameter", "fixed",
                         "start s_p at the path point closest to R(0)", start=True)
        self.s_p_prime_start = 1.0
        self.add_real("s_p_prime_start", "parameter", "fixed", "1",
                      "initial d s_p / d s_T (used unless s_p_prime_start_from_tangent)", start=1.0)
        self.s_p_prime_start_from_tangent = True
        self.add_boolean("s_p_prime_start_from_tangent", "parameter", "fixed",
                         "start with s_p' = T(0) . T_p(s_p(0))", start=True)
        self.agreement_gain = 10.0
        self.add_real("agreement_gain", "parameter", "fixed", f"1/{length}",
                      "redundant cobots: rate at which each CVT is steered towards agreement with "
                      "the consensus allowed direction", start=10.0, min=0.0)
        self.steering_rate_limit = 0.0
        self.add_real("steering_rate_limit", "parameter", "fixed", "rad/s",
                      "largest commanded |steering rate|; 0 for no limit", start=0.0, min=0.0)
        self.singularity_threshold = 0.05
        self.add_real("singularity_threshold", "parameter", "fixed", "1",
                      "smallest |T . T_p| used in M^-1; below it the command is bounded and "
                      "command_limited is true", start=0.05, min=1e-6, max=0.99)
        # -- inputs (setters invalidate the outputs, which are computed on demand)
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
        self.add_real("operator_speed", "input", "continuous", f"{length}/s",
                      "path speed s_dot along the allowed direction T", start=0.0,
                      getter=lambda: self._s_dot, setter=self._set_speed)
        phi_in = [f"phi[{i + 1}]" for i in range(p)]
        R_in = [f"R[{k + 1}]" for k in range(n)]
        inputs = phi_in + R_in + ["operator_speed"]
        # -- outputs
        out = self._out
        for i in range(p):
            self.add_real(f"steering_rate[{i + 1}]", "output", "continuous", "rad/s",
                          f"commanded steering rate of {cvt_names[i]}",
                          getter=lambda i=i: self._rate(i), depends_on=inputs)
        for k in range(n):
            self.add_real(f"R_p[{k + 1}]", "output", "continuous", units[k],
                          f"reference point R_p(s_p), {self.task_names[k]}",
                          getter=lambda k=k: float(out().command.R_p[k]), depends_on=())
            self.add_real(f"dR[{k + 1}]", "output", "continuous", units[k],
                          f"configuration error R - R_p, {self.task_names[k]} (eq. 34)",
                          getter=lambda k=k: float(out().command.dR[k]), depends_on=R_in)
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
                      "distance from R to the closest point of the path", getter=self._path_distance,
                      depends_on=R_in)
        self.add_real("singularity_margin", "output", "continuous", "1",
                      "T . T_p (det M = -T . T_p; the controller is singular at 0)",
                      getter=lambda: float(out().command.singularity_margin), depends_on=phi_in + R_in)
        self.add_boolean("command_limited", "output", "discrete",
                         "true while the command is bounded near the singularity or by the "
                         "steering-rate limit", getter=self._limited, depends_on=inputs)
        self.component = None
        self._was_limited = False
        #: inputs set since the last step (else the outputs are for the predicted state)
        self._fresh = True
        #: the steering rates the master last read: the ones the cobot holds next
        self._delivered = None

    # -- inputs ---------------------------------------------------------------------

    def _set_input(self, array, index, value):
        array[index] = value
        self._fresh = True
        if self.component is not None:
            self.component.inputs_changed()

    def _set_speed(self, value):
        self._s_dot = float(value)
        self._fresh = True
        if self.component is not None:
            self.component.inputs_changed()

    # -- outputs --------------------------------------------------------------------

    _NO_OUTPUT = None

    def _out(self):
        if self.component is None or self.error_message is not None:
            return self._placeholder()
        c = self.component
        if not c.has_output:
            try:
                # A master that reads outputs after a step without setting inputs first
                # (Jacobi stepping) gets them for the predicted state at the new time.
                if self._fresh or not c.predict_inputs():
                    c.set_inputs(self._R, self._phi, self._s_dot)
                return c.output
            except CobotValueError as error:
                self.report_error(f"{type(self).__name__}: {error}")
                return self._placeholder()
        return c.output

    def _rate(self, i):
        out = self._out()
        self._delivered = out.steering_rates
        return float(out.steering_rates[i])

    def _placeholder(self):
        """Outputs before initialisation or after an error: zeros (R_p at the start)."""
        if self._NO_OUTPUT is None:
            from types import SimpleNamespace
            n, p = self.MAPS.TASK_DIMENSION, len(self.MAPS.CVTS)
            command = SimpleNamespace(R_p=np.zeros(n), dR=np.zeros(n), singularity_margin=1.0,
                                      limited=False)
            type(self)._NO_OUTPUT = SimpleNamespace(steering_rates=np.zeros(p), T=np.zeros(n),
                                                     command=command, rate_limited=False)
        return self._NO_OUTPUT

    def _state_value(self, name):
        if self.component is None or getattr(self.component, name) is None:
            return 0.0
        return float(getattr(self.component, name))

    def _path_distance(self):
        if self.component is None or self.error_message is not None:
            return 0.0
        return float(self.component.path_distance())

    def _limited(self):
        out = self._out()
        return bool(out.command.limited or out.rate_limited)

    # -- life cycle -------------------------------------------------------------------

    def _path_spec(self):
        n = self.MAPS.TASK_DIMENSION
        kind = self.path_type
        if kind == "line":
            return {"type": "line", "point": self.path_point, "direction": self.path_direction}
        axes = {f"axis{k}": getattr(self, f"path_axis{k}") for k in (1, 2, 3) if k <= n}
        if kind == "circle":
            return {"type": "circle", "center": self.path_center, "radius": self.path_radius,
                    "axis1": axes["axis1"], "axis2": axes["axis2"]}
        if kind == "helix":
            return {"type": "helix", "center": self.path_center, "radius": self.path_radius,
                    "rise_per_radian": self.path_rise_per_radian, **axes}
        if kind == "spline":
            return {"type": "spline", "closed": bool(self.path_closed),
                    "waypoints": parse_points(self.path_waypoints, n, "path_waypoints")}
        raise CobotValueError(f"path_type = {kind!r}; expected one of {list(PATH_TYPES)}")

    def _build(self):
        kin = self._kinematics()
        path = make_path(self._path_spec(), kin.task_dimension)
        poles = [complex(self.pole_1_real, self.pole_1_imag), complex(self.pole_2_real, self.pole_2_imag)]
        poles = [z.real if z.imag == 0.0 else z for z in poles]
        controller = PathFollowingLaw(path, poles=poles,
                                      singularity_threshold=self.singularity_threshold)
        limit = self.steering_rate_limit if self.steering_rate_limit > 0.0 else math.inf
        steering = SteeringLaw(kin, controller, self.agreement_gain, limit)
        component = SteeringComponent(
            steering, None if self.s_p_start_closest else self.s_p_start,
            None if self.s_p_prime_start_from_tangent else self.s_p_prime_start)
        component.set_inputs(self._R, self._phi, self._s_dot)
        component.initialize()
        self.component = component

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
        limited = bool(out.command.limited)
        if limited != self._was_limited:
            self._was_limited = limited
            if limited:
                self.log_warning(
                    f"t = {current_time:.6g} s: T . T_p = {out.command.singularity_margin:.3g} is below the "
                    f"singularity threshold {self.singularity_threshold:g}; the command is bounded")
            else:
                self.log_info(f"t = {current_time:.6g} s: the singularity margin has recovered")
        self.component.advance(step_size, self._delivered)
        self._fresh = False
        return True

    def get_internal_state(self):
        return {"component": None if self.component is None else self.component.get_state(),
                "was_limited": self._was_limited,
                "inputs": [self._R.copy(), self._phi.copy(), self._s_dot],
                "fresh": self._fresh,
                "delivered": None if self._delivered is None else np.array(self._delivered)}

    def set_internal_state(self, state):
        self._R[:], self._phi[:], self._s_dot = state["inputs"][0], state["inputs"][1], state["inputs"][2]
        self._was_limited = state["was_limited"]
        self._fresh = bool(state["fresh"])
        delivered = state["delivered"]
        self._delivered = None if delivered is None else np.array(delivered, dtype=float)
        if state["component"] is not None:
            self._build()  # from the restored parameters: path, gains and kinematics may differ
            self.component.set_state(state["component"])


class OperatorSlave(CobotSlave):
    """Human operator: the path speed s_dot(t) along the cobot's allowed direction.

    Profiles: 'constant' (speed), 'ramp' (the paper's Fig. 8: ramp_low at t = 0 up to
    ramp_high at ramp_peak_time, back to ramp_low at ramp_end_time), 'table'
    (piecewise linear in table_times/table_speeds, held beyond the ends). The output at
    each communication point t is s_dot(t).
    """

    fmu_state_attributes = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.profile = "constant"
        self.add_string("profile", "parameter", "fixed", "speed profile: 'constant', 'ramp' or 'table'",
                        start="constant")
        for name, value, unit, text in [
                ("speed", 1.0, "m/s", "constant: the speed"),
                ("ramp_low", 0.5, "m/s", "ramp: speed at t = 0 and after ramp_end_time"),
                ("ramp_high", 2.5, "m/s", "ramp: speed at ramp_peak_time"),
                ("ramp_peak_time", 4.0, "s", "ramp: time of the highest speed"),
                ("ramp_end_time", 8.0, "s", "ramp: time the speed is back to ramp_low")]:
            setattr(self, name, value)
            self.add_real(name, "parameter", "fixed", unit, text, start=value)
        self.table_times = "0"
        self.add_string("table_times", "parameter", "fixed",
                        "table: strictly increasing times in s, separated by spaces", start="0")
        self.table_speeds = "1"
        self.add_string("table_speeds", "parameter", "fixed",
                        "table: speeds in m/s at those times, separated by spaces", start="1")
        self.operator_speed = 1.0
        self.add_real("operator_speed", "output", "continuous", "m/s",
                      "path speed s_dot commanded by the operator at the current time")
        self.component = None

    def _model(self):
        if self.profile == "constant":
            return make_operator({"type": "constant", "speed": self.speed})
        if self.profile == "ramp":
            return make_operator({"type": "ramp", "low": self.ramp_low, "high": self.ramp_high,
                                  "peak_time": self.ramp_peak_time, "end_time": self.ramp_end_time})
        if self.profile == "table":
            return make_operator({"type": "table",
                                  "times": parse_numbers(self.table_times, "table_times"),
                                  "speeds": parse_numbers(self.table_speeds, "table_speeds")})
        raise CobotValueError(f"profile = {self.profile!r}; expected one of {list(PROFILES)}")

    def _build(self):
        try:
            self.component = OperatorComponent(self._model(), self.start_time or 0.0)
            self.operator_speed = self.component.speed
        except CobotValueError as error:
            self.report_error(f"Operator: {error}")

    def on_enter_initialization_mode(self):
        self._build()

    def on_exit_initialization_mode(self):
        self._build()

    def step(self, current_time, step_size):
        if self.component is None:
            return self.report_error("Operator: not initialised")
        self.component.set_time(current_time + step_size)
        self.operator_speed = self.component.speed
        return True

    def get_internal_state(self):
        return {"time": None if self.component is None else self.component.time}

    def set_internal_state(self, state):
        if state["time"] is not None:
            self._build()  # from the restored parameters (the profile may differ)
            self.component.set_time(state["time"])
            self.operator_speed = self.component.speed
