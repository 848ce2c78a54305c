"""Compile the force-driven parts of the native runtime (issue 11: cobot_force.c,
cobot_force_plant.c, cobot_walls.c) with native-core's runtime, one architecture's
generated maps and the harnesses native_core_harness.c + native_force_harness.c into one
shared library in a temporary directory, and wrap it with ctypes for
test_native_force.py. One library per architecture per session."""

import ctypes
import subprocess
from pathlib import Path

import numpy as np

from native_core_build import HARNESS, RUNTIME, Native, NativeError, array, compile_command, pointer

FORCE_HARNESS = Path(__file__).resolve().parent / "native_force_harness.c"
#: the runtime files of issue 11 (beyond native-core's RUNTIME_SOURCES)
FORCE_SOURCES = ["cobot_force.c", "cobot_force_plant.c"]

_LIBRARIES = {}
D = ctypes.c_double
P = ctypes.c_void_p


def force_library(architecture, directory):
    """The force harness library for ``architecture`` (compiled once per process)."""
    key = (architecture.name, architecture.source_hash())
    if key not in _LIBRARIES:
        directory = Path(directory) / f"force-{architecture.name}-{key[1]}"
        directory.mkdir(parents=True, exist_ok=True)
        target = directory / "libnativeforce.so"
        extra = [RUNTIME / name for name in FORCE_SOURCES] + [HARNESS, FORCE_HARNESS]
        command = compile_command(directory, architecture, target, extra)
        result = subprocess.run(command, capture_output=True, text=True)
        assert result.returncode == 0 and not result.stderr, f"{' '.join(command)}\n{result.stderr}"
        _LIBRARIES[key] = NativeForce(ctypes.CDLL(str(target)), architecture)
    return _LIBRARIES[key]


class Profile:
    """A C force profile (cobot_force.h), freed with the wrapper."""

    def __init__(self, lib, handle, dimension):
        self.lib, self.handle, self.dimension = lib, handle, dimension

    def __call__(self, t, R=None, R_dot=None):
        n = self.dimension
        out = np.zeros(n)
        R = np.zeros(n) if R is None else array(R, n)
        R_dot = np.zeros(n) if R_dot is None else array(R_dot, n)
        self.lib.h_force_evaluate(P(self.handle), D(t), pointer(R), pointer(R_dot), pointer(out))
        return out

    def target(self, t):
        x, x_dot = np.zeros(self.dimension), np.zeros(self.dimension)
        self.lib.h_force_target(P(self.handle), D(t), pointer(x), pointer(x_dot))
        return x, x_dot

    def __del__(self):
        if self.handle:
            self.lib.h_force_free(P(self.handle))
            self.handle = None


class NativeForce(Native):
    """native_core_build.Native plus the issue-11 entry points."""

    def __init__(self, lib, architecture):
        super().__init__(lib, architecture)
        lib.h_force_new.restype = P
        lib.h_force_new.argtypes = [ctypes.c_int, ctypes.c_int] + [P, P, ctypes.c_int, P, ctypes.c_int,
                                                                     D, D, D, ctypes.c_char_p, ctypes.c_int]
        lib.h_force_free.argtypes = [P]
        lib.h_force_plant_new.restype = P

    def force_profile(self, kind, dimension, force=None, times=(), values=(), stiffness=0.0,
                      damping=0.0, force_limit=np.inf):
        """kind "force", "force_table" or "hand"; NativeError with the C message."""
        message = ctypes.create_string_buffer(1024)
        force = array(force if force is not None else np.zeros(dimension))
        times = array(np.asarray(times, dtype=float).ravel())
        values_array = np.ascontiguousarray(values, dtype=float)
        count = values_array.shape[0] if values_array.ndim >= 1 and values_array.size else 0
        values_array = array(values_array.ravel())
        handle = self.lib.h_force_new(["force", "force_table", "hand"].index(kind), dimension,
                                      pointer(force), pointer(times), times.size, pointer(values_array),
                                      count, stiffness, damping, force_limit, message, 1024)
        if not handle:
            raise NativeError(message.value.decode())
        return Profile(self.lib, handle, dimension)

    def force_plant(self, kin, R0, phi0, M, damping, v_start, substeps=1):
        handle = self.lib.h_force_plant_new(P(kin.handle), pointer(array(R0, self.n)),
                                            pointer(array(phi0, self.p)), pointer(array(M, self.n)),
                                            D(damping), D(v_start), int(substeps), self.message)
        if not handle:
            raise self.error()
        from native_core_build import Handle
        return Handle(self, handle, keep=[kin])

    def force_plant_step(self, plant, rates, F, h):
        self.check(self.lib.h_force_plant_step(P(plant.handle), pointer(array(rates, self.p)),
                                               pointer(array(F, self.n)), D(h), self.message))

    def force_plant_state(self, plant):
        n, N, p = self.n, self.N, self.p
        R, phi, T, R_dot, q, u, s = (np.zeros(n), np.zeros(p), np.zeros(n), np.zeros(n), np.zeros(N),
                                     np.zeros(p), np.zeros(6))
        self.lib.h_force_plant_state(P(plant.handle), *map(pointer, (R, phi, T, R_dot, q, u, s)))
        return {"R": R, "phi": phi, "T": T, "R_dot": R_dot, "q": q, "u": u, "v": s[0],
                "kinetic_energy": s[1], "work": s[2], "dissipation": s[3], "w": s[4],
                "disagreement": s[5]}

    def force_substeps(self, h, rates, v, F, M, least=1):
        count = self.lib.h_force_substeps(D(h), pointer(array(rates, self.p)), self.p, D(v),
                                          pointer(array(F, self.n)), pointer(array(M, self.n)), self.n,
                                          int(least), self.message)
        if count == 0:
            raise self.error()
        return count
