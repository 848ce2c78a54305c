"""Studies on Dask, with faults of the infrastructure injected for real.

A LocalCluster of two workers gives the serial run's rows bit for bit; a case that raises
or gives NaN is a failed row, one that kills its worker every time is *lost* (retried,
never written). On a ``dask scheduler`` with two ``dask worker`` processes started here
on 127.0.0.1 (free ports), each fault by SIGKILL of the right process id:

* a worker killed in the middle of a case: the case runs again, no failed row;
* the scheduler killed: the sweep exits with status 3 within SCHEDULER_LOST_EXIT s, and a
  rerun on a new scheduler completes with the rows of an undisturbed run;
* the sweep killed: the scheduler's settings are what they were;
* a case that hangs: ``timed out`` at its time limit, the others finish.

Every process a test starts is killed by its fixture's finalizer, also when it fails.
"""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from cobotfmi import cli
from cobotfmi.study import expand, load_spec, run_study
from cobotfmi.study import settings as study_settings
from cobotfmi.study.storage import PROVENANCE_COLUMNS, read_results

pytestmark = pytest.mark.xdist_group("dask")

import cloudpickle  # noqa: E402  (a dependency of distributed)

# the helpers below run on the workers and the scheduler, which cannot import this file
cloudpickle.register_pickle_by_value(sys.modules[__name__])

SOURCE = str(Path(__file__).resolve().parents[1] / "fmu_src")
#: s within which a sweep whose scheduler was killed must have exited.
SCHEDULER_LOST_EXIT = 30.0

#: The jib 1 cm off its line at 1 m/s, 2 s at large steps, through both backends.
GRID = """
[study]
name = "grid"
[study.set]
offset = 0.01
duration = 2.0
[[group]]
scenario = "jib-line"
[group.grid]
backend = ["pythonfmu", "native"]
step_size = [0.05, 0.1]
natural_rate = [1.0, 3.0]
damping = [0.8]
"""

FAULTS = """
[study]
name = "faults"
[study.set]
offset = 0.01
duration = 2.0
step_size = 0.1
backend = "native"
[[group]]
scenario = "jib-line"
[group.grid]
"operator.speed" = [0.5, 1.0, 1.5]
[[group]]
name = "faulty"
scenario = "jib-line"
[group.grid]
fault = ["raise", "nan", "exit"]
"""

#: Cases that each sleep SLEEP s of wall time before they run (so that a fault lands
#: while cases are running), and one group that hangs past its time limit.
SLOW = """
[study]
name = "slow"
[study.set]
offset = 0.01
duration = 2.0
step_size = 0.1
backend = "native"
[[group]]
scenario = "jib-line"
[group.set]
fault = "sleep:SLEEP"
[group.grid]
"operator.speed" = SPEEDS
"""

HUNG = SLOW + """
[[group]]
name = "hung"
scenario = "jib-line"
[group.set]
fault = "sleep:3600"
time_limit = 2.0
"""


@pytest.fixture(autouse=True)
def faults_enabled(monkeypatch):
    """The test-only setting ``fault`` (for the specs read here and the local workers)."""
    monkeypatch.setenv(study_settings.FAULTS_VARIABLE, "1")


def write(tmp_path, text, name="study.toml", **values):
    for key, value in values.items():
        text = text.replace(key, str(value))
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def measured(rows):
    """Rows without the columns that say where and when they ran."""
    return [{k: v for k, v in row.items() if k not in PROVENANCE_COLUMNS} for row in rows]


def environment():
    return {**os.environ, "PYTHONPATH": SOURCE + os.pathsep + os.environ.get("PYTHONPATH", ""),
            study_settings.FAULTS_VARIABLE: "1"}


def test_local_cluster_gives_the_serial_rows_bit_for_bit(tmp_path, models):
    spec = load_spec(write(tmp_path, GRID))
    serial = run_study(spec, tmp_path / "serial", serial=True, models=models, progress=False, report=False)
    cluster = run_study(spec, tmp_path / "cluster", workers=2, models=models, progress=False, report=False)
    assert serial.table.num_rows == 8 and serial.failed == 0
    assert measured(cluster.table.to_pylist()) == measured(serial.table.to_pylist())
    assert len(set(serial.table.column("final_distance").to_pylist())) == 4  # 4 distinct runs per backend
    by_backend = {}
    for row in serial.table.to_pylist():
        by_backend.setdefault(row["backend"], []).append(row["final_distance"])
    assert all(abs(a - b) < 1e-9 for a, b in zip(by_backend["pythonfmu"], by_backend["native"]))
    workers = {row["worker"] for row in cluster.table.to_pylist()}
    assert all(w.startswith("tcp://127.0.0.1:") for w in workers)
    assert {row["worker"] for row in serial.table.to_pylist()} == {f"serial:{socket.gethostname()}:{os.getpid()}"}


def test_local_cluster_fails_raising_cases_and_loses_one_that_kills_its_worker(tmp_path, models, monkeypatch):
    monkeypatch.setenv(study_settings.FAULTS_VARIABLE, "1")  # the spawned workers inherit it
    spec = load_spec(write(tmp_path, FAULTS))
    outcome = run_study(spec, tmp_path / "out", workers=2, models=models, progress=False, report=False)
    exit_case = next(c.case_id for c in expand(spec) if c.settings.get("fault") == "exit")
    assert outcome.lost == [exit_case]  # its worker died 1 + LOST_RETRIES times
    rows = outcome.table.to_pylist()
    assert exit_case not in {r["case_id"] for r in rows}  # lost: never written
    faulty = sorted(r["error"] for r in rows if r["group"] == "faulty")
    assert len(faulty) == 2 and "fault injected" in faulty[0] and "non-finite distance" in faulty[1]
    healthy = [r for r in rows if r["group"] != "faulty"]
    assert len(healthy) == 3 and all(r["verdict"] in ("converged", "bounded") and r["error"] is None
                                     for r in healthy)


# -- a scheduler and two workers started with the dask command line ----------------------------

def free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class DaskCluster:
    """``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, each in its own
    process group (a worker's nanny and the worker it starts)."""

    def __init__(self, directory):
        self.directory = directory
        self.processes = []
        self.logs = []

    def start(self, workers=2):
        port = free_port()
        self.address = f"tcp://127.0.0.1:{port}"
        self.scheduler = self._spawn(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
                                      "--no-dashboard"], f"scheduler-{port}")
        for k in range(workers):
            self._spawn(["distributed.cli.dask_worker", self.address, "--nthreads", "1", "--nworkers", "1",
                         "--host", "127.0.0.1", "--no-dashboard"], f"worker-{port}-{k}")
        from distributed import Client
        deadline = time.monotonic() + 90
        with Client(self.address, timeout="60s") as client:
            while len(client.scheduler_info()["workers"]) < workers:
                assert time.monotonic() < deadline, "the dask workers did not start"
                time.sleep(0.2)
        return self.address

    def _spawn(self, arguments, name):
        log = open(self.directory / f"{name}.log", "w")
        self.logs.append(log)
        process = subprocess.Popen([sys.executable, "-m", *arguments], env=environment(), stdout=log,
                                   stderr=subprocess.STDOUT, cwd=self.directory, start_new_session=True)
        self.processes.append(process)
        return process

    def stop(self):
        for process in self.processes:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
        for process in self.processes:
            process.wait()
        for log in self.logs:
            log.close()


@pytest.fixture
def dask_cluster(tmp_path):
    """A :class:`DaskCluster` (not started); every process it started is killed after the test."""
    cluster = DaskCluster(tmp_path)
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture
def sweeps(tmp_path):
    """Start ``cobot-fmi sweep`` processes; each is killed after the test if still running."""
    started = []

    def start(*arguments):
        process = subprocess.Popen([sys.executable, "-m", "cobotfmi.cli", "sweep", *map(str, arguments), "--quiet",
                                    "--no-report"], env=environment(), stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, cwd=tmp_path, start_new_session=True)
        started.append(process)
        return process

    try:
        yield start
    finally:
        for process in started:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
            process.communicate()


def executing(dask_worker):
    """On a worker: its process id and the keys of the tasks it is running."""
    return os.getpid(), [ts.key for ts in dask_worker.state.executing]


def wait_for_case(client, case_id, timeout=600):
    """(worker address, worker pid) of the worker running the case, once it runs."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for address, (pid, keys) in client.run(executing).items():
            if any(case_id in key for key in keys):
                return address, pid
        time.sleep(0.1)
    raise AssertionError(f"case {case_id} did not start within {timeout} s")


def scheduler_settings(dask_scheduler):
    """On the scheduler: the settings a sweep must leave alone."""
    import dask
    return (dask_scheduler.allowed_failures, dask_scheduler.WORKER_SATURATION,
            dask.config.get("distributed.scheduler.allowed-failures"),
            dask.config.get("distributed.scheduler.worker-saturation"))


def test_sweep_on_the_dask_command_line_cluster(tmp_path, models, dask_cluster, monkeypatch, capsys):
    address = dask_cluster.start()
    monkeypatch.setenv(study_settings.FAULTS_VARIABLE, "1")
    spec = write(tmp_path, FAULTS.replace(', "exit"', ""))
    out = tmp_path / "out"
    status = cli.main(["sweep", str(spec), "--out", str(out), "--scheduler", address,
                       "--models", str(models), "--quiet", "--no-report"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "5 cases (5 run now, 0 resumed" in captured.out and "2 failed" in captured.out
    assert f"Dask workers ({address})" in captured.err and "dashboard" not in captured.err  # none served
    rows = read_results(out).to_pylist()
    assert {r["spec_hash"] for r in rows} == {load_spec(spec).digest}
    assert all(r["worker"].startswith("tcp://127.0.0.1:") and r["started"] < r["finished"] for r in rows)
    assert all(r["cobotfmi_version"] and r["cobotfmi_commit"] for r in rows)
    guids = [r["fmu_guids"] for r in rows if r["group"] != "faulty"]
    assert len(set(guids)) == 1 and '"JibCobot.fmu": "' in guids[0] and "null" not in guids[0]
    assert cli.main(["sweep", str(spec), "--out", str(out), "--scheduler", address, "--models", str(models),
                     "--quiet", "--no-report", "--fail-on-failed"]) == 1  # resumed: the 2 failed rows
    assert "2 cases failed or timed out (--fail-on-failed)" in capsys.readouterr().err


def test_a_worker_killed_in_the_middle_of_a_case_reruns_it(tmp_path, models, dask_cluster, sweeps):
    from distributed import Client
    address = dask_cluster.start()
    spec = write(tmp_path, SLOW, SLEEP=3, SPEEDS=[1.0, 1.5])
    victim = expand(load_spec(spec))[0].case_id
    out = tmp_path / "out"
    sweep = sweeps(spec, "--out", out, "--scheduler", address, "--models", models)
    with Client(address, timeout="30s") as client:
        killed_address, pid = wait_for_case(client, victim)
        os.kill(pid, signal.SIGKILL)
    _, err = sweep.communicate(timeout=300)
    assert sweep.returncode == 0, err
    rows = {r["case_id"]: r for r in read_results(out).to_pylist()}
    assert len(rows) == 2 and all(r["verdict"] in ("converged", "bounded") and r["error"] is None
                                  for r in rows.values())
    assert rows[victim]["worker"] != killed_address  # it ran again, on another worker process


def test_a_killed_scheduler_stops_the_sweep_and_a_rerun_completes_it(tmp_path, models, dask_cluster, sweeps):
    address = dask_cluster.start()
    spec = write(tmp_path, SLOW, SLEEP=1, SPEEDS=[0.5, 0.75, 1.0, 1.25, 1.5, 1.75])
    out = tmp_path / "out"
    sweep = sweeps(spec, "--out", out, "--scheduler", address, "--models", models)
    deadline = time.monotonic() + 600  # the first sweep of a session builds the native FMUs
    while not list((out / "cases").glob("part-*.parquet")):  # some cases are written, others run
        assert time.monotonic() < deadline and sweep.poll() is None, "no case was written"
        time.sleep(0.1)
    os.kill(dask_cluster.scheduler.pid, signal.SIGKILL)
    killed = time.monotonic()
    _, err = sweep.communicate(timeout=SCHEDULER_LOST_EXIT + 30)
    print(f"the sweep exited {time.monotonic() - killed:.1f} s after its scheduler was killed")
    assert time.monotonic() - killed < SCHEDULER_LOST_EXIT
    assert sweep.returncode == 3, err
    lines = [line for line in err.splitlines() if line.strip()]
    went_out = [k for k, line in enumerate(lines) if line.startswith("slow: 6 cases on 2 Dask workers")]
    after = lines[went_out[0] + 1:]  # what came after the cases went out: one line of what happened
    assert len(after) == 1 and "Traceback" not in err, err
    assert after[0].startswith("cobot-fmi: sweep: slow: lost the Dask scheduler at " + address)
    assert "cases (0 failed or timed out) are kept in" in after[0] and "run the same command again" in after[0]
    kept = read_results(out).num_rows if (out / "results.parquet").exists() else None
    assert kept is None  # stopped before the export: the rows are in the parts only
    again = DaskCluster(tmp_path)
    try:
        second = again.start()
        rerun = sweeps(spec, "--out", out, "--scheduler", second, "--models", models)
        printed, err = rerun.communicate(timeout=120)
    finally:
        again.stop()
    assert rerun.returncode == 0, err
    assert " resumed from " in printed and "0 resumed" not in printed
    undisturbed = run_study(load_spec(spec), tmp_path / "undisturbed", workers=2, models=models, progress=False,
                            report=False)
    assert measured(read_results(out).to_pylist()) == measured(undisturbed.table.to_pylist())


def test_a_sweep_killed_with_sigkill_leaves_the_scheduler_as_it_was(tmp_path, models, dask_cluster, sweeps):
    from distributed import Client
    address = dask_cluster.start()
    spec = write(tmp_path, SLOW, SLEEP=30, SPEEDS=[1.0, 1.5, 2.0])
    with Client(address, timeout="30s") as client:
        before = client.run_on_scheduler(scheduler_settings)
        sweep = sweeps(spec, "--out", tmp_path / "out", "--scheduler", address, "--models", models)
        wait_for_case(client, expand(load_spec(spec))[0].case_id)
        os.kill(sweep.pid, signal.SIGKILL)
        sweep.wait(timeout=30)
        after = client.run_on_scheduler(scheduler_settings)
    assert before == (3, 1.1, 3, 1.1) and after == before


def test_a_hung_case_times_out_and_the_others_finish(tmp_path, models, dask_cluster, sweeps):
    address = dask_cluster.start()
    spec = write(tmp_path, HUNG, SLEEP=0, SPEEDS=[1.0, 1.5])
    out = tmp_path / "out"
    sweep = sweeps(spec, "--out", out, "--scheduler", address, "--models", models)
    _, err = sweep.communicate(timeout=600)
    assert sweep.returncode == 0, err
    rows = read_results(out).to_pylist()
    verdicts = sorted((r["group"], r["verdict"]) for r in rows)
    assert [v for v in verdicts if v[0] == "hung"] == [("hung", "timed out")] and len(verdicts) == 3
    assert all(v in ("converged", "bounded") for g, v in verdicts if g != "hung")
    hung = next(r for r in rows if r["group"] == "hung")
    assert "longer than its time limit of 2 s" in hung["error"] and 2.0 <= hung["wall_time"] < 10.0
    status = subprocess.run([sys.executable, "-m", "cobotfmi.cli", "sweep", "--status", str(out)],
                            env=environment(), capture_output=True, text=True, timeout=60)
    assert status.returncode == 0, status.stderr
    assert "slow in" in status.stdout and ": finished" in status.stdout
    assert "cases: 3 of 3 on disk:" in status.stdout and "0 diverged, 0 failed, 1 timed out" in status.stdout
