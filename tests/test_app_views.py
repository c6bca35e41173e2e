"""What the dashboard shows, as pure functions: readout text, scene geometry, chart data."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app._plot_inputs import PlotLimits
from app._plots import CHARTS, chart_data
from app._readout import certificate_text, filter_text, format_error, format_readout, violation_text
from app._scene import REGION_COLOURS, box_colours, box_segments, trail_segments
from smrac.config import SimConfig
from smrac.status import RunStatus
from smrac.step import LEFT_RANGE, LOG_COLUMNS, NO_REGION, NOT_FINITE, NULL_SPEED, OVER_LIMIT, STATUS


@dataclasses.dataclass
class Cfg:
    """The readout's view of a SimConfig."""

    inner_margin: float = 0.0
    brake_decel: float = 10.0
    accel_limit: float = 10.0


@dataclasses.dataclass
class Snap:
    """The readout's view of a snapshot, with harmless defaults."""

    t: float = 12.3456
    rtf: float = 0.998
    behind: bool = False
    dropped: float = 0.0
    paused: bool = False
    error: str | None = None
    ee: np.ndarray = dataclasses.field(default_factory=lambda: np.array([0.1234, 0.3]))
    force: np.ndarray = dataclasses.field(default_factory=lambda: np.array([3.0, -4.0]))
    region: tuple[int, int] = (1, 2)
    violation: float = 0.0
    cqlf_ok: bool = True
    cqlf_message: str = "P is a CQLF"
    scenario: str = "drag"
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    controller: str = "paper"
    certificate: dict[str, object] | None = None
    tracking_margin: float | None = None
    filter_walls: tuple[tuple[float, float], ...] | None = None
    filter_now: np.ndarray | None = None
    ee_violation: float = 0.0
    switching_gain: float | None = 0.0
    config: Cfg = dataclasses.field(default_factory=Cfg)


def test_readout_has_every_field_the_issue_lists() -> None:
    text = format_readout(Snap())
    for expected in (
        "**Sim time**    12.35 s",
        "**RTF** 0.998",
        "x: 1 · compliant · y: 2 · stiff",
        "**F_ext** (+3.00, -4.00) N · |F| 5.00 N",
        "**End-effector** (+0.123, +0.300) m",
        "**Controller** `paper`",
        "**Certificate** none (paper: position-only surface, not certified)",
        "**Largest violation** Δ_1: none · end-effector: none",
        "no braking filter",
        "**CQLF** ✓ P is a CQLF",
    ):
        assert expected in text
    assert "Behind" not in text


def test_readout_warns_when_behind_and_when_cqlf_fails() -> None:
    text = format_readout(Snap(behind=True, cqlf_ok=False, cqlf_message="no CQLF for these models"))
    assert "**⚠ Behind real time:**" in text
    assert "0 ms of sim time dropped" in text
    assert "1250 ms of sim time dropped" in format_readout(Snap(behind=True, dropped=1.25))
    assert "**CQLF** ✗ no CQLF for these models" in text


def test_readout_shows_the_configuration_warnings() -> None:
    from smrac.config import SimConfig
    from smrac.system import build

    warnings = build(SimConfig()).warnings  # the paper's box holds the base's singular point
    text = format_readout(Snap(warnings=warnings))
    assert f"**⚠ Warning:** {warnings[0]}" in text


@pytest.mark.parametrize(
    ("violation", "text"),
    [(0.0, "none"), (-1.0, "none"), (0.0123, "12.3 mm beyond L"), (1e-7, "0.0001 mm beyond L"),
     (4.2e-5, "0.042 mm beyond L")],
)
def test_violation_is_reported_not_rounded_away(violation: float, text: str) -> None:
    assert violation_text(violation) == text


def _certified_snapshot(**changes: object) -> Snap:
    """A Snap carrying what the loop reports for the certified controller with the defaults."""
    from smrac.config import SimConfig
    from smrac.system import build

    system = build(SimConfig(controller="certified"))
    assert system.plan is not None and system.plan.certificate is not None
    fields: dict[str, object] = dict(
        controller="certified", certificate=system.plan.certificate.as_dict(),
        filter_walls=system.plan.filter_walls, filter_now=np.zeros(2), notes=system.notes,
        switching_gain=system.switching_gain,
        tracking_margin=None if system.plan.tracking is None else system.plan.tracking.margin)
    fields.update(changes)
    return Snap(**fields)  # type: ignore[arg-type]


def test_readout_shows_the_certificate_the_walls_and_the_inner_margin() -> None:
    snap = _certified_snapshot()
    text = format_readout(snap)
    assert "**Controller** `certified`" in text
    walls = ", ".join(f"{ax} [{lo:+.4g}, {hi:+.4g}] m"
                      for ax, (lo, hi) in zip("xy", snap.filter_walls or (), strict=True))
    margin = snap.tracking_margin
    assert margin is not None and 0.0 < margin < 0.005
    assert (f"**Certificate** ✓ holds, |Δ_m1| ≤ 1 m: c = 0.04137 s, θ = 0.998 m, x\\* = 1 m · filter walls {walls} · "
            f"derived tracking margin {margin * 1e3:.3g} mm (a_b = 10 m/s², |ẍ_r| ≤ 10 m/s²)") in text
    assert snap.filter_walls is not None and snap.filter_walls[0][1] == pytest.approx(1.0 - margin, abs=1e-9)
    assert "filter idle" in text
    # The plan's notes are plain lines (no warning sign); the warnings keep theirs.
    lines = text.split("  \n")
    assert snap.notes and all(note in lines for note in snap.notes)
    velocity = certificate_text(_certified_snapshot(controller="velocity", filter_walls=None))
    assert velocity.startswith("✓ holds") and "filter walls" not in velocity
    refused = dict(snap.certificate or {}, feasible=False, reason="F_max/K2 = 1.5 m > L = 1 m")
    assert certificate_text(_certified_snapshot(certificate=refused)).startswith(
        "✗ does not hold: F_max/K2 = 1.5 m > L = 1 m")


@pytest.mark.parametrize(
    ("controller", "gain", "text"),
    [("paper", 0.0, "none (paper: position-only surface, not certified)"),
     ("paper", 0.1, "none (paper: surface σ = Δ_m1 + 0.1 s·Δ_m2 not derived from F_max, not certified)"),
     ("compliant", None, "none (compliant: no single switching surface, not certified)")],
)
def test_readout_says_when_nothing_is_certified(controller: str, gain: float | None, text: str) -> None:
    assert certificate_text(Snap(controller=controller, switching_gain=gain)) == text


def test_readout_shows_both_violations_and_what_the_filter_does() -> None:
    text = format_readout(Snap(violation=0.0208, ee_violation=0.0209))
    assert "**Largest violation** Δ_1: 20.8 mm beyond L · end-effector: 20.9 mm beyond the box" in text
    assert filter_text(Snap()) == "no braking filter"
    assert filter_text(Snap(filter_now=np.zeros(2))) == "filter idle"
    assert filter_text(Snap(filter_now=np.array([-1.85, 0.0]))) == "filter acting on x (u_f − U = -1.85 m/s²)"
    both = filter_text(Snap(filter_now=np.array([1e-12, 3.0])))
    assert both == "filter acting on x (u_f − U = +1e-12 m/s²), y (u_f − U = +3 m/s²)"


def test_error_box_says_reset_recovers() -> None:
    assert format_error(Snap()) is None
    box = format_error(Snap(error="the state became non-finite at t = 3.000 s", paused=True))
    assert box is not None
    assert "the state became non-finite at t = 3.000 s" in box
    assert "Press **Reset** to recover" in box


@pytest.mark.parametrize("code", [NO_REGION, NOT_FINITE, LEFT_RANGE, OVER_LIMIT, NULL_SPEED])
def test_the_error_box_shows_the_loops_status_and_the_hint_the_loop_once_wrote(code: int) -> None:
    """The live loop keeps a RunStatus; the box shows its text and adds the hint that Reset recovers, and for a
    stop of the step's own (a safety stop too) that the setting which caused it is undone first, as the
    loop's own words said before the status was a value."""
    status = RunStatus.stopped(STATUS[code], 3.0)
    box = format_error(Snap(error=str(status), paused=True))
    assert box == (f"**⛔ The simulation stopped:** {STATUS[code]} at t = 3.0000 s  \n"
                   "It is paused; the server is still up. Press **Reset** to recover "
                   "(undo the setting that caused it first).")


def test_the_error_box_of_an_exception_has_the_plain_hint() -> None:
    box = format_error(Snap(error=str(RunStatus.stopped("RuntimeError: a bug", 1.25)), paused=True))
    assert box == ("**⛔ The simulation stopped:** RuntimeError: a bug at t = 1.2500 s  \n"
                   "It is paused; the server is still up. Press **Reset** to recover.")


def test_box_segments_bound_each_axis() -> None:
    segments = box_segments((0.0, 0.3), 1.0)
    assert segments.shape == (4, 2, 3)
    assert not np.isnan(segments).any()
    # Edges 0, 1 are x = x_d ± L; edges 2, 3 are y = x_d ± L.
    np.testing.assert_allclose(segments[0, :, 0], -1.0)
    np.testing.assert_allclose(segments[1, :, 0], +1.0)
    np.testing.assert_allclose(segments[2, :, 1], -0.7)
    np.testing.assert_allclose(segments[3, :, 1], +1.3, rtol=1e-6)


def test_box_colours_follow_each_axis_region() -> None:
    colours = box_colours((2, 1))
    assert colours.shape == (4, 2, 3) and colours.dtype == np.uint8
    assert (colours[:2] == REGION_COLOURS[2]).all()  # x edges: stiff
    assert (colours[2:] == REGION_COLOURS[1]).all()  # y edges: compliant


def test_trail_fades_from_old_to_new() -> None:
    x = np.linspace(0.0, 0.5, 10)
    segments, colours = trail_segments(x, 0.3 + 0 * x)
    assert segments.shape == (9, 2, 3) and colours.shape == (9, 2, 3)
    brightness = colours.astype(int).sum(axis=-1)[:, 0]
    assert (np.diff(brightness) < 0).all()  # newest is the strongest (darkest) colour


def test_chart_data_uses_history_columns_and_limits() -> None:
    n = 50
    history = {name: np.linspace(0.0, 1.0, n) + k for k, name in enumerate(LOG_COLUMNS)}
    limits = PlotLimits(limit=1.0, threshold=0.998, walls=((-0.995, 0.995), (-0.2332, 0.995)))
    for _, charts in CHARTS:
        for chart in charts:
            data = chart_data(chart, history, limits)
            assert len(data) == len(chart.lines) + 1
            assert all(d.shape == (n,) and d.dtype == np.float32 for d in data)
            assert not any(np.isnan(d).any() for d in data)
            np.testing.assert_array_equal(data[0], history["t"].astype(np.float32))
    delta_x = CHARTS[0][1][0]
    data = chart_data(delta_x, history, limits)
    labels = [line.label for line in delta_x.lines]
    assert data[1 + labels.index("+L")][0] == 1.0
    assert data[1 + labels.index("−(1−φ)L")][0] == pytest.approx(-0.998)
    np.testing.assert_allclose(data[1 + labels.index("Δ_1")], history["d1_x"], rtol=1e-6)
    assert data[1 + labels.index("filter lo")][0] == pytest.approx(-0.995)
    assert data[1 + labels.index("filter hi")][0] == pytest.approx(0.995)
    delta_y = CHARTS[0][1][1]
    data = chart_data(delta_y, history, limits)
    assert data[1 + labels.index("filter lo")][0] == pytest.approx(-0.2332)  # the wall kept off the base


def test_filter_walls_are_nan_without_a_filter() -> None:
    history = {name: np.linspace(0.0, 1.0, 20) for name in LOG_COLUMNS}
    delta_x = CHARTS[0][1][0]
    labels = [line.label for line in delta_x.lines]
    data = chart_data(delta_x, history, PlotLimits(limit=1.0, threshold=0.998))
    for label in ("filter lo", "filter hi"):
        assert np.isnan(data[1 + labels.index(label)]).all()
    assert not np.isnan(data[1 + labels.index("+L")]).any()


def test_every_line_that_can_be_nan_is_left_out_of_the_y_fit() -> None:
    """uPlot's automatic y range does not survive NaN: one all-NaN series blanks the chart."""
    history = {name: np.linspace(0.0, 1.0, 20) for name in LOG_COLUMNS}
    bare = PlotLimits(limit=1.0, threshold=0.998, switching_gain=None)  # compliant: no σ, no filter
    for _, charts in CHARTS:
        for chart in charts:
            for line in chart.lines:
                if np.isnan(line.values(history, bare)).any():
                    assert not line.autorange, f"{chart.title}: {line.label}"


def test_torque_bars_show_the_command_against_the_limit_and_turn_red_when_saturated() -> None:
    from app._torque import bar_states

    states = bar_states([-165.0, 30.0], [-150.0, 30.0], (150.0, 60.0))
    assert states[0] == (100.0, "red", "τ1: -165.0 N·m of ±150 (saturated: -150.0 applied)")
    assert states[1] == (50.0, "green", "τ2: +30.0 N·m of ±60")
    assert bar_states(None, None, (float("inf"), 10.0))[0][0] == 0.0  # no finite limit: an empty bar


def test_the_notes_say_when_the_plant_is_beyond_what_the_certificate_covers() -> None:
    from smrac.controllers import uncovered

    assert uncovered(SimConfig()) == ()
    notes = uncovered(SimConfig(payload=0.5, payload_max=0.2, plant_mass_scale=1.2, mass_tolerance=0.1,
                                sensor_noise=0.5, sensor_error=0.5))
    assert len(notes) == 3
    assert notes[0].startswith("the plant's payload 0.5 kg is beyond payload_max = 0.2 kg")
    assert "mass scale 1.2 is beyond 1 ± mass_tolerance = 1 ± 0.1" in notes[1]
    assert "noise σ = 0.5 N (Gaussian: no bound)), beyond sensor_error = 0.5 N" in notes[2]
