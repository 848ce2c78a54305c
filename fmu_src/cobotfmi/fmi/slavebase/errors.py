"""The error a slave reports on purpose."""


class SlaveError(Exception):
    """A problem a slave reports on purpose (bad parameter, infeasible input...).

    Raise it from :meth:`CobotSlave.step` or any ``on_*`` hook: the message is
    logged with status ``fmi2Error`` *without* a traceback and the instance
    enters the error state (see :meth:`CobotSlave.report_error`).  Any other
    exception is treated the same way but logged with its traceback, since it
    indicates a bug.
    """
