"""Demo slave for tests/test_fmi_packaging.py: an integrator with feedthrough.

The module name is unique on purpose (pythonfmu FMUs share one interpreter and
modules by name).  It imports the slave base class under the vendored name
``cobotfmi_test_demo_fmi``: the test ships a copy of ``cobotfmi/fmi/__init__.py``
and the ``slavebase`` framework with ``build_fmu(..., packages={"cobotfmi_test_demo_fmi": copy})``.
"""

import numpy as np

from cobotfmi_test_demo_fmi.slavebase import CobotSlave, DefaultExperiment, SlaveError


class CobotfmiTestDemoIntegrator(CobotSlave):
    """Integrates a velocity input into a position (cobotfmi packaging test fixture)."""

    author = "cobotfmi"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.01)
    fmu_state_attributes = ("_z", "_n_steps")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x0 = 0.0
        self.fail = False
        self.fail_message = "integrator failure requested (100% intentional, %s %n are literal)"
        self._z = np.zeros(2)  # [position x, velocity applied during the last step]
        self._n_steps = 0
        self._initialized = False

        self.add_real("u", "input", "continuous", "m/s", "Velocity to integrate", start=0.0)
        self.add_real(
            "x0", "parameter", "fixed", "m", "Initial position x(t0)", start=0.0, min=-100.0, max=100.0
        )
        self.add_boolean(
            "fail", "parameter", "tunable", "Test hook: if true, the next step raises RuntimeError", start=False
        )
        self.add_string(
            "fail_message", "parameter", "tunable", "Test hook: message of the RuntimeError raised when fail is true"
        )
        self.add_real(
            "x", "output", "continuous", "m", "Position x(t) = x0 + integral of u dt",
            getter=self._position, initial_depends_on=("x0",),
        )
        self.add_real(
            "y", "output", "continuous", "m",
            "Position predicted 1 s ahead at constant velocity, y = x + u * 1 s (direct feedthrough of u)",
            getter=lambda: self._position() + self.u * 1.0,
            depends_on=("u",), initial_depends_on=("u", "x0"),
        )
        self.add_real_vector(
            "z", "output", "continuous", ("m", "m/s"),
            ("Integrator state: position", "Integrator state: velocity applied during the last step"),
            attr="_z",
        )
        self.add_integer(
            "n_steps", "output", "discrete", "Number of completed communication steps",
            getter=lambda: self._n_steps, initial_depends_on=(),
        )

    def _position(self) -> float:
        return float(self._z[0]) if self._initialized else float(self.x0)

    def on_exit_initialization_mode(self):
        self._z[0] = self.x0
        self._initialized = True

    def step(self, current_time, step_size):
        if step_size <= 0.0:
            raise SlaveError(f"step size must be positive, got {step_size!r} s")
        if self.fail:
            raise RuntimeError(self.fail_message)
        self._z[0] += self.u * step_size
        self._z[1] = self.u
        self._n_steps += 1
        return True
