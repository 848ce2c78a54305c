"""What the plant and controller slaves of one architecture share: its parameters
and its kinematics."""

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
    def task_names(self):
        return [name for name, _, _ in self.MAPS.TASK_COORDINATES]

    @property
    def cvt_names(self):
        return [spec[1] for spec in self.MAPS.CVTS]
