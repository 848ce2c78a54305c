"""FMI 2.0 co-simulation layer of cobotfmi (design notes: ``docs/fmi.md``).

``slavebase``
    The slave framework: :class:`~cobotfmi.fmi.slavebase.CobotSlave` and its
    variable declarations, modelDescription.xml, FMU state and pythonfmu workarounds
    (FMU runtime: imports only numpy, pythonfmu and the standard library).
``plant_slave``, ``controller_slave``, ``operator_slave``
    One slave per FMU role, over :mod:`cobotfmi.core.components`.
``build``, ``packaging``
    Build time only (they import fmpy): build the FMUs, vendor packages, verify.

This ``__init__`` deliberately imports nothing: a vendored copy of this
package is imported at FMU runtime, where every import costs start-up time.
"""
