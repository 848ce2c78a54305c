"""Studies on Dask: a LocalCluster of two workers gives the serial run's rows bit for bit;
a case that raises, one with NaN and one that kills its worker process are recorded as
failed while the others complete; and a scheduler with two workers started here with the
``dask`` command line runs a study sent with ``cobot-fmi sweep --scheduler``."""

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
from cobotfmi.study import load_spec, run_study
from cobotfmi.study import settings as study_settings

SOURCE = str(Path(__file__).resolve().parents[1] / "fmu_src")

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


def write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def rows_without_wall_time(table):
    return [{k: v for k, v in row.items() if k != "wall_time"} for row in table.to_pylist()]


def check_faults(table):
    rows = table.to_pylist()
    faulty = {r["settings"]: r for r in rows if r["group"] == "faulty"}
    assert all(r["verdict"] == "failed" for r in faulty.values())
    errors = sorted(r["error"] for r in faulty.values())
    assert any("fault injected" in e for e in errors)
    assert any("non-finite distance to the path" in e for e in errors)
    assert any("worker process running this case died" in e for e in errors)
    healthy = [r for r in rows if r["group"] != "faulty"]
    assert len(healthy) == 3 and all(r["verdict"] != "failed" and r["error"] is None for r in healthy)


def test_local_cluster_gives_the_serial_rows_bit_for_bit(tmp_path, models):
    spec = load_spec(write(tmp_path, GRID))
    serial = run_study(spec, tmp_path / "serial", serial=True, models=models, progress=False, report=False)
    cluster = run_study(spec, tmp_path / "cluster", workers=2, models=models, progress=False, report=False)
    assert serial.table.num_rows == 8 and serial.failed == 0
    assert rows_without_wall_time(cluster.table) == rows_without_wall_time(serial.table)
    assert len(set(serial.table.column("final_distance").to_pylist())) == 4  # 4 distinct runs per backend
    by_backend = {}
    for row in serial.table.to_pylist():
        by_backend.setdefault(row["backend"], []).append(row["final_distance"])
    assert all(abs(a - b) < 1e-9 for a, b in zip(by_backend["pythonfmu"], by_backend["native"]))


def test_local_cluster_records_crashed_cases_as_failed_and_completes_the_others(tmp_path, models,
                                                                                monkeypatch):
    monkeypatch.setenv(study_settings.FAULTS_VARIABLE, "1")  # the spawned workers inherit it
    spec = load_spec(write(tmp_path, FAULTS))
    outcome = run_study(spec, tmp_path / "out", workers=2, models=models, progress=False, report=False)
    assert outcome.table.num_rows == 6 and outcome.failed == 3
    check_faults(outcome.table)


def free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def dask_cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes on this machine; torn down after."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": SOURCE + os.pathsep + os.environ.get("PYTHONPATH", ""),
           study_settings.FAULTS_VARIABLE: "1"}
    logs = []
    processes = []

    def start(arguments, name):
        log = open(tmp_path / f"{name}.log", "w")
        logs.append(log)
        processes.append(subprocess.Popen([sys.executable, "-m", *arguments], env=env, stdout=log,
                                          stderr=subprocess.STDOUT, cwd=tmp_path, start_new_session=True))

    start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
           "--dashboard-address", ":0"], "scheduler")
    for k in range(2):
        start(["distributed.cli.dask_worker", address, "--nthreads", "1", "--nworkers", "1",
               "--host", "127.0.0.1", "--no-dashboard"], f"worker{k}")
    try:
        from distributed import Client
        deadline = time.monotonic() + 60
        with Client(address, timeout="30s") as client:
            while len(client.scheduler_info()["workers"]) < 2:
                assert time.monotonic() < deadline, "the two dask workers did not start"
                time.sleep(0.2)
        yield address
    finally:
        for process in reversed(processes):  # the workers (and their nannies) first
            process.terminate()
        for process in reversed(processes):
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:  # a nanny waiting for its worker: not worth waiting for
                process.kill()
                process.wait()
            with contextlib.suppress(ProcessLookupError):  # a worker its nanny left behind
                os.killpg(process.pid, signal.SIGKILL)
        for log in logs:
            log.close()


def test_sweep_with_a_scheduler_and_two_workers_started_with_the_dask_command(tmp_path, models, dask_cluster,
                                                                            monkeypatch, capsys):
    monkeypatch.setenv(study_settings.FAULTS_VARIABLE, "1")
    spec = write(tmp_path, FAULTS)
    out = tmp_path / "out"
    status = cli.main(["sweep", str(spec), "--out", str(out), "--scheduler", dask_cluster,
                       "--models", str(models), "--quiet", "--no-report"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "6 cases (6 run now, 0 resumed" in captured.out and "3 failed" in captured.out
    assert f"Dask workers ({dask_cluster})" in captured.err
    from cobotfmi.study.storage import read_results
    check_faults(read_results(out))
