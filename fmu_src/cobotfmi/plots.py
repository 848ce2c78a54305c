"""Figures in the style of the paper's Figs. 8-12, plus a convergence plot.

Reference points chosen by the controller are drawn as circles, the cobot's
positions at the same instants as asterisks; every axis is labelled with its unit.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .linear import predicted_error  # noqa: E402

MARKER_INTERVAL = 0.25  # s between plotted circles/asterisks


def _marker_indices(result, interval=MARKER_INTERVAL):
    t = result.time
    step = max(1, int(round(interval / max(t[1] - t[0], 1e-12))))
    return np.arange(0, t.size, step)


def _axis_labels(built):
    return [f"{name} ({unit})" for name, unit, _ in built.kinematics.maps.TASK_COORDINATES]


def _path_curve(built, result, count=600):
    path = built.path
    if path.closed:
        s = np.linspace(0.0, path.length, count)
    else:
        s_p = result["s_p"]
        s = np.linspace(min(s_p.min(), 0.0) - 0.5, s_p.max() + 0.5, count)
    return np.array([path.point(x).R for x in s])


def _finish(fig, ax, title, path):
    """Common epilogue: legend, title, layout, save, close."""
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plane_figure(built, result, path):
    """Fig. 8/9 style: the motion in a planar task space C_T."""
    R, R_p = result.vector("R"), result.vector("R_p")
    idx = _marker_indices(result)
    curve = _path_curve(built, result)
    labels = _axis_labels(built)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(curve[:, 0], curve[:, 1], color="0.7", lw=1, label="pre-planned path $S_P$")
    ax.plot(R[:, 0], R[:, 1], color="C0", lw=0.8)
    ax.plot(R_p[idx, 0], R_p[idx, 1], "o", mfc="none", color="C1", ms=5,
            label="reference point $R_p(s_p)$")
    ax.plot(R[idx, 0], R[idx, 1], "*", color="C0", ms=6, label="cobot $R$")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    return _finish(fig, ax, f"{result.scenario_name}: path following in $C_T$ "
                   f"(markers every {MARKER_INTERVAL:g} s)", path)


def error_figure(built, result, path):
    """Fig. 10 style: the components of the configuration error dR against path length s."""
    s, dR = result["s"], result.vector("dR")
    labels = _axis_labels(built)
    unit = built.kinematics.maps.LENGTH_UNIT
    fig, ax = plt.subplots(figsize=(7, 4))
    for k in range(dR.shape[1]):
        ax.plot(s, dR[:, k], label=f"$\\Delta R_{k + 1}$: {labels[k]}")
    ax.set_xlabel(f"path length s ({unit})")
    ax.set_ylabel("configuration error $\\Delta R$ (task units)")
    ax.grid(True, lw=0.3)
    return _finish(fig, ax, f"{result.scenario_name}: configuration error", path)


def task3d_figure(built, result, path):
    """Fig. 11 style: the motion in a three-dimensional task space."""
    R, R_p = result.vector("R"), result.vector("R_p")
    idx = _marker_indices(result)
    curve = _path_curve(built, result)
    labels = _axis_labels(built)
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(curve[:, 0], curve[:, 1], curve[:, 2], color="0.7", lw=1, label="pre-planned path $S_P$")
    ax.plot(R_p[idx, 0], R_p[idx, 1], R_p[idx, 2], "o", mfc="none", color="C1", ms=4,
            label="reference point $R_p$")
    ax.plot(R[idx, 0], R[idx, 1], R[idx, 2], "*", color="C0", ms=5, label="cobot $R$")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_zlabel(labels[2])
    return _finish(fig, ax, f"{result.scenario_name}: path following in $C_T$", path)


def coupling_figure(built, result, path):
    """Fig. 12 style: the motion in every coupling space Sigma_i."""
    kin = built.kinematics
    R = result.vector("R")
    r = np.array([kin.coupling_coordinates(x) for x in R])  # (samples, p, 2)
    idx = _marker_indices(result)
    unit = kin.cvts[0].coupling_unit
    fig, ax = plt.subplots(figsize=(6, 6))
    for i, cvt in enumerate(kin.cvts):
        ax.plot(r[:, i, 0], r[:, i, 1], color=f"C{i}", lw=0.8)
        ax.plot(r[idx, i, 0], r[idx, i, 1], "*", color=f"C{i}", ms=4,
                label=f"$\\Sigma_{i + 1}$: {cvt.name}")
    names = ("$x_i$", "$y_i$") if unit == "m" else ("$\\theta_1$", "$\\theta_2$")  # eqs. (42), (47)
    ax.set_xlabel(f"{names[0]}, first coordinate of $\\Sigma_i$ ({unit})")
    ax.set_ylabel(f"{names[1]}, second coordinate of $\\Sigma_i$ ({unit})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    return _finish(fig, ax, f"{result.scenario_name}: path following in the coupling spaces", path)


def convergence_figure(built, result, path):
    """|dR| and the distance to the path against path length, with the linear
    prediction of the designed poles."""
    s = result["s"]
    dR = result.vector("dR")
    controller = built.steering.path_following
    dR_prime0 = built.T0 - built.path.point(built.s_p0).T * built.s_p_prime0
    predicted = predicted_error(s, dR[0], dR_prime0, controller.k_p, controller.k_d)
    unit = built.kinematics.maps.LENGTH_UNIT
    floor = 1e-14
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(s, np.maximum(np.linalg.norm(dR, axis=1), floor), label="simulated $|\\Delta R|$")
    ax.semilogy(s, np.maximum(np.linalg.norm(predicted, axis=1), floor), "--",
                label="linear prediction (designed poles)")
    ax.semilogy(s, np.maximum(result["path_distance"], floor), ":", label="distance to $S_P$")
    ax.set_xlabel(f"path length s ({unit})")
    ax.set_ylabel(f"error ({unit})")
    ax.grid(True, which="both", lw=0.3)
    return _finish(fig, ax, f"{result.scenario_name}: error decay ({result.engine})", path)


# -- force-driven cobots ------------------------------------------------------------------

ARROW_INTERVAL = 0.5  # s between drawn force arrows


def _wall_curve(wall, R, count=600):
    """Points of a wall for drawing: a closed wall whole, an open one over the stretch
    the cobot came near (2 m beyond either end of its closest points)."""
    path = wall.path
    if path.closed:
        s = np.linspace(0.0, path.length, count)
    else:
        near = [path.closest(r)[0] for r in R[:: max(1, len(R) // 50)]]
        s = np.linspace(min(near) - 2.0, max(near) + 2.0, count)
    return np.array([path.point(x).R for x in s])


def walls_figure(built, result, path):
    """The plane of a force-driven run: the wall(s) with their free side, the cobot's
    path (contact drawn thicker), the hand target's path and the operator force as
    arrows (N, to the scale in the legend). Planar task spaces show (x, y); the
    Scooter shows its first two coordinates."""
    R, F = result.vector("R"), result.vector("operator_force")
    mode = result["mode_active"]
    labels = _axis_labels(built)
    fig, ax = plt.subplots(figsize=(6.5, 6))
    walls = built.wall_modes.walls if built.wall_modes is not None else []
    for k, wall in enumerate(walls):
        curve = _wall_curve(wall, R)
        ax.plot(curve[:, 0], curve[:, 1], color="k", lw=2,
                label="virtual wall" if k == 0 else None)
        middle = curve[len(curve) // 2]
        n_in = wall.locate(middle + 1e-9).n_in
        ax.annotate("free", middle, middle + 0.15 * n_in, fontsize=8,
                    arrowprops={"arrowstyle": "<-", "lw": 0.8})
    ax.plot(R[:, 0], R[:, 1], color="C0", lw=0.9, label="cobot $R$")
    contact = np.where(mode == 2, 1.0, np.nan)
    ax.plot(R[:, 0] * contact, R[:, 1] * contact, color="C3", lw=2.5, label="in contact")
    profile = built.operator
    if hasattr(profile, "target"):
        targets = np.array([profile.target(t)[0] for t in result.time])
        ax.plot(targets[:, 0], targets[:, 1], "--", color="C2", lw=1, label="hand target $x_h$")
        ax.plot(profile.waypoints[:, 0], profile.waypoints[:, 1], "s", color="C2", ms=4)
    idx = _marker_indices(result, ARROW_INTERVAL)
    largest = max(float(np.max(np.linalg.norm(F[:, :2], axis=1))), 1e-12)
    extent = max(float(np.ptp(R[:, 0])), float(np.ptp(R[:, 1])), 0.5)
    scale = 0.15 * extent / largest  # m per N
    ax.quiver(R[idx, 0], R[idx, 1], F[idx, 0] * scale, F[idx, 1] * scale, angles="xy",
              scale_units="xy", scale=1.0, color="C1", width=0.004,
              label=f"operator force (arrow {0.15 * extent:.2g} m = {largest:.3g} N)")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    return _finish(fig, ax, f"{result.scenario_name}: force-driven motion ({result.engine}, "
                   f"force every {ARROW_INTERVAL:g} s)", path)


def speed_figure(built, result, path):
    """Speed v along T (m/s), the wall distance (m) and the active mode over time (s)."""
    t = result.time
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 1]})
    unit = built.kinematics.maps.LENGTH_UNIT
    top.plot(t, result["v"], color="C0", label="speed $v$ along $T$")
    top.set_ylabel(f"speed v ({unit}/s)")
    top.grid(True, lw=0.3)
    distance = result["wall_distance"]
    if np.any(distance != 0.0):   # 0 throughout: no wall
        right = top.twinx()
        right.plot(t, distance, color="C3", lw=0.8, label="wall distance $d$")
        right.set_ylabel(f"wall distance d ({unit})")
        right.legend(loc="lower right", fontsize=8)
    bottom.step(t, result["mode_active"], where="post", color="k")
    bottom.set_yticks([0, 1, 2], ["path", "free", "contact"])
    bottom.set_ylim(-0.3, 2.3)
    bottom.set_xlabel("time t (s)")
    bottom.set_ylabel("mode")
    bottom.grid(True, lw=0.3)
    return _finish(fig, top, f"{result.scenario_name}: speed and mode ({result.engine})", path)


FIGURES = {"plane": plane_figure, "error": error_figure, "task3d": task3d_figure,
           "coupling": coupling_figure, "walls": walls_figure, "speed": speed_figure}


def scenario_figures(built, result, directory):
    """Draw the scenario's figures into ``directory``; return their paths (a
    force-driven scenario has no path, so no convergence figure)."""
    paths = []
    for kind in built.scenario.figures:
        paths.append(FIGURES[kind](built, result, directory / f"{result.scenario_name}-{kind}.png"))
    if getattr(built, "drive", "speed") == "speed":
        paths.append(convergence_figure(built, result,
                                        directory / f"{result.scenario_name}-convergence.png"))
    return paths
