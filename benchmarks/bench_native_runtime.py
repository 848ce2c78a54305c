"""Speed and agreement of native-core's C runtime (no FMI layer), per paper scenario.

For every built-in scenario and the cart example: the C controller step (output and
advance), the C plant step (one Runge-Kutta step with four T evaluations) and one
closed-loop step of both, in ns per call (the best of several repeats, since the
machine is shared), next to the Python components' closed-loop step; and the largest
difference between the C and the Python closed loops over 2000 steps of 5 ms
(R, phi, s_p, steering rates). Run: python benchmarks/bench_native_runtime.py
"""

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "native")]

from native_core_build import library  # noqa: E402
from test_native_controller import LOOP_SCENARIOS, python_loop  # noqa: E402

STEPS, H, REPEATS = 2000, 0.005, 5


def native_setup(native, scenario, built, speeds):
    kin = built.kinematics
    ckin = native.kinematics(list(kin.parameters) or None)
    path = native.path(scenario.path)
    c = native.controller(ckin, path, poles=scenario.poles, threshold=scenario.singularity_threshold,
                          agreement_gain=scenario.agreement_gain, limit=scenario.steering_rate_limit,
                          is_helix=scenario.path["type"] == "helix", s_p0=scenario.s_p0,
                          s_p_prime0=scenario.s_p_prime0)
    plant = native.plant(ckin, built.R0, built.phi0)
    state = native.plant_state(plant)
    native.controller_set_inputs(c, state["R"], state["phi"], speeds[0])
    native.controller_initialize(c)
    return c, plant


def main():
    directory = Path(tempfile.mkdtemp(prefix="bench-native-runtime-"))
    print(f"{'scenario':24s} {'ctrl ns':>8s} {'plant ns':>8s} {'loop ns':>8s} {'Python us':>9s} "
          f"{'speed-up':>8s}  max |C - Python| over {STEPS} steps: R, phi, s_p, rates")
    for name, scenario in LOOP_SCENARIOS.items():
        built = scenario.build()
        n, p = built.kinematics.task_dimension, built.kinematics.cvt_count
        start = time.perf_counter()
        speeds, expected = python_loop(built, STEPS, H)
        python_step = (time.perf_counter() - start) / STEPS
        native = library(scenario.architecture, directory)
        loop_times, trace = [], None
        for _ in range(REPEATS):
            c, plant = native_setup(native, scenario, built, speeds)
            trace, seconds = native.closed_loop(c, plant, speeds, H)
            loop_times.append(seconds / STEPS)
        c, plant = native_setup(native, scenario, built, speeds)
        controller_step = min(native.lib.h_time_controller_step(c.handle, 20000) / 20000
                              for _ in range(REPEATS))
        plant_step = min(native.lib.h_time_plant_step(plant.handle, 20000, H) / 20000
                         for _ in range(REPEATS))
        loop_step = min(loop_times)
        d = np.abs(trace - expected)
        errors = [d[:, :n].max(), d[:, n:n + p].max(), d[:, n + p].max(), d[:, n + p + 2:].max()]
        print(f"{name:24s} {controller_step * 1e9:8.0f} {plant_step * 1e9:8.0f} {loop_step * 1e9:8.0f} "
              f"{python_step * 1e6:9.1f} {python_step / loop_step:8.0f}  "
              + ", ".join(f"{e:.1e}" for e in errors))


if __name__ == "__main__":
    main()
