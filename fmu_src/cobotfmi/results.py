"""Simulation results: one table with named columns, written as CSV.

The columns, in order: ``time`` (s), ``R[1]`` .. ``R[n]`` (task units),
``phi[1]`` .. ``phi[p]`` (rad), ``s_p`` (m), ``path_distance`` (m), then
``s_p_prime`` (1), ``s`` (travelled path length, m), ``operator_speed`` (m/s),
``R_p[k]``, ``dR[k]``, ``T[k]``, ``wheel_disagreement`` (1) and
``singularity_margin`` (T . T_p, 1).
"""

import csv
from pathlib import Path

import numpy as np


def vector_names(base, count):
    """``base[1]``, ..., ``base[count]`` (FMI-style 1-based element names)."""
    return [f"{base}[{i}]" for i in range(1, count + 1)]


class SimulationResult:
    """A table of simulated signals with named columns.

    Attributes
    ----------
    columns : list of str
    data : ndarray, shape (samples, columns)
    engine : str
        "reference" or "fmi".
    wall_time : float
        Seconds of wall-clock time the simulation took.
    """

    def __init__(self, columns, data, engine, scenario_name="", units=None):
        self.columns = list(columns)
        self.data = np.asarray(data, dtype=float)
        self.engine = engine
        self.scenario_name = scenario_name
        self.units = dict(units or {})
        self.wall_time = float("nan")
        self._index = {c: i for i, c in enumerate(self.columns)}

    def __getitem__(self, name):
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns are {self.columns}") from None

    def __contains__(self, name):
        return name in self._index

    def vector(self, base):
        """All columns ``base[1]``, ``base[2]``, ... as an array of shape (samples, k)."""
        names = [c for c in self.columns if c.startswith(base + "[")]
        return self.data[:, [self._index[c] for c in names]]

    @property
    def time(self):
        return self["time"]

    def at(self, name, t):
        """Value of column ``name`` at the sample closest to time ``t``."""
        return float(self[name][int(np.argmin(np.abs(self.time - t)))])

    def write_csv(self, path):
        """Write the table to ``path`` (header row of column names)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(self.columns)
            writer.writerows(np.char.mod("%.12g", self.data).tolist())
        return path

    @classmethod
    def read_csv(cls, path, engine="csv"):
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
        columns = (["time"] + vector_names("R", n) + vector_names("phi", p)
                   + ["s_p", "path_distance", "s_p_prime", "s", "operator_speed"]
                   + vector_names("R_p", n) + vector_names("dR", n) + vector_names("T", n)
                   + ["wheel_disagreement", "singularity_margin"])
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
