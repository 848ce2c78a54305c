"""The three figures of an analysis report: pole map, error decay, stability against step.

Every axis carries its unit: poles in 1/m, path length and errors in m.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..design import agreement_pole, mapped_poles, pole_shift, spectral_radius  # noqa: E402
from .text import range_text  # noqa: E402


def pole_map_figure(analysis, path):
    """Design poles and the sampled poles mapped back, log(z) / Delta s (1/m).

    Two panels of one pole map: the whole locus (left) and a zoom on this scenario's
    range of Delta s (right).
    """
    design, prediction = analysis.design, analysis.prediction
    lo, hi = analysis.scenario_path_steps
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    sweep = np.geomspace(1e-4 * prediction.stability_limit, 0.995 * prediction.stability_limit, 300)
    locus = np.array([mapped_poles(design, d) for d in sweep])
    scenario_range = np.geomspace(lo, hi, 25) if hi > lo else np.array([lo])
    in_range = np.array([mapped_poles(design, d) for d in scenario_range])
    for ax, zoom in zip(axes, (False, True)):
        points = _draw_pole_map(ax, analysis, sweep, locus, scenario_range, in_range,
                                decades=not zoom)
        if zoom:
            _zoom_on_scenario(fig, ax, design, in_range, points, lo, hi)
        else:
            limit = 4.0 * max(abs(p) for p in design.poles)
            ax.set_xlim(-limit, 0.3 * limit)
            ax.set_ylim(-limit, limit)
            ax.set_title("continuous design and sampled poles mapped back, log(z)/$\\Delta s$",
                         fontsize=10)
            ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{analysis.scenario.name}: outer-loop poles per unit path length", fontsize=11)
    return _save(fig, path)


def _draw_pole_map(ax, analysis, sweep, locus, scenario_range, in_range, decades):
    """The ZOH locus over ``sweep`` (marked at the decades of Delta s if ``decades``),
    this scenario's mapped poles, the measured ones and the design, on one axes."""
    design = analysis.design
    for i in range(2):
        ax.plot(locus[:, i].real, locus[:, i].imag, color="C0", lw=1.4, alpha=0.7, zorder=2,
                label=(f"ZOH, $\\Delta s$ = {sweep[0]:.2g} to {sweep[-1]:.3g} m"
                       if i == 0 else None))
    if decades:
        _mark_decades(ax, design, sweep)
    points = ax.scatter(in_range.real.ravel(), in_range.imag.ravel(),
                        c=np.repeat(scenario_range, 2), cmap="viridis", s=18, zorder=3,
                        label=f"scenario at h = {analysis.step_size:g} s")
    for factor, run in analysis.shift_runs + analysis.stability_runs:
        mapped = run.mapped_poles(design)
        if mapped is not None and np.all(np.isfinite(mapped)) and run.verdict == "decays":
            ax.plot(mapped.real, mapped.imag, "s", mfc="none", color="C3", ms=6)
    ax.plot([], [], "s", mfc="none", color="C3", label="measured (co-simulation, fitted)")
    ax.plot(np.real(design.poles), np.imag(design.poles), "x", color="k", ms=10, mew=2,
            label="design", zorder=4)
    ax.axvline(0.0, color="0.3", lw=0.5, zorder=0)
    ax.axhline(0.0, color="0.3", lw=0.5, zorder=0)
    ax.set_xlabel("Re (1/m)")
    ax.set_ylabel("Im (1/m)")
    ax.grid(True, lw=0.3)
    return points


def _mark_decades(ax, design, sweep):
    """Dots on the locus at Delta s = 1e-4 ... 1 m, labelled where they stand apart."""
    for decade in 10.0 ** np.arange(-4, 1):
        if sweep[0] <= decade <= sweep[-1]:
            marks = mapped_poles(design, decade)
            ax.plot(marks.real, marks.imag, ".", color="C0", ms=7, zorder=3)
            for m, p, up in zip(marks, design.poles, (1, -1)):
                if abs(m - p) > 0.25 * abs(p):  # label only where they stand apart
                    ax.annotate(f"{decade:g} m", (m.real, m.imag), fontsize=7,
                                textcoords="offset points", xytext=(2, 6 * up - 3), color="C0")


def _zoom_on_scenario(fig, ax, design, in_range, points, lo, hi):
    span = np.concatenate([in_range.ravel(), np.array(design.poles)])
    width = max(np.ptp(span.real), np.ptp(span.imag), 0.05 * abs(design.decay_rate))
    centre = complex(np.mean(span.real), np.mean(span.imag))
    ax.set_xlim(centre.real - 0.8 * width, centre.real + 0.8 * width)
    ax.set_ylim(centre.imag - 0.8 * width, centre.imag + 0.8 * width)
    ax.set_title(f"zoom: $\\Delta s$ = {range_text(lo, hi)} m in this scenario", fontsize=10)
    fig.colorbar(points, ax=ax, label="$\\Delta s$ (m)")


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def error_decay_figure(analysis, path):
    """|dR(s)| simulated and predicted, and their difference (m against m)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True)
    colours = {"reference": "C0", "fmi": "C1"}
    labels = {"reference": "reference simulator", "fmi": "FMU co-simulation"}
    for check in analysis.checks:
        c = colours.get(check.engine, "C2")
        name = labels.get(check.engine, check.engine)
        if check.step_size:
            name += f" (h = {check.step_size:g} s)"
        top.semilogy(check.s, np.linalg.norm(check.dR, axis=1), color=c, lw=1.6, label=name)
        fit = check.fit
        top.axvspan(*fit.window, color=c, alpha=0.04)
        bottom.semilogy(check.s, np.maximum(np.linalg.norm(check.dR - check.predicted, axis=1),
                                            1e-18), color=c, lw=1,
                        label=f"{name} - linear prediction")
        if check.sampled is not None:
            bottom.semilogy(check.s, np.maximum(np.linalg.norm(check.dR - check.sampled, axis=1),
                                                1e-18), color=c, lw=1, ls=":",
                            label=f"{name} - sampled (ZOH) prediction")
    first = analysis.checks[0]
    top.semilogy(first.s, np.linalg.norm(first.predicted, axis=1), "k--", lw=1,
                 label="python-control: linear closed loop, same initial state")
    top.set_ylabel("|$\\Delta$R| (m)")
    top.legend(fontsize=7)
    top.grid(True, lw=0.3, which="both")
    top.set_title(f"{analysis.scenario.name}: error against path length (shaded: fit windows)",
                  fontsize=10)
    bottom.set_xlabel("path length s (m)")
    bottom.set_ylabel("|$\\Delta$R$_{sim}$ - $\\Delta$R$_{pred}$| (m)")
    bottom.set_ylim(bottom=1e-14)
    bottom.legend(fontsize=7)
    bottom.grid(True, lw=0.3, which="both")
    return _save(fig, path)


def step_stability_figure(analysis, path):
    """Predicted spectral radius and pole shift against Delta s, with measurements."""

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.6))
    _stability_panel(left, analysis)
    _shift_panel(right, analysis)
    fig.suptitle(f"{analysis.scenario.name}: sampled-data loop", fontsize=11)
    return _save(fig, path)


def _stability_panel(left, analysis):
    """Spectral radius against Delta s: predicted (outer and agreement loop), measured."""
    design, prediction = analysis.design, analysis.prediction
    top = 2.0 * max(prediction.governing_limit, prediction.stability_limit)
    sweep = np.geomspace(1e-4 * prediction.stability_limit, top, 400)
    left.semilogx(sweep, [spectral_radius(design, d) for d in sweep], color="C0",
                  label="outer loop (ZOH prediction)")
    if prediction.agreement_gain > 0.0:
        left.semilogx(sweep, [abs(agreement_pole(prediction.agreement_gain, d)) for d in sweep],
                      color="C2",
                      label=f"CVT agreement loop, g = {prediction.agreement_gain:g} 1/m")
        left.axvline(prediction.agreement_limit, color="C2", ls=":", lw=1)
    left.axvline(prediction.stability_limit, color="C0", ls=":", lw=1)
    if analysis.measured_boundary is not None:
        left.axvspan(*analysis.measured_boundary, color="C3", alpha=0.25,
                     label="measured limit (bisection)")
    left.axhline(1.0, color="k", lw=0.6)
    markers = {"decays": ("o", "C1"), "grows": ("x", "C3"), "bounded": ("d", "C4")}
    shown = set()
    runs = [r for _, r in analysis.stability_runs + analysis.shift_runs] + analysis.boundary_runs
    for run in runs:
        marker, colour = markers[run.verdict]
        rho = run.spectral_radius
        if not np.isfinite(rho):
            continue
        left.semilogx(run.path_step, min(rho, 3.0), marker, color=colour, ms=8, mew=2,
                      label=(f"co-simulation: loop {run.verdict}"
                             if run.verdict not in shown else None))
        shown.add(run.verdict)
    first = True
    for _, run in analysis.stability_runs:
        if run.agreement_growth is not None:
            left.semilogx(run.path_step, min(run.agreement_growth, 3.0), "^", color="C2", ms=8,
                          mfc="none", mew=2,
                          label="measured growth of the wheel disagreement" if first else None)
            first = False
    left.set_ylim(0.0, 3.0)
    left.set_xlabel("path step $\\Delta s$ = $\\dot s$ h (m)")
    left.set_ylabel("spectral radius max|z| (1)")
    left.set_title("stability against step", fontsize=10)
    left.grid(True, lw=0.3, which="both")
    left.legend(fontsize=7, loc="upper left")


def _shift_panel(right, analysis):
    """Pole shift against Delta s: predicted, this scenario's range, measured."""
    design, prediction = analysis.design, analysis.prediction
    shift_sweep = np.geomspace(1e-4, 0.999, 300) * prediction.stability_limit
    right.loglog(shift_sweep, [100.0 * pole_shift(design, d) for d in shift_sweep], color="C0",
                 label="predicted (ZOH)")
    right.axhline(100.0 * prediction.shift_threshold, color="k", lw=0.6)
    right.axvline(prediction.shift_limit, color="C0", ls=":", lw=1)
    lo, hi = analysis.scenario_path_steps
    right.axvspan(lo, max(hi, lo * 1.02), color="C1", alpha=0.2,
                  label=f"this scenario at h = {analysis.step_size:g} s")
    first = True
    for _, run in analysis.shift_runs + analysis.stability_runs:
        shift = run.pole_shift(design)
        if shift is not None and run.verdict == "decays" and np.isfinite(shift):
            right.loglog(run.path_step, 100.0 * shift, "s", mfc="none", color="C3", ms=7,
                         label="measured (poles fitted to co-simulation)" if first else None)
            first = False
    right.set_xlabel("path step $\\Delta s$ (m)")
    right.set_ylabel("pole shift max|log(z)/$\\Delta s$ - p|/|p| (%)")
    right.set_title("how far sampling moves the poles", fontsize=10)
    right.grid(True, lw=0.3, which="both")
    right.legend(fontsize=7, loc="upper left")
