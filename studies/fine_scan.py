"""Write studies/step-stability-fine.toml: the stability limit of studies/step-stability.toml
re-measured on a fine scan, Delta s from 70 % to 110 % of each pole pair's predicted limit
in steps of 2 % of it (the prediction of the report: the zero-order-hold outer loop's
limit, or 2/g of a redundant cobot's agreement loop where that is smaller).

    python studies/fine_scan.py > studies/step-stability-fine.toml
    python studies/fine_scan.py DIR/results.parquet FIGURE.png   # the summary and its figure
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



def summary(results, figure=None):
    """Per pole pair: the predicted limit and, as fractions of it, the largest Delta s that
    converged, the bounded ones, and the smallest that diverged or failed; with
    ``figure``, a PNG of every case at (pole pair, Delta s / prediction) by verdict."""
    import json

    import pyarrow.parquet as pq
    rows = pq.read_table(results).to_pylist()
    groups = {}
    for row in rows:
        groups.setdefault(row["group"], []).append(row)
    table = []
    for name, members in groups.items():
        settings = json.loads(members[0]["settings"])
        predicted = limit(get_scenario(members[0]["scenario"]), settings["damping"], settings["natural_rate"])
        fraction = {r["case_id"]: r["path_step"] / predicted for r in members}
        by = {v: sorted(fraction[r["case_id"]] for r in members if r["verdict"] == v)
              for v in ("converged", "bounded", "diverged", "failed", "timed out")}
        unstable = by["diverged"] + by["failed"]
        table.append((name, predicted, max(by["converged"], default=None), by["bounded"],
                      min(unstable, default=None), members))
    if figure is not None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from cobotfmi.study.report import VERDICT_STYLE
        fig, axis = plt.subplots(figsize=(11, 5.5))
        labelled = set()
        for k, (name, predicted, _, _, _, members) in enumerate(table):
            for verdict, (marker, colour) in VERDICT_STYLE.items():
                ys = [r["path_step"] / predicted for r in members if r["verdict"] == verdict]
                if ys:
                    axis.scatter([k] * len(ys), ys, marker=marker, color=colour, s=18,
                                 label=verdict if verdict not in labelled else None)
                    labelled.add(verdict)
        axis.axhline(1.0, color="black", lw=1, label="predicted limit")
        axis.set_xticks(range(len(table)), [t[0] for t in table], rotation=90, fontsize=7)
        axis.set_ylabel("Delta s / predicted limit (1)")
        axis.set_title("step-stability-fine: every case against its pole pair's predicted limit (12 m of path)")
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        fig.tight_layout()
        fig.savefig(figure, dpi=110)
        plt.close(fig)
    return [t[:5] for t in table]


if __name__ == "__main__":
    import sys
    if len(sys.argv) > 1:  # python studies/fine_scan.py DIR/results.parquet FIGURE.png
        for name, predicted, converged, bounded, unstable in summary(sys.argv[1], *sys.argv[2:3]):
            def f(x):
                return "-" if x is None else f"{x:.2f}"
            print(f"{name:24s} {predicted:8.4g} m  converged up to {f(converged)}  bounded "
                  f"[{', '.join(map(f, bounded))}]  diverged/failed from {f(unstable)}")
    else:
        main()
