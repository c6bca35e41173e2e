"""Live uPlot charts fed from ``RealtimeLoop.history``.

Following docs/viser-notes.md: every chart is created once with fixed series, scales
and title (changing them rebuilds the chart and loses the user's zoom); the
x scale is numeric sim time; each update replaces the data with short,
decimated arrays of a rolling window.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import numpy as np
import numpy.typing as npt
import viser
import viser.uplot as uplot

from app._phase import PhasePlane
from app._plot_inputs import History, PlotLimits
from smrac.layout import AXIS_NAMES as AXES_ALL  # "xyz": a planar arm's charts take the first two

WINDOW_S = 10.0  # [s] rolling window
MAX_POINTS = 300  # per series and update, after decimation
PANEL_WIDTH = 430  # [px] of the left-docked plot panel

_BLUE, _ORANGE, _GREEN, _RED, _GREY, _PURPLE = (
    "#1f6fd0", "#e8841a", "#2a9d55", "#d8352a", "#8a8f98", "#7a4cc2",
)


@dataclasses.dataclass(frozen=True)
class Line:
    """One series: its legend label, how to compute it, and its style.

    ``autorange``: the y range is fitted to it. uPlot's fit does not survive NaN, so a
    line that may be NaN throughout (a filter wall without a filter) is left out of it.
    """

    label: str
    values: Callable[[History, PlotLimits], npt.NDArray[np.float64]]
    stroke: str
    dash: tuple[float, ...] | None = None
    width: float = 1.5
    autorange: bool = True


def filter_wall(history: History, axis: str, side: int, limits: PlotLimits) -> npt.NDArray[np.float64]:
    """The filter's wall on Δ_1 per row, lo (``side`` 0) or hi (1); NaN without a filter."""
    n = len(history["t"])
    if limits.walls is None:
        return np.full(n, np.nan)
    return np.full(n, limits.walls[AXES_ALL.index(axis)][side])


def switching_variable(history: History, axis: str, limits: PlotLimits) -> npt.NDArray[np.float64]:
    """σ = Δ_m1 + c Δ_m2 per row (NaN for a custom partition, which has no single σ)."""
    if limits.switching_gain is None:
        return np.full(len(history["t"]), np.nan)
    return history[f"dm1_{axis}"] + limits.switching_gain * history[f"dm2_{axis}"]


@dataclasses.dataclass(frozen=True)
class Chart:
    """One chart: title, y-axis label, series, optional fixed y range."""

    title: str
    y_label: str
    lines: tuple[Line, ...]
    y_range: tuple[float, float] | None = None


def _col(name: str) -> Callable[[History, PlotLimits], npt.NDArray[np.float64]]:
    return lambda h, lim: h[name]


def _const(sign: float, attr: str) -> Callable[[History, PlotLimits], npt.NDArray[np.float64]]:
    return lambda h, lim: np.full(len(h["t"]), sign * getattr(lim, attr))


def _delta_chart(axis: str) -> Chart:
    return Chart(
        title=f"Δ_{axis}: admittance output vs reference model; σ switches at ±(1−φ)L",
        y_label="[m]",
        lines=(
            Line("Δ_1", _col(f"d1_{axis}"), _BLUE, width=2.0),
            Line("Δ_m1", _col(f"dm1_{axis}"), _ORANGE),
            # NaN without a single σ (the fixed-gain controllers, a custom partition).
            Line("σ = Δ_m1 + cΔ_m2", lambda h, lim: switching_variable(h, axis, lim), _PURPLE,
                 dash=(3.0, 2.0), width=1.0, autorange=False),
            Line("+L", _const(+1.0, "limit"), _RED, dash=(6.0, 4.0), width=1.0),
            Line("−L", _const(-1.0, "limit"), _RED, dash=(6.0, 4.0), width=1.0),
            Line("+(1−φ)L", _const(+1.0, "threshold"), _GREY, dash=(2.0, 3.0), width=1.0),
            Line("−(1−φ)L", _const(-1.0, "threshold"), _GREY, dash=(2.0, 3.0), width=1.0),
            # Inside ±L by construction: the range needs them not (nor σ, within cΔ_m2 of Δ_m1).
            Line("filter lo", lambda h, lim: filter_wall(h, axis, 0, lim), _GREEN, dash=(8.0, 3.0), width=1.0,
                 autorange=False),
            Line("filter hi", lambda h, lim: filter_wall(h, axis, 1, lim), _GREEN, dash=(8.0, 3.0), width=1.0,
                 autorange=False),
        ),
    )


def _gain_chart(axis: str) -> Chart:
    return Chart(
        title=f"Adaptive gains K_x, {axis} axis",
        y_label="",
        lines=(
            Line("stiffness K_x[0]", _col(f"kx1_{axis}"), _BLUE),
            Line("damping K_x[1]", _col(f"kx2_{axis}"), _GREEN),
        ),
    )


_AXIS_STROKES = (_BLUE, _ORANGE, _GREEN)  # x, y, z
_JOINT_STROKES = (_BLUE, _ORANGE, _GREEN, _PURPLE)  # within one torque chart
JOINTS_PER_CHART = 4  # a 7-joint arm's torques: τ1–τ4 and τ5–τ7, four lines at most in one chart


def _torque_charts(n_joints: int) -> tuple[Chart, ...]:
    """The joint torques, JOINTS_PER_CHART joints a chart (one chart, titled as today, up to that many)."""
    if n_joints <= JOINTS_PER_CHART:
        groups = [range(n_joints)]
    else:
        groups = [range(k, min(k + JOINTS_PER_CHART, n_joints)) for k in range(0, n_joints, JOINTS_PER_CHART)]
    charts = []
    for group in groups:
        lines = tuple(Line(f"τ{j + 1}", _col(f"tau{j + 1}"), _JOINT_STROKES[k % len(_JOINT_STROKES)])
                      for k, j in enumerate(group))
        title = "Joint torques" if len(groups) == 1 else f"Joint torques τ{group[0] + 1}–τ{group[-1] + 1}"
        charts.append(Chart(title, "[N·m]", lines))
    return tuple(charts)


def charts(n_axes: int = 2, n_joints: int = 2) -> tuple[tuple[str, tuple[Chart, ...]], ...]:
    """The tabs and their charts for an arm with ``n_axes`` task axes and ``n_joints`` joints."""
    axes = AXES_ALL[:n_axes]
    strokes = dict(zip(axes, _AXIS_STROKES, strict=False))
    v_sum = " + ".join(f"V_{a}" for a in axes)
    return (
        ("Δ", tuple(_delta_chart(a) for a in axes)),
        ("Gains", tuple(_gain_chart(a) for a in axes)),
        (
            "Force",
            (
                Chart("F_ext", "[N]", tuple(Line(f"F_{a}", _col(f"f_{a}"), strokes[a]) for a in axes)),
                *_torque_charts(n_joints),
            ),
        ),
        (
            "Region, V",
            (
                Chart(
                    "Region (1 compliant, 2 stiff)",
                    "",
                    tuple(Line(a, _col(f"region_{a}"), strokes[a], dash=None if k == 0 else (4.0 + k, 3.0))
                          for k, a in enumerate(axes)),
                    y_range=(0.8, 2.2),
                ),
                Chart(
                    "Lyapunov function V(t)",
                    "",
                    (
                        *(Line(f"V_{a}", _col(f"lyap_{a}"), strokes[a]) for a in axes),
                        Line(f"V = {v_sum}", lambda h, lim: np.sum([h[f"lyap_{a}"] for a in axes], axis=0), _PURPLE),
                    ),
                ),
            ),
        ),
    )


CHARTS: tuple[tuple[str, tuple[Chart, ...]], ...] = charts(2, 2)
"""The two-link arm's tabs."""


def _series(chart: Chart) -> tuple[uplot.Series, ...]:
    out: list[uplot.Series] = [uplot.Series(label="t [s]")]
    for line in chart.lines:
        series = uplot.Series(label=line.label, stroke=line.stroke, width=line.width, scale="y")
        if line.dash is not None:
            series["dash"] = line.dash
        if not line.autorange:
            series["auto"] = False
        out.append(series)
    return tuple(out)


def chart_data(chart: Chart, history: History, limits: PlotLimits) -> tuple[npt.NDArray[np.float32], ...]:
    """The chart's data tuple: sim time, then one array per series (float32)."""
    columns = [history["t"]] + [line.values(history, limits) for line in chart.lines]
    return tuple(np.ascontiguousarray(c, dtype=np.float32) for c in columns)


class PlotPanel:
    """The tabbed charts, in a panel docked to the left of the scene.

    Args:
        server: the viser server.
        limit: the safety limit L [m] (the phase plane's scale).
        n_axes, n_joints: the arm's task axes and joints (the charts' series).
    """

    def __init__(self, server: viser.ViserServer, limit: float = 1.0, *, n_axes: int = 2,
                 n_joints: int = 2) -> None:
        gui = server.gui
        self._handles: list[tuple[Chart, viser.GuiUplotHandle]] = []
        self._last_t: float | None = None
        self.updates = 0
        """Data updates sent so far (for tests and the benchmark)."""
        empty = np.zeros(2, dtype=np.float32)
        # A panel of its own, docked left: the charts stay in view beside the
        # scene while the controls on the right are in use.
        panel = gui.add_panel()
        for tab_name, tab_charts in charts(n_axes, n_joints):
            with panel.add_tab(tab_name):
                for chart in tab_charts:
                    y_scale = uplot.Scale(auto=chart.y_range is None)
                    if chart.y_range is not None:
                        y_scale["range"] = chart.y_range
                    handle = gui.add_uplot(
                        data=(empty,) * (len(chart.lines) + 1),
                        series=_series(chart),
                        title=chart.title,
                        scales={"x": uplot.Scale(time=False, auto=True), "y": y_scale},
                        axes=(uplot.Axis(label="sim time [s], last 10 s"), uplot.Axis(label=chart.y_label)),
                        aspect=1.8,
                    )
                    self._handles.append((chart, handle))
        with panel.add_tab("Phase plane"):
            self.phase = PhasePlane(server, limit, AXES_ALL[:n_axes])
        panel.dock_left()
        panel.set_width(PANEL_WIDTH)

    def update(self, history: History, limits: PlotLimits, dm: npt.NDArray[np.float64] | None = None,
               certificate: Mapping[str, object] | None = None) -> bool:
        """Send new data if the history moved on. Returns whether it sent.

        ``dm``: the current (Δ_m1, Δ_m2) per axis, and ``certificate`` the snapshot's, for the phase plane.
        """
        t = history.get("t")
        if t is None or len(t) < 2:
            return False
        last = float(t[-1])
        if last == self._last_t:
            return False  # paused: nothing new, send nothing
        self._last_t = last
        for chart, handle in self._handles:
            handle.data = chart_data(chart, history, limits)  # type: ignore[assignment]
        if dm is not None:
            self.phase.update(history, limits, dm, certificate)
        self.updates += 1
        return True
