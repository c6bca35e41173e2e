"""The readout panel's text, as pure functions of a snapshot.

Kept free of viser so the tests can check the wording directly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Protocol

import numpy as np
import numpy.typing as npt

from smrac.layout import AXIS_NAMES as AXES  # x, y and z: a planar arm's readout has two
from smrac.status import RunStatus
from smrac.step import OK, STATUS
from smrac.text import one_line

REGION_NAMES = {1: "1 · compliant", 2: "2 · stiff"}
_STEP_STOPS = frozenset(text for code, text in STATUS.items() if code != OK)  # what the step itself stops on
VIOLATION_TOLERANCE = 0.0  # [m] any positive excess over L is reported, never rounded away


class ReadoutConfig(Protocol):
    """The fields of ``smrac.config.SimConfig`` the readout reads."""

    inner_margin: float
    brake_decel: float
    accel_limit: float


class ReadoutSnapshot(Protocol):
    """The fields of ``smrac.realtime.Snapshot`` the readout reads."""

    t: float
    rtf: float
    behind: bool
    dropped: float
    paused: bool
    error: str | None
    ee: npt.NDArray[np.float64]
    force: npt.NDArray[np.float64]
    region: npt.NDArray[np.int_]
    violation: float
    cqlf_ok: bool
    cqlf_message: str
    scenario: str
    warnings: tuple[str, ...]
    notes: tuple[str, ...]
    controller: str
    certificate: Mapping[str, object] | None
    filter_walls: Sequence[tuple[float, float]] | None
    filter_now: npt.NDArray[np.float64] | None
    ee_violation: float
    switching_gain: float | None
    config: ReadoutConfig


def region_name(region: int) -> str:
    """``1 · compliant``, ``2 · stiff``, or the raw value if unknown."""
    return REGION_NAMES.get(int(region), f"{region} · ?")


def violation_text(violation: float, beyond: str = "L") -> str:
    """The largest excess so far (of |Δ_1| over L by default), or ``none``."""
    if not np.isfinite(violation):
        return f"{violation} (non-finite)"
    if violation <= VIOLATION_TOLERANCE:
        return "none"
    mm = violation * 1000.0
    return f"{mm:.1f} mm beyond {beyond}" if mm >= 0.1 else f"{mm:.2g} mm beyond {beyond}"  # never 0.0


def walls_text(snap: ReadoutSnapshot) -> str | None:
    """The braking filter's walls on Δ_1 per axis and the inner-loop margin, or None without a filter."""
    if snap.filter_walls is None:
        return None
    walls = ", ".join(f"{AXES[a]} [{lo:+.4g}, {hi:+.4g}] m" for a, (lo, hi) in enumerate(snap.filter_walls))
    margin = getattr(snap, "tracking_margin", None)
    if margin is not None:  # certified: derived (docs/safety.md, section 8), plus any extra
        extra = snap.config.inner_margin * 1000.0
        return (f"filter walls {walls} · derived tracking margin {margin * 1000.0:.3g} mm"
                f"{f' + {extra:g} mm extra' if extra else ''} (a_b = {snap.config.brake_decel:g} m/s², "
                f"|ẍ_r| ≤ {snap.config.accel_limit:g} m/s²)")
    return (f"filter walls {walls} · inner margin {snap.config.inner_margin * 1000.0:g} mm "
            f"(a_b = {snap.config.brake_decel:g} m/s²)")


def certificate_text(snap: ReadoutSnapshot) -> str:
    """Whether the partition is certified to keep Δ_m1 within L, and on what (docs/safety.md)."""
    cert = snap.certificate
    if cert is None:
        c = snap.switching_gain
        surface = ("position-only surface" if c == 0.0 else "no single switching surface" if c is None
                   else f"surface σ = Δ_m1 + {c:.4g} s·Δ_m2 not derived from F_max")
        text = f"none ({snap.controller}: {surface}, not certified)"
    elif not cert.get("feasible"):
        text = f"✗ does not hold: {cert.get('reason')}"
    else:
        text = (f"✓ holds, |Δ_m1| ≤ {cert['position_bound']:.6g} m: c = {cert['velocity_gain']:.4g} s, "
                f"θ = {cert['threshold']:.5g} m, x\\* = {cert['x_star']:.4g} m")
    walls = walls_text(snap)
    return text if walls is None else f"{text} · {walls}"


def filter_text(snap: ReadoutSnapshot) -> str:
    """Whether the braking filter changed the plant's acceleration over the last step."""
    if snap.filter_now is None:
        return "no braking filter"
    acting = [(AXES[a], float(u)) for a, u in enumerate(np.asarray(snap.filter_now)) if u != 0.0]
    if not acting:
        return "filter idle"
    return "filter acting on " + ", ".join(f"{axis} (u_f − U = {u:+.3g} m/s²)" for axis, u in acting)


def format_readout(snap: ReadoutSnapshot) -> str:
    """The status panel, in markdown."""
    n = len(np.asarray(snap.ee))  # the arm's task axes: 2 (x, y) or 3 (x, y, z)
    force = [float(v) for v in np.asarray(snap.force)[:n]]
    ee = [float(v) for v in np.asarray(snap.ee)[:n]]
    regions = [int(r) for r in np.asarray(snap.region)[:n]]
    magnitude = float(np.hypot(force[0], force[1])) if n == 2 else math.hypot(*force)
    state = "paused" if snap.paused else "running"
    lines = [
        f"**Sim time** {snap.t:8.2f} s · **RTF** {snap.rtf:.3f} · {state} · scenario `{snap.scenario}`",
    ]
    if snap.behind:
        lines.append(f"**⚠ Behind real time:** a stall longer than the catch-up allows; "
                     f"{snap.dropped * 1000.0:.0f} ms of sim time dropped so far.")
    lines += [
        f"**Controller** `{snap.controller}`",
        f"**Certificate** {certificate_text(snap)}",
        "**Region** " + " · ".join(f"{AXES[a]}: {region_name(r)}" for a, r in enumerate(regions)),
        f"**F_ext** ({', '.join(f'{v:+.2f}' for v in force)}) N · |F| {magnitude:.2f} N",
        f"**End-effector** ({', '.join(f'{v:+.3f}' for v in ee)}) m",
        f"**Largest violation** Δ_1: {violation_text(snap.violation)} · "
        f"end-effector: {violation_text(snap.ee_violation, 'the box')}",
        filter_text(snap),
        ("**CQLF** ✓ " if snap.cqlf_ok else "**CQLF** ✗ ") + snap.cqlf_message,
        *map(one_line, snap.notes),  # a name from a file inside may hold a newline: one line each
        *(f"**⚠ Warning:** {one_line(warning)}" for warning in snap.warnings),
    ]
    return "  \n".join(lines)


def format_error(snap: ReadoutSnapshot) -> str | None:
    """A visible error box for a stopped loop, or ``None`` when healthy: the loop's status (its text, what
    stopped the run and when) and the hint that Reset recovers."""
    if not snap.error:
        return None
    return (
        f"**⛔ The simulation stopped:** {one_line(snap.error)}  \n"
        f"It is paused; the server is still up. Press **Reset** to recover{_undo_hint(snap.error)}."
    )


def _undo_hint(error: str) -> str:
    """What a stop of the step's own adds to the hint (the state, the partition, a safety stop: the setting
    that drove the run there drives it there again after a Reset); nothing for an exception's words."""
    try:
        detail = RunStatus.parse(error).detail
    except ValueError:  # not a status's text: the plain hint
        return ""
    return " (undo the setting that caused it first)" if detail in _STEP_STOPS else ""
