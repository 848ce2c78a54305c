"""The Operator FMU's slave: the human operator's path speed."""

from ..core.components import OperatorComponent
from ..core.errors import CobotValueError
from ..core.parameters import OPERATOR_PARAMETERS, operator_model, operator_spec
from .slavebase import CobotSlave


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
        self.add_string("profile", "parameter", "fixed",
                        "speed profile: 'constant', 'ramp' or 'table'", start="constant")
        for name, value, unit, text in [
                ("speed", 1.0, "m/s", "constant: the speed"),
                ("ramp_low", 0.5, "m/s", "ramp: speed at t = 0 and after ramp_end_time"),
                ("ramp_high", 2.5, "m/s", "ramp: speed at ramp_peak_time"),
                ("ramp_peak_time", 4.0, "s", "ramp: time of the highest speed"),
                ("ramp_end_time", 8.0, "s", "ramp: time the speed is back to ramp_low")]:
            self.add_real(name, "parameter", "fixed", unit, text, start=value)
        self.add_string("table_times", "parameter", "fixed",
                        "table: strictly increasing times in s, separated by spaces", start="0")
        self.add_string("table_speeds", "parameter", "fixed",
                        "table: speeds in m/s at those times, separated by spaces", start="1")
        self.operator_speed = 1.0
        self.add_real("operator_speed", "output", "continuous", "m/s",
                      "path speed s_dot commanded by the operator at the current time")
        self.component = None
        #: parameter revision the component was built with (None: not built)
        self._built_revision = None

    def _build(self):
        try:
            model = operator_model(operator_spec(self.values_of(OPERATOR_PARAMETERS)))
            self.component = OperatorComponent(model, self.start_time or 0.0)
            self._built_revision = self.parameter_revision
            self.operator_speed = self.component.speed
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
        return True

    def get_internal_state(self):
        return {"time": None if self.component is None else self.component.time}

    def set_internal_state(self, state):
        if state["time"] is not None:
            self._build()  # from the restored parameters (the profile may differ)
            self.component.set_time(state["time"])
            self.operator_speed = self.component.speed
