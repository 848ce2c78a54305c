"""Fault cases of the command line and the master (issue 10), through the real ``cobot-fmi``.

Every case runs ``python -m cobotfmi.cli`` in a subprocess: real signals (os.kill),
a real full filesystem (a 64 kB tmpfs, where this machine lets the tests mount one),
a real read-only directory and two real concurrent processes.  Whatever a message
claims was kept is checked against the file on disk, row by row.
"""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "fmu_src"
HERE = Path(__file__).resolve().parent


def cli_env(tmp_path, extra_path=()):
    """Environment for the subprocess: this tree first on PYTHONPATH, a private TMPDIR."""
    tmpdir = tmp_path / "tmpdir"
    tmpdir.mkdir(exist_ok=True)
    paths = [str(p) for p in extra_path] + [str(SOURCE)]
    return dict(os.environ, PYTHONPATH=os.pathsep.join(paths), TMPDIR=str(tmpdir))


def cobot_fmi(tmp_path, *args, timeout=180, extra_path=()):
    return subprocess.run([sys.executable, "-m", "cobotfmi.cli", *map(str, args)], cwd=tmp_path,
                          env=cli_env(tmp_path, extra_path), capture_output=True, text=True,
                          timeout=timeout)


def start_cobot_fmi(tmp_path, *args):
    return subprocess.Popen([sys.executable, "-m", "cobotfmi.cli", *map(str, args)], cwd=tmp_path,
                            env=cli_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def assert_message(completed, pattern, status=2):
    assert completed.returncode == status, (completed.returncode, completed.stderr)
    assert "Traceback" not in completed.stderr, completed.stderr
    assert re.search(pattern, completed.stderr), completed.stderr


def claimed_rows(stderr):
    """(rows, path) of the message's "partial results (N rows ...) kept in PATH"."""
    found = re.search(r"partial results \((\d+) rows up to t = \S+ s\) kept in (\S+)", stderr)
    assert found, stderr
    return int(found.group(1)), Path(found.group(2))


def rows_on_disk(path, columns=None):
    """The data rows of a results CSV; every row complete (as many fields as the header)."""
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    for line in lines[1:]:
        assert len(line.split(",")) == len(header), f"torn row in {path}: {line!r}"
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data


def wait_for(condition, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def system_file(models, tmp_path_factory):
    """jib-line as a system TOML (exported by the CLI) in its own directory."""
    directory = tmp_path_factory.mktemp("systems")
    completed = cobot_fmi(directory, "export-system", "jib-line", "--out", directory)
    assert completed.returncode == 0, completed.stderr
    return directory / "jib-line.toml"


@pytest.fixture(scope="module")
def ssp_file(models, tmp_path_factory):
    directory = tmp_path_factory.mktemp("ssp")
    completed = cobot_fmi(directory, "export-ssp", "jib-line", "--models", models, "--out", directory)
    assert completed.returncode == 0, completed.stderr
    return directory / "jib-line.ssp"


def edited_system(system_file, tmp_path, **values):
    """The system file with some [system] keys replaced."""
    text = system_file.read_text()
    for key, value in values.items():
        text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
    path = tmp_path / "edited.toml"
    path.write_text(text)
    return path


# -- bad numbers -------------------------------------------------------------


STEP_COMMANDS = {
    "run": lambda d, m, s: ["run", "jib-line", "--models", m, "--out", d, "--no-figures", "--quiet"],
    "export-system": lambda d, m, s: ["export-system", "jib-line", "--out", d],
    "analyze": lambda d, m, s: ["analyze", "jib-line", "--models", m, "--out", d],
    "run-ssp": lambda d, m, s: ["run-ssp", s, "--engine", "fmpy", "--out", d],
}


@pytest.mark.parametrize("value", ["0", "nan", "inf", "-0.001", "abc"])
@pytest.mark.parametrize("command", sorted(STEP_COMMANDS))
def test_bad_step_is_a_message(command, value, models, ssp_file, tmp_path):
    # before: ZeroDivisionError tracebacks (0), "cannot convert float NaN to integer" (nan),
    # a false "stop_time ... got nan" (inf)
    completed = cobot_fmi(tmp_path, *STEP_COMMANDS[command](tmp_path / "out", models, ssp_file),
                          f"--step={value}")
    assert_message(completed, rf"argument --step: expected a .*number of seconds.*{re.escape(value)}")
    assert "got nan" not in completed.stderr.replace(f"'{value}'", "")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("option", ["--stop", "--output-interval"])
def test_bad_ssp_times_are_messages(option, ssp_file, tmp_path):
    completed = cobot_fmi(tmp_path, "run-ssp", ssp_file, "--engine", "fmpy", f"{option}=nan")
    assert_message(completed, rf"argument {option}: expected a finite number of seconds")


def test_absurd_step_count_is_refused_before_starting(models, tmp_path):
    # before: 10^15 steps started without a word and ignored two SIGINTs
    started = time.monotonic()
    completed = cobot_fmi(tmp_path, "run", "jib-line", "--models", models, "--out", tmp_path / "out",
                          "--step", "1e-14", "--no-figures", timeout=120)
    assert_message(completed, r"1e\+15 communication steps is more than the 1e\+09 the engine "
                              r"accepts.*use a larger step_size")
    assert time.monotonic() - started < 60
    assert not list((tmp_path / "out").glob("*.csv"))


def test_recording_that_does_not_fit_in_memory_is_refused(system_file, models, tmp_path):
    # before: numpy "Unable to allocate 149. PiB" (a traceback)
    tiny = edited_system(system_file, tmp_path, step_size="1e-14", output_interval="1e-14")
    completed = cobot_fmi(tmp_path, "run-system", tiny, "--models", models, "--out", tmp_path / "out")
    assert_message(completed, r"communication steps is more than the 1e\+09")
    huge = edited_system(system_file, tmp_path, step_size="1e-8", output_interval="1e-8")
    completed = cobot_fmi(tmp_path, "run-system", huge, "--models", models, "--out", tmp_path / "out")
    assert_message(completed, r"recording 1e\+09 rows of \d+ columns would take \S+ GiB of memory.*"
                              r"larger output_interval")


# -- output directories ------------------------------------------------------


OUT_COMMANDS = {
    "run": lambda m, y, s: ["run", "jib-line", "--models", m, "--no-figures", "--quiet"],
    "run-system": lambda m, y, s: ["run-system", y, "--models", m, "--quiet"],
    "export-system": lambda m, y, s: ["export-system", "jib-line"],
    "export-ssp": lambda m, y, s: ["export-ssp", "jib-line", "--models", m],
    "run-ssp": lambda m, y, s: ["run-ssp", s, "--engine", "fmpy"],
    "analyze": lambda m, y, s: ["analyze", "jib-line", "--models", m],
}


@pytest.mark.parametrize("command", sorted(OUT_COMMANDS))
def test_out_naming_an_existing_file_is_a_message(command, models, system_file, ssp_file, tmp_path):
    # before: FileExistsError tracebacks
    existing = tmp_path / "results"
    existing.write_text("not a directory\n")
    completed = cobot_fmi(tmp_path, *OUT_COMMANDS[command](models, system_file, ssp_file),
                          "--out", existing)
    assert_message(completed, rf"--out {re.escape(str(existing))}: is an existing file, not a directory")
    assert existing.read_text() == "not a directory\n"


def _mount_tmpfs(directory, options):
    if os.geteuid() != 0:
        return False
    directory.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(directory)],
                          capture_output=True)
    return done.returncode == 0


@pytest.fixture
def read_only_directory(tmp_path):
    """A directory nobody can write into: a read-only tmpfs as root, mode 555 otherwise."""
    directory = tmp_path / "read-only"
    if os.geteuid() == 0:
        if not _mount_tmpfs(directory, "ro,size=64k"):
            pytest.skip("running as root and cannot mount a read-only tmpfs here")
        yield directory
        subprocess.run(["umount", str(directory)], check=True)
    else:
        directory.mkdir()
        directory.chmod(0o555)
        yield directory
        directory.chmod(0o755)


@pytest.mark.parametrize("command", ["run", "run-system", "run-ssp"])
def test_unwritable_out_is_refused_before_running(command, models, system_file, ssp_file,
                                                  read_only_directory, tmp_path):
    # before: `run` said "partial results (0 rows up to t = nan s) kept in DIR/jib-line.csv",
    # a file that did not exist
    completed = cobot_fmi(tmp_path, *OUT_COMMANDS[command](models, system_file, ssp_file),
                          "--out", read_only_directory)
    assert_message(completed, r"cannot write there")
    assert "kept in" not in completed.stderr
    assert list(read_only_directory.iterdir()) == []


@pytest.fixture
def full_disk(tmp_path):
    """A 64 kB tmpfs (root only; skipped where mounting is not allowed)."""
    directory = tmp_path / "full"
    if not _mount_tmpfs(directory, "size=64k"):
        pytest.skip("cannot mount a small tmpfs here (needs root and mount permission)")
    yield directory
    subprocess.run(["umount", str(directory)], check=True)


def test_full_disk_keeps_complete_rows_and_says_how_many(models, full_disk, tmp_path):
    # before: "partial results (N rows ...)" with N larger than the file held, last row torn
    completed = cobot_fmi(tmp_path, "run", "jib-line", "--models", models, "--out", full_disk,
                          "--no-figures", "--quiet")
    assert_message(completed, r"No space left on device")
    rows, path = claimed_rows(completed.stderr)
    assert path == full_disk / "jib-line.csv"
    data = rows_on_disk(path)
    assert rows > 0 and data.shape[0] == rows
    np.testing.assert_allclose(data[:, 0], np.arange(rows) * 0.01, atol=1e-9)
    assert sorted(p.name for p in full_disk.iterdir()) == ["jib-line.csv"]  # no temporary, no lock


# -- SSP archives --------------------------------------------------------------


@pytest.mark.parametrize("engine", ["fmpy", "libcosim"])
def test_run_ssp_on_a_file_that_is_not_a_zip(engine, tmp_path):
    # before: zipfile.BadZipFile traceback
    bogus = tmp_path / "bogus.ssp"
    bogus.write_text("hello\n")
    completed = cobot_fmi(tmp_path, "run-ssp", bogus, "--engine", engine, "--out", tmp_path / "out")
    assert_message(completed, rf"{re.escape(str(bogus))} is not an SSP archive: not a zip file")
    completed = cobot_fmi(tmp_path, "run-ssp", tmp_path, "--engine", engine, "--out", tmp_path / "out")
    assert_message(completed, r"is a directory, not an SSP archive")


def test_run_ssp_without_libcosimpy(ssp_file, tmp_path):
    # before: ImportError traceback from the default engine
    blocker = tmp_path / "block"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text((HERE / "cli_block_libcosimpy.py").read_text())
    completed = cobot_fmi(tmp_path, "run-ssp", ssp_file, "--out", tmp_path / "out", extra_path=[blocker])
    assert_message(completed, r"--engine libcosim \(the default\) needs libcosimpy.*--engine fmpy")


# -- system files ------------------------------------------------------------------


def test_fmu_path_climbing_out_of_the_models_directory_is_refused(system_file, models, tmp_path):
    # before: accepted silently
    deep = tmp_path / "a" / "b" / "c"
    deep.mkdir(parents=True)
    climbing = "../" * 3 + "../" * len(tmp_path.parts) + str(models).lstrip("/") + "/Operator.fmu"
    text = system_file.read_text().replace('fmu = "Operator.fmu"', f'fmu = "{climbing}"')
    path = tmp_path / "climbing.toml"
    path.write_text(text)
    completed = cobot_fmi(tmp_path, "run-system", path, "--models", deep, "--out", tmp_path / "out")
    assert_message(completed, rf"component 'operator': FMU path '{re.escape(climbing)}' climbs out of "
                              r"the models directory")


# -- signals -----------------------------------------------------------------------


def _stepping(out):
    """True once the engine writes its temporary CSV (FMUs loaded)."""
    return any(out.glob(".jib-line.csv.*.partial"))


@pytest.mark.parametrize("signal_number, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_the_run_keeps_the_rows_and_cleans_up(signal_number, status, models, tmp_path):
    # before: SIGINT swallowed by the slave (run went on) or reported as an FMU failure, a
    # second SIGINT needed; SIGTERM: killed at once, the unzip directory left in TMPDIR
    out = tmp_path / "out"
    process = start_cobot_fmi(tmp_path, "run", "jib-line", "--models", models, "--out", out,
                              "--step", "1e-5", "--no-figures", "--quiet")
    try:
        wait_for(lambda: _stepping(out), 120, "the run to start stepping")
        time.sleep(1.5)
        sent = time.monotonic()
        os.kill(process.pid, signal_number)
        _, stderr = process.communicate(timeout=10)
        stopped_after = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == status, stderr
    assert "Traceback" not in stderr, stderr
    assert f"interrupted by {signal.Signals(signal_number).name}" in stderr, stderr
    assert stopped_after < 2.0, f"stopped {stopped_after:.2f} s after the signal"
    rows, path = claimed_rows(stderr)
    assert path == out / "jib-line.csv"
    data = rows_on_disk(path)
    assert rows > 0 and data.shape[0] == rows
    np.testing.assert_allclose(data[:, 0], np.arange(rows) * 0.01, atol=1e-9)
    assert sorted(p.name for p in out.iterdir()) == ["jib-line.csv"]
    assert list((tmp_path / "tmpdir").iterdir()) == []  # the unzipped FMUs are removed


def test_concurrent_writer_of_the_same_file_is_refused(models, tmp_path):
    # before: both runs wrote into the same file and both reported success
    out = tmp_path / "out"
    first = start_cobot_fmi(tmp_path, "run", "jib-line", "--models", models, "--out", out,
                            "--step", "1e-5", "--no-figures", "--quiet")
    try:
        wait_for(lambda: (out / ".jib-line.csv.lock").exists(), 120, "the first run's lock")
        second = cobot_fmi(tmp_path, "run", "jib-line", "--models", models, "--out", out,
                           "--step", "1e-5", "--no-figures", "--quiet")
        assert_message(second, rf"{re.escape(str(out / 'jib-line.csv'))} is being written by another "
                               rf"run \(process {first.pid}")
        assert first.poll() is None
        os.kill(first.pid, signal.SIGINT)
        _, stderr = first.communicate(timeout=10)
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    assert first.returncode == 130, stderr
    rows, path = claimed_rows(stderr)
    data = rows_on_disk(path)
    assert data.shape[0] == rows and np.all(np.diff(data[:, 0]) > 0)
    assert sorted(p.name for p in out.iterdir()) == ["jib-line.csv"]


# -- the master in one process ---------------------------------------------------------


def test_repeated_runs_map_no_new_fmu_libraries(system_file, models, tmp_path):
    # before: every run_system mapped fresh copies of the FMU libraries from a deleted
    # temporary directory (66 -> 396 mappings over 12 runs, RSS +10 MB)
    short = edited_system(system_file, tmp_path, stop_time="0.1")
    completed = subprocess.run([sys.executable, HERE / "cli_repeated_runs.py", short, models, "12"],
                               env=cli_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    counts = [tuple(map(int, line.split())) for line in completed.stdout.split("\n") if line.strip()]
    assert len(counts) == 12
    assert counts[-1] == counts[1], counts  # (mappings of unzipped libraries, of deleted files)
    assert counts[-1][1] == 0


GUID_MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="guidstub" guid="{guid}" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="guidstub" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/></Outputs>
  </ModelStructure>
</fmiModelDescription>
"""
BUILT_GUID = "{6a0cbb7e-0b8f-4f5e-9a57-1d2c3b4a5f60}"


def _guid_fmu(directory, build_dir, guid):
    """guidstub.fmu whose binary is built for BUILT_GUID and whose modelDescription says `guid`."""
    import shutil
    import zipfile
    library = build_dir / "guidstub.so"
    if not library.exists():
        if shutil.which("gcc") is None:
            pytest.skip("gcc is needed to build the GUID test FMU")
        subprocess.run(["gcc", "-shared", "-fPIC", "-O1", f'-DBUILT_GUID="{BUILT_GUID}"',
                        "-o", str(library), str(HERE / "cli_guid_fmu.c")], check=True)
    fmu = directory / "guidstub.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", GUID_MODEL_DESCRIPTION.format(guid=guid))
        archive.write(library, "binaries/linux64/guidstub.so")
    return fmu


@pytest.mark.parametrize("guid", [BUILT_GUID, "{00000000-1111-2222-3333-444444444444}"])
def test_fmu_whose_guid_does_not_match_its_binary(guid, tmp_path):
    # before: fmpy's "Exception: Failed to instantiate model", named as a master failure
    models = tmp_path / "models"
    models.mkdir()
    _guid_fmu(models, tmp_path, guid)
    system = tmp_path / "guid.toml"
    system.write_text('[system]\nstop_time = 0.01\nstep_size = 0.001\n\n'
                      '[components.stub]\nfmu = "guidstub.fmu"\n')
    completed = cobot_fmi(tmp_path, "run-system", system, "--models", models, "--out", tmp_path / "out")
    if guid == BUILT_GUID:  # the stub runs: the refusal below is the GUID's
        assert completed.returncode == 0, completed.stderr
        np.testing.assert_allclose(rows_on_disk(tmp_path / "out" / "guid.csv")[:, 1],
                                   np.arange(11) * 1e-3, atol=1e-12)
        return
    assert_message(completed, rf"component 'stub'.*fmi2Instantiate returned NULL: \S+guidstub.fmu "
                              rf"refused to instantiate with the GUID {re.escape(guid)}")
    assert f"does not match this binary's {BUILT_GUID}" in completed.stderr  # the FMU's own log
    assert "kept in" not in completed.stderr and not (tmp_path / "out" / "guid.csv").exists()


def test_sigint_stops_run_ssp_with_fmpy(ssp_file, tmp_path):
    # before: the KeyboardInterrupt landed inside a slave, which swallowed it
    process = start_cobot_fmi(tmp_path, "run-ssp", ssp_file, "--engine", "fmpy", "--step", "1e-5",
                              "--out", tmp_path / "out")
    try:
        time.sleep(6)
        assert process.poll() is None
        sent = time.monotonic()
        os.kill(process.pid, signal.SIGINT)
        _, stderr = process.communicate(timeout=10)
        stopped_after = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted by SIGINT" in stderr, stderr
    assert stopped_after < 2.0
    assert not list((tmp_path / "out").glob("*.csv"))  # nothing claimed, nothing written


def test_project_fmu_with_a_foreign_guid_in_its_model_description(system_file, models, tmp_path):
    # before: accepted silently (the run went on with the swapped modelDescription)
    import shutil
    import zipfile
    swapped = tmp_path / "models"
    shutil.copytree(models, swapped)
    fmu = swapped / "JibCobot.fmu"
    foreign = "{00000000-1111-2222-3333-444444444444}"
    with zipfile.ZipFile(models / "JibCobot.fmu") as source, zipfile.ZipFile(fmu, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb'guid="[^"]*"', f'guid="{foreign}"'.encode(), data)
            target.writestr(item, data)
    completed = cobot_fmi(tmp_path, "run-system", system_file, "--models", swapped, "--out", tmp_path / "out")
    assert_message(completed, rf"component 'plant'.*fmi2Instantiate returned NULL: \S+JibCobot.fmu "
                              rf"refused to instantiate with the GUID {re.escape(foreign)}")
    assert "kept in" not in completed.stderr and not (tmp_path / "out" / "jib-line.csv").exists()
