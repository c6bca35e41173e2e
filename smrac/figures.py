"""The paper's four figures (Figs. `admout`, `param`, `traj`, `ctrli`) from a run's log, as PNG."""

from __future__ import annotations

import pathlib

import numpy as np

from smrac.sim import RunResult

__all__ = ["FIGURES", "write_figures"]

FIGURES = ("admittance.png", "gains.png", "path.png", "torques.png")


def write_figures(result: RunResult, directory: str | pathlib.Path) -> list[pathlib.Path]:
    """Write the four figures into ``directory`` (created if needed); return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = pathlib.Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    cfg = result.system.config
    t = result.column("t")
    L, thr = cfg.limit, cfg.threshold
    paths = []

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, a in zip(axes, "xy", strict=False):
        ax.plot(t, result.column(f"d1_{a}"), label=f"admittance Δ_1{a}", lw=1.4)
        ax.plot(t, result.column(f"dm1_{a}"), "--", label=f"reference Δ_m1{a}", lw=1.0)
        for sign in (1, -1):
            ax.axhline(sign * L, color="crimson", lw=1.0,
                       label="safety limit ±L" if sign > 0 else None)
            ax.axhline(sign * thr, color="orange", lw=0.8, ls=":",
                       label="switching threshold ±(1−φ)L" if sign > 0 else None)
        ax.set_ylabel(f"Δ_1{a} [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[0].set_title(f"Admittance output (violation of L: {result.summary.violation * 1e3:.1f} mm)")
    axes[-1].set_xlabel("time [s]")
    paths.append(_save(fig, out / FIGURES[0]))

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, a in zip(axes, "xy", strict=False):
        ax.plot(t, result.column(f"kx1_{a}"), label="stiffness entry K_x(1) [N/m]")
        ax.plot(t, result.column(f"kx2_{a}"), label="damping entry K_x(2) [N s/m]")
        ax.set_ylabel(f"axis {a}")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower left", fontsize=8)
    axes[0].set_title("Adaptive admittance gains (active region's K_x)")
    axes[-1].set_xlabel("time [s]")
    paths.append(_save(fig, out / FIGURES[1]))

    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    xd = np.asarray(cfg.x_d)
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
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("End-effector path in the XY plane")
    paths.append(_save(fig, out / FIGURES[2]))

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, result.column("tau1"), label="τ_1 (joint 1)")
    ax.plot(t, result.column("tau2"), label="τ_2 (joint 2)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("torque [N m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Joint torques")
    paths.append(_save(fig, out / FIGURES[3]))
    return paths


def _save(fig: object, path: pathlib.Path) -> pathlib.Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()  # type: ignore[attr-defined]
    fig.savefig(path, dpi=110)  # type: ignore[attr-defined]
    plt.close(fig)  # type: ignore[arg-type]
    return path
