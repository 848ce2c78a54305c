"""What the plant and controller slaves of one architecture share: its parameters
and its kinematics."""

import numpy as np

from ..core.errors import CobotValueError
from ..core.kinematics import CobotKinematics
from .slavebase import CobotSlave


class ArchitectureSlave(CobotSlave):
    """Common parts of the plant and controller slaves of one architecture.

    A generated slave script binds a subclass to one architecture by setting
    :attr:`MAPS`.
    """

    #: The generated kinematic-maps module (set by the generated slave script).
    MAPS = None

    def _register_architecture_parameters(self):
        """One fixed Real parameter per architecture parameter (unit, range, default)."""
        self.architecture_parameters = {}
        for name, default, unit, description, low, high in self.MAPS.PARAMETERS:
            self.architecture_parameters[name] = float(default)
            self.add_real(name, "parameter", "fixed", unit, description, start=float(default),
                          min=low, max=high,
                          getter=lambda name=name: self.architecture_parameters[name],
                          setter=lambda value, name=name: self.architecture_parameters.__setitem__(
                              name, float(value)))

    def _kinematics(self):
        """The cobot's kinematics for the current architecture parameter values."""
        return CobotKinematics(self.MAPS, dict(self.architecture_parameters))

    def _try(self, action):
        """Run ``action``; report a :class:`CobotValueError` it raises as an FMI error."""
        try:
            action()
        except CobotValueError as error:
            self.report_error(f"{type(self).__name__}: {error}")

    @property
    def task_units(self):
        return [unit for _, unit, _ in self.MAPS.TASK_COORDINATES]

    @property
    def force_units(self):
        """Unit of each operator_force element: N for a length coordinate, N.m for an
        angle (a generalised force: F.R_dot is a power)."""
        return ["N.m" if u == "rad" else "N" for u in self.task_units]

    def _register_force_input(self, what, setter=None):
        """The inputs operator_force[1..n] (the operator's generalised force F), held in
        the array ``self.operator_force``; ``setter(array, k, value)`` (optional) writes
        element k. Returns their names."""
        self.operator_force = np.zeros(self.MAPS.TASK_DIMENSION)
        names = []
        for k, (c, _, d) in enumerate(self.MAPS.TASK_COORDINATES):
            name = f"operator_force[{k + 1}]"
            write = ((lambda v, k=k: self.operator_force.__setitem__(k, v)) if setter is None
                     else (lambda v, k=k: setter(self.operator_force, k, v)))
            self.add_real(name, "input", "continuous", self.force_units[k],
                          f"{what}: operator's force F on {d} ({c})", start=0.0,
                          getter=lambda k=k: float(self.operator_force[k]), setter=write)
            names.append(name)
        return names

    @property
    def task_names(self):
        return [name for name, _, _ in self.MAPS.TASK_COORDINATES]

    @property
    def cvt_names(self):
        return [spec[1] for spec in self.MAPS.CVTS]
