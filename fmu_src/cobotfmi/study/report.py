"""DIR/REPORT.md of a study, with its figures in DIR/figures/.

* Verdicts per group.
* The measured stability boundary in the (pole, Delta s) plane, for every group whose
  cases ran at several path steps Delta s = s_dot h: each case a marker by verdict at
  (max |p|, Delta s), and, per pole set, the sampled-data prediction of ``cobot-fmi
  analyze`` (:func:`cobotfmi.design.predict_sampled_data`: the largest Delta s at which
  the zero-order-hold outer loop, and the agreement loop of a redundant cobot, is
  stable) drawn over them; a table sets each prediction against the largest Delta s
  that converged and the smallest that diverged or failed.
* Final distance and settling length against each model-error axis (every numeric
  axis other than the step and the poles), and the largest |value| up to which every
  case converged.
* The worst cases.

Every number is computed from the results table the report is written with.
"""

import json
import math
from pathlib import Path

import numpy as np

VERDICT_STYLE = {"converged": ("o", "tab:green"), "bounded": ("s", "tab:orange"),
                 "diverged": ("x", "tab:red"), "failed": ("+", "black"), "timed out": ("v", "tab:purple")}
#: Markers only, for figures coloured by another axis.
VERDICT_MARKERS = {verdict: marker for verdict, (marker, _) in VERDICT_STYLE.items()}
#: Axes that belong to the stability-boundary figure, not the model-error figures.
STEP_AXES = ("step_size", "poles", "damping", "natural_rate", "operator.speed")
WORST_CASES = 12


def _columns(table):
    return {name: table.column(name).to_pylist() for name in table.column_names}


def _rows(table):
    return table.to_pylist()


def _g(value):
    if value is None:
        return "—"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return f"{value:.3g}"
    return str(value)


def write_report(spec, table, out):
    """Write ``out/REPORT.md`` and ``out/figures/*.png``; return the report's path."""
    import matplotlib
    matplotlib.use("Agg")
    out = Path(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    rows = _rows(table)
    lines = [f"# Study `{spec.name}`", ""]
    if spec.description:
        lines += [spec.description, ""]
    lines += [f"{len(rows)} cases; a case *converged* when its distance to the path stays within "
              f"{spec.tolerance * 1e3:g} mm over the last quarter of its path length, *diverged* when it "
              f"ends farther from the path than it started (and than 10 x that), *bounded* otherwise, "
              f"*failed* when it raised or produced NaN, *timed out* when it ran past its time limit (a case "
              f"whose worker died is retried and has no row). Distances in m, path lengths in m, steering "
              f"rates in rad/s.", ""]
    lines += _verdict_table(spec, rows)
    for group in spec.groups:
        group_rows = [r for r in rows if r["group"] == group.name]
        if not group_rows:
            continue
        steps = {r["path_step"] for r in group_rows if r["path_step"] is not None and math.isfinite(r["path_step"])}
        if len(steps) >= 2:
            lines += _stability_section(group, group_rows, figures)
        for axis in list(group.grid) + list(group.random):
            if axis in STEP_AXES:
                continue
            values = [_number(json.loads(r["settings"]).get(axis)) for r in group_rows]
            if sum(v is not None for v in values) >= 2 and len({v for v in values if v is not None}) >= 2:
                lines += _axis_section(group, axis, group_rows, values, figures, spec.tolerance)
        random_axes = [a for a in group.random if a not in STEP_AXES]
        if len(random_axes) >= 2 and len(_units(group, random_axes)) == 1:
            # several errors of one kind and unit (wheels, CVTs): the largest of them
            label = "largest random-axis magnitude"
            values = []
            for r in group_rows:
                settings = json.loads(r["settings"])
                numbers = [_number(settings.get(a)) for a in random_axes]
                values.append(max(abs(v) for v in numbers) if all(v is not None for v in numbers) else None)
            lines += _axis_section(group, label, group_rows, values, figures, spec.tolerance,
                                   file_label="largest-random-axis")
    lines += _worst_cases(spec, rows)
    path = out / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _units(group, axes):
    from .cases import resolve_scenario
    from .settings import setting_unit
    base = resolve_scenario(group.scenario)
    return {setting_unit(a, base) for a in axes}


def _number(value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def _verdict_table(spec, rows):
    lines = ["## Verdicts", "", "| group | scenario | cases | converged | bounded | diverged | failed | "
             "timed out | median wall time per case (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for group in spec.groups:
        group_rows = [r for r in rows if r["group"] == group.name]
        counts = {v: sum(1 for r in group_rows if r["verdict"] == v) for v in VERDICT_STYLE}
        walls = [r["wall_time"] for r in group_rows if r["wall_time"] is not None and math.isfinite(r["wall_time"])]
        lines.append(f"| {group.name} | {group.scenario} | {len(group_rows)} | " +
                     " | ".join(str(counts[v]) for v in VERDICT_STYLE) +
                     f" | {_g(float(np.median(walls))) if walls else '—'} |")
    return lines + [""]


def _pole_set(row):
    return (row["pole_1_real"], row["pole_1_imag"], row["pole_2_real"], row["pole_2_imag"])


def _prediction(group, pole_set):
    """(outer-loop limit, governing limit, governing loop) of the sampled-data prediction (m):
    the outer loop's limit and, for a redundant cobot, the agreement loop's 2 / g
    (:class:`cobotfmi.design.SampledDataPrediction`)."""
    from ..core.controller import gains_from_poles
    from ..design import zoh_stability_limit
    from .cases import case_scenario, resolve_scenario
    base = case_scenario(resolve_scenario(group.scenario), dict(group.fixed))
    built = base.build()
    poles = [complex(pole_set[0], pole_set[1]), complex(pole_set[2], pole_set[3])]
    k_p, k_d = gains_from_poles([p.real if p.imag == 0 else p for p in poles])
    outer = zoh_stability_limit(k_p, k_d)
    agreement = 2.0 / base.agreement_gain if built.kinematics.redundant and base.agreement_gain > 0 else math.inf
    if agreement < outer:
        return outer, agreement, "agreement loop"
    return outer, outer, "outer loop"


def _largest_magnitude(pole_set):
    return max(abs(complex(pole_set[0], pole_set[1])), abs(complex(pole_set[2], pole_set[3])))


def pole_set_positions(sets):
    """x position (1/m) of each pole set in the stability figure: its largest |p|, spread
    by a few per cent where several sets share it, so that each set's cases and
    prediction bar stand apart (and carry its label)."""
    positions = {}
    by_magnitude = {}
    for pole_set in sets:
        by_magnitude.setdefault(round(_largest_magnitude(pole_set), 9), []).append(pole_set)
    for magnitude, members in by_magnitude.items():
        for k, pole_set in enumerate(members):
            positions[pole_set] = magnitude * 1.12 ** (k - (len(members) - 1) / 2)
    return positions


def _stability_section(group, rows, figures):
    import matplotlib.pyplot as plt
    finite = [r for r in rows if r["pole_1_real"] is not None and math.isfinite(r["pole_1_real"])]
    sets = sorted({_pole_set(r) for r in finite}, key=_largest_magnitude)
    x_of = pole_set_positions(sets)
    figure, axis = plt.subplots(figsize=(9.5, 5.5))
    for verdict, (marker, colour) in VERDICT_STYLE.items():
        chosen = [r for r in finite if r["verdict"] == verdict and r["path_step"] is not None
                  and math.isfinite(r["path_step"])]
        if chosen:
            axis.scatter([x_of[_pole_set(r)] for r in chosen], [r["path_step"] for r in chosen], marker=marker,
                         color=colour, label=verdict, zorder=3, s=22)
    table = ["| poles (1/m) | predicted limit of Delta s (m) | governing loop | largest Delta s converged (m) | "
             "smallest Delta s diverged or failed (m) | agrees |", "|---|---|---|---|---|---|"]
    xs, predicted, outer = [], [], []
    for pole_set in sets:
        outer_limit, limit, loop = _prediction(group, pole_set)
        xs.append(x_of[pole_set])
        predicted.append(limit)
        outer.append(outer_limit)
        mine = [r for r in rows if _pole_set(r) == pole_set]
        stable = [r["path_step"] for r in mine if r["verdict"] == "converged"]
        unstable = [r["path_step"] for r in mine if r["verdict"] in ("diverged", "failed")]
        largest = max(stable) if stable else None
        smallest = min(unstable) if unstable else None
        # at the limit itself the sampled loop is marginal (a pole on |z| = 1): not a disagreement
        agrees = ((largest is None or largest <= limit * (1 + 1e-9)) and (smallest is None or smallest > limit))
        table.append(f"| {_poles_text(pole_set)} | {_g(limit)} | {loop} | {_g(largest)} | {_g(smallest)} | "
                     f"{'yes' if agrees else 'no'} |")
        axis.annotate(_poles_text(pole_set), (x_of[pole_set], limit), xytext=(7, 0), textcoords="offset points",
                      fontsize=6, ha="left", va="center", zorder=5,
                      bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.8})
    axis.scatter(xs, predicted, marker="_", s=300, linewidths=2, color="black", zorder=4,
                 label="predicted limit (sampled data, governing loop)")
    if any(abs(a - b) > 1e-12 * max(a, 1e-300) for a, b in zip(outer, predicted)):
        axis.scatter(xs, outer, marker="_", s=300, linewidths=1.5, color="grey", zorder=4,
                     label="predicted limit of the outer loop alone")
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.margins(x=0.12)  # room for the labels of the outermost pole sets
    axis.set_xlabel("largest pole magnitude |p| (1/m); sets of equal |p| side by side, labelled by their poles")
    axis.set_ylabel("path step Delta s = s_dot h (m)")
    axis.set_title(f"{group.name}: measured stability against the prediction")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    name = f"{group.name}-stability.png"
    figure.tight_layout()
    figure.savefig(figures / name, dpi=110)
    plt.close(figure)
    return [f"## {group.name}: stability boundary in the (pole, Delta s) plane", "",
            f"![stability boundary](figures/{name})", "",
            "A prediction *agrees* when every case that converged ran below it (or at it: a pole on the unit "
            "circle, marginal) and every case that diverged or failed ran above it (bounded cases, slow near "
            "the limit, decide neither way).", ""] + table + [""]


def _poles_text(pole_set):
    poles = [complex(pole_set[0], pole_set[1]), complex(pole_set[2], pole_set[3])]
    return ", ".join(f"{p.real:.3g}" if p.imag == 0 else f"{p.real:.3g}{p.imag:+.3g}j" for p in poles)


def varying_axes(group, rows, exclude=()):
    """The group's axes (grid and random) that take two or more values over ``rows``."""
    varying = []
    for axis in list(group.grid) + list(group.random):
        if axis in exclude:
            continue
        seen = {json.dumps(json.loads(r["settings"]).get(axis), sort_keys=True) for r in rows}
        if len(seen) >= 2:
            varying.append(axis)
    return varying


def _axis_section(group, axis, rows, values, figures, tolerance, file_label=None):
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize
    combined = tuple(group.random) if file_label is not None else (axis,)
    others = varying_axes(group, rows, exclude=combined)
    colour_axis = others[0] if others else None
    shade = None
    if colour_axis is not None:  # coloured by the other axis, so that it cannot hide behind this one
        shade = [_number(json.loads(r["settings"]).get(colour_axis)) for r in rows]
        magnitudes = [abs(v) for v in shade if v is not None]
        positive = [m for m in magnitudes if m > 0]
        use_log = bool(positive) and max(positive) > 20 * min(positive)
        norm = LogNorm(min(positive), max(positive)) if use_log else Normalize(min(magnitudes, default=0),
                                                                               max(magnitudes, default=1))
        shade = [abs(v) if v is not None else math.nan for v in shade]
        if use_log:
            shade = [v if v > 0 else min(positive) for v in shade]
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(8.5, 6), sharex=True)
    mappable = None
    for verdict, (marker, colour) in VERDICT_STYLE.items():
        chosen = [(v, r, k) for k, (v, r) in enumerate(zip(values, rows)) if v is not None and r["verdict"] == verdict]
        if not chosen:
            continue
        x = [v for v, _, _ in chosen]
        final = [r["final_distance"] if r["final_distance"] is not None else math.nan for _, r, _ in chosen]
        settle = [r["settle_length"] if r["settle_length"] is not None else math.nan for _, r, _ in chosen]
        style = {"marker": marker, "s": 16}
        if shade is None:
            style["color"] = colour
        else:
            style.update(c=[shade[k] for _, _, k in chosen], cmap="viridis", norm=norm)
        mappable = top.scatter(x, np.maximum(final, 1e-16), label=verdict, **style)
        bottom.scatter(x, settle, **style)
    top.axhline(tolerance, color="grey", lw=0.8, label="tolerance")
    top.set_yscale("log")
    top.set_ylabel("final distance to the path (m)")
    bottom.set_ylabel("path length to settle within tolerance (m)")
    from .cases import resolve_scenario
    from .settings import setting_unit
    base = resolve_scenario(group.scenario)
    unit = setting_unit(axis, base) if file_label is None else ""
    if file_label is not None:  # the largest of several axes: their common unit, if they share one
        units = {setting_unit(a, base) for a in group.random}
        unit = units.pop() if len(units) == 1 else ""
    bottom.set_xlabel(f"{axis} ({unit})" if unit else axis)
    top.set_title(f"{group.name}: against {axis}")
    legend = top.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    if shade is not None:
        for handle in legend.legend_handles:
            with_colour = getattr(handle, "set_color", None)
            if with_colour is not None and handle.get_label() != "tolerance":
                handle.set_color("grey")
        colour_unit = setting_unit(colour_axis, base)
        bar = figure.colorbar(mappable, ax=[top, bottom], location="right", pad=0.02, shrink=0.6, anchor=(0, 0))
        bar.set_label(f"|{colour_axis}|" + (f" ({colour_unit})" if colour_unit else ""))
    for a in (top, bottom):
        a.grid(True, alpha=0.3)
    label = file_label or axis.replace('.', '_').replace('[', '_').replace(']', '')
    name = f"{group.name}-{label}.png"
    if shade is None:
        figure.tight_layout()
    figure.savefig(figures / name, dpi=110, bbox_inches="tight")
    plt.close(figure)
    heading = axis if file_label is None else f"{axis} (the largest of {', '.join(group.random)})"
    lines = [f"## {group.name}: {heading}", "", f"![{axis}](figures/{name})", ""]
    if others:  # another axis varies too: a tolerance read off this axis would be the other's as well
        lines += [f"Coloured by |{colour_axis}|. No tolerance is stated: {', '.join(others)} "
                  f"{'varies' if len(others) == 1 else 'vary'} in this group as well, so a case that did not "
                  f"converge may owe it to {'that axis' if len(others) == 1 else 'those axes'}; a tolerance "
                  f"is read only from a group in which this axis alone varies.", ""]
        return lines
    tolerated, first_bad, count = tolerated_magnitude(values, [r["verdict"] for r in rows])
    shown = axis if file_label is not None else f"|{axis}|"
    if first_bad is None:
        answer = f"every case converged, up to {shown} = {_g(tolerated)}"
    else:
        answer = (f"every case with {shown} <= {_g(tolerated)} converged ({count} cases); the smallest "
                  f"{shown} that did not: {_g(first_bad)}")
    return lines + [f"Tolerated: {answer}.", ""]


def tolerated_magnitude(values, verdicts):
    """(largest |v| up to which every case converged, smallest |v| that did not or None,
    cases up to the first)."""
    pairs = sorted((abs(v), verdict) for v, verdict in zip(values, verdicts) if v is not None)
    tolerated, count = 0.0, 0
    for magnitude, verdict in pairs:
        if verdict != "converged":
            return tolerated, magnitude, count
        tolerated, count = magnitude, count + 1
    return tolerated, None, count


def _worst_cases(spec, rows):
    rank = {"failed": 0, "timed out": 0, "diverged": 1, "bounded": 2, "converged": 3}
    ordered = sorted(rows, key=lambda r: (rank.get(r["verdict"], 0),
                                          -(r["final_distance"] if r["final_distance"] is not None
                                            and math.isfinite(r["final_distance"]) else math.inf)))
    axes = spec.axis_names()
    lines = [f"## Worst cases (of {len(rows)})", "",
             "| case | group | verdict | final distance (m) | largest distance (m) | settle length (m) | "
             "largest steering rate (rad/s) | axis values | error |", "|---|---|---|---|---|---|---|---|---|"]
    for r in ordered[:WORST_CASES]:
        settings = json.loads(r["settings"])
        shown = ", ".join(f"{a} = {_g(settings[a]) if isinstance(settings[a], float) else settings[a]}"
                          for a in axes if a in settings)
        error = (r["error"] or "").split("\n")[0]
        error = error[:160] + (" ..." if len(error) > 160 else "")
        lines.append(f"| `{r['case_id']}` | {r['group']} | {r['verdict']} | {_g(r['final_distance'])} | "
                     f"{_g(r['max_distance'])} | {_g(r['settle_length'])} | {_g(r['max_steering_rate'])} | "
                     f"{shown} | {error.replace('|', '/')} |")
    return lines + [""]
