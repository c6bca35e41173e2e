"""Safety maps: heat maps of a sweep's largest violation over two swept axes, one panel per controller.

Every panel shares one colour scale, a square-root one, so that millimetres show
next to metres. Where the sweep varied more than the two mapped axes (other fields,
force sources, random samples), a cell shows the worst scenario in it: a map never
averages a violation away. A cell is marked × when it violates (beyond NUMERICAL,
0.1 mm), ● when a run in it did not reach its horizon (singular arm, no region, non-finite
state, a safety stop, a configuration error or a refusal: every :class:`~smrac.status.RunStatus`
but ok), and the region where the certified controller's certificate
holds (the table's ``certified`` column, docs/safety.md) is outlined.

An axis with more than 60 distinct values (a random one, or a fine grid) is binned into
BINS bins; one with fewer keeps its own values.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc  # pyarrow does not import it by itself
from numpy.typing import NDArray

from smrac.errors import ConfigError
from smrac.metrics import FIGURES, NUMERICAL
from smrac.status import RunStatus

__all__ = ["BINS", "cells", "write_map"]

Arr = NDArray[np.float64]
BINS = 24
_MAX_LEVELS = 60  # an axis with more distinct values than this is binned


def _levels(values: Arr) -> tuple[Arr, NDArray[np.int64]]:
    """The axis's cell centres and each value's cell."""
    unique = np.unique(values)
    if unique.shape[0] <= _MAX_LEVELS:
        return unique, np.searchsorted(unique, values)
    edges = np.linspace(unique[0], unique[-1], BINS + 1)
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, BINS - 1)
    return 0.5 * (edges[:-1] + edges[1:]), index


def cells(table: pa.Table, x: str, y: str, metric: str, controller: str) -> tuple[Arr, Arr, Arr, Arr, Arr]:
    """(x centres, y centres, worst metric, stopped, certified) per cell for one controller; NaN where empty.

    ``stopped`` is 1 where some run in the cell did not end ok; ``certified`` 1 where every
    scenario of the cell is in the certified region.

    Raises:
        ValueError: a ``status`` cell is not a run's status (:meth:`RunStatus.parse`).
    """
    mine = table.filter(pc.equal(table["controller"], controller))
    xs = np.asarray(mine[x].to_numpy(), dtype=float)
    ys = np.asarray(mine[y].to_numpy(), dtype=float)
    value = np.asarray(mine[metric].to_numpy(zero_copy_only=False), dtype=float)
    # the table's text, perhaps read from disk: parsed, so that a cell that is no status is refused, not drawn
    stopped = np.array([not RunStatus.parse(s).ok for s in mine["status"].to_pylist()], dtype=float)
    certified = np.asarray(mine["certified"].to_numpy(zero_copy_only=False), dtype=float)
    cx, ix = _levels(xs)
    cy, iy = _levels(ys)
    worst = np.full((cy.shape[0], cx.shape[0]), np.nan)
    stop = np.zeros_like(worst)
    cert = np.ones_like(worst)
    seen = np.zeros_like(worst, dtype=bool)
    for k in range(value.shape[0]):
        j, i = iy[k], ix[k]
        v = value[k]
        if not math.isnan(v):
            worst[j, i] = v if math.isnan(worst[j, i]) else max(worst[j, i], v)
        stop[j, i] = max(stop[j, i], stopped[k])
        cert[j, i] = min(cert[j, i], certified[k])
        seen[j, i] = True
    cert[~seen] = 0.0
    return cx, cy, worst, stop, cert


def _label(name: str) -> str:
    """A swept field with its unit, from its SimConfig metadata."""
    import dataclasses

    from smrac.config import SimConfig

    units = {f.name: f.metadata.get("unit") for f in dataclasses.fields(SimConfig)}
    unit = units.get(name.removesuffix("_x").removesuffix("_y") if name.startswith("x_d_") else name)
    return f"{name} [{unit}]" if unit else name


def _edges(centres: Arr) -> Arr:
    if centres.shape[0] == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    mid = 0.5 * (centres[:-1] + centres[1:])
    return np.concatenate([[2 * centres[0] - mid[0]], mid, [2 * centres[-1] - mid[-1]]])


def write_map(table: pa.Table, x: str, y: str, path: str | pathlib.Path, metric: str = "ee_beyond_mm",
              controllers: Sequence[str] | None = None, title: str | None = None) -> pathlib.Path:
    """Write the map of ``metric`` over (``x``, ``y``) as a PNG, a panel per controller; return its path."""
    for name in (x, y):
        if name not in table.column_names or name in ("controller", "force", "status"):
            swept = [c for c in table.column_names if c not in ("scenario", "controller", "force", "status",
                                                                  "steps", "certified", *FIGURES)]
            raise ConfigError("map", name, f"is not a swept axis of this table (swept: {', '.join(swept) or 'none'})")
    if x == y:
        raise ConfigError("map", f"{x},{y}", "needs two different axes")
    if metric not in FIGURES:
        raise ConfigError("metric", metric, f"must be one of {', '.join(FIGURES)}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import PowerNorm
    from matplotlib.lines import Line2D

    names = list(controllers) if controllers else list(dict.fromkeys(table["controller"].to_pylist()))
    panels = [cells(table, x, y, metric, name) for name in names]
    top = max([float(np.nanmax(p[2])) for p in panels if np.isfinite(p[2]).any()] or [0.0])
    vmax = top if top > 0 else 1.0
    fig, axes = plt.subplots(1, len(names), figsize=(4.6 * len(names) + 1.2, 4.2), squeeze=False,
                             sharex=True, sharey=True, layout="constrained")
    image = None
    for ax, name, (cx, cy, worst, stop, cert) in zip(axes[0], names, panels, strict=True):
        image = ax.pcolormesh(_edges(cx), _edges(cy), np.ma.masked_invalid(worst), cmap="magma_r",
                              norm=PowerNorm(0.5, vmin=0.0, vmax=vmax), shading="flat")
        gx, gy = np.meshgrid(cx, cy)
        if metric.endswith("_beyond_mm"):  # only a violation has a threshold to mark
            bad = worst > 1e3 * NUMERICAL
            ax.scatter(gx[bad], gy[bad], marker="x", s=14, c="tab:cyan", linewidths=0.8)
        ax.scatter(gx[stop > 0], gy[stop > 0], marker="o", s=10, c="tab:blue")
        if name != "certified":
            pass  # the outline is the certified controller's own: on another panel it would read as that one's
        elif cert.min() >= 1.0:  # certified everywhere: the outline is the panel's own border
            for side in ax.spines.values():
                side.set_edgecolor("tab:green")
                side.set_linewidth(3.0)
        elif cert.max() > 0.0 and min(cert.shape) > 1:
            ax.contour(cx, cy, cert, levels=[0.5], colors="tab:green", linewidths=2.0)
        worst_here = float(np.nanmax(worst)) if np.isfinite(worst).any() else math.nan
        ax.set_title(f"{name}: worst {worst_here:.3g} mm" if metric.endswith("_mm") else f"{name}")
        ax.set_xlabel(_label(x))
    axes[0][0].set_ylabel(_label(y))
    if image is not None:
        fig.colorbar(image, ax=axes[0].tolist(), label=metric.replace("_mm", " [mm]") + " (√ scale)")
    legend = [*([Line2D([], [], ls="", marker="x", c="tab:cyan", label="violates (> 0.1 mm)")]
                if metric.endswith("_beyond_mm") else []),
              Line2D([], [], ls="", marker="o", c="tab:blue", label="a run stopped"),
              Line2D([], [], c="tab:green", lw=2, label="certified controller's certificate holds")]
    axes[0][-1].legend(handles=legend, loc="upper right", fontsize=7, framealpha=0.85)
    fig.suptitle(title or f"largest {metric} over {x} × {y} (worst over every other swept value)", fontsize=10)
    out = pathlib.Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
