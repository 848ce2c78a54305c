#!/usr/bin/env python
"""Benchmark: the largest crossing of a virtual wall against approach speed and angle.

The unicycle (m = 50 kg, b = 0, steering-rate limit L = 3 rad/s, the wall x = 1 m free
on x < 1, outer-loop poles as given) coasts without force at speed v towards the wall
at an approach angle theta (between its direction of motion and the wall), starting
1 m before it. Free mode keeps it straight; contact begins at the trigger distance of
``docs/force.md`` and the wall law turns it onto the wall. For each (v, theta) the
table gives the largest crossing max(0, -min d) in mm, on the reference engine
(continuous mode switches) and through the discrete components at a communication
step h (the trigger then includes |v| h a_s), next to the physical bound of a turn at
the steering-rate limit begun at contact, without anticipation:
(1 - cos theta)/kappa_max with kappa_max = L/v (the unicycle: phi_dot = v kappa).
Goal of the walls: no crossing beyond 1 mm wherever anticipation can avoid it (always,
for a cobot that starts turning at the trigger distance).

    python benchmarks/bench_walls.py [--step H] [--poles P1 P2] [--limit L]
"""

import argparse
import dataclasses
import math
import time

import numpy as np

from cobotfmi.scenarios import FORCE_SCENARIOS
from cobotfmi.simulate import simulate_components, simulate_reference

SPEEDS = (0.25, 0.5, 1.0, 1.5)  # m/s
ANGLES = (10.0, 30.0, 50.0, 80.0)  # degrees between the motion and the wall


def approach_scenario(speed, angle, poles, limit):
    """The unicycle coasting at ``speed`` (m/s) towards the wall x = 1 m at ``angle``
    (degrees), from 1 m before it; long enough to settle on the wall."""
    theta = math.radians(angle)
    T0 = [math.sin(theta), math.cos(theta)]  # a_s = sin(theta) towards +x
    base = FORCE_SCENARIOS["unicycle-wall"]
    duration = (1.0 / math.sin(theta)) / speed + 2.0
    return dataclasses.replace(
        base, name=f"approach-{speed:g}-{angle:g}", R0=[0.0, 0.0], T0=T0, v_start=speed,
        damping=0.0, operator={"type": "force", "force": [0.0, 0.0]}, duration=duration,
        poles=tuple(poles), steering_rate_limit=limit, output_interval=0.001)


def crossing(result):
    """Largest crossing of the wall (m): max(0, -min d)."""
    return max(0.0, -float(np.min(result["wall_distance"])))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--step", type=float, default=0.01, help="communication step (s)")
    parser.add_argument("--poles", type=float, nargs=2, default=(-2.0, -2.0),
                        help="wall-law poles (1/m)")
    parser.add_argument("--limit", type=float, default=3.0, help="steering-rate limit (rad/s)")
    args = parser.parse_args()
    print(f"unicycle, L = {args.limit:g} rad/s, poles {tuple(args.poles)} 1/m, components at "
          f"h = {args.step:g} s; crossings in mm")
    print(f"{'v (m/s)':>8} {'angle':>6} {'bound':>9} {'reference':>10} {'components':>11} "
          f"{'switches':>8}")
    started, worst = time.perf_counter(), 0.0
    for speed in SPEEDS:
        for angle in ANGLES:
            scenario = approach_scenario(speed, angle, args.poles, args.limit)
            bound = (1.0 - math.cos(math.radians(angle))) * speed / args.limit
            reference = simulate_reference(scenario)
            discrete = simulate_components(scenario, args.step)
            worst = max(worst, crossing(reference), crossing(discrete))
            print(f"{speed:8.2f} {angle:6.0f} {1e3 * bound:9.2f} {1e3 * crossing(reference):10.4f} "
                  f"{1e3 * crossing(discrete):11.4f} {len(reference.mode_switches):8d}")
    print(f"largest crossing {1e3 * worst:.4f} mm; {time.perf_counter() - started:.1f} s")


if __name__ == "__main__":
    main()
