"""Simulation results: one table type, one column schema, one CSV format.

Every simulator returns a :class:`SimulationResult`: the reference simulator
(:mod:`cobotfmi.simulate`), the co-simulation engine (:mod:`cobotfmi.cosim`)
and the SSP runners (:mod:`cobotfmi.ssp`).  A scenario's columns are given once,
in :data:`SCENARIO_COLUMNS`; the CSV files are written by :class:`CsvWriter`
(header row of column names, one row per recorded point, values in their
shortest exact decimal form) and read by :meth:`SimulationResult.read_csv`.
"""

from __future__ import annotations

import csv
import fcntl
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["CsvWriter", "ResultFileError", "FMU_ONLY_VARIABLES", "FORCE_COLUMNS", "SCENARIO_COLUMNS",
           "SimulationResult",
           "recorded_variables", "renamed_columns", "scenario_columns", "vector_names"]

#: The columns of a scenario's result after ``time`` (s), in order:
#: (column or vector base, the FMU variable recorded for it, unit, size).
#: Size "n" is the configuration dimension, "p" the number of steering angles,
#: 1 a scalar.
SCENARIO_COLUMNS = (
    ("R", "plant.R", "task units", "n"),
    ("phi", "plant.phi", "rad", "p"),
    ("s_p", "controller.s_p", "m", 1),
    ("path_distance", "controller.path_distance", "m", 1),
    ("s_p_prime", "controller.s_p_prime", "1", 1),
    ("s", "plant.path_length", "m", 1),
    ("operator_speed", "operator.operator_speed", "m/s", 1),
    ("R_p", "controller.R_p", "task units", "n"),
    ("dR", "controller.dR", "task units", "n"),
    ("T", "plant.T", "task units per m", "n"),
    ("wheel_disagreement", "plant.wheel_disagreement", "1", 1),
    ("singularity_margin", "controller.singularity_margin", "1", 1),
)
#: The columns of a force-driven scenario's result (drive "force") after
#: ``time``, in the same form, instead of :data:`SCENARIO_COLUMNS` (the reference engine's
#: :func:`cobotfmi.simulate.force_columns` reads it);
#: operator_force: the first n of the Operator's operator_force[1..6].
FORCE_COLUMNS = (
    ("R", "plant.R", "task units", "n"),
    ("phi", "plant.phi", "rad", "p"),
    ("v", "plant.v", "m/s", 1),
    ("R_dot", "plant.R_dot", "task units/s", "n"),
    ("kinetic_energy", "plant.kinetic_energy", "J", 1),
    ("work", "plant.work", "J", 1),
    ("dissipation", "plant.dissipation", "J", 1),
    ("operator_force", "operator.operator_force", "N or N m", "n"),
    ("mode_active", "controller.mode_active", "1", 1),
    ("wall_distance", "controller.wall_distance", "m", 1),
    ("contact_count", "controller.contact_count", "1", 1),
    ("T", "plant.T", "task units per m", "n"),
)
#: Variables the FMU system records after the scenario columns (no reference counterpart).
FMU_ONLY_VARIABLES = ("controller.steering_rate", "plant.u", "plant.q")


def vector_names(base, count):
    """``base[1]``, ..., ``base[count]`` (FMI-style 1-based element names)."""
    return [f"{base}[{i}]" for i in range(1, count + 1)]


def _schema(force_driven):
    return FORCE_COLUMNS if force_driven else SCENARIO_COLUMNS


def scenario_columns(n, p, force_driven=False):
    """The reference columns of a scenario with n configuration and p steering coordinates
    (a force-driven one: those of :data:`FORCE_COLUMNS`)."""
    sizes = {"n": n, "p": p}
    columns = ["time"]
    for base, _, _, size in _schema(force_driven):
        columns += [base] if size == 1 else vector_names(base, sizes[size])
    return columns


def recorded_variables(n=None, force_driven=False):
    """``component.variable`` names a scenario's FMU system records, in column order
    (a force-driven one: :data:`FORCE_COLUMNS`, the first ``n`` elements of the Operator's
    operator_force)."""
    if not force_driven:
        return [variable for _, variable, _, _ in SCENARIO_COLUMNS] + list(FMU_ONLY_VARIABLES)
    names = []
    for _, variable, _, size in FORCE_COLUMNS:
        names += vector_names(variable, n) if variable.startswith("operator.") else [variable]
    return names + list(FMU_ONLY_VARIABLES)


def renamed_columns():
    """Recorded variable -> column name, for the scenario columns named differently."""
    return {variable: base for base, variable, _, _ in SCENARIO_COLUMNS
            if variable.split(".", 1)[1] != base}


class ResultFileError(RuntimeError):
    """A results file could not be written (or is being written by another process).

    Attributes
    ----------
    path : pathlib.Path
        The results file.
    rows_written : int
        Complete rows on disk when the error happened.
    """

    def __init__(self, message: str, path, rows_written: int = 0):
        super().__init__(message)
        self.path = Path(path)
        self.rows_written = rows_written


class CsvWriter:
    """A results CSV file written row block by row block (the one CSV format).

    The header row holds the column names; every value is written with
    ``repr`` of a Python float (the shortest string that reads back exactly).

    The rows go to a temporary file beside `path` (``.NAME.*.partial``), which
    :meth:`close` renames to `path`: a reader never sees a half-written file
    under the target name, and an earlier file there stays until the new one
    is complete.  Each block of rows is written with ``os.write`` to the end;
    a block that fails (disk full, I/O error) is cut off again, so the file
    holds only complete rows and :attr:`rows_written` counts exactly those.
    A lock (``flock`` on ``.NAME.lock`` beside `path`) refuses a second writer
    of the same file, in this or another process, with :class:`ResultFileError`.
    """

    def __init__(self, path, columns: Sequence[str]):
        self.path = Path(path)
        self.rows_written = 0
        self.failed: ResultFileError | None = None
        self.fd = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise ResultFileError(f"cannot write results to {self.path}: cannot create the directory "
                                  f"{self.path.parent}: {error.strerror}", self.path) from error
        self.lock = _ResultLock(self.path)
        try:
            self.fd, temporary = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".partial",
                                                  dir=self.path.parent)
        except OSError as error:
            self.lock.release()
            raise ResultFileError(f"cannot write results to {self.path}: {error.strerror}",
                                  self.path) from error
        self.temporary = Path(temporary)
        os.chmod(self.temporary, 0o644)
        self._positions = {}
        self.row_format = ",".join(["%r"] * len(columns)) + "\n"
        self.header_end = None
        try:
            self._write_all((",".join(_csv_field(c) for c in columns) + "\n").encode("utf-8"))
        except OSError as error:
            self.close(keep=False)
            raise ResultFileError(f"cannot write results to {self.path}: {error.strerror}",
                                  self.path) from error
        self.header_end = self.position()

    def _append(self, lines: list[str]) -> None:
        """Write whole lines at the end; if the block fails, as many whole lines as fit."""
        if self.failed is not None:
            raise self.failed
        good = os.lseek(self.fd, 0, os.SEEK_END)
        try:
            self._write_all("".join(lines).encode("utf-8"))
            self.rows_written += len(lines)
            return
        except OSError:
            self._cut(good)  # no torn row: retry line by line below
        for line in lines:
            try:
                self._write_all(line.encode("utf-8"))
            except OSError as error:
                self._cut(good)
                self.failed = ResultFileError(
                    f"could not write results to {self.path}: {error.strerror}; it holds the "
                    f"{self.rows_written} complete rows written before", self.path, self.rows_written)
                raise self.failed from error
            good = os.lseek(self.fd, 0, os.SEEK_END)
            self.rows_written += 1

    def _cut(self, position: int) -> None:
        """End the file at `position`, and write on from there (no hole of NUL bytes)."""
        os.ftruncate(self.fd, position)
        os.lseek(self.fd, position, os.SEEK_SET)

    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self.fd, view):]

    def write_rows(self, rows: np.ndarray) -> None:
        """Append rows (2-D array, one column per name); raise ResultFileError if that fails."""
        self._append([self.row_format % tuple(row) for row in np.asarray(rows).tolist()])

    def position(self) -> int:
        """The current end of the file (for :meth:`truncate`)."""
        position = os.lseek(self.fd, 0, os.SEEK_END)
        self._positions[position] = self.rows_written
        return position

    def truncate(self, position: int) -> None:
        """Drop everything written after `position` (a value :meth:`position` returned)."""
        self._cut(position)
        self.rows_written = self._positions.get(position, self.rows_written)
        self.failed = None

    def close(self, keep: bool = True) -> Path | None:
        """Move the file to :attr:`path` (or delete it if not `keep`); release the lock.

        Returns the path the rows are in, or None if nothing was kept.
        """
        if self.fd is None:
            return self.path if keep else None
        fd, self.fd = self.fd, None
        kept = None
        try:
            if keep:
                try:
                    os.fsync(fd)
                except OSError:
                    pass
            os.close(fd)
            if keep:
                os.replace(self.temporary, self.path)
                kept = self.path
            else:
                self.temporary.unlink(missing_ok=True)
        finally:
            if kept is None:
                self.temporary.unlink(missing_ok=True)
            self.lock.release()
        return kept

    def __enter__(self):
        return self

    def __exit__(self, kind, error, traceback):
        self.close(keep=error is None)
        return False


def _csv_field(text: str) -> str:
    text = str(text)
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


class _ResultLock:
    """An exclusive ``flock`` on ``.NAME.lock`` beside a results file, refused at once if held."""

    def __init__(self, path: Path):
        self.path = path.parent / f".{path.name}.lock"
        self.fd = None
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as error:
                raise ResultFileError(f"cannot write results to {path}: {error.strerror} "
                                      f"({self.path})", path) from error
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
                os.close(fd)
                raise ResultFileError(
                    f"{path} is being written by another run (process {holder}, lock {self.path}); "
                    f"wait for it to finish or write elsewhere (--out)", path) from None
            try:  # the holder before us may have removed the lock file: lock the current one
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            try:
                self.path.unlink(missing_ok=True)
            finally:
                os.close(self.fd)
                self.fd = None


class SimulationResult:
    """A table of simulated signals with named columns.

    Attributes
    ----------
    columns : list of str
        ``"time"`` followed by the recorded column names (as in the CSV).
    data : ndarray, shape (samples, columns)
    engine : str
        Which simulator produced it: "reference", "fmi", "fmpy-ssp", "libcosim", ...
    scenario_name : str
        Name of the scenario or system.
    units : dict of str to str
        Column -> unit, where known.
    variables : dict of str to str
        Column -> ``"component.variable"`` for results recorded from FMUs.
    csv_path : pathlib.Path or None
        The CSV file written while simulating, if any.
    n_steps : int or None
        Communication steps completed (co-simulation).
    step_size : float or None
        Communication step in s (co-simulation).
    wall_time : float
        Seconds of wall-clock time the whole simulation took (nan if unknown).
    stepping_wall_time : float
        Seconds spent stepping (co-simulation; nan if unknown).
    log_messages : dict of str to list of str
        Captured FMU log messages per component.
    """

    def __init__(self, columns, data, engine, scenario_name="", units=None, *, variables=None,
                 csv_path=None, n_steps=None, step_size=None, wall_time=math.nan,
                 stepping_wall_time=math.nan, log_messages=None):
        self.columns = list(columns)
        self.data = np.asarray(data, dtype=float).reshape(-1, len(self.columns))
        self.engine = engine
        self.scenario_name = scenario_name
        self.units = dict(units or {})
        self.variables = dict(variables or {})
        self.csv_path = csv_path
        self.n_steps = n_steps
        self.step_size = step_size
        self.wall_time = wall_time
        self.stepping_wall_time = stepping_wall_time
        self.log_messages = {k: list(v) for k, v in (log_messages or {}).items()}
        self._index = {c: i for i, c in enumerate(self.columns)}
        for column, qualified in self.variables.items():
            self._index.setdefault(qualified, self._index[column])

    def __getitem__(self, name):
        """Column by name, or by ``"component.variable"``."""
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns are {self.columns}") from None

    def __contains__(self, name):
        return name in self._index

    def __len__(self):
        return self.data.shape[0]

    def vector(self, base):
        """All columns ``base[1]``, ``base[2]``, ... as an array of shape (samples, k)."""
        names = [c for c in self.columns if c.startswith(base + "[")]
        return self.data[:, [self._index[c] for c in names]]

    @property
    def time(self):
        """Recorded points in s."""
        return self["time"]

    @property
    def simulated_time(self) -> float:
        """Simulated duration in s (steps completed times step size)."""
        return self.n_steps * self.step_size

    @property
    def real_time_factor(self) -> float:
        """Simulated time over stepping wall time (> 1: faster than real time)."""
        if not self.stepping_wall_time > 0:
            return math.inf
        return self.simulated_time / self.stepping_wall_time

    def at(self, name, t):
        """Value of column ``name`` at the sample closest to time ``t``."""
        return float(self[name][int(np.argmin(np.abs(self.time - t)))])

    def as_dict(self) -> dict[str, np.ndarray]:
        """Columns as a dict of 1-D arrays (views into :attr:`data`)."""
        return {name: self.data[:, i] for i, name in enumerate(self.columns)}

    def write_csv(self, path):
        """Write the table to ``path`` with :class:`CsvWriter`; return the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with CsvWriter(path, self.columns) as writer:
            writer.write_rows(self.data)
        return writer.path

    @classmethod
    def read_csv(cls, path, engine="csv"):
        """Read a CSV file written by :class:`CsvWriter`."""
        path = Path(path)
        with path.open() as handle:
            columns = next(csv.reader(handle))
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return cls(columns, data, engine, scenario_name=path.stem)

    @classmethod
    def from_states(cls, built, time, states, engine):
        """Derive every output column from the ODE states [R, phi, s_p, s_p', s]."""
        kin, path, steering = built.kinematics, built.path, built.steering
        n, p = kin.task_dimension, kin.cvt_count
        columns = scenario_columns(n, p)
        rows = np.empty((len(time), len(columns)))
        T = built.T0
        s_closest = None
        for k, (t, y) in enumerate(zip(time, states)):
            R, phi, s_p, s_p_prime, s = y[:n], y[n:n + p], y[n + p], y[n + p + 1], y[n + p + 2]
            estimate = kin.task_tangent(R, phi, T)
            T = estimate.T
            command = steering.path_following.command(R, T, s_p, s_p_prime)
            s_closest, distance = path.closest(R, s_closest if path.closed is False and
                                               type(path).__name__ == "Helix" else None)
            rows[k] = np.concatenate([
                [t], R, phi, [s_p, distance, s_p_prime, s, built.operator(t)],
                command.R_p, command.dR, T, [estimate.disagreement, command.singularity_margin]])
        units = {"time": "s", "s_p": built.kinematics.maps.LENGTH_UNIT}
        return cls(columns, rows, engine, built.scenario.name, units)

    def __repr__(self) -> str:
        return (f"SimulationResult({self.scenario_name!r}, {self.engine}, {len(self)} rows x "
                f"{len(self.columns)} columns)")
