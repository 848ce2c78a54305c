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
FORCE_SOURCES = ["cobot_force.c", "cobot_force_plant.c", "cobot_walls.c"]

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
        lib.h_walls_new.restype = P
        lib.h_walls_free.argtypes = [P]
        for name in ("h_approach_sine", "h_largest_curvature", "h_trigger_distance"):
            getattr(lib, name).restype = D
        lib.h_trigger_distance.argtypes = [D, D, D, D, D]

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

    # -- free mode and walls -----------------------------------------------------------------

    def turning_rates(self, kin, R, T, T_dot, s_dot, phi):
        rates = np.zeros(self.p)
        self.lib.h_turning_rates(P(kin.handle), pointer(array(R, self.n)), pointer(array(T, self.n)),
                                 pointer(array(T_dot, self.n)), D(s_dot), pointer(array(phi, self.p)),
                                 pointer(rates))
        return rates

    def free_body_turn_rate(self, T, v, F, M, b, v0):
        T_dot, a = np.zeros(self.n), np.zeros(self.n)
        self.lib.h_free_body(self.n, pointer(array(T, self.n)), D(v), pointer(array(F, self.n)),
                             pointer(array(M, self.n)), D(b), D(v0), pointer(T_dot), pointer(a))
        return T_dot, a

    def parse_walls(self, text, dimension=2):
        """The walls of a text as parameters.parse_walls' dictionaries; NativeError on failure."""
        message = ctypes.create_string_buffer(2048)
        out = np.zeros(20000)
        used = self.lib.h_parse_walls(text.encode(), dimension, pointer(out), out.size, message, 2048)
        if used < 0:
            raise NativeError(message.value.decode())
        walls, k = [], 0
        while k < used:
            head = out[k:k + 17]
            count = int(head[16])
            kind = ("line", "circle", "spline")[int(head[0])]
            wall = {"type": kind, "free_side": "left" if head[15] > 0 else "right"}
            if kind == "line":
                wall.update(point=head[1:3].tolist(), direction=head[3:5].tolist())
            elif kind == "circle":
                wall.update(center=head[5:7].tolist(), radius=float(head[7]))
                if head[8]:
                    wall["axis1"] = head[9:11].tolist()
                if head[11]:
                    wall["axis2"] = head[12:14].tolist()
            else:
                wall.update(waypoints=out[k + 17:k + 17 + 2 * count].reshape(count, 2).tolist(),
                            closed=bool(head[14]))
            walls.append(wall)
            k += 17 + 2 * count
        return walls

    def walls(self, text):
        """Built walls (Walls handle with locate(j, R)); NativeError on failure."""
        message = ctypes.create_string_buffer(2048)
        count = ctypes.c_int(0)
        handle = self.lib.h_walls_new(text.encode(), ctypes.byref(count), message, 2048)
        if not handle:
            raise NativeError(message.value.decode())
        return Walls(self.lib, handle, count.value)

    def approach_sine(self, T, v, n_in):
        return self.lib.h_approach_sine(pointer(array(T, 2)), D(v), pointer(array(n_in, 2)))

    def turn_direction(self, T, n_in):
        N = np.zeros(2)
        self.lib.h_turn_direction(pointer(array(T, 2)), pointer(array(n_in, 2)), pointer(N))
        return N

    def largest_curvature(self, kin, R, T, phi, v, n_in, limit):
        return self.lib.h_largest_curvature(P(kin.handle), pointer(array(R, self.n)),
                                            pointer(array(T, self.n)), pointer(array(phi, self.p)), D(v),
                                            pointer(array(n_in, 2)), D(limit))

    def trigger_distance(self, a_s, kappa_max, p_fast, v, h_last):
        return self.lib.h_trigger_distance(a_s, kappa_max, p_fast, v, h_last)

    def fastest_real_pole(self, poles):
        poles = [complex(z) for z in poles]
        re, im = array([z.real for z in poles]), array([z.imag for z in poles])
        out = np.zeros(1)
        self.check(self.lib.h_fastest_real_pole(pointer(re), pointer(im), pointer(out), self.message))
        return out[0]


class Walls:
    """C walls built from a walls text (cobot_walls.h)."""

    def __init__(self, lib, handle, count):
        self.lib, self.handle, self.count = lib, handle, count

    def locate(self, j, R):
        out = np.zeros(6)
        self.lib.h_wall_locate(P(self.handle), int(j), pointer(array(R, 2)), pointer(out))
        return {"distance": out[0], "s": out[1], "n_in": out[2:4], "point": out[4:6]}

    def __del__(self):
        if self.handle:
            self.lib.h_walls_free(P(self.handle))
            self.handle = None


DRIVER = Path(__file__).resolve().parent / "native_force_driver.c"


def compile_force_driver(architecture, directory):
    """native_force_driver.c with the runtime and ``architecture``'s maps, as a program
    (-g -O0, for valgrind)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    target = directory / "native_force_driver"
    command = compile_command(directory, architecture, target, [RUNTIME / name for name in FORCE_SOURCES] + [DRIVER])
    command = [c for c in command if c not in ("-shared", "-fPIC", "-O2")] + ["-g", "-O0"]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 0 and not result.stderr, f"{' '.join(command)}\n{result.stderr}"
    return target
