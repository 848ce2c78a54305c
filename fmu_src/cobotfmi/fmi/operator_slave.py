"""The Operator FMU's slave: the human operator's path speed, or the force of the
operator's hand."""

import math

import numpy as np

from ..core.components import OperatorComponent
from ..core.errors import CobotValueError
from ..core.parameters import (FORCE_PROFILES, OPERATOR_FORCE_SIZE, OPERATOR_PARAMETERS,
                               operator_model, operator_spec)
from .slavebase import CobotSlave


class OperatorSlave(CobotSlave):
    """Human operator: the path speed s_dot(t) along the cobot's allowed direction, or
    the generalised force F on a force-driven cobot (``docs/force.md``).

    Speed profiles: 'constant' (speed), 'ramp' (the paper's Fig. 8: ramp_low at t = 0 up
    to ramp_high at ramp_peak_time, back to ramp_low at ramp_end_time), 'table'
    (piecewise linear in table_times/table_speeds, held beyond the ends). The output at
    each communication point t is s_dot(t).

    Force profiles (output operator_force[1..dimension], the rest 0; operator_speed 0):
    'force' (the constant vector ``force``), 'force_table' (piecewise linear in
    table_times/table_forces, held beyond the ends), 'hand': the impedance
    F = K_h (x_h - R) + B_h (x_h' - R_dot), scaled down to |F| = F_max when larger, with
    the target x_h moving through hand_waypoints at hand_times with minimum-jerk timing.
    The hand reads the cobot's R and R_dot (inputs): operator_force depends directly on
    them (declared for every profile; only the hand reads them), so a master evaluates
    the cobot (outputs from its state only), then the operator, then the controller.
    """

    fmu_state_attributes = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_string("profile", "parameter", "fixed",
                        "speed profile 'constant', 'ramp' or 'table', or force profile 'force', "
                        "'force_table' or 'hand'", start="constant")
        for name, value, unit, text in [
                ("speed", 1.0, "m/s", "constant: the speed"),
                ("ramp_low", 0.5, "m/s", "ramp: speed at t = 0 and after ramp_end_time"),
                ("ramp_high", 2.5, "m/s", "ramp: speed at ramp_peak_time"),
                ("ramp_peak_time", 4.0, "s", "ramp: time of the highest speed"),
                ("ramp_end_time", 8.0, "s", "ramp: time the speed is back to ramp_low")]:
            self.add_real(name, "parameter", "fixed", unit, text, start=value)
        self.add_string("table_times", "parameter", "fixed",
                        "table, force_table: strictly increasing times in s, separated by spaces",
                        start="0")
        self.add_string("table_speeds", "parameter", "fixed",
                        "table: speeds in m/s at those times, separated by spaces", start="1")
        self.operator_speed = 1.0
        self.add_real("operator_speed", "output", "continuous", "m/s",
                      "path speed s_dot commanded by the operator at the current time "
                      "(0 for a force profile)")
        self.component = None
        #: the force profile (None: a speed profile, or not built)
        self.force_profile = None
        #: parameter revision the component was built with (None: not built)
        self._built_revision = None
        self._register_forces()  # after the speed interface: its value references stay

    def _register_forces(self):
        size = OPERATOR_FORCE_SIZE
        self.dimension = 2
        self.add_integer("dimension", "parameter", "fixed",
                         f"force profiles: the cobot's task-space dimension n (1 to {size}); "
                         f"operator_force[k > n] is 0", start=2, min=1, max=size)
        self.add_real_vector("force", "parameter", "fixed", "N",
                             "force: the constant force F (N; N m for an angle coordinate)",
                             start=[0.0] * size)
        self.add_string("table_forces", "parameter", "fixed",
                        "force_table: forces at table_times, 'F1 F2; F1 F2; ...' with dimension "
                        "numbers each (N; N m for an angle coordinate)", start="")
        for name, value, unit, text in [
                ("hand_stiffness", 300.0, "N/m", "hand: stiffness K_h (N m/rad for an angle)"),
                ("hand_damping", 30.0, "N.s/m", "hand: damping B_h (N m s/rad for an angle)"),
                ("hand_force_limit", 0.0, "N", "hand: largest |F| = F_max; 0 for no limit")]:
            setattr(self, name, value)
            self.add_real(name, "parameter", "fixed", unit, text, start=value, min=0.0)
        self.add_string("hand_times", "parameter", "fixed",
                        "hand: strictly increasing waypoint times in s (at least two)", start="")
        self.add_string("hand_waypoints", "parameter", "fixed",
                        "hand: the target's waypoints 'x y; x y; ...' in task units, one per "
                        "time", start="")
        self._R, self._R_dot = np.zeros(size), np.zeros(size)
        inputs = []
        for base, array, unit, text in [("R", self._R, "m", "cobot configuration R"),
                                        ("R_dot", self._R_dot, "m/s", "cobot velocity R_dot")]:
            for k in range(size):
                name = f"{base}[{k + 1}]"
                self.add_real(name, "input", "continuous", unit,
                              f"hand: {text}, coordinate {k + 1} (task units; rad for an angle)",
                              start=0.0, getter=lambda a=array, k=k: float(a[k]),
                              setter=lambda v, a=array, k=k: self._set_motion(a, k, v))
                inputs.append(name)
        self._force = None
        for k in range(size):
            self.add_real(f"operator_force[{k + 1}]", "output", "continuous", "N",
                          f"force profiles: operator's force F on task coordinate {k + 1} "
                          f"(N; N m for an angle coordinate; 0 beyond dimension)",
                          getter=lambda k=k: float(self._current_force()[k]), depends_on=inputs)

    # -- force output -------------------------------------------------------------------

    def _set_motion(self, array, k, value):
        array[k] = value
        self._force = None

    def _current_force(self):
        """F at the current time for the current inputs, padded with zeros to size 6."""
        if self._force is None:
            self._force = np.zeros(OPERATOR_FORCE_SIZE)
            profile = self.force_profile
            if profile is not None and self.error_message is None:
                n = profile.dimension
                R, R_dot = self._R[:n], self._R_dot[:n]
                if profile.needs_motion:
                    for base, values in (("R", R), ("R_dot", R_dot)):
                        bad = [k + 1 for k, x in enumerate(values.tolist()) if not math.isfinite(x)]
                        if bad:
                            self.report_error(
                                f"Operator at t = {self.component.time:.6g} s: input "
                                f"{', '.join(f'{base}[{k}]' for k in bad)} is not finite "
                                f"({values.tolist()}); the hand needs the cobot's motion")
                            return self._force
                self._force[:n] = profile(self.component.time, R.copy(), R_dot.copy())
        return self._force

    # -- life cycle -----------------------------------------------------------------------

    def _build(self):
        try:
            spec = operator_spec(self.values_of(OPERATOR_PARAMETERS))
            model = operator_model(spec)
            if spec["type"] in FORCE_PROFILES:
                self.force_profile = model
                self.component = OperatorComponent(lambda t: 0.0, self.start_time or 0.0)
            else:
                self.force_profile = None
                self.component = OperatorComponent(model, self.start_time or 0.0)
            self._built_revision = self.parameter_revision
            self.operator_speed = self.component.speed
            self._force = None
        except CobotValueError as error:
            self.report_error(f"Operator: {error}")

    def on_enter_initialization_mode(self):
        self._build()  # the speed at the start, readable in initialisation mode

    def on_exit_initialization_mode(self):
        if self._built_revision != self.parameter_revision:  # parameters set meanwhile
            self._build()

    def step(self, current_time, step_size):
        if self.component is None:
            return self.report_error("Operator: not initialised")
        self.component.set_time(current_time + step_size)
        self.operator_speed = self.component.speed
        self._force = None
        return True

    def get_internal_state(self):
        return {"time": None if self.component is None else self.component.time}

    def set_internal_state(self, state):
        if state["time"] is not None:
            self._build()  # from the restored parameters (the profile may differ)
            self.component.set_time(state["time"])
            self.operator_speed = self.component.speed
            self._force = None
