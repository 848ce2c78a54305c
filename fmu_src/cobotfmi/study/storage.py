"""A study's results on disk: Parquet parts streamed as cases finish, a CSV export, resume.

Layout of the output directory ``DIR``::

    DIR/cases/part-000001.parquet ...  rows as they arrived, one file per flush (every
                                       FLUSH_SECONDS or FLUSH_ROWS rows); each part is
                                       written beside its name and renamed into place,
                                       so a part on disk is always complete
    DIR/results.parquet, results.csv   every case of the spec once (the newest row of a
                                       case wins), in study order; rewritten at the end of
                                       each run (rows of cases a changed spec no longer
                                       has stay in the parts only)
    DIR/.sweep.lock                    held while a run writes DIR (a second run is refused)
    DIR/sweep.json                     the study's state for ``cobot-fmi sweep --status``:
                                       name, spec hash, cases, running / finished /
                                       stopped / incomplete, the coordinator's pid, lost cases

Resuming: :meth:`CaseStore.finished` reads the case ids from the parts; the runner skips
them (failed cases too, unless asked to retry them). What a message says was kept is
counted from the files (:meth:`CaseStore.count_on_disk`), not from memory.
"""

import csv as csv_module
import fcntl
import json
import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..core.errors import CobotValueError
from .cases import canonical_json

FLUSH_SECONDS = 2.0
FLUSH_ROWS = 200

#: The columns of every row before the settings, with their Arrow types.
FIXED_COLUMNS = [
    ("case_id", pa.string()), ("index", pa.int64()), ("group", pa.string()), ("scenario", pa.string()),
    ("sample", pa.int64()), ("engine", pa.string()), ("backend", pa.string()), ("step_size", pa.float64()),
    ("path_step", pa.float64()), ("pole_1_real", pa.float64()), ("pole_1_imag", pa.float64()),
    ("pole_2_real", pa.float64()), ("pole_2_imag", pa.float64()), ("verdict", pa.string()),
    ("initial_distance", pa.float64()), ("final_distance", pa.float64()), ("max_distance", pa.float64()),
    ("settle_length", pa.float64()), ("path_length", pa.float64()), ("max_steering_rate", pa.float64()),
    ("wall_time", pa.float64()), ("error", pa.string()), ("time_limit", pa.float64()),
    ("worker", pa.string()), ("started", pa.string()), ("finished", pa.string()),
    ("cobotfmi_version", pa.string()), ("cobotfmi_commit", pa.string()), ("spec_hash", pa.string()),
    ("fmu_guids", pa.string()), ("settings", pa.string()),
]
#: Columns that say where, when and with what a row was made (not what it measured).
PROVENANCE_COLUMNS = ("wall_time", "worker", "started", "finished", "cobotfmi_version", "cobotfmi_commit",
                      "spec_hash", "fmu_guids")
#: Verdicts of rows that did not run to their end (``--retry-failed`` runs them again).
UNFINISHED_VERDICTS = ("failed", "timed out")


class StorageError(CobotValueError):
    """The output directory cannot hold a study's results (or another run is writing it)."""


def setting_columns(spec):
    """(name, Arrow type) of a column per setting: float64 where every value is a number,
    else string (strings as they are, other values as canonical JSON)."""
    fixed = {name for name, _ in FIXED_COLUMNS}
    columns = []
    for name in spec.setting_names():
        if name in fixed:
            continue
        values = []
        for group in spec.groups:
            if name in group.random:
                values.append(0.0)
            values += group.grid.get(name, [])
            if name in group.fixed:
                values.append(group.fixed[name])
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        columns.append((name, pa.float64() if numeric else pa.string()))
    return columns


def schema(spec):
    """The Arrow schema of a study's rows."""
    return pa.schema(FIXED_COLUMNS + setting_columns(spec))


def record(row, case_settings, spec_schema):
    """One row as a dict fitting ``spec_schema``: the worker's row plus a column per setting."""
    out = dict(row)
    out["settings"] = canonical_json(case_settings)
    for field in spec_schema:
        name = field.name
        if name in out:
            continue
        value = case_settings.get(name)
        if value is None:
            out[name] = None
        elif field.type == pa.float64():
            out[name] = float(value)
        else:
            out[name] = value if isinstance(value, str) else canonical_json(value)
    return {field.name: out.get(field.name) for field in spec_schema}


class CaseStore:
    """The results of a study in ``directory`` (see the module docstring).

    Use as a context manager: it holds the directory's lock and flushes on exit.
    """

    def __init__(self, directory, spec_schema):
        self.directory = Path(directory)
        self.parts_dir = self.directory / "cases"
        self.schema = spec_schema
        self.pending = []
        self.last_flush = time.monotonic()
        self.lock_fd = None
        try:
            self.parts_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise StorageError(f"cannot write the study's results to {self.directory}: {error.strerror}") from None

    def __enter__(self):
        path = self.directory / ".sweep.lock"
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise StorageError(f"{self.directory} is being written by another sweep (process {holder}); "
                               f"wait for it or give another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.lock_fd = fd
        return self

    def __exit__(self, *exc):
        try:
            self.flush()
        finally:
            if self.lock_fd is not None:
                os.close(self.lock_fd)
                self.lock_fd = None
        return False

    # -- reading -------------------------------------------------------------------------

    def parts(self):
        """The complete part files, oldest first."""
        return sorted(self.parts_dir.glob("part-*.parquet"))

    def read_parts(self):
        """Every row on disk (an Arrow table; later parts after earlier ones)."""
        tables = [pq.read_table(part) for part in self.parts()]
        if not tables:
            return self.schema.empty_table()
        return pa.concat_tables(tables, promote_options="permissive")

    def finished(self):
        """case id -> verdict of the newest row of every case on disk."""
        table = self.read_parts()
        return dict(zip(table.column("case_id").to_pylist(), table.column("verdict").to_pylist()))

    def count_on_disk(self):
        """(cases, failed or timed-out cases) counted from the part files."""
        verdicts = self.finished()
        return len(verdicts), sum(1 for v in verdicts.values() if v in UNFINISHED_VERDICTS)

    # -- writing -------------------------------------------------------------------------

    def add(self, row):
        """Queue one row (a dict fitting the schema); flush when due."""
        self.pending.append(row)
        if len(self.pending) >= FLUSH_ROWS or time.monotonic() - self.last_flush >= FLUSH_SECONDS:
            self.flush()

    def flush(self):
        """Write the queued rows as one new part file (renamed into place when complete)."""
        self.last_flush = time.monotonic()
        if not self.pending:
            return None
        numbers = [int(p.stem.split("-")[1]) for p in self.parts()]
        number = max(numbers, default=0) + 1
        target = self.parts_dir / f"part-{number:06d}.parquet"
        temporary = self.parts_dir / f".part-{number:06d}.{os.getpid()}.tmp"
        table = pa.Table.from_pylist(self.pending, schema=self.schema)
        try:
            pq.write_table(table, temporary)
            with open(temporary, "rb") as handle:
                os.fsync(handle.fileno())
            os.replace(temporary, target)
        except OSError as error:
            temporary.unlink(missing_ok=True)
            raise StorageError(f"could not write {len(self.pending)} finished cases to {target}: "
                               f"{error.strerror}") from None
        self.pending = []
        return target

    def export(self, order=None):
        """Write DIR/results.parquet and DIR/results.csv: every case once (newest row): the
        cases ``order`` lists (case ids, the current spec's), in that order, or without it
        every case on disk in the order they finished.

        Returns
        -------
        (parquet path, csv path, table)
        """
        table = self.read_parts()
        ids = table.column("case_id").to_pylist()
        newest = {case: k for k, case in enumerate(ids)}
        if order is not None:  # rows of cases the spec no longer has stay in the parts only
            keep = [newest[c] for c in order if c in newest]
        else:
            keep = sorted(newest.values())
        table = table.take(pa.array(keep, type=pa.int64()))
        parquet = self.directory / "results.parquet"
        csv = self.directory / "results.csv"
        for path, writer in ((parquet, pq.write_table), (csv, write_csv)):
            temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            writer(table, temporary)
            os.replace(temporary, path)
        return parquet, csv, table


class StudyState:
    """DIR/sweep.json: what ``cobot-fmi sweep --status`` reads besides the rows."""

    def __init__(self, directory, spec, total):
        self.path = Path(directory) / "sweep.json"
        self.data = {"study": spec.name, "spec": str(spec.source) if spec.source else None,
                     "spec_hash": spec.digest, "cases": total, "pid": os.getpid(),
                     "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}

    def write(self, state, message="", lost=()):
        self.data.update(state=state, message=message, lost=list(lost),
                         updated=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
        temporary = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        temporary.write_text(json.dumps(self.data, indent=1) + "\n")
        os.replace(temporary, self.path)


def study_status(directory):
    """A few lines on the study in ``directory``, running or finished: its state, the
    cases on disk by verdict and group, their time span, workers and provenance.

    Raises
    ------
    StorageError
        When ``directory`` holds no study.
    """
    from collections import Counter
    directory = Path(directory)
    state_file = directory / "sweep.json"
    parts = sorted((directory / "cases").glob("part-*.parquet"))
    if not parts and not state_file.is_file():
        raise StorageError(f"--status {directory}: no study there (no sweep.json, no cases/part-*.parquet); "
                           f"expected the --out directory of a sweep")
    state = json.loads(state_file.read_text()) if state_file.is_file() else {}
    running = _locked_by(directory / ".sweep.lock")
    tables = [pq.read_table(p) for p in parts]
    table = pa.concat_tables(tables, promote_options="permissive") if tables else None
    rows = {}
    if table is not None:
        for row in table.to_pylist():
            rows[row["case_id"]] = row  # the newest row of a case wins
    total = state.get("cases")
    verdicts = Counter(r["verdict"] for r in rows.values())
    name = state.get("study", directory.name)
    if running:
        headline = f"running (coordinator process {running})"
    else:
        headline = state.get("state", "unknown")
        if headline == "running":
            headline = "stopped without a word (the coordinator is gone: killed?)"
    lines = [f"{name} in {directory}: {headline}",
             f"  cases: {len(rows)} of {total if total is not None else '?'} on disk: "
             + ", ".join(f"{verdicts.get(v, 0)} {v}" for v in ("converged", "bounded", "diverged", "failed",
                                                                "timed out"))]
    groups = Counter(r["group"] for r in rows.values())
    if groups:
        lines.append("  by group: " + ", ".join(f"{g} {n}" for g, n in groups.items()))
    times = sorted(t for r in rows.values() for t in [r.get("finished")] if t)
    if times:
        lines.append(f"  finished between {times[0]} and {times[-1]}")
    workers = Counter(r.get("worker") for r in rows.values() if r.get("worker"))
    if workers:
        lines.append(f"  workers: {len(workers)} (" + ", ".join(f"{w} {n}" for w, n in workers.most_common(4))
                     + (", ..." if len(workers) > 4 else "") + ")")
    for column, label in (("spec_hash", "spec hash"), ("cobotfmi_commit", "cobotfmi commit")):
        values = Counter(r.get(column) for r in rows.values() if r.get(column))
        if values:
            lines.append(f"  {label}: " + ", ".join(f"{v} ({n} rows)" for v, n in values.items()))
    if state.get("lost"):
        lines.append(f"  lost (not written): {len(state['lost'])} cases: {', '.join(state['lost'][:8])}")
    if state.get("message"):
        lines.append(f"  last word: {state['message']}")
    return "\n".join(lines)


def _locked_by(path):
    """The pid written in a held lock file, or None when no sweep holds it."""
    if not path.is_file():
        return None
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
    finally:
        os.close(fd)
    return None


def write_csv(table, path):
    """A table as CSV: a header row of column names, numbers in their shortest exact form
    (``repr``), an empty field for a missing value."""
    with open(path, "w", newline="") as handle:
        writer = csv_module.writer(handle)
        writer.writerow(table.column_names)
        columns = [table.column(name).to_pylist() for name in table.column_names]
        for row in zip(*columns):
            writer.writerow(["" if v is None else repr(v) if isinstance(v, float) else v for v in row])


def read_results(directory):
    """DIR/results.parquet as an Arrow table."""
    return pq.read_table(Path(directory) / "results.parquet")
