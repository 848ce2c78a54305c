"""FMI 2.0 co-simulation packaging layer of cobotfmi.

``slavebase``
    :class:`~cobotfmi.fmi.slavebase.CobotSlave`, the base class of every
    cobotfmi slave script (FMU runtime: imports only numpy, pythonfmu and the
    standard library).
``packaging``
    Build-time helpers (:func:`~cobotfmi.fmi.packaging.build_fmu`,
    :func:`~cobotfmi.fmi.packaging.vendor_package`, verification).  It imports
    fmpy and must never be imported from inside an FMU.

This ``__init__`` deliberately imports nothing: a vendored copy of this
package is imported at FMU runtime, where every import costs start-up time.
"""
