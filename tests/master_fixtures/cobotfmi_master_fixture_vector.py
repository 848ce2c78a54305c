"""Test fixture slave: a two-channel integrator with array-style variables.

``x[i]' = rate * u[i]`` (explicit Euler), ``i = 1, 2``, with start values
from the array parameter ``x0[1]``, ``x0[2]``.  Used to test the master's
vector shorthand (``"a.x" -> "b.u"`` connects ``x[1]``, ``x[2]``) and list
valued parameters.  No output depends directly on an input.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

SIZE = 2


class CobotfmiMasterFixtureVector(Fmi2Slave):
    """Two-channel explicit-Euler integrator, no direct feedthrough."""

    description = "cobotfmi master test fixture: vector integrator"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.rate = 1.0
        self.x0_values = [0.0] * SIZE
        self.u_values = [0.0] * SIZE
        self.x_values = [0.0] * SIZE
        self.register_variable(Real("rate", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        for name, causality, store in [("x0", Fmi2Causality.parameter, self.x0_values),
                                       ("u", Fmi2Causality.input, self.u_values),
                                       ("x", Fmi2Causality.output, self.x_values)]:
            for i in range(SIZE):
                variability = Fmi2Variability.fixed if name == "x0" else None
                self.register_variable(Real(
                    f"{name}[{i + 1}]", causality=causality, variability=variability,
                    getter=_item_getter(store, i), setter=_item_setter(store, i)))

    def exit_initialization_mode(self):
        self.x_values[:] = self.x0_values

    def do_step(self, current_time, step_size):
        for i in range(SIZE):
            self.x_values[i] += step_size * self.rate * self.u_values[i]
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        for unknown in root.findall("ModelStructure/Outputs/Unknown"):
            unknown.set("dependencies", "")
        return root


def _item_getter(store, index):
    return lambda: store[index]


def _item_setter(store, index):
    def set_item(value):
        store[index] = value
    return set_item
