"""A system of FMI 2.0 Model Exchange FMUs integrated together by one scipy solver.

Where the co-simulation engine (:mod:`.engine`) steps each FMU with the inputs held over
a communication step, here every component is a model-exchange instance and one
variable-step solver (scipy's ``DOP853``, tolerances a setting) integrates all their
continuous states at once: the closed loop of the paper's continuous-time system. At
every evaluation of the right-hand side the time and the states are set in every
instance, the connections are propagated in the system's evaluation order (which the
wiring check derives from the declared direct feedthrough) and the derivatives read.

Events (FMI 2.0, section 3.2.2): after every accepted solver step
``fmi2CompletedIntegratorStep``; a sign change of an event indicator over the step is
located on the solver's dense output (``scipy.optimize.brentq``), the instances enter
event mode there and ``fmi2NewDiscreteStates`` is iterated; time events
(``nextEventTime``) bound the solver's steps. A model error at an event (the plant's
domain edge) ends the run with :class:`~.instance.SimulationError` and the FMU's message.
Results are recorded on the system's output grid from the dense output.

Not here (the co-simulation engine): CS components in the same system, FMU state
get/set across the run, CSV streaming.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
import time as _time

import numpy as np

from ..results import SimulationResult
from .instance import SimulationError, set_value

__all__ = ["simulate_model_exchange"]


class _MEComponent:
    """One model-exchange instance of the system and its slice of the state vector."""

    def __init__(self, component, directory, log):
        import fmpy
        from fmpy.fmi2 import FMU2Model
        model = component.model
        if model.modelExchange is None:
            raise _failure(f"component '{component.name}' ({component.fmu_path.name}) is not a "
                           "model-exchange FMU (no <ModelExchange> in its modelDescription)",
                           component.name, float("nan"), None, None)
        self.name = component.name
        self.component = component
        unzipped = fmpy.extract(str(component.fmu_path), str(directory / component.name))
        self.fmu = FMU2Model(guid=model.guid, unzipDirectory=unzipped,
                             modelIdentifier=model.modelExchange.modelIdentifier,
                             instanceName=component.name)
        self.nx = len(model.derivatives)
        self.nz = model.numberOfEventIndicators
        self.log = log
        self._x = (ctypes.c_double * max(self.nx, 1))()
        self._dx = (ctypes.c_double * max(self.nx, 1))()
        self._z = (ctypes.c_double * max(self.nz, 1))()

    def states(self):
        self.fmu.getContinuousStates(self._x, self.nx)
        return np.array(self._x[:self.nx])

    def set_states(self, x):
        if self.nx:
            self._x[:self.nx] = list(x)
            self.fmu.setContinuousStates(self._x, self.nx)

    def derivatives(self):
        if not self.nx:
            return np.zeros(0)
        self.fmu.getDerivatives(self._dx, self.nx)
        return np.array(self._dx[:self.nx])

    def indicators(self):
        if not self.nz:
            return np.zeros(0)
        self.fmu.getEventIndicators(self._z, self.nz)
        return np.array(self._z[:self.nz])


def _feedthrough_order(system):
    """The components so that every link whose source output depends directly on its
    component's inputs comes after that component's inputs are set (a topological order
    of those links; the wiring check has ruled out loops). In model exchange every output
    is evaluated at the same instant, so a target must see the source's output for the
    inputs of this evaluation, not of the last one."""
    after = {name: set() for name in system.order}
    for link in system.links:
        source = system.components[link.source_component]
        if source.feedthrough.get(link.source.name) and link.source_component != link.target_component:
            after[link.target_component].add(link.source_component)
    order, placed = [], set()
    while len(order) < len(after):
        ready = [name for name in system.order if name not in placed and after[name] <= placed]
        if not ready:   # not reached: System.from_description refuses algebraic loops
            ready = [name for name in system.order if name not in placed][:1]
        order.append(ready[0])
        placed.add(ready[0])
    return order


def _failure(message, component, time, function, status, log=()):
    return SimulationError(message, component=component, time=time, function=function,
                           status=status, log_messages=log)


def _logger(messages):
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE

    def log(environment, instance, status, category, message):
        messages.append(f"{(instance or b'').decode()}: {(message or b'').decode(errors='replace')}")
    return fmi2CallbackLoggerTYPE(log)


def simulate_model_exchange(system, rtol=1e-10, atol=1e-12, column_names=None, quiet=True):
    """Simulate a :class:`~.wiring.System` of model-exchange FMUs with one solver.

    Parameters
    ----------
    system : System
        Checked system; every component's FMU must declare ModelExchange.
    rtol, atol : float
        Relative and absolute tolerance of the solver (scipy ``DOP853``).
    column_names : dict of str to str, optional
        ``"component.variable"`` -> result column name, as :func:`~.engine.run_system`.

    Returns
    -------
    SimulationResult
        ``engine="fmi-me"``; the system's columns on its output grid.

    Raises
    ------
    SimulationError
        A component that is not model exchange, or an FMU error (its message included).
    """
    import fmpy
    from fmpy.fmi2 import fmi2CallbackFunctions
    from scipy.integrate import DOP853
    from scipy.optimize import brentq

    description = system.description
    messages: list[str] = []
    directory = __import__("pathlib").Path(tempfile.mkdtemp(prefix="cobotfmi-me-"))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _logger(messages)
    callbacks.allocateMemory = fmpy.fmi2.fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmpy.fmi2.fmi2CallbackFreeMemoryTYPE(fmpy.free)
    started = _time.perf_counter()
    components = {}
    try:
        for name in system.order:
            components[name] = _MEComponent(system.components[name], directory, messages)
        ordered = [components[name] for name in _feedthrough_order(system)]
        # the links into each component, as (source instance, source vr, target vr) arrays
        incoming = {name: [] for name in system.order}
        for link in system.links:
            incoming[link.target_component].append(
                (components[link.source_component], link.source.valueReference,
                 link.target.valueReference))

        def propagate():
            for c in ordered:
                for source, source_vr, target_vr in incoming[c.name]:
                    c.fmu.setReal([target_vr], source.fmu.getReal([source_vr]))

        t0, t_stop = description.start_time, description.stop_time
        for c in ordered:
            c.fmu.instantiate(callbacks=callbacks, loggingOn=False)
            c.fmu.setupExperiment(tolerance=rtol, startTime=t0, stopTime=t_stop)
            for variable, value in c.component.parameter_values + c.component.constant_inputs:
                set_value(c.fmu, variable, value)
        for c in ordered:
            c.fmu.enterInitializationMode()
        propagate()
        for c in ordered:
            c.fmu.exitInitializationMode()

        def event_iteration(t):
            """Event mode at t for every instance; the next time event (or inf)."""
            next_time = np.inf
            for c in ordered:
                c.fmu.setTime(t)
            propagate()
            for c in ordered:
                while True:
                    needed, terminate, _, _, defined, event_time = c.fmu.newDiscreteStates()
                    if not needed:
                        break
                if terminate:
                    raise _failure(f"{c.name} asked to terminate at t = {t!r} s", c.name, t,
                                   "fmi2NewDiscreteStates", 0)
                if defined:
                    next_time = min(next_time, event_time)
            for c in ordered:
                c.fmu.enterContinuousTimeMode()
            return next_time

        slices, at = [], 0
        for c in ordered:
            slices.append(slice(at, at + c.nx))
            at += c.nx

        def load(t, x):
            for c, part in zip(ordered, slices):
                c.fmu.setTime(t)
                c.set_states(x[part])
            propagate()

        def rhs(t, x):
            load(t, x)
            return np.concatenate([c.derivatives() for c in ordered])

        def indicators(t, x):
            load(t, x)
            return np.concatenate([c.indicators() for c in ordered])

        grid = t0 + description.output_interval * np.arange(
            int(round((t_stop - t0) / description.output_interval)) + 1)
        grid[-1] = t_stop
        recorded = [(components[r.component], r.variable.valueReference) for r in system.recorded]

        def record(t, x):
            load(t, x)
            return [t] + [c.fmu.getReal([vr])[0] for c, vr in recorded]

        rows = []
        t = t0
        next_event = event_iteration(t)
        x = np.concatenate([c.states() for c in ordered])
        next_row = 0
        evaluations = 0
        while True:
            if next_row < len(grid) and grid[next_row] <= t + 1e-12:
                rows.append(record(t, x))
                next_row += 1
            if t >= t_stop - 1e-12 * max(1.0, abs(t_stop)):
                break
            bound = min(t_stop, next_event)
            solver = DOP853(rhs, t, x, bound, rtol=rtol, atol=atol)
            z_old = indicators(t, x)
            event_at = None
            while solver.status == "running":
                message = solver.step()
                if solver.status == "failed":
                    raise _failure(f"the solver failed at t = {solver.t!r} s: {message}", None,
                                   solver.t, None, None)
                dense = solver.dense_output()
                t_new, x_new = solver.t, solver.y
                z_new = indicators(t_new, x_new)
                crossed = np.nonzero(np.sign(z_new) != np.sign(z_old))[0]
                if crossed.size:
                    def first(s, i):
                        return indicators(s, dense(s))[i]
                    event_at = min(brentq(first, solver.t_old, t_new, args=(i,), xtol=1e-14,
                                          rtol=4 * np.finfo(float).eps) for i in crossed)
                    t_new, x_new = event_at, dense(event_at)
                while next_row < len(grid) and grid[next_row] < t_new - 1e-12:
                    rows.append(record(grid[next_row], dense(grid[next_row])))
                    next_row += 1
                load(t_new, x_new)
                for c in ordered:
                    enter_event, terminate = c.fmu.completedIntegratorStep()
                t, x = t_new, x_new
                if event_at is not None:
                    break
                z_old = z_new
            evaluations += solver.nfev
            if event_at is not None or t >= bound - 1e-12 * max(1.0, abs(bound)):
                for c in ordered:
                    c.fmu.enterEventMode()
                next_event = event_iteration(t)
                x = np.concatenate([c.states() for c in ordered])
        for c in ordered:
            c.fmu.terminate()
    except SimulationError:
        raise
    except Exception as error:
        text = "; ".join(messages[-3:]) or str(error)
        raise _failure(f"{description.name}: {text}", None, float("nan"),
                       getattr(error, "function", None) or str(error).split(" ")[0],
                       getattr(error, "status", None), messages) from error
    finally:
        for c in components.values():
            try:
                c.fmu.freeInstance()
            except Exception:  # an instance that failed to instantiate
                pass
            try:
                c.fmu.freeLibrary()
            except Exception:
                pass
        shutil.rmtree(directory, ignore_errors=True)
    names = dict(column_names or {})
    columns = ["time"] + [names.get(system.variables[c], c) for c in system.columns[1:]]
    result = SimulationResult(columns, np.array(rows), engine="fmi-me", scenario_name=description.name,
                              variables={names.get(v, c): v for c, v in system.variables.items()})
    result.wall_time = _time.perf_counter() - started
    result.evaluations = evaluations
    result.log_messages = {"all": messages}
    return result
