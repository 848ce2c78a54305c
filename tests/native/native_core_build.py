"""Compile native-core's C runtime (kinematics, controller, plant, with the paths of
native-paths) plus the generated maps of one architecture and the test harness
native_core_harness.c into a shared library in a temporary directory, and wrap it with
ctypes, for test_native_kinematics.py and test_native_controller.py (and the benchmark
benchmarks/bench_native_runtime.py). One library per architecture per test run."""

import ctypes
import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from filelock import FileLock

ROOT = Path(__file__).resolve().parents[2]
RUNTIME = ROOT / "fmu_src" / "cobotfmi" / "native" / "runtime"
HARNESS = Path(__file__).resolve().parent / "native_core_harness.c"

#: The flags the runtime must compile warning-free with (-Werror: a warning fails).
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off", "-fPIC"]

#: Runtime files of the controller role except the FMI layer, the role model and arch_maps.c.
RUNTIME_SOURCES = ["cobot_controller.c", "cobot_plant.c", "cobot_kinematics.c", "cobot_linalg.c",
                   "cobot_paths.c", "cobot_parse.c"]

_LIBRARIES = {}

D = ctypes.POINTER(ctypes.c_double)


def project_conftest():
    """tests/conftest.py as a module (a conftest.py in tests/native/ would shadow a plain import):
    ARCHITECTURES, CART_MODULE, random_unit, random_motion."""
    name = "cobotfmi_tests_conftest"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "tests" / "conftest.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def compiler():
    """The C compiler (gcc or cc), or None."""
    return shutil.which("gcc") or shutil.which("cc")


def compile_command(directory, architecture, target, sources=()):
    """Write arch_maps.c of ``architecture`` into ``directory``; the gcc command line."""
    from cobotfmi.native.codegen import architecture_c_source
    maps = Path(directory) / "arch_maps.c"
    maps.write_text(architecture_c_source(architecture))
    files = [RUNTIME / name for name in RUNTIME_SOURCES] + [maps, *sources]
    return [compiler(), *CFLAGS, "-shared", f"-I{RUNTIME}", "-o", str(target), *map(str, files), "-lm"]


def library(architecture, directory):
    """The harness library for ``architecture``, compiled once per test run into
    ``directory`` (shared by the run's workers: tests/shared_builds.py) and loaded once
    per process. The library's directory is named after the architecture's declaration
    and the runtime's and the harness's sources, so a stale library is never loaded."""
    from shared_builds import sources_digest
    key = (architecture.name, architecture.source_hash(), sources_digest(RUNTIME, HARNESS))
    if key not in _LIBRARIES:
        directory = Path(directory) / f"{architecture.name}-{key[1]}-{key[2]}"
        target = directory / "libnativecore.so"
        directory.mkdir(parents=True, exist_ok=True)
        with FileLock(str(directory) + ".lock"):
            if not target.exists():
                command = compile_command(directory, architecture, directory / "building.so", [HARNESS])
                result = subprocess.run(command, capture_output=True, text=True)
                assert result.returncode == 0 and not result.stderr, f"{' '.join(command)}\n{result.stderr}"
                (directory / "building.so").rename(target)
        _LIBRARIES[key] = Native(ctypes.CDLL(str(target)), architecture)
    return _LIBRARIES[key]


def array(values, size=None):
    values = np.ascontiguousarray(values, dtype=float)
    if size is not None:
        assert values.shape == (size,)
    return values


def pointer(values):
    """A double* into a contiguous float64 array (None stays NULL)."""
    if values is None:
        return None
    return values.ctypes.data_as(D)


class NativeError(Exception):
    """A runtime function failed; the message is the C runtime's."""


class Native:
    """ctypes wrapper of one architecture's harness library."""

    def __init__(self, lib, architecture):
        self.lib = lib
        maps = architecture.maps()
        self.n, self.N, self.p = maps.TASK_DIMENSION, maps.JOINT_DIMENSION, len(maps.CVTS)
        self.parameter_count = len(maps.PARAMETERS)
        lib.h_kinematics_new.restype = ctypes.c_void_p
        lib.h_path_new.restype = ctypes.c_void_p
        lib.h_controller_new.restype = ctypes.c_void_p
        lib.h_plant_new.restype = ctypes.c_void_p
        lib.h_beta_rate.restype = ctypes.c_double
        lib.h_beta_rate.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double]
        lib.h_time_controller_step.restype = ctypes.c_double
        lib.h_time_controller_step.argtypes = [ctypes.c_void_p, ctypes.c_int]
        lib.h_time_plant_step.restype = ctypes.c_double
        lib.h_time_plant_step.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double]
        lib.h_free.argtypes = [ctypes.c_void_p]
        lib.h_path_free.argtypes = [ctypes.c_void_p]
        self.message = ctypes.create_string_buffer(lib.h_message_size())

    def error(self):
        return NativeError(self.message.value.decode("utf-8", "replace"))

    def check(self, status):
        if status:
            raise self.error()

    # -- generated maps ------------------------------------------------------------------

    def map(self, name, shape, *arguments):
        """Call cobot_arch_<name>(arguments..., out) and return out reshaped."""
        out = np.zeros(int(np.prod(shape)) if shape else 1)
        args = [pointer(array(a)) if not np.isscalar(a) else a for a in arguments]
        getattr(self.lib, f"cobot_arch_{name}")(*args, pointer(out))
        return out.reshape(shape) if shape else out[0]

    def cvt_tangent(self, i, phi, parameters, derivative=False):
        out = np.zeros(2)
        function = self.lib.cobot_arch_cvt_tangent_derivative if derivative else self.lib.cobot_arch_cvt_tangent
        function(ctypes.c_int(i), ctypes.c_double(phi), pointer(array(parameters or [0.0])), pointer(out))
        return out

    # -- kinematics ------------------------------------------------------------------------

    def kinematics(self, parameters=None):
        values = None if parameters is None else array(parameters, self.parameter_count)
        handle = self.lib.h_kinematics_new(pointer(values), self.message)
        if not handle:
            raise self.error()
        return Handle(self, handle)

    def task_tangent(self, kin, R, phi, reference=None):
        T, extra = np.zeros(self.n), np.zeros(2)
        ref = None if reference is None else array(reference, self.n)
        self.check(self.lib.h_task_tangent(ctypes.c_void_p(kin.handle), pointer(array(R, self.n)),
                                           pointer(array(phi, self.p)), pointer(ref), pointer(T),
                                           pointer(extra), self.message))
        return T, extra[0], extra[1]

    def check_configuration(self, kin, R):
        self.check(self.lib.cobot_check_configuration(ctypes.c_void_p(kin.handle),
                                                      pointer(array(R, self.n)), self.message))

    def steering_angles(self, kin, R, T, near=None):
        phi = np.zeros(self.p)
        near = None if near is None else array(near, self.p)
        self.check(self.lib.cobot_steering_angles(ctypes.c_void_p(kin.handle), pointer(array(R, self.n)),
                                                  pointer(array(T, self.n)), pointer(near), pointer(phi),
                                                  self.message))
        return phi

    def steering_rates(self, kin, R, T, kN, s_dot, phi):
        rates = np.zeros(self.p)
        self.lib.cobot_steering_rates(ctypes.c_void_p(kin.handle), pointer(array(R, self.n)),
                                      pointer(array(T, self.n)), pointer(array(kN, self.n)),
                                      ctypes.c_double(s_dot), pointer(array(phi, self.p)), pointer(rates))
        return rates

    def coupling_speeds(self, kin, R, T, s_dot, phi):
        u = np.zeros(self.p)
        self.lib.cobot_coupling_speeds(ctypes.c_void_p(kin.handle), pointer(array(R, self.n)),
                                       pointer(array(T, self.n)), ctypes.c_double(s_dot),
                                       pointer(array(phi, self.p)), pointer(u))
        return u

    def beta_rate(self, kin, i, phi):
        return self.lib.h_beta_rate(kin.handle, i, phi)

    # -- paths, controller, plant ------------------------------------------------------------

    def path(self, spec):
        """A C path from a core/paths.make_path specification dictionary."""
        n = self.n
        eye = np.eye(n)

        def vector(key, default):
            return array(spec.get(key, default), n)

        waypoints = np.ascontiguousarray(spec.get("waypoints", np.zeros((1, n))), dtype=float)
        axis3 = vector("axis3", eye[2]) if n >= 3 else None
        keep = [vector("point", np.zeros(n)), vector("direction", eye[0]), vector("center", np.zeros(n)),
                vector("axis1", eye[0]), vector("axis2", eye[1]), axis3, waypoints]
        handle = self.lib.h_path_new(
            spec["type"].encode(), n, *[pointer(v) for v in keep[:3]],
            ctypes.c_double(spec.get("radius", 1.0)), ctypes.c_double(spec.get("rise_per_radian", 1.0)),
            *[pointer(v) for v in keep[3:6]], pointer(keep[6]), len(spec.get("waypoints", ())),
            int(bool(spec.get("closed", False))), self.message)
        if not handle:
            raise self.error()
        return Handle(self, handle, self.lib.h_path_free, keep)

    def controller(self, kin, path, poles=(-2.0, -2.0), threshold=0.05, agreement_gain=10.0,
                   limit=np.inf, is_helix=False, s_p0=None, s_p_prime0=None, outer_loop="paper"):
        """A controller component; outer_loop "integral" takes three poles (state z)."""
        poles = [complex(z) for z in poles]
        re, im = array([z.real for z in poles]), array([z.imag for z in poles])
        s_p0 = None if s_p0 is None else array([s_p0])
        s_p_prime0 = None if s_p_prime0 is None else array([s_p_prime0])
        handle = self.lib.h_controller_new(
            ctypes.c_void_p(kin.handle), ctypes.c_void_p(path.handle), pointer(re), pointer(im),
            int(outer_loop == "integral"), ctypes.c_double(threshold), ctypes.c_double(agreement_gain), ctypes.c_double(limit),
            int(is_helix), pointer(s_p0), pointer(s_p_prime0), self.message)
        if not handle:
            raise self.error()
        return Handle(self, handle, keep=[kin, path])

    def gains(self, poles):
        poles = [complex(z) for z in poles]
        re, im = array([z.real for z in poles]), array([z.imag for z in poles])
        out = np.zeros(2)
        self.check(self.lib.h_gains(pointer(re), pointer(im), pointer(out), self.message))
        return tuple(out)

    def controller_set_inputs(self, c, R, phi, s_dot):
        self.check(self.lib.h_controller_set_inputs(ctypes.c_void_p(c.handle), pointer(array(R, self.n)),
                                                    pointer(array(phi, self.p)), ctypes.c_double(s_dot),
                                                    self.message))

    def controller_initialize(self, c):
        self.check(self.lib.h_controller_initialize(ctypes.c_void_p(c.handle), self.message))

    def controller_output(self, c):
        n, p = self.n, self.p
        rates, T, kN, R_p, dR, scalars = (np.zeros(p), np.zeros(n), np.zeros(n), np.zeros(n),
                                          np.zeros(n), np.zeros(6))
        self.check(self.lib.h_controller_output(ctypes.c_void_p(c.handle), *map(pointer, (rates, T, kN, R_p, dR,
                                                                                          scalars)),
                                                self.message))
        return {"rates": rates, "T": T, "kN": kN, "R_p": R_p, "dR": dR, "s_p_ddot": scalars[0],
                "margin": scalars[1], "limited": bool(scalars[2]), "rate_limited": bool(scalars[3]),
                "disagreement": scalars[4], "progress_ratio_rate": scalars[5]}

    def controller_advance(self, c, h, applied=None):
        applied = None if applied is None else array(applied, self.p)
        self.check(self.lib.h_controller_advance(ctypes.c_void_p(c.handle), ctypes.c_double(h),
                                                 pointer(applied), self.message))

    def controller_predict(self, c):
        status = self.lib.h_controller_predict(ctypes.c_void_p(c.handle), self.message)
        if status < 0:
            raise self.error()
        return bool(status)

    def controller_state(self, c):
        out = np.zeros(3)
        self.lib.h_controller_state(ctypes.c_void_p(c.handle), pointer(out))
        return {"s_p": out[0], "s_p_prime": out[1], "path_distance": out[2]}

    def plant(self, kin, R0, phi0, substeps=1):
        handle = self.lib.h_plant_new(ctypes.c_void_p(kin.handle), pointer(array(R0, self.n)),
                                      pointer(array(phi0, self.p)), int(substeps), self.message)
        if not handle:
            raise self.error()
        return Handle(self, handle, keep=[kin])

    def plant_step(self, plant, rates, s_dot, h):
        self.check(self.lib.h_plant_step(ctypes.c_void_p(plant.handle), pointer(array(rates, self.p)),
                                         ctypes.c_double(s_dot), ctypes.c_double(h), self.message))

    def plant_state(self, plant):
        n, N, p = self.n, self.N, self.p
        R, phi, T, q, u, dis = np.zeros(n), np.zeros(p), np.zeros(n), np.zeros(N), np.zeros(p), np.zeros(1)
        self.lib.h_plant_state(ctypes.c_void_p(plant.handle), *map(pointer, (R, phi, T, q, u, dis)))
        return {"R": R, "phi": phi, "T": T, "q": q, "u": u, "disagreement": dis[0]}

    def closed_loop(self, c, plant, speeds, h, sideslip=None):
        """R, phi, s_p, s_p', rates after each step (rows), and the loop's wall time (s).

        With a sideslip (p angles) the plant, started at phi0 + sideslip, runs on the
        realised angles, and the controller and the trace get phi = realised - sideslip."""
        speeds = array(speeds)
        sideslip = None if sideslip is None else array(np.broadcast_to(sideslip, (self.p,)))
        width = self.n + 2 * self.p + 2
        trace = np.zeros((len(speeds), width))
        seconds = np.zeros(1)
        failed = self.lib.h_closed_loop(ctypes.c_void_p(c.handle), ctypes.c_void_p(plant.handle),
                                        len(speeds), ctypes.c_double(h), pointer(speeds),
                                        pointer(sideslip), pointer(trace),
                                        pointer(seconds), self.message)
        if failed:
            raise NativeError(f"step {failed - 1}: {self.message.value.decode()}")
        return trace, seconds[0]


class Handle:
    """A C object of the harness, freed with the wrapper."""

    def __init__(self, native, handle, free=None, keep=()):
        self.native, self.handle = native, handle
        self._free = free or native.lib.h_free
        self._keep = keep

    def __del__(self):
        if self.handle:
            self._free(self.handle)
            self.handle = None
