#!/usr/bin/env python
"""Benchmark: how long ``cobot-fmi --help`` and ``cobot-fmi list`` take to start.

Each command runs ``--repeat`` times as ``python -m cobotfmi.cli ...`` in a fresh
interpreter (wall time of the whole process, best and median), next to a bare
``python -c pass`` for the interpreter's own start; then one ``python -X importtime``
run of each command, summarised as the slowest top-level imports (cumulative) and the
total. Goal: both commands under 0.5 s on the project's machine. On a shared machine
the best of N is the figure to quote (the median shows the load).

    python benchmarks/bench_cli_startup.py [--repeat N] [--top K]
"""

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

COMMANDS = {
    "python -c pass": ["-c", "pass"],
    "cobot-fmi --help": ["-m", "cobotfmi.cli", "--help"],
    "cobot-fmi list": ["-m", "cobotfmi.cli", "list"],
}


def environment():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "fmu_src"), env.get("PYTHONPATH", "")])
    return env


def wall_times(arguments, repeat):
    times = []
    for _ in range(repeat):
        began = time.perf_counter()
        subprocess.run([sys.executable, *arguments], env=environment(), stdout=subprocess.DEVNULL,
                       check=True)
        times.append(time.perf_counter() - began)
    return times


def import_times(arguments):
    """(total us, [(cumulative us, module)] of the top-level imports) of one run."""
    process = subprocess.run([sys.executable, "-X", "importtime", *arguments], env=environment(),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=True)
    top = []
    for line in process.stderr.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        _, cumulative, name = line.split("|", 2)
        if not name.startswith("  "):  # top level: one space after the bar
            top.append((int(cumulative), name.strip()))
    return sum(t for t, _ in top), sorted(top, reverse=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--top", type=int, default=6)
    args = parser.parse_args()
    print(f"{'command':20s} {'best (s)':>9s} {'median (s)':>11s}   (n = {args.repeat}, load "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    for label, arguments in COMMANDS.items():
        times = wall_times(arguments, args.repeat)
        print(f"{label:20s} {min(times):9.3f} {statistics.median(times):11.3f}")
    for label, arguments in list(COMMANDS.items())[1:]:
        total, top = import_times(arguments)
        print(f"\n{label}: imports {total / 1e6:.3f} s in all (-X importtime, one run); slowest:")
        for cumulative, name in top[:args.top]:
            print(f"  {cumulative / 1e6:8.3f} s  {name}")


if __name__ == "__main__":
    main()
