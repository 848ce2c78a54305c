"""The framework of every cobotfmi pythonfmu slave (FMU runtime: imports only numpy,
pythonfmu and the standard library).

slave           :class:`CobotSlave`, the base class: safe FMI entry points, error latch, log
variables       variable declarations (``add_real`` ...) and the complete modelDescription.xml
units           SI base units, ``<UnitDefinitions>``, the exact XML text of a real number
fmu_state       FMU state get/set/serialise
pythonfmu_fixes workarounds for pythonfmu 0.7.0 defects
errors          :class:`SlaveError`

Design notes: ``docs/fmi.md``.
"""

from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from .errors import SlaveError
from .slave import CobotSlave
from .units import BASE_UNIT_EXPONENTS, base_unit_of, format_real, unit_definitions_element

__all__ = [
    "BASE_UNIT_EXPONENTS",
    "CobotSlave",
    "DefaultExperiment",
    "Fmi2Status",
    "SlaveError",
    "base_unit_of",
    "format_real",
    "unit_definitions_element",
]
