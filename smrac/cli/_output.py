"""What the command line prints: the run summary (table or JSON) and a progress bar."""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from smrac.text import one_line

__all__ = ["EXIT_CLUSTER", "EXIT_USAGE", "ProgressBar", "efforts", "fail", "finite_json", "format_summary",
           "json_default", "summary_json"]

EXIT_USAGE = 2
#: A Dask cluster failed under a sweep (its scheduler lost, a chunk given up): the parts done are kept.
EXIT_CLUSTER = 3


def fail(message: str, prog: str = "smrac") -> int:
    """Print ``PROG: error: MESSAGE`` (one line: control characters in it escaped) on stderr and return
    exit status 2."""
    print(f"{prog}: error: {one_line(message)}", file=sys.stderr)
    return EXIT_USAGE



class ProgressBar:
    """A one-line progress bar on stderr; where stderr is not a terminal (a log, CI), a line per tenth.

    ``unit`` names what is counted; with ``rate`` it also shows how many per second and the time left.
    """

    def __init__(self, total: int, unit: str = "steps", rate: bool = False) -> None:
        self.total = max(total, 1)
        self.unit, self.rate = unit, rate
        self.tty = sys.stderr.isatty()
        self._tenth = -1  # the last tenth printed where stderr is not a terminal
        self.start = time.perf_counter()
        self.shown = False
        self.lost = False  # stderr went away
        self._first: tuple[float, int] | None = None  # (time, done) of the first update: a resumed start

    def __call__(self, done: int, total: int) -> None:
        if self.lost:
            return
        now = time.perf_counter()
        if self._first is None:
            self._first = (now, done)
        if now - self.start < 0.5 and done < total:
            return  # short runs show nothing
        frac = done / self.total
        if not self.tty:
            if int(10 * frac) == self._tenth:
                return
            self._tenth = int(10 * frac)
        bar = "#" * int(30 * frac)
        line = f"  [{bar:<30}] {100 * frac:5.1f}%  {done}/{self.total} {self.unit}"
        t0, d0 = self._first
        if self.rate and now > t0 and done > d0:
            speed = (done - d0) / (now - t0)
            left = (self.total - done) / speed
            line += f"  {speed:,.0f}" if speed >= 10 else f"  {speed:.2g}"
            line += f" {self.unit}/s  {_clock(left)} left"
        try:
            sys.stderr.write(f"\r{line}   " if self.tty else f"{line}\n")
            sys.stderr.flush()
        except OSError:  # stderr closed (`2>&1 | head`): the progress is lost, not the run
            self.lost = True
            return
        self.shown = True

    def close(self) -> None:
        if self.shown and self.tty:
            sys.stderr.write("\n")


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


#: What a scenario's force is, where its name alone does not say.
_FORCES = {"force-from": "recorded", "replay": "a recorded hand's spring", "drag": "the hand's spring"}


def _what(scenario: str, controller: str) -> str:
    parts = [f"controller {controller}" if controller else "",
             f"force: {_FORCES.get(scenario, scenario)}" if scenario else ""]
    shown = ", ".join(p for p in parts if p)
    return f" ({shown})" if shown else ""


def format_summary(summary: Any, scenario: str = "", controller: str = "", units: tuple[str, ...] = ("N·m",)) -> str:
    """The run summary as a short table for a person. Its first line names the controller and the force (the
    scenario), so that "paper" reads as what it is. ``units``: each joint's unit of effort (the arm's
    ``effort_units``; one for all)."""
    s = summary
    pace = (f"real-time factor {s.realtime_factor:.3g}" if s.steps and math.isfinite(s.realtime_factor)
            else "no step simulated, no real-time factor")
    lines = [
        f"SMRAC run{_what(scenario, controller)}: {s.sim_time:.3f} s simulated in "
        f"{s.wall_time:.3f} s ({pace}), {s.steps} steps",
        f"  {'axis':<5}{'max|Δ_1| [m]':>14}{'max|Δ_m1| [m]':>15}{'L [m]':>8}"
        f"{'(1−φ)L [m]':>12}{'switches':>10}",
    ]
    for a, ax in enumerate("xyz"[:len(s.max_abs_d1)]):
        lines.append(f"  {ax:<5}{s.max_abs_d1[a]:>14.4f}{s.max_abs_dm1[a]:>15.4f}{s.limit:>8.3f}"
                     f"{s.threshold:>12.4f}{s.switches[a]:>10d}")
    if s.violation > 0:
        lines.append(f"  largest boundary violation: {s.violation * 1e3:.2f} mm "
                     f"(|Δ_1{s.violation_axis}| beyond L; the admittance output left the safe box)")
    else:
        lines.append("  largest boundary violation: none (|Δ_1| stayed within L)")
    lines += [
        f"  reference model beyond the threshold: {s.ref_violation * 1e3:.2f} mm",
        *([f"  switching variable σ = Δ_m1 + c Δ_m2 beyond the threshold: {s.switching_excess * 1e3:.2f} mm"]
          if s.switching_excess is not None and s.switching_excess != s.ref_violation else []),
        f"  end-effector beyond the safety box:  {s.ee_violation * 1e3:.2f} mm",
        f"  max tracking error |x_r(t) − x(t)|: {s.max_tracking_error * 1e3:.3f} mm at the same instant "
        f"(the arm leads x_r by one step; against its command x_r(t+dt): {s.max_command_error * 1e3:.3f} mm)",
        f"  max |τ|: {efforts(s.max_abs_tau, units)} commanded, {s.max_torque_ratio:.3f} of the "
        f"limit at most, saturated on {100.0 * s.saturated_fraction:.1f} % of the steps;  "
        f"max |F_ext|: {s.max_abs_force:.2f} N",
        f"  the human port: {s.energy_in:.4g} J delivered, passivity deficit {s.passivity_deficit:.3g} J "
        "(the most the arm gave back beyond what it received; 0: passive on this run)",
        f"  status: {s.status}",
    ]
    return "\n".join(lines)


def summary_json(summary: Any, **extra: Any) -> str:
    """The run summary as one JSON object."""
    data = summary.as_dict()
    data.update(extra)
    return json.dumps(data, allow_nan=False, default=json_default)


def finite_json(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, for ``json.dumps(allow_nan=False)``."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_json(v) for v in value]
    return value


def json_default(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(type(value).__name__)


def efforts(values: Sequence[float], units: tuple[str, ...]) -> str:
    """Per-joint efforts with their units: "25.39, 32.39 N·m" when they share one, else "0.52 N, 3.10 N·m"."""
    if len(set(units)) <= 1:
        return f"{', '.join(f'{v:.2f}' for v in values)} {units[0] if units else 'N·m'}"
    return ", ".join(f"{v:.2f} {unit}" for v, unit in zip(values, units, strict=True))
