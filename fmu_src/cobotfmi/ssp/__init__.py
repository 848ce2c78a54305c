"""SSP 1.0 archives of the scenario systems: export, validation, and three engines to run them.

- :mod:`.archive`: namespaces, member names, the default experiment, :class:`SspError`.
- :mod:`.export`: :func:`system_ssd`, :func:`write_ssp`, :func:`export_ssp`.
- :mod:`.validation`: :func:`validate_ssp` (schemas and FMUs).
- :mod:`.runners`: :func:`ssp_system` (an SSP as a system description), :func:`run_ssp`
  (the project's engine), :func:`run_ssp_fmpy` (fmpy's SSP simulator) and
  :func:`run_ssp_libcosim` (libcosim).

Design notes and measured differences between the schemes: ``docs/engine.md``.
"""

from .archive import OSP_ANNOTATION, SSD_NAME, SSP_NAMESPACES, SspError, SspExperiment, ssp_experiment
from .export import CONNECTOR_CHOICES, export_ssp, initial_input_values, system_ssd, write_ssp
from .runners import libcosim_version, run_ssp, run_ssp_fmpy, run_ssp_libcosim, ssp_system
from .validation import validate_ssp

__all__ = ["CONNECTOR_CHOICES", "OSP_ANNOTATION", "SSD_NAME", "SSP_NAMESPACES", "SspError", "SspExperiment",
           "export_ssp", "initial_input_values", "libcosim_version", "run_ssp", "run_ssp_fmpy",
           "run_ssp_libcosim", "ssp_experiment", "ssp_system", "system_ssd", "validate_ssp", "write_ssp"]
