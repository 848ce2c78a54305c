"""Co-simulation of FMI 2.0 Co-Simulation FMUs: the project's one engine.

- :mod:`.description`: a system as data (components, connections, timing, outputs; TOML).
- :mod:`.wiring`: the checks against the FMUs and the evaluation order.
- :mod:`.instance`: FMU instances, their life cycle, log capture, :class:`SimulationError`.
- :mod:`.engine`: :class:`Engine` (step by step, FMU states) and :func:`run_system`.
- :mod:`.scenario_system`: a scenario as a system of FMUs, and its FMU parameters.

Design notes: ``docs/engine.md``.
"""

from .description import (ComponentDescription, Connection, SystemDescription, SystemDescriptionError,
                          load_system)
from .engine import SCHEMES, Engine, run_system
from .instance import SimulationError
from .scenario_system import (RECORDED, controller_parameters, fmu_names, fmus_present,
                              operator_parameters, scenario_system, simulate_fmi, system_toml)
from .wiring import AlgebraicLoopError, System, WiringError

__all__ = ["RECORDED", "SCHEMES", "AlgebraicLoopError", "ComponentDescription", "Connection", "Engine",
           "SimulationError", "System", "SystemDescription", "SystemDescriptionError", "WiringError",
           "controller_parameters", "fmu_names", "fmus_present", "load_system",
           "operator_parameters", "run_system",
           "scenario_system", "simulate_fmi", "system_toml"]
