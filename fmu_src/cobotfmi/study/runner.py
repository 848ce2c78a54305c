"""Running a study: its cases on a Dask cluster (local or given) or serially in-process.

:func:`run_study` is the coordinator: it expands the spec into cases, skips those already
on disk, connects to the cluster (a given scheduler is checked before any FMU is built),
builds the FMUs every remaining case needs once (into ``MODELS`` for pythonfmu and
``MODELS/native`` for native, before any case is dispatched; workers only load them),
sends the cases out, and streams each row to the :class:`~.storage.CaseStore` as it
arrives. :func:`run_case` is what runs on a worker: one co-simulation (through the
project's engine, :func:`cobotfmi.cosim.simulate_fmi`, or the reference simulator) and
its metrics, within its time limit; it never raises.

Engines
    ``serial=True``: in this process, one case after the other (for debugging).
    Otherwise a ``dask.distributed.LocalCluster`` of ``workers`` single-threaded worker
    processes (default: one per core), or, with ``scheduler``, the existing cluster at
    that address (whose workers must import cobotfmi and read the models directory).
What a simulation did and what the infrastructure did are kept apart
    A case's row holds its simulation's verdict: converged, bounded, diverged, failed
    (it raised or produced NaN/inf) or ``timed out`` (it ran longer than its
    ``time_limit``). A case whose worker process died, whose result was lost with its
    worker or its connection, is *lost*: never written as a row, sent out again up to
    :data:`LOST_RETRIES` times (on top of the scheduler's own retries, its
    ``allowed-failures``), and if still lost, left for the next run of the same command.
    Losing the scheduler stops the sweep (:class:`ClusterLost`): what arrived is kept,
    and a rerun resumes.
The user's cluster is left as it was
    Nothing is changed on a given scheduler (a setting changed for the study could not
    be restored if the sweep were killed with SIGKILL). Only the sweep's own LocalCluster,
    which dies with it, runs with ``allowed-failures = 0`` and worker saturation 1.0 (one
    case per single-threaded worker, so that a dying worker holds no second case); its
    lost cases are retried by the sweep alone.
"""

import contextlib
import dataclasses
import datetime
import functools
import json
import math
import os
import re
import socket
import subprocess
import threading
import time
import uuid
import warnings
import zipfile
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
#: How many times the sweep sends a lost case out again before it leaves it for the next
#: run (the scheduler's own retries, its allowed-failures, come on top on a given cluster).
LOST_RETRIES = 2
#: s to wait for a given scheduler to answer before anything is built.
CONNECT_TIMEOUT = 10.0
#: Exit status of ``cobot-fmi sweep`` when cases were lost (the scheduler, or a case
#: whose worker died every time); a rerun resumes them.
EXIT_LOST = 3


class ClusterLost(RuntimeError):
    """The scheduler (or the connection to it) was lost: the sweep stops; a rerun resumes."""

    exit_status = EXIT_LOST


class CaseTimedOut(Exception):
    """A case ran longer than its time limit."""


@dataclasses.dataclass
class StudyOutcome:
    """What a run of :func:`run_study` did.

    Attributes
    ----------
    total : int
        Cases in the study.
    ran : int
        Cases run (and written) in this invocation.
    skipped : int
        Cases found on disk and not run again.
    failed : int
        Cases of this invocation recorded as failed.
    timed_out : int
        Cases of this invocation recorded as timed out.
    lost : list of str
        Case ids lost to the infrastructure every time they were sent out: not written;
        the next run of the same command runs them.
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
    timed_out: int = 0
    lost: list = dataclasses.field(default_factory=list)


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
    """Run one case within its time limit and measure it; never raises.

    Parameters
    ----------
    case : dict
        :meth:`~.cases.Case.as_dict`.
    models : dict
        backend -> FMU directory.

    Returns
    -------
    dict
        The row's columns (see :mod:`.storage`), without the setting columns and the
        spec's hash (the coordinator's).
    """
    row = _blank_row(case)
    row.update(worker=_worker_address(), cobotfmi_version=_version(), cobotfmi_commit=_commit(), started=_now())
    started = time.perf_counter()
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
        if run["engine"] == "fmi" and run["backend"] in models:
            row["fmu_guids"] = json.dumps(fmu_guids(models[run["backend"]], scenario.architecture), sort_keys=True)
        limit = run["time_limit"] or study_settings.default_time_limit(scenario.duration)
        row["time_limit"] = limit
        s, distance, rates, times = within_time_limit(limit, _simulate_quietly, scenario, run, models,
                                                      study_settings.fault_sleep(fault))
        if fault == "nan":
            distance = np.array(distance, dtype=float)
            distance[len(distance) // 2:] = math.nan
        row.update(case_metrics(s, distance, rates, case["tolerance"], times))
    except CaseTimedOut as error:
        row["verdict"] = "timed out"
        row["error"] = str(error)
    except NonFiniteResult as error:
        row["error"] = str(error)
    except Exception as error:  # a failed case is a row, never the end of the study
        row["error"] = _message(error)
    row["wall_time"] = time.perf_counter() - started
    row["finished"] = _now()
    return row


def within_time_limit(limit, function, *args):
    """``function(*args)`` in a thread of its own, given ``limit`` s of wall time.

    Raises
    ------
    CaseTimedOut
        When it has not returned by then. The thread is abandoned (a daemon): Python
        cannot stop a thread, and a run stuck inside an FMU call would not look at a
        flag; it ends with its process (the worker, or the serial sweep).
    """
    outcome = {}

    def target():
        try:
            outcome["value"] = function(*args)
        except BaseException as error:  # handed to the caller's thread
            outcome["error"] = error

    thread = threading.Thread(target=target, name="cobotfmi-case", daemon=True)
    thread.start()
    thread.join(limit)
    if thread.is_alive():
        raise CaseTimedOut(f"the case ran longer than its time limit of {limit:g} s of wall time (setting "
                           f"time_limit; default {study_settings.TIME_LIMIT_BASE:g} s + "
                           f"{study_settings.TIME_LIMIT_PER_SIMULATED_SECOND:g} x duration) and was abandoned")
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def _simulate_quietly(scenario, run, models, sleep=None):
    if sleep:  # the test-only fault "sleep:SECONDS": a case that hangs (inside the timed run)
        time.sleep(sleep)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        return _simulate(scenario, run, models)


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


def _now():
    """The time now, UTC, ISO 8601 with microseconds."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="microseconds")


def _worker_address():
    """The Dask worker's address, or ``serial:HOST:PID`` outside a worker."""
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return f"serial:{socket.gethostname()}:{os.getpid()}"


def _version():
    from .. import __version__
    return __version__


@functools.lru_cache(maxsize=None)
def _commit():
    """The git commit of the cobotfmi source this process imported (``-dirty`` when its
    tracked files differ from it), or ``unknown`` outside a git checkout."""
    source = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(source), "diff", "--quiet", "HEAD", "--", "."],
                               capture_output=True, timeout=30).returncode != 0
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "") if commit else "unknown"


_GUID = re.compile(rb'guid="([^"]*)"')


@functools.lru_cache(maxsize=256)
def _guid(path, stamp):
    """The guid of modelDescription.xml in the FMU at ``path`` (``stamp``: its mtime and size)."""
    with zipfile.ZipFile(path) as fmu:
        found = _GUID.search(fmu.read("modelDescription.xml"))
    return found.group(1).decode() if found else None


def fmu_guids(directory, architecture):
    """FMU file name -> the guid of its model description, for the FMUs a case of
    ``architecture`` loads from ``directory`` (Operator, Cobot, Controller)."""
    from ..fmi.build import fmu_names
    guids = {}
    for name in ("Operator.fmu",) + tuple(fmu_names(architecture)):
        path = Path(directory) / name
        try:
            stat = path.stat()
            guids[name] = _guid(str(path), (stat.st_mtime_ns, stat.st_size))
        except (OSError, zipfile.BadZipFile, KeyError):
            guids[name] = None
    return guids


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
           "wall_time": math.nan, "error": None, "time_limit": math.nan, "worker": None, "started": None,
           "finished": None, "cobotfmi_version": None, "cobotfmi_commit": None, "spec_hash": None,
           "fmu_guids": None}
    try:
        run, _ = study_settings.split(case["settings"])
        row.update(engine=run["engine"], backend=run["backend"] if run["engine"] == "fmi" else None,
                   step_size=run["step_size"] if run["engine"] == "fmi" else math.nan)
    except CobotValueError:
        pass
    return row



# -- executors ---------------------------------------------------------------------------


def _serial(cases, models):
    for case in cases:
        yield case, run_case(case.as_dict(), models)


#: The sweep's own LocalCluster only (never a given scheduler): a case whose worker dies is
#: not retried by the scheduler (the sweep does it, LOST_RETRIES times), and a
#: single-threaded worker holds one case at a time.
_LOCAL_CLUSTER_CONFIG = {"distributed.scheduler.allowed-failures": 0,
                         "distributed.scheduler.worker-saturation": 1.0}


class SchedulerAddressError(CobotValueError):
    """A ``--scheduler`` address that cannot be read, or where no scheduler answers."""


_ADDRESS = re.compile(r"^(?:(?P<protocol>[a-z]+)://)?(?P<host>\[[^\]]+\]|[^:/\s]+):(?P<port>[^:/\s]*)$")


def check_scheduler(address, timeout=CONNECT_TIMEOUT):
    """The address of a reachable scheduler, ``tcp://HOST:PORT``, from ``HOST:PORT`` or
    ``tcp://HOST:PORT``; checked by opening a TCP connection to it.

    Raises
    ------
    SchedulerAddressError
        Naming the address and what was expected.
    """
    expected = "expected tcp://HOST:PORT, the address `dask scheduler` prints, with PORT from 1 to 65535"
    text = str(address).strip()
    match = _ADDRESS.match(text)
    if match is None or (match["protocol"] or "tcp") != "tcp":
        raise SchedulerAddressError(f"--scheduler {address!r}: {expected}")
    host, port = match["host"].strip("[]"), match["port"]
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise SchedulerAddressError(f"--scheduler {address!r}: port {port!r}: {expected}")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise SchedulerAddressError(f"--scheduler {address!r}: nothing answers at {host}:{port} ({reason}); "
                                    f"expected a running `dask scheduler` there") from None
    return f"tcp://{match['host']}:{port}"


@contextlib.contextmanager
def dask_client(workers=None, scheduler=None, progress=None):
    """A distributed Client: on the cluster at ``scheduler`` (its settings untouched), or
    on a new LocalCluster of ``workers`` single-threaded workers (default one per core)."""
    import dask
    from distributed import Client, LocalCluster
    if scheduler is not None:
        address = check_scheduler(scheduler)
        with _quiet_client_logs():  # a lost scheduler is one line of the sweep's, not the client's tracebacks
            try:
                client = Client(address, timeout=f"{CONNECT_TIMEOUT:g}s")
            except (OSError, TimeoutError) as error:
                raise SchedulerAddressError(f"--scheduler {scheduler!r}: the scheduler did not answer a Dask "
                                            f"client within {CONNECT_TIMEOUT:g} s ({type(error).__name__}: "
                                            f"{error})") from None
            try:
                yield client
            finally:
                with contextlib.suppress(Exception):
                    client.close(timeout=5)
        return
    count = workers or os.cpu_count() or 1
    with dask.config.set(_LOCAL_CLUSTER_CONFIG):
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


#: Loggers of the Dask client that report a lost connection with tracebacks.
_CLIENT_LOGGERS = ("distributed.client", "distributed.comm", "distributed.core", "distributed.batched",
                   "distributed.utils")


@contextlib.contextmanager
def _quiet_client_logs():
    """The Dask client's loggers at CRITICAL while the sweep's client lives (restored after):
    the sweep reports what it does about a lost scheduler or worker itself."""
    import logging
    loggers = [logging.getLogger(name) for name in _CLIENT_LOGGERS]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


def _have_bokeh():
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def _loss(future):
    """Why a future that did not finish was lost: its exception or its cancellation."""
    if future.status == "cancelled":
        return "cancelled (the connection to the scheduler was lost)"
    try:
        error = future.exception(timeout=5)
    except Exception as failure:  # the scheduler may be gone as well
        return f"{type(failure).__name__}: {failure}"
    return f"{type(error).__name__}: {error}".splitlines()[0][:300]


class _Quiet:
    """A progress bar that shows nothing (for callers without one)."""

    def message(self, text):
        pass

    def case_lost(self):
        pass


def _distributed(client, cases, models, bar=None, lost=None, address="the cluster"):
    """(case, row) as cases finish on the cluster; a lost case is sent out again up to
    :data:`LOST_RETRIES` times, then its id is appended to ``lost`` (and ``bar``, a
    :class:`~.progress.StudyProgress`, told).

    Raises
    ------
    ClusterLost
        When the client has lost its scheduler.
    """
    from distributed import as_completed
    token = uuid.uuid4().hex[:8]
    by_key, attempts = {}, {}
    bar = bar or _Quiet()
    lost = lost if lost is not None else []

    def submit(case):
        attempts[case.case_id] = attempts.get(case.case_id, 0) + 1
        future = client.submit(run_case, case.as_dict(), models, pure=False,
                               key=f"cobotfmi-case-{case.case_id}-{token}-{attempts[case.case_id]}")
        by_key[future.key] = (case, future)
        return future

    pending = as_completed([submit(case) for case in cases])
    try:
        for future in pending:
            case, _ = by_key.pop(future.key)
            if future.status == "finished":
                try:
                    row = future.result(timeout=60)
                except Exception as error:  # the result went with its worker or the connection
                    reason = f"{type(error).__name__}: {error}".splitlines()[0][:300]
                else:
                    future.release()
                    yield case, row
                    continue
            else:
                reason = _loss(future)
            if client.status != "running":
                raise ClusterLost(f"lost the Dask scheduler at {address} ({reason})")
            tries = attempts[case.case_id]
            if tries <= LOST_RETRIES:
                bar.message(f"case {case.case_id} ({case.group}) was lost ({reason}); sending it out again "
                            f"({tries} of {LOST_RETRIES} retries)")
                pending.add(submit(case))
            else:
                lost.append(case.case_id)
                bar.case_lost()
                bar.message(f"case {case.case_id} ({case.group}) was lost {tries} times ({reason}); not written, "
                            f"the next run of the same command tries it again")
    finally:
        for _, future in by_key.values():
            with contextlib.suppress(Exception):
                future.cancel()


# -- the coordinator ---------------------------------------------------------------------


def run_study(spec, out, workers=None, scheduler=None, models=None, retry_failed=False, progress=True,
              report=True, stream=None, serial=False):
    """Run (or resume) a study and write its results into ``out``.

    Parameters
    ----------
    spec : StudySpec
    out : path-like
        Output directory (see :mod:`.storage`).
    workers : int, optional
        Worker processes of the LocalCluster (>= 1; default: one per core).
    scheduler : str, optional
        Address of an existing Dask scheduler (not with ``workers`` or ``serial``).
    models : path-like, optional
        FMU directory (default ``out/models``); pythonfmu FMUs there, native in ``native/``.
    retry_failed : bool
        Run again the cases recorded as failed or timed out.
    progress : bool
        Show the progress bar.
    report : bool
        Write DIR/REPORT.md and its figures.
    serial : bool
        Run the cases one after the other in this process (no Dask).

    Returns
    -------
    StudyOutcome

    Raises
    ------
    ClusterLost
        The scheduler was lost; what arrived is on disk, a rerun resumes.
    SchedulerAddressError
        ``scheduler`` cannot be read or does not answer (before any FMU is built).
    """
    from .storage import StudyState
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise CobotValueError(f"workers = {workers!r}: expected a number of worker processes >= 1")
    if scheduler is not None and (workers is not None or serial):
        raise CobotValueError("give either a scheduler (an existing cluster) or workers / serial (a cluster of "
                              "this machine), not both")
    if serial and workers is not None:
        raise CobotValueError("serial runs in this process; it takes no number of workers")
    started = time.perf_counter()
    out = Path(out)
    cases = expand(spec)
    spec_schema = schema(spec)
    lost = []
    with CaseStore(out, spec_schema) as store:
        finished = store.finished()
        todo = [c for c in cases if c.case_id not in finished
                or (retry_failed and finished[c.case_id] in ("failed", "timed out"))]
        skipped = len(cases) - len(todo)
        state = StudyState(out, spec, len(cases))
        state.write("running")
        bar = StudyProgress(spec.name, len(todo), skipped, enabled=progress, stream=stream)
        try:
            with contextlib.ExitStack() as stack:
                client = None
                if todo and not serial:  # the cluster first: a bad --scheduler before any build
                    client = stack.enter_context(dask_client(workers, scheduler, progress=bar.message))
                models_dir = Path(models) if models is not None else out / "models"
                prepared = prepare_models(todo, models_dir, progress=bar.message) if todo else {}
                if not todo:
                    rows = iter(())
                elif client is None:
                    rows = _serial(todo, prepared)
                else:
                    info = client.scheduler_info()
                    bar.message(f"{spec.name}: {len(todo)} cases on {len(info['workers'])} Dask workers "
                                f"({scheduler or 'local cluster'})")
                    link = _dashboard(client, info)
                    if link:
                        bar.message(f"{spec.name}: Dask dashboard at {link}")
                    rows = _distributed(client, todo, prepared, bar, lost, scheduler or "the local cluster")
                bar.start()
                try:
                    for case, row in rows:
                        row["spec_hash"] = spec.digest
                        store.add(record(row, case.settings, spec_schema))
                        bar.case_finished(row["verdict"])
                except BaseException as error:
                    store.flush()
                    kept, failed = store.count_on_disk()
                    bar.close()
                    where = (f"{kept} of {len(cases)} cases ({failed} failed or timed out) are kept in "
                             f"{store.parts_dir}; run the same command again to resume")
                    if isinstance(error, ClusterLost):
                        state.write("stopped", f"{error}; {where}")
                        raise ClusterLost(f"{spec.name}: {error}; {where}") from None
                    state.write("stopped", f"stopped ({type(error).__name__}); {where}")
                    bar.message(f"{spec.name}: stopped; {where}")
                    raise
        except BaseException as error:
            if state.data.get("state") == "running":  # stopped before any case ran (no cluster, a build)
                state.write("stopped", f"stopped before the cases ran: {error}".splitlines()[0])
            raise
        finally:
            bar.close()
        store.flush()
        parquet, csv, table = store.export(order=[c.case_id for c in cases])
        state.write("finished" if not lost else "incomplete",
                    f"{len(lost)} cases lost, not written; run the same command again" if lost else "",
                    lost=lost)
    if report:
        from .report import write_report
        write_report(spec, table, out)
    return StudyOutcome(len(cases), len(todo) - len(lost), skipped, bar.failed, table, parquet, csv,
                        time.perf_counter() - started, timed_out=bar.timed_out, lost=lost)


def _dashboard(client, info):
    """The dashboard's address when the scheduler serves one, else None: its HTTP
    service (which a scheduler runs for its health and metrics routes, dashboard or not)
    must answer ``/status`` (only with bokeh installed on the scheduler's machine)."""
    import urllib.error
    import urllib.request
    port = (info.get("services") or {}).get("dashboard")
    if not port:
        return None
    host = re.sub(r"^[a-z]+://", "", info.get("address", "")).rpartition(":")[0] or "127.0.0.1"
    link = f"http://{host}:{port}/status"
    try:
        with urllib.request.urlopen(link, timeout=3) as answer:
            return link if answer.status == 200 else None
    except (OSError, urllib.error.URLError, ValueError):
        return None
