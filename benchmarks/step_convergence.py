#!/usr/bin/env python
"""Deviation of the FMU co-simulation from the reference simulator against the step.

For each paper scenario and communication steps of 4, 2, 1 and 0.5 ms: the largest
|R_cosim(t) - R_reference(t)| over the whole run (task units: m, and rad for Scooter's
theta), and the observed order log2(dev(2h)/dev(h)).

    python benchmarks/step_convergence.py [--models DIR] [SCENARIO ...]
"""

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from cobotfmi.cosim import simulate_fmi
from cobotfmi.fmi.build import build_all
from cobotfmi.scenarios import PAPER_SCENARIOS, SCENARIOS
from cobotfmi.simulate import simulate_reference

STEPS = (0.004, 0.002, 0.001, 0.0005)


def deviation(scenario, models, h, reference):
    result = simulate_fmi(scenario, models, step_size=h)
    n = result.vector("R").shape[1]
    R_ref = np.array([np.interp(result.time, reference.time, reference[f"R[{k + 1}]"])
                      for k in range(n)]).T
    return float(np.abs(result.vector("R") - R_ref).max())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(PAPER_SCENARIOS))
    parser.add_argument("--models", help="directory with built FMUs (default: build into a tmp dir)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        models = Path(args.models) if args.models else Path(tmp)
        if not args.models:
            build_all(models, progress=None)
        print(f"{'scenario':16s}" + "".join(f"{h * 1e3:>9g} ms" for h in STEPS) + "   orders")
        for name in args.scenarios:
            scenario = SCENARIOS[name]
            reference = simulate_reference(scenario, output_interval=0.0005)
            devs = [deviation(scenario, models, h, reference) for h in STEPS]
            orders = [math.log2(a / b) for a, b in zip(devs[:-1], devs[1:])]
            print(f"{name:16s}" + "".join(f"{d:12.3e}" for d in devs) + "   "
                  + " ".join(f"{o:.2f}" for o in orders))
    return 0


if __name__ == "__main__":
    sys.exit(main())
