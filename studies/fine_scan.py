"""Write studies/step-stability-fine.toml: the stability limit of studies/step-stability.toml
re-measured on a fine scan, Delta s from 70 % to 110 % of each pole pair's predicted limit
in steps of 2 % of it (the prediction of the report: the zero-order-hold outer loop's
limit, or 2/g of a redundant cobot's agreement loop where that is smaller).

    python studies/fine_scan.py > studies/step-stability-fine.toml
"""

import math

from cobotfmi.core.controller import gains_from_poles
from cobotfmi.design import poles_from_damping
from cobotfmi.scenarios import get_scenario
from cobotfmi.study.report import outer_loop_limit

DAMPING = (0.7, 1.0, 1.5)
NATURAL_RATE = (1.0, 2.0, 4.0, 8.0)
FRACTIONS = [round(0.70 + 0.02 * k, 2) for k in range(21)]  # 0.70 ... 1.10 of the prediction


def limit(scenario, damping, natural_rate):
    poles = [p.real if p.imag == 0 else p for p in poles_from_damping(damping, natural_rate)]
    outer = outer_loop_limit(*gains_from_poles(poles))
    built = scenario.build()
    agreement = 2.0 / scenario.agreement_gain if built.kinematics.redundant and scenario.agreement_gain > 0 \
        else math.inf
    return min(outer, agreement)


def main():
    print(__doc__.strip().replace("\n", "\n# ").join(["# ", "\n"]))
    print('[study]\nname = "step-stability-fine"\ndescription = """jib-line and scooter-helix near their paths '
          'at 1 m/s (Delta s = h), 12 m of path, damping 0.7, 1, 1.5 x natural rate 1, 2, 4, 8 1/m, Delta s '
          'from 0.70 to 1.10 of the predicted limit in steps of 0.02 of it, native FMUs."""\ntolerance = 0.001\n')
    print('[study.set]\nbackend = "native"\noffset = 0.01\nduration = 12.0\n')
    for name in ("jib-line", "scooter-helix"):
        scenario = get_scenario(name)
        for damping in DAMPING:
            for natural_rate in NATURAL_RATE:
                predicted = limit(scenario, damping, natural_rate)
                steps = ", ".join(repr(round(f * predicted, 6)) for f in FRACTIONS)
                print(f'[[group]]\nname = "{name}-z{damping:g}-w{natural_rate:g}"\nscenario = "{name}"\n'
                      f'[group.set]\ndamping = {damping!r}\nnatural_rate = {natural_rate!r}\n'
                      f'[group.grid]  # predicted limit {predicted:.6g} m\nstep_size = [{steps}]\n')


if __name__ == "__main__":
    main()
