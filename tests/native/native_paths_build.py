"""Compile native-paths' runtime C files (paths, parsing, operator) with a test harness
into a shared library in a temporary directory, for the ctypes tests of
test_native_paths.py, test_native_parse.py and test_native_operator.py."""

import ctypes
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUNTIME = ROOT / "fmu_src" / "cobotfmi" / "native" / "runtime"
HARNESS = Path(__file__).resolve().parent / "native_paths_harness.c"

#: The flags the runtime must compile warning-free with (-Werror makes a warning fail).
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off", "-fPIC"]

#: Operator variables, in the order of tests/data/value_references.json.
OPERATOR_REALS = ["speed", "ramp_low", "ramp_high", "ramp_peak_time", "ramp_end_time", "operator_speed"]
OPERATOR_STRINGS = ["profile", "table_times", "table_speeds"]
#: The force profiles' variables (issue 11; native-force), after the speed profiles' ones.
OPERATOR_FORCE_REALS = ([f"force_{k}" for k in range(1, 7)]
                        + ["hand_stiffness", "hand_damping", "hand_force_limit"]
                        + [f"{v}_{k}" for v in ("R", "R_dot", "operator_force") for k in range(1, 7)])
OPERATOR_FORCE_STRINGS = ["table_forces", "hand_times", "hand_waypoints"]


def compiler():
    """The C compiler (gcc or cc), or skip the test when there is none."""
    found = shutil.which("gcc") or shutil.which("cc")
    if found is None:
        pytest.skip("no C compiler (gcc or cc) on PATH: the native runtime cannot be compiled")
    return found


def operator_config(directory):
    """A config.h for the Operator role, as native-fmi's build generates one."""
    lines = ["#define MODEL_IDENTIFIER Operator", '#define INSTANTIATION_TOKEN "{test}"',
             "#define COBOT_ROLE_OPERATOR 1",
             f"#define NUMBER_OF_REALS {len(OPERATOR_REALS) + len(OPERATOR_FORCE_REALS)}",
             "#define NUMBER_OF_INTEGERS 1", "#define NUMBER_OF_BOOLEANS 0",
             f"#define NUMBER_OF_STRINGS {len(OPERATOR_STRINGS) + len(OPERATOR_FORCE_STRINGS)}"]
    lines += [f"#define VI_{name} {k}" for k, name in enumerate(OPERATOR_REALS + OPERATOR_FORCE_REALS)]
    lines += [f"#define VI_{name} {k}" for k, name in enumerate(OPERATOR_STRINGS + OPERATOR_FORCE_STRINGS)]
    lines += ["#define VI_dimension 0"]
    for vector in ("force", "R", "R_dot", "operator_force"):
        items = ", ".join(f"VI_{vector}_{k}" for k in range(1, 7))
        lines.append(f"static const int VI_{vector}[6 + 1] = {{{items}, -1}};")
    path = Path(directory) / "config.h"
    path.write_text("\n".join(lines) + "\n")
    return path


def sources():
    return [RUNTIME / name for name in ("cobot_paths.c", "cobot_parse.c", "cobot_operator.c",
                                        "cobot_force.c", "model_operator.c")] + [HARNESS]


def compile_library(directory):
    """Build libnativepaths.so in ``directory``; returns (ctypes.CDLL, path)."""
    cc = compiler()
    directory = Path(directory)
    operator_config(directory)
    target = directory / "libnativepaths.so"
    command = [cc, *CFLAGS, "-shared", f"-I{directory}", f"-I{RUNTIME}", "-o", str(target),
               *map(str, sources()), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 0 and not result.stderr, f"{' '.join(command)}\n{result.stderr}"
    return ctypes.CDLL(str(target)), target


def compile_driver(directory):
    """Build the harness as a program (its main runs every function once), for valgrind."""
    cc = compiler()
    directory = Path(directory)
    operator_config(directory)
    target = directory / "native_paths_driver"
    command = [cc, *[f for f in CFLAGS if f != "-fPIC"], "-g", "-DHARNESS_MAIN", f"-I{directory}",
               f"-I{RUNTIME}", "-o", str(target), *map(str, sources()), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 0 and not result.stderr, f"{' '.join(command)}\n{result.stderr}"
    return target


class PathSpec(ctypes.Structure):
    """ctypes mirror of CobotPathSpec (cobot_paths.h)."""

    _fields_ = [("type", ctypes.c_char_p), ("dimension", ctypes.c_int),
                ("point", ctypes.POINTER(ctypes.c_double)),
                ("direction", ctypes.POINTER(ctypes.c_double)),
                ("center", ctypes.POINTER(ctypes.c_double)),
                ("radius", ctypes.c_double), ("rise_per_radian", ctypes.c_double),
                ("axis1", ctypes.POINTER(ctypes.c_double)),
                ("axis2", ctypes.POINTER(ctypes.c_double)),
                ("axis3", ctypes.POINTER(ctypes.c_double)),
                ("waypoints", ctypes.POINTER(ctypes.c_double)),
                ("waypoint_count", ctypes.c_size_t), ("closed", ctypes.c_int)]


def declare(lib):
    """Argument and result types of the runtime's functions."""
    D, P, S = ctypes.c_double, ctypes.c_void_p, ctypes.c_size_t
    DP = ctypes.POINTER(ctypes.c_double)
    signatures = {
        "cobot_path_create": (ctypes.c_int, [ctypes.POINTER(PathSpec), ctypes.POINTER(P), ctypes.c_char_p, S]),
        "cobot_path_free": (None, [P]),
        "cobot_path_dimension": (ctypes.c_int, [P]),
        "cobot_path_is_closed": (ctypes.c_int, [P]),
        "cobot_path_length": (D, [P]),
        "cobot_path_point": (None, [P, D, DP, DP, DP]),
        "cobot_path_closest": (D, [P, DP, DP, DP]),
        "cobot_parse_numbers": (ctypes.c_int, [ctypes.c_char_p, ctypes.c_char_p, ctypes.POINTER(DP),
                                               ctypes.POINTER(S), ctypes.c_char_p, S]),
        "cobot_parse_points": (ctypes.c_int, [ctypes.c_char_p, S, ctypes.c_char_p, ctypes.POINTER(DP),
                                              ctypes.POINTER(S), ctypes.c_char_p, S]),
        "cobot_format_double": (ctypes.c_int, [ctypes.c_char_p, S, D]),
        "cobot_repr_string": (ctypes.c_int, [ctypes.c_char_p, S, ctypes.c_char_p]),
        "harness_repeat_points": (D, [P, D, D, ctypes.c_long]),
        "harness_repeat_closest": (D, [P, DP, ctypes.c_long, ctypes.c_int]),
        "harness_instance_new": (P, []),
        "harness_instance_free": (None, [P]),
        "harness_set_string": (ctypes.c_int, [P, ctypes.c_int, ctypes.c_char_p]),
        "harness_set_real": (None, [P, ctypes.c_int, D]),
        "harness_get_real": (D, [P, ctypes.c_int]),
        "harness_set_time": (None, [P, D]),
        "harness_message": (ctypes.c_char_p, [P]),
        "harness_log_count": (ctypes.c_int, [P]),
        "harness_log_status": (ctypes.c_int, [P]),
        "harness_operator_defaults": (ctypes.c_int, [P]),
        "model_exit_initialization": (ctypes.c_int, [P]),
        "model_calculate_outputs": (ctypes.c_int, [P]),
        "model_do_step": (ctypes.c_int, [P, D, D]),
        "model_reset": (None, [P]),
        "model_state_size": (S, [P]),
        "model_state_write": (None, [P, ctypes.c_char_p]),
        "model_state_read": (ctypes.c_int, [P, ctypes.c_char_p, S]),
    }
    for name, (restype, argtypes) in signatures.items():
        function = getattr(lib, name)
        function.restype, function.argtypes = restype, argtypes
    return lib


def doubles(values):
    values = [float(v) for v in values]
    return (ctypes.c_double * max(len(values), 1))(*values)


class NativePath:
    """A cobot_paths path built from the same dictionary as core.paths.make_path."""

    def __init__(self, lib, spec, dimension):
        self.lib, self.n = lib, dimension
        c = PathSpec()
        keep = []
        c.type = spec["type"].encode() if spec.get("type") is not None else None
        c.dimension = dimension
        for key in ("point", "direction", "center", "axis1", "axis2", "axis3"):
            if spec.get(key) is not None:
                array = doubles(spec[key])
                keep.append(array)
                setattr(c, key, ctypes.cast(array, ctypes.POINTER(ctypes.c_double)))
        c.radius = float(spec.get("radius", 0.0))
        c.rise_per_radian = float(spec.get("rise_per_radian", 0.0))
        waypoints = [float(x) for row in spec.get("waypoints", []) for x in row]
        array = doubles(waypoints)
        keep.append(array)
        c.waypoints = ctypes.cast(array, ctypes.POINTER(ctypes.c_double))
        c.waypoint_count = len(spec.get("waypoints", []))
        c.closed = int(bool(spec.get("closed", False)))
        message = ctypes.create_string_buffer(1024)
        handle = ctypes.c_void_p()
        self.status = lib.cobot_path_create(ctypes.byref(c), ctypes.byref(handle), message, 1024)
        self.message = message.value.decode()
        self.handle = handle if self.status == 0 else None
        self._R, self._T, self._kN = (ctypes.c_double * dimension)(), (ctypes.c_double * dimension)(), \
            (ctypes.c_double * dimension)()

    def __del__(self):
        if getattr(self, "handle", None) is not None:
            self.lib.cobot_path_free(self.handle)
            self.handle = None

    @property
    def length(self):
        return self.lib.cobot_path_length(self.handle)

    @property
    def closed(self):
        return bool(self.lib.cobot_path_is_closed(self.handle))

    def point(self, s):
        self.lib.cobot_path_point(self.handle, s, self._R, self._T, self._kN)
        return list(self._R), list(self._T), list(self._kN)

    def closest(self, R, s_guess=None):
        distance = ctypes.c_double()
        guess = None if s_guess is None else ctypes.byref(ctypes.c_double(s_guess))
        s = self.lib.cobot_path_closest(self.handle, doubles(R), guess, ctypes.byref(distance))
        return s, distance.value


def compile_failing_alloc_driver(directory):
    """The harness as a program whose runtime allocations fail one after the other
    (the runtime compiled with -Dmalloc=harness_malloc etc.), for the out-of-memory paths."""
    cc = compiler()
    directory = Path(directory)
    operator_config(directory)
    flags = [f for f in CFLAGS if f != "-fPIC"] + ["-g", f"-I{directory}", f"-I{RUNTIME}"]
    renames = ["-Dmalloc=harness_malloc", "-Dcalloc=harness_calloc", "-Drealloc=harness_realloc"]
    objects = []
    for source in sources():
        target = directory / (source.stem + ".o")
        extra = ["-DHARNESS_FAILING_ALLOC"] if source == HARNESS else renames
        command = [cc, *flags, *extra, "-c", "-o", str(target), str(source)]
        result = subprocess.run(command, capture_output=True, text=True)
        assert result.returncode == 0 and not result.stderr, f"{' '.join(command)}\n{result.stderr}"
        objects.append(str(target))
    target = directory / "native_paths_failing_alloc"
    result = subprocess.run([cc, "-o", str(target), *objects, "-lm"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return target
