"""The paper's four figures (Figs. `admout`, `param`, `traj`, `ctrli`) from a run's log, the
comparison's figures and the worst force's, as PNG (matplotlib loads when one is drawn)."""

from __future__ import annotations

import itertools
import pathlib
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from smrac.sim import RunResult

if TYPE_CHECKING:
    from smrac.compare import Metrics
    from smrac.worst import Excursion, WorstForce

__all__ = ["FIGURES", "write_comparison", "write_figures", "write_worst"]

FIGURES = ("admittance.png", "gains.png", "path.png", "torques.png")


def write_figures(result: RunResult, directory: str | pathlib.Path) -> list[pathlib.Path]:
    """Write the four figures into ``directory`` (created if needed); return their paths."""
    plt = _pyplot()

    out = pathlib.Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    cfg = result.system.config
    lay = result.system.layout
    t = result.column("t")
    L, thr = cfg.limit, cfg.threshold
    paths = []
    rows = lay.n_axes

    fig, axes = plt.subplots(rows, 1, figsize=(8, 3 * rows), sharex=True)
    for ax, a in zip(axes, lay.AXES, strict=True):
        d1 = result.column(f"d1_{a}")
        ax.plot(t, d1, label=f"admittance Δ_1{a}", lw=1.4)
        ax.plot(t, result.column(f"dm1_{a}"), "--", label=f"reference Δ_m1{a}", lw=1.0)
        for sign in (1, -1):
            ax.axhline(sign * L, color="crimson", lw=1.0,
                       label=f"safety limit ±L = ±{L:g} m" if sign > 0 else None)
            ax.axhline(sign * thr, color="orange", lw=0.8, ls=":",
                       label=f"switching threshold ±(1−φ)L = ±{thr:.4g} m" if sign > 0 else None)
        ax.set_ylabel(f"Δ_1{a} [m]")
        ax.grid(alpha=0.3)
        # each axis its own legend, outside the axes: inside, it sat on the curves
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
        _limit_inset(ax, t, d1, L, thr)
    fig.set_size_inches(10, 3 * rows)
    axes[0].set_title(f"Admittance output (violation of L: {result.summary.violation * 1e3:.1f} mm)")
    axes[-1].set_xlabel("time [s]")
    paths.append(_save(fig, out / FIGURES[0]))

    fig, axes = plt.subplots(rows, 1, figsize=(8, 3 * rows), sharex=True)
    for ax, a in zip(axes, lay.AXES, strict=True):
        ax.plot(t, result.column(f"kx1_{a}"), label="stiffness entry K_x(1) [1/s² = N/(m·kg)]")
        ax.plot(t, result.column(f"kx2_{a}"), label="damping entry K_x(2) [1/s = N·s/(m·kg)]")
        ax.set_ylabel(f"K_x, axis {a} [1/s², 1/s]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    fig.set_size_inches(10, 3 * rows)
    axes[0].set_title("Adaptive admittance gains (active region's K_x)")
    axes[-1].set_xlabel("time [s]")
    paths.append(_save(fig, out / FIGURES[1]))

    paths.append(_path_figure(plt, result, out / FIGURES[2]))

    # the torques, at most four joints to a panel so that a 7-joint arm stays readable. With finite limits on
    # an arm of more than two joints, as fractions of each joint's own τ_max (one ±1 line is every joint's
    # limit: in N m, the Panda's 87 and 12 N m cannot share a scale with its torques)
    limits = np.asarray(result.system.model.tau_max[:lay.n_joints], dtype=np.float64)
    relative = lay.n_joints > 2 and bool(np.all(np.isfinite(limits)))
    groups = [list(range(j, min(j + 4, lay.n_joints))) for j in range(0, lay.n_joints, 4)]
    fig, axes = plt.subplots(len(groups), 1, figsize=(8, 4 * len(groups)), sharex=True, squeeze=False)
    for ax, joints in zip(axes[:, 0], groups, strict=True):
        for j in joints:
            colour = f"C{j % 10}"
            torque = result.column(f"tau{j + 1}")
            if relative:
                ax.plot(t, torque / limits[j], color=colour,
                        label=f"τ_{j + 1} / τ_max,{j + 1} (τ_max,{j + 1} = {limits[j]:g} N m)")
            else:
                ax.plot(t, torque, color=colour, label=f"τ_{j + 1} (joint {j + 1}, commanded)")
                if np.isfinite(limits[j]):
                    ax.axhline(limits[j], color=colour, ls=":", lw=0.8, label=f"±τ_max,{j + 1} = {limits[j]:g} N m")
                    ax.axhline(-limits[j], color=colour, ls=":", lw=0.8)
        if relative:
            for sign in (1, -1):
                ax.axhline(sign, color="crimson", ls=":", lw=0.9, label="±τ_max (every joint)" if sign > 0 else None)
        ax.set_ylabel("torque / τ_max" if relative else "torque [N m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    fig.set_size_inches(11, 4 * len(groups))
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title("Joint torques, commanded" + (" (each joint's fraction of its limit)" if relative else ""))
    paths.append(_save(fig, out / FIGURES[3]))
    return paths


def _path_figure(plt: Any, result: RunResult, path: pathlib.Path) -> pathlib.Path:
    """The end-effector's path and x_r's with the box: in the XY plane, or in 3-D for a spatial arm."""
    cfg = result.system.config
    L, thr = cfg.limit, cfg.threshold
    xd = np.asarray(cfg.x_d)
    if len(xd) == 3:
        fig = plt.figure(figsize=(9, 7))
        ax = fig.add_subplot(projection="3d")
        for half, style, colour, label in ((L, "-", "crimson", "safety box ±L"),
                                           (thr, ":", "orange", "threshold ±(1−φ)L")):
            first = True
            for u, v in _cube_edges():
                ends = xd + half * np.array([u, v])
                ax.plot(ends[:, 0], ends[:, 1], ends[:, 2], style, color=colour, lw=0.8,
                        label=label if first else None)
                first = False
        ax.plot(result.column("xr_x"), result.column("xr_y"), result.column("xr_z"), lw=0.8, label="reference x_r")
        ax.plot(result.column("ee_x"), result.column("ee_y"), result.column("ee_z"), "--", lw=0.8,
                label="end-effector x")
        ax.scatter(*xd, color="k", marker="+", s=80, label="x_d")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        points = np.column_stack([result.column(f"{kind}_{a}") for kind in ("xr", "ee") for a in "xyz"])
        half = max(L, float(np.nanmax(np.abs(points.reshape(-1, 2, 3) - xd)))) * 1.05
        for setter, centre in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), xd, strict=True):
            setter(centre - half, centre + half)  # equal scales: the cube looks a cube
        ax.set_box_aspect((1, 1, 1))
        ax.legend(loc="upper left", bbox_to_anchor=(1.05, 1.0), fontsize=8, borderaxespad=0.0)
        ax.set_title("End-effector path in 3-D")
        return _save(fig, path)
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    for half, style, label in ((L, "-", "safety box ±L"), (thr, ":", "threshold ±(1−φ)L")):
        bx = xd[0] + half * np.array([-1, 1, 1, -1, -1])
        by = xd[1] + half * np.array([-1, -1, 1, 1, -1])
        ax.plot(bx, by, style, color="crimson" if half == L else "orange", label=label)
    ax.plot(result.column("xr_x"), result.column("xr_y"), lw=0.8, label="reference x_r")
    ax.plot(result.column("ee_x"), result.column("ee_y"), "--", lw=0.8, label="end-effector x")
    ax.plot(*xd, "k+", ms=12, label="x_d")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0.0)  # off the path
    fig.set_size_inches(9, 6.5)
    ax.set_title("End-effector path in the XY plane")
    return _save(fig, path)


def _limit_inset(ax: Any, t: Any, d1: Any, L: float, thr: float) -> None:
    """A zoom on the band around ±L where the curve comes nearest to or passes it, when that band is too thin
    to see at the axis's scale (φ = 0.002 puts the threshold 2 mm inside a 1 m limit; a 20 mm violation is a
    hair on the plot): both lines and the curve, over the time around its peak."""
    if d1.size == 0 or not np.all(np.isfinite(d1)):
        return
    k = int(np.argmax(np.abs(d1)))
    peak, sign = float(abs(d1[k])), 1.0 if d1[k] >= 0.0 else -1.0
    span = max(abs(peak - L), L - thr, 1e-6)
    lo, hi = ax.get_ylim()
    if span > 0.05 * (hi - lo):
        return  # the band is visible as it is
    window = max(0.5, 0.02 * float(t[-1] - t[0]))
    near = (t >= t[k] - window) & (t <= t[k] + window)
    inset = ax.inset_axes((0.62, 0.08, 0.35, 0.4))
    inset.plot(t[near], sign * d1[near], lw=1.2)
    inset.axhline(L, color="crimson", lw=1.0)
    inset.axhline(thr, color="orange", lw=0.8, ls=":")
    inset.set_ylim(min(thr, peak) - 0.5 * span, max(L, peak) + 0.5 * span)
    inset.tick_params(labelsize=6)
    inset.set_title(f"{'+' if sign > 0 else '−'}L: peak {(peak - L) * 1e3:+.1f} mm from L", fontsize=7)
    inset.grid(alpha=0.3)


def _pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (files only, no window), imported now: a figure is being drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _cube_edges() -> list[tuple[Any, Any]]:
    """The 12 edges of the cube [−1, 1]³, as pairs of corners."""
    corners = [np.array(c, dtype=float) for c in itertools.product((-1.0, 1.0), repeat=3)]
    return [(a, b) for i, a in enumerate(corners) for b in corners[i + 1:] if np.sum(a != b) == 1]


def _save(fig: object, path: pathlib.Path) -> pathlib.Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()  # type: ignore[attr-defined]
    fig.savefig(path, dpi=110)  # type: ignore[attr-defined]
    plt.close(fig)  # type: ignore[arg-type]
    return path


def write_comparison(rows: Sequence[Metrics], directory: str | pathlib.Path) -> list[pathlib.Path]:
    """The comparison's figures: the end-effector's violation per controller and input (a heat
    map on a log scale, 0 in white), and the effort on the hand paths."""
    plt = _pyplot()
    from matplotlib.colors import LogNorm

    out = pathlib.Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    names = list(dict.fromkeys(r.controller for r in rows))
    cases = list(dict.fromkeys(r.case for r in rows))
    grid = np.full((len(names), len(cases)), np.nan)
    failed = np.zeros_like(grid, dtype=bool)
    for r in rows:
        i, j = names.index(r.controller), cases.index(r.case)
        grid[i, j] = r.ee_beyond_mm
        failed[i, j] = not r.status.ok
    paths = []
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(cases), 1.2 + 0.5 * len(names)))
    shown = np.where(grid > 0.0, grid, np.nan)
    image = ax.imshow(shown, cmap="Reds", norm=LogNorm(vmin=0.1, vmax=max(1.0, float(np.nanmax(grid)))),
                      aspect="auto")
    for i in range(len(names)):
        for j in range(len(cases)):
            text = f"{grid[i, j]:.1f}" + ("†" if failed[i, j] else "")
            ax.text(j, i, text, ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(cases)), cases, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(names)), names, fontsize=8)
    ax.set_title("End-effector beyond the box [mm] († the run stopped early)")
    fig.colorbar(image, ax=ax, label="mm (log)")
    paths.append(_save(fig, out / "compare-violation.png"))

    paths_rows = [r for r in rows if r.kind == "path"]
    if paths_rows:
        path_cases = list(dict.fromkeys(r.case for r in paths_rows))
        fig, ax = plt.subplots(figsize=(8, 4))
        width = 0.8 / len(names)
        for k, name in enumerate(names):
            values = [next((r.effort_rms for r in paths_rows if r.controller == name and r.case == c), np.nan)
                      for c in path_cases]
            ax.bar(np.arange(len(path_cases)) + k * width, values, width, label=name)
        ax.set_xticks(np.arange(len(path_cases)) + 0.4 - width / 2, path_cases)
        ax.set_ylabel("RMS |F_ext| inside 0.8 L [N]")
        ax.set_title("Human effort on the hand paths (lower is lighter)")
        ax.legend(fontsize=8, ncol=4)
        ax.grid(alpha=0.3, axis="y")
        paths.append(_save(fig, out / "compare-effort.png"))
    return paths


def write_worst(result: WorstForce, replayed: RunResult, where: Excursion, path: pathlib.Path) -> None:
    """The worst force replayed: f_x, f_y and |F| against time, then each axis's x − x_d against ±L."""
    plt = _pyplot()

    cfg = replayed.system.config
    t = replayed.column("t")
    fx, fy = replayed.column("f_x"), replayed.column("f_y")
    L = cfg.limit
    fig, axes = plt.subplots(3, 1, figsize=(9.5, 7.5), sharex=True)
    ax = axes[0]
    ax.plot(t, fx, lw=1.0, label="f_x")
    ax.plot(t, fy, lw=1.0, label="f_y")
    ax.plot(t, np.hypot(fx, fy), "k", lw=0.8, alpha=0.6, label="|F|")
    ax.axhline(cfg.f_max, color="crimson", lw=0.8, ls=":", label="±F_max")
    ax.axhline(-cfg.f_max, color="crimson", lw=0.8, ls=":")
    ax.set_ylabel("force [N]")
    for k, (ax, a) in enumerate(zip(axes[1:], "xy", strict=True)):
        ax.plot(t, replayed.column(f"ee_{a}") - cfg.x_d[k], lw=1.2, label=f"end-effector − x_d ({a})")
        ax.plot(t, replayed.column(f"xr_{a}") - cfg.x_d[k], "--", lw=0.8, label=f"x_r − x_d ({a})")
        for sign in (1, -1):
            ax.axhline(sign * L, color="crimson", lw=1.0, label="safety limit ±L" if sign > 0 else None)
        if a == where.axis:
            ax.plot(where.time, where.sign * (L + where.beyond_mm * 1e-3), "o", color="crimson", ms=5,
                    mfc="none", label="furthest out")
        ax.set_ylabel(f"{a} − x_d [m]")
    for ax in axes:  # legends outside the axes: the data may be anywhere inside
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    axes[-1].set_xlabel("time [s]")
    controller = cfg.controller
    if result.violation_mm > 0.0:
        side = f"{'+' if where.sign > 0 else '−'}{where.axis}"
        headline = f"{result.violation_mm:.1f} mm beyond the box ({side}, t = {where.time:.2f} s)"
    else:
        headline = f"no candidate left the box (shown: the closest, {-where.beyond_mm:.2f} mm inside)"
    axes[0].set_title(f"Worst force found for {controller}: {headline}\n{result.evaluations} runs, "
                      f"{result.space.describe()}", fontsize=9)
    _save(fig, path)
