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
    python benchmarks/bench_walls.py --campaign short|full [--step H]

The campaign: the unicycle sliding along x = 1 into corners of 30-150 degrees (the
free region's interior angle; the hand pulls beyond both walls), and coasting onto
circles of radius 0.25-2 m from outside and inside, at speeds 0.25-1.5 m/s, poles -1
to -20 1/m and rate limits 1 rad/s to none; crossing (mm), sign flips of the steering
rate in contact, contacts, and the reference engine's time per case.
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


def corner_scenario(angle, speed_target, limit, poles):
    """Sliding along x = 1 (free x < 1) towards a second wall through (1, 1) that makes
    the free region's interior angle ``angle`` (degrees) with it; the hand pulls from
    (0.9, 0) to (1.3, y_target) in 3 s, beyond both walls (faster for a larger
    ``speed_target``, m: the target's height)."""
    alpha = math.radians(angle)
    walls = [{"type": "line", "point": [1.0, 0.0], "direction": [0.0, 1.0], "free_side": "left"},
             {"type": "line", "point": [1.0, 1.0], "direction": [-math.sin(alpha), -math.cos(alpha)],
              "free_side": "left"}]
    base = FORCE_SCENARIOS["unicycle-wall"]
    hand = {k: v for k, v in base.operator.items() if k not in ("times", "waypoints")}
    return dataclasses.replace(
        base, name=f"corner-{angle:g}", walls=walls, R0=[0.9, 0.0], T0=[0.0, 1.0],
        operator={**hand, "type": "hand", "times": [0.0, 3.0],
                  "waypoints": [[0.9, 0.0], [1.3, speed_target]]},
        duration=5.0, poles=tuple(poles), steering_rate_limit=limit, output_interval=0.01)


def circle_scenario(radius, inside, speed, limit, poles):
    """Coasting along +x onto a circle about (1, 1), 0.3 radii off its centre."""
    offset = 0.3 * radius
    side = "left" if inside else "right"
    R0 = [1.0, 1.0 - offset] if inside else [1.0 - radius - 0.6, 1.0 - offset]
    base = FORCE_SCENARIOS["unicycle-wall"]
    return dataclasses.replace(
        base, name=f"circle-{radius:g}-{side}", R0=R0, T0=[1.0, 0.0], v_start=speed, damping=0.0,
        walls=[{"type": "circle", "center": [1.0, 1.0], "radius": radius, "free_side": side}],
        operator={"type": "force", "force": [0.0, 0.0]}, duration=2.0 * radius / speed + 1.5,
        poles=tuple(poles), steering_rate_limit=limit, output_interval=0.001)


def sign_flips(result):
    """Sign changes of the first steering rate between samples in contact."""
    rate = np.diff(result["phi[1]"]) / np.diff(result.time)
    mode = result["mode_active"]
    contact = (mode[1:] == 2) & (mode[:-1] == 2) & (np.abs(rate) > 1e-9)
    signs = np.sign(rate[contact])
    return int(np.sum(signs[1:] != signs[:-1]))


def campaign(step, full):
    """The campaign table: corners and circles over speeds, poles and rate limits."""
    corners = (30.0, 60.0, 90.0, 120.0, 150.0) if full else (60.0, 90.0, 150.0)
    radii = ((0.25, False), (0.5, False), (2.0, False), (0.5, True), (2.0, True)) if full else (
        (0.25, False), (0.5, False), (2.0, True))
    speeds = (0.25, 0.75, 1.5) if full else (0.5, 1.5)
    gains = (((-1.0, -1.0), 1.0), ((-2.0, -2.0), 3.0), ((-10.0, -10.0), math.inf),
             ((-20.0, -20.0), 3.0)) if full else (((-2.0, -2.0), math.inf), ((-10.0, -10.0), 3.0))
    cases = [(f"corner {a:g} deg", corner_scenario(a, 2.5, limit, poles), poles, limit)
             for a in corners for poles, limit in gains]
    cases += [(f"circle r={r:g} {'in' if inside else 'out'} v={v:g}",
               circle_scenario(r, inside, v, limit, poles), poles, limit)
              for r, inside in radii for v in speeds for poles, limit in gains]
    print(f"| case | poles | L (rad/s) | reference crossing (mm) | components crossing (mm), h = "
          f"{step:g} s | sign flips in contact | contacts | reference time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    worst_reference = worst_discrete = 0.0
    for label, scenario, poles, limit in cases:
        started = time.perf_counter()
        try:
            reference = simulate_reference(scenario)
            ref_crossing = crossing(reference)
            worst_reference = max(worst_reference, ref_crossing)
            ref_text = f"{1e3 * ref_crossing:.4f}"
        except Exception as error:  # the budget: a stall is reported, not hidden
            ref_text = f"stopped: {error}"
        elapsed = time.perf_counter() - started
        discrete = simulate_components(scenario, step, output_interval=step)
        worst_discrete = max(worst_discrete, crossing(discrete))
        print(f"| {label} | {poles[0]:g} | {limit:g} | {ref_text} | {1e3 * crossing(discrete):.4f} | "
              f"{sign_flips(discrete)} | {int(discrete['contact_count'][-1])} | {elapsed:.1f} |",
              flush=True)
    print(f"worst crossing: reference {1e3 * worst_reference:.4f} mm, components "
          f"{1e3 * worst_discrete:.4f} mm")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--campaign", choices=("short", "full"),
                        help="corners and circles over speeds, poles and rate limits instead")
    parser.add_argument("--step", type=float, default=0.01, help="communication step (s)")
    parser.add_argument("--poles", type=float, nargs=2, default=(-2.0, -2.0),
                        help="wall-law poles (1/m)")
    parser.add_argument("--limit", type=float, default=3.0, help="steering-rate limit (rad/s)")
    args = parser.parse_args()
    if args.campaign:
        campaign(args.step, args.campaign == "full")
        return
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
