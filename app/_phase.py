"""The phase plane (Δ_m1, Δ_m2) of the reference model, per axis, with the switching surface.

The partition switches on σ = Δ_m1 + c Δ_m2 against ±(1−φ)L: in the phase
plane that surface is two lines (vertical when c = 0), and the walls ±L are
vertical lines. The recent trail is drawn as points and the current state as
a larger point. With a certificate (controllers velocity and certified) the
set it proves invariant (docs/safety.md, eq. D6) is drawn as a closed polygon:
its upper and lower chains, each a function of Δ_m1. uPlot wants one sorted x
array shared by every series, so the x samples are the trail's Δ_m1 sorted,
plus the lines' end points and the polygon's vertices; each series is NaN where
it has nothing to draw (the canvas skips NaN points). uPlot's automatic ranges
do not survive NaN, so both ranges are fixed: ±1.3 L and ±V_SPAN, and are reset
only when L changes (which rebuilds the chart).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt
import viser
import viser.uplot as uplot

from app._plot_inputs import History, PlotLimits
from smrac.certify.partition import PartitionCertificate, invariant_set_polygon

__all__ = ["PHASE_SERIES", "PhasePlane", "certified_polygon", "phase_data", "polygon_chains"]

Arr = npt.NDArray[np.float64]
V_SPAN = 1.5  # [m/s] half-height of the velocity axis (a hard 20 N push peaks near 1.1 m/s)
X_SPAN = 1.3  # half-width of the position axis, in units of L
_EPS = 1e-9  # [m] a vertical line is drawn between x and x + _EPS

PHASE_SERIES = ("trail", "now", "σ = +(1−φ)L", "σ = −(1−φ)L", "+L", "−L",
                 "certified set, upper", "certified set, lower")
_UPPER = PHASE_SERIES.index("certified set, upper")


@dataclasses.dataclass(frozen=True)
class _Segment:
    start: tuple[float, float]
    end: tuple[float, float]


def _surface(sign: float, limits: PlotLimits, x_lo: float, x_hi: float, v: float) -> _Segment | None:
    """The line Δ_m1 + c Δ_m2 = sign (1−φ)L inside the window [x_lo, x_hi] × [−v, v]."""
    thr, c = sign * limits.threshold, limits.switching_gain
    if c is None:
        return None
    if c == 0.0:
        return _Segment((thr, -v), (thr + _EPS, v))
    # Δ_m2 = (thr − Δ_m1) / c, clipped to |Δ_m2| ≤ v
    xs = sorted((thr - c * v, thr + c * v))
    a, b = max(xs[0], x_lo), min(xs[1], x_hi)
    if a >= b:
        return None
    return _Segment((a, (thr - a) / c), (b, (thr - b) / c))


def certified_polygon(certificate: Mapping[str, object] | None, v_span: float = V_SPAN) -> Arr | None:
    """The vertices of the certified invariant set, clipped to |Δ_m2| ≤ ``v_span``; None unless
    ``certificate`` (a snapshot's, :meth:`PartitionCertificate.as_dict`) is feasible."""
    if certificate is None or not certificate.get("feasible"):
        return None
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in certificate.items()}  # as_dict made lists
    vertices = invariant_set_polygon(PartitionCertificate(**fields), v_span)  # type: ignore[arg-type]
    return vertices if len(vertices) >= 3 else None


def polygon_chains(vertices: Arr) -> tuple[Arr, Arr]:
    """The upper and lower chains of a convex polygon, each with Δ_m1 non-decreasing.

    Both run from the leftmost-lowest vertex to the rightmost-highest one, so that
    together they close the polygon; the upper one takes the left vertical edge, if
    any, and the lower one the right.
    """
    v = np.asarray(vertices, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0.0:
        v = v[::-1]  # counter-clockwise
    order = np.lexsort((v[:, 1], v[:, 0]))
    lo, hi = int(order[0]), int(order[-1])
    n = len(v)
    walk = [v[(lo + k) % n] for k in range((hi - lo) % n + 1)]  # counter-clockwise: along the bottom
    back = [v[(hi + k) % n] for k in range((lo - hi) % n + 1)]  # on along the top, right to left
    return np.array(back[::-1]), np.array(walk)


def phase_data(history: History, axis: str, limits: PlotLimits,
               now: tuple[float, float], polygon: Arr | None = None) -> tuple[Arr, ...]:
    """The chart's data: sorted Δ_m1 samples, then one array per :data:`PHASE_SERIES`.

    ``polygon``: the vertices of the certified set (:func:`certified_polygon`), or None.
    """
    dm1, dm2 = history[f"dm1_{axis}"], history[f"dm2_{axis}"]
    ok = np.isfinite(dm1) & np.isfinite(dm2)
    dm1, dm2 = dm1[ok], dm2[ok]
    v, x_hi = V_SPAN, X_SPAN * limits.limit
    segments: list[_Segment | None] = [
        _surface(+1.0, limits, -x_hi, x_hi, v), _surface(-1.0, limits, -x_hi, x_hi, v),
        _Segment((limits.limit, -v), (limits.limit + _EPS, v)),
        _Segment((-limits.limit, -v), (-limits.limit + _EPS, v)),
    ]
    points: list[tuple[float, int, float]] = [(float(x), 0, float(y)) for x, y in zip(dm1, dm2, strict=True)]
    points.append((now[0], 1, now[1]))
    for k, seg in enumerate(segments):
        if seg is not None:
            points += [(seg.start[0], 2 + k, seg.start[1]), (seg.end[0], 2 + k, seg.end[1])]
    if polygon is not None:
        for k, chain in enumerate(polygon_chains(polygon)):
            points += [(float(px), _UPPER + k, float(py)) for px, py in chain]
    points.sort(key=lambda p: p[0])  # stable: a chain's vertical edge keeps its order
    x = np.array([p[0] for p in points])
    columns = np.full((len(PHASE_SERIES), len(points)), np.nan)
    for j, (_, series, y) in enumerate(points):
        columns[series, j] = y
    return (x, *columns)


def _scales(limit: float) -> dict[str, uplot.Scale]:
    x = uplot.Scale(time=False, auto=False)
    x["range"] = (-X_SPAN * limit, X_SPAN * limit)
    y = uplot.Scale(auto=False)
    y["range"] = (-V_SPAN, V_SPAN)
    return {"x": x, "y": y}


class PhasePlane:
    """One phase-plane chart per axis, in a tab of the plot panel."""

    def __init__(self, server: viser.ViserServer, limit: float, axes: str = "xy") -> None:
        gui = server.gui
        self._axes = axes
        self._limit = limit
        self._handles: list[viser.GuiUplotHandle] = []
        purple, grey, red, orange, green = "#7a4cc2", "#8a8f98", "#d8352a", "#e8841a", "#2a9d55"
        styles = (
            uplot.Series(label="trail", stroke="rgba(0,0,0,0)", width=0,
                         points={"show": True, "size": 3, "stroke": orange, "fill": orange}),
            uplot.Series(label="now", stroke="rgba(0,0,0,0)", width=0,
                         points={"show": True, "size": 9, "stroke": purple, "fill": purple}),
            uplot.Series(label=PHASE_SERIES[2], stroke=grey, width=1.5, dash=(4.0, 3.0)),
            uplot.Series(label=PHASE_SERIES[3], stroke=grey, width=1.5, dash=(4.0, 3.0)),
            uplot.Series(label="+L", stroke=red, width=1.0, dash=(6.0, 4.0)),
            uplot.Series(label="−L", stroke=red, width=1.0, dash=(6.0, 4.0)),
            uplot.Series(label=PHASE_SERIES[6], stroke=green, width=2.0),
            uplot.Series(label=PHASE_SERIES[7], stroke=green, width=2.0),
        )
        empty = np.zeros(2)
        for axis in axes:
            self._handles.append(gui.add_uplot(
                data=(empty,) * (len(PHASE_SERIES) + 1),
                series=(uplot.Series(label="Δ_m1 [m]"), *styles),
                title=f"Phase plane, {axis} axis: reference model (Δ_m1, Δ_m2)",
                scales=_scales(limit),
                axes=(uplot.Axis(label="Δ_m1 [m]"), uplot.Axis(label="Δ_m2 [m/s]")),
                aspect=1.2,
            ))

    def update(self, history: History, limits: PlotLimits, dm: Arr,
               certificate: Mapping[str, object] | None = None) -> None:
        """Redraw from the recent history and the current Δ_m per axis (N_AXES, 2).

        ``certificate``: the snapshot's; its invariant set is the same on every axis.
        """
        rescale = limits.limit != self._limit
        self._limit = limits.limit
        polygon = certified_polygon(certificate)
        for a, (axis, handle) in enumerate(zip(self._axes, self._handles, strict=True)):
            if rescale:
                handle.scales = _scales(limits.limit)
            handle.data = phase_data(history, axis, limits, (float(dm[a, 0]), float(dm[a, 1])), polygon)
