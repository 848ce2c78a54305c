"""Running a study: its cases on a Dask cluster (local or given) or serially in-process.

:func:`run_study` is the coordinator: it expands the spec into cases, skips those already
on disk, builds the FMUs every remaining case needs once (into ``MODELS`` for pythonfmu
and ``MODELS/native`` for native, before any case is dispatched; workers only load
them), sends the cases out, and streams each row to the :class:`~.storage.CaseStore` as
it arrives. :func:`run_case` is what runs on a worker: one co-simulation (through the
project's engine, :func:`cobotfmi.cosim.simulate_fmi`, or the reference simulator) and
its metrics; it never raises.

Engines
    ``workers=1``: serially in this process (for debugging). Otherwise a
    ``dask.distributed.LocalCluster`` with one single-threaded worker process per core
    (``workers`` of them if given), or, with ``scheduler``, the existing cluster at that
    address (whose workers must be able to import cobotfmi and read the models
    directory).
A crashing case
    An FMU that takes its process down kills the worker running the case; the nanny
    starts a new worker. The scheduler must not retry the case on the next worker
    (it would kill every worker in turn, and with the default ``allowed-failures`` of 3
    then still fail), and must not have queued an innocent case on the dying worker:
    the coordinator sets the scheduler's ``allowed_failures`` to 0 and its worker
    saturation to 1.0 (one case per single-threaded worker at a time), on the
    LocalCluster through the Dask config and on a given scheduler for the duration of
    the study (restored afterwards). The case is then recorded as failed ("the worker
    process running this case died") and the study goes on. Measured on this machine: a
    fresh Python process that imports cobotfmi, loads the native FMUs and runs one
    jib-line case (10 s at 1 ms) takes 1.3-1.6 s; the same case in a warm worker
    0.06-0.09 s. A subprocess per case would pay that start-up for every case (about
    20 times the case); the worker the nanny starts after a crash pays it once per crash.
"""

import contextlib
import dataclasses
import math
import os
import time
import uuid
import warnings
from pathlib import Path

import numpy as np

from ..core.errors import CobotValueError
from . import settings as study_settings
from .cases import case_scenario, expand, resolve_scenario
from .metrics import NonFiniteResult, case_metrics
from .progress import StudyProgress
from .storage import CaseStore, record, schema

#: Exit status of a process killed by the test-only fault "exit".
FAULT_EXIT_STATUS = 17
#: Longest error message kept in a row (characters).
MAX_ERROR = 4000


@dataclasses.dataclass
class StudyOutcome:
    """What a run of :func:`run_study` did.

    Attributes
    ----------
    total : int
        Cases in the study.
    ran : int
        Cases run in this invocation.
    skipped : int
        Cases found on disk and not run again.
    failed : int
        Cases of this invocation recorded as failed.
    table : pyarrow.Table
        Every case's row (DIR/results.parquet).
    parquet, csv : pathlib.Path
    wall_time : float
        s.
    """

    total: int
    ran: int
    skipped: int
    failed: int
    table: object
    parquet: Path
    csv: Path
    wall_time: float


def models_directory(models, backend):
    """Where a backend's FMUs are: ``models`` (pythonfmu), ``models/native`` (native)."""
    return str(Path(models) / "native") if backend == "native" else str(models)


def prepare_models(cases, models, progress=None):
    """Build (where missing or stale) the FMUs the FMI cases need, per backend.

    Returns
    -------
    dict
        backend -> directory, for :func:`run_case`.
    """
    from .. import backends
    needed = {}
    for case in cases:
        try:
            run, _ = study_settings.split(case.settings)
        except CobotValueError:
            continue  # the case will fail with this message on its worker
        if run["engine"] == "fmi":
            needed.setdefault(run["backend"], {})[case.scenario] = resolve_scenario(case.scenario).architecture
    directories = {}
    for backend, architectures in needed.items():
        directory = models_directory(models, backend)
        Path(directory).mkdir(parents=True, exist_ok=True)
        backends.ensure_fmus(list({a.name: a for a in architectures.values()}.values()), directory, backend,
                             progress=progress)
        directories[backend] = directory
    return directories


def run_case(case, models):
    """Run one case and measure it; never raises.

    Parameters
    ----------
    case : dict
        :meth:`~.cases.Case.as_dict`.
    models : dict
        backend -> FMU directory.

    Returns
    -------
    dict
        The row's columns (see :mod:`.storage`), without the setting columns.
    """
    started = time.perf_counter()
    row = _blank_row(case)
    try:
        run, _ = study_settings.split(case["settings"])
        fault = run.get("fault")
        if fault is not None and not study_settings.faults_enabled():
            raise CobotValueError(f"the setting 'fault' needs {study_settings.FAULTS_VARIABLE}=1 (tests only)")
        if fault == "exit":
            os._exit(FAULT_EXIT_STATUS)
        if fault == "raise":
            raise RuntimeError("fault injected by the test setting fault = 'raise'")
        scenario = case_scenario(resolve_scenario(case["scenario"]), case["settings"])
        poles = [complex(p) for p in scenario.poles]
        row.update(pole_1_real=poles[0].real, pole_1_imag=poles[0].imag, pole_2_real=poles[1].real,
                   pole_2_imag=poles[1].imag)
        if run["engine"] == "fmi" and scenario.operator.get("type") == "constant":
            row["path_step"] = abs(float(scenario.operator.get("speed", 1.0))) * run["step_size"]
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            s, distance, rates, times = _simulate(scenario, run, models)
        if fault == "nan":
            distance = np.array(distance, dtype=float)
            distance[len(distance) // 2:] = math.nan
        row.update(case_metrics(s, distance, rates, case["tolerance"], times))
    except NonFiniteResult as error:
        row["error"] = str(error)
    except Exception as error:  # a failed case is a row, never the end of the study
        row["error"] = _message(error)
    row["wall_time"] = time.perf_counter() - started
    return row


def _simulate(scenario, run, models):
    """(s, path distance, steering rates, times) of one run."""
    if run["engine"] == "reference":
        from ..simulate import simulate_reference
        result = simulate_reference(scenario)
        built = scenario.build()
        T = built.T0
        rates = []
        for R, phi, s_dot, s_p, v in zip(result.vector("R"), result.vector("phi"), result["operator_speed"],
                                         result["s_p"], result["s_p_prime"]):
            out = built.steering.evaluate(R, phi, float(s_dot), float(s_p), float(v), T)
            T = out.T
            rates.append(out.steering_rates)
        return result["s"], true_distance(built, result), np.array(rates), result.time
    from ..cosim import simulate_fmi
    if run["backend"] not in models:
        raise CobotValueError(f"no FMUs of backend {run['backend']!r} were prepared for this study")
    result = simulate_fmi(scenario, models[run["backend"]], step_size=run["step_size"])
    return result["s"], true_distance(scenario.build(), result), result.vector("steering_rate"), result.time


def true_distance(built, result):
    """Distance (m) from the plant's R (the true configuration, not the controller's
    measurement of it) to the path at every recorded point; as the reference
    simulator's ``path_distance`` (a helix's closest point continued from the previous one)."""
    path = built.path
    continued = path.closed is False and type(path).__name__ == "Helix"
    s_closest, distances = None, []
    for R in result.vector("R"):
        if not np.all(np.isfinite(R)):
            distances.append(math.nan)
            continue
        s_closest, distance = path.closest(R, s_closest if continued else None)
        distances.append(distance)
    return np.array(distances)


def _message(error):
    text = f"{type(error).__name__}: {error}" if not isinstance(error, CobotValueError) else str(error)
    return text if len(text) <= MAX_ERROR else text[:MAX_ERROR] + " ..."


def _blank_row(case):
    """A failed row of a case, with what its settings say about how it runs."""
    row = {"case_id": case["case_id"], "index": case["index"], "group": case["group"],
           "scenario": case["scenario"], "sample": case["sample"], "engine": None, "backend": None,
           "step_size": math.nan, "path_step": math.nan, "pole_1_real": math.nan, "pole_1_imag": math.nan,
           "pole_2_real": math.nan, "pole_2_imag": math.nan, "verdict": "failed",
           "initial_distance": math.nan, "final_distance": math.nan, "max_distance": math.nan,
           "settle_length": math.nan, "path_length": math.nan, "max_steering_rate": math.nan,
           "wall_time": math.nan, "error": None}
    try:
        run, _ = study_settings.split(case["settings"])
        row.update(engine=run["engine"], backend=run["backend"] if run["engine"] == "fmi" else None,
                   step_size=run["step_size"] if run["engine"] == "fmi" else math.nan)
    except CobotValueError:
        pass
    return row


def _killed_row(case, error):
    """The row of a case whose worker process died."""
    row = _blank_row(case)
    row["error"] = (f"the worker process running this case died (an FMU or the case took its process "
                    f"down): {type(error).__name__}: {error}")[:MAX_ERROR]
    return row


# -- executors ---------------------------------------------------------------------------


def _serial(cases, models):
    for case in cases:
        yield case, run_case(case.as_dict(), models)


_NO_RETRY_CONFIG = {"distributed.scheduler.allowed-failures": 0,
                    "distributed.scheduler.worker-saturation": 1.0}


def _no_retries(dask_scheduler=None, restore=None):
    """On the scheduler: no retry of a task whose worker died, one task per thread."""
    if restore is not None:
        dask_scheduler.allowed_failures, dask_scheduler.WORKER_SATURATION = restore
        return None
    old = (dask_scheduler.allowed_failures, dask_scheduler.WORKER_SATURATION)
    dask_scheduler.allowed_failures = 0
    dask_scheduler.WORKER_SATURATION = 1.0
    return old


@contextlib.contextmanager
def dask_client(workers=None, scheduler=None, progress=None):
    """A distributed Client: on the cluster at ``scheduler``, or on a new LocalCluster."""
    import dask
    from distributed import Client, LocalCluster
    if scheduler is not None:
        client = Client(scheduler, timeout="20s")
        try:
            try:
                old = client.run_on_scheduler(_no_retries)
            except Exception as error:  # e.g. a scheduler that cannot import cobotfmi
                old = None
                if progress is not None:
                    progress(f"could not set allowed-failures = 0 on the scheduler ({type(error).__name__}: "
                             f"{error}); a case that kills its worker may be retried on other workers "
                             f"before it is recorded as failed")
            try:
                yield client
            finally:
                if old is not None:
                    with contextlib.suppress(Exception):
                        client.run_on_scheduler(_no_retries, restore=old)
        finally:
            client.close()
        return
    count = workers or os.cpu_count() or 1
    with dask.config.set(_NO_RETRY_CONFIG):
        dashboard = ":0" if _have_bokeh() else None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                                   dashboard_address=dashboard, silence_logs=50)
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()


def _have_bokeh():
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def _distributed(client, cases, models):
    from distributed import as_completed
    token = uuid.uuid4().hex[:8]
    by_key = {}
    futures = []
    for case in cases:
        future = client.submit(run_case, case.as_dict(), models, key=f"cobotfmi-case-{case.case_id}-{token}",
                               pure=False)
        by_key[future.key] = case
        futures.append(future)
    try:
        for future in as_completed(futures):
            case = by_key[future.key]
            if future.status == "finished":
                row = future.result()
            else:
                row = _killed_row(case.as_dict(), future.exception())
            future.release()
            yield case, row
    finally:
        for future in futures:
            future.cancel()


# -- the coordinator ---------------------------------------------------------------------


def run_study(spec, out, workers=None, scheduler=None, models=None, retry_failed=False, progress=True,
              report=True, stream=None):
    """Run (or resume) a study and write its results into ``out``.

    Parameters
    ----------
    spec : StudySpec
    out : path-like
        Output directory (see :mod:`.storage`).
    workers : int, optional
        1: serially in-process; n > 1: a LocalCluster of n workers; default: one per core.
    scheduler : str, optional
        Address of an existing Dask scheduler (overrides ``workers``).
    models : path-like, optional
        FMU directory (default ``out/models``); pythonfmu FMUs there, native in ``native/``.
    retry_failed : bool
        Run again the cases recorded as failed.
    progress : bool
        Show the progress bar.
    report : bool
        Write DIR/REPORT.md and its figures.

    Returns
    -------
    StudyOutcome
    """
    started = time.perf_counter()
    out = Path(out)
    cases = expand(spec)
    spec_schema = schema(spec)
    with CaseStore(out, spec_schema) as store:
        finished = store.finished()
        todo = [c for c in cases if c.case_id not in finished or (retry_failed and finished[c.case_id] == "failed")]
        skipped = len(cases) - len(todo)
        bar = StudyProgress(spec.name, len(todo), skipped, enabled=progress, stream=stream)
        try:
            models_dir = Path(models) if models is not None else out / "models"
            prepared = prepare_models(todo, models_dir, progress=bar.message) if todo else {}
            if not todo:
                rows = iter(())
            elif scheduler is None and workers == 1:
                rows = _serial(todo, prepared)
            else:
                rows = None
            with contextlib.ExitStack() as stack:
                if rows is None:
                    client = stack.enter_context(dask_client(workers, scheduler, progress=bar.message))
                    link = _dashboard(client)
                    bar.message(f"{spec.name}: {len(todo)} cases on {len(client.scheduler_info()['workers'])} "
                                f"Dask workers ({scheduler or 'local cluster'}); dashboard: {link}")
                    rows = _distributed(client, todo, prepared)
                try:
                    for case, row in rows:
                        store.add(record(row, case.settings, spec_schema))
                        bar.case_finished(row["verdict"])
                except BaseException:
                    store.flush()
                    kept, failed = store.count_on_disk()
                    bar.close()
                    bar.message(f"{spec.name}: stopped; {kept} of {len(cases)} cases ({failed} failed) are "
                                f"kept in {store.parts_dir}; run the same command again to resume")
                    raise
        finally:
            bar.close()
        store.flush()
        parquet, csv, table = store.export(order=[c.case_id for c in cases])
    failed = bar.failed
    if report:
        from .report import write_report
        write_report(spec, table, out)
    return StudyOutcome(len(cases), len(todo), skipped, failed, table, parquet, csv,
                        time.perf_counter() - started)


def _dashboard(client):
    try:
        link = client.dashboard_link
    except Exception:
        link = None
    if not link or not _have_bokeh():
        return "none (install bokeh >= 3.1 for the Dask dashboard)"
    return link
