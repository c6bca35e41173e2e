"""``smrac compare``: every controller on the battery of human inputs, as a table, JSON and figures."""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
from collections.abc import Sequence

from smrac.cli._flags import config_from_args
from smrac.cli._output import ProgressBar, finite_json, json_default
from smrac.compare import BATTERY, Metrics, compare, verdicts
from smrac.controller_names import CONTROLLER_NAMES, ControllerName
from smrac.errors import ConfigError
from smrac.status import RunStatus

__all__ = ["add_compare_arguments", "cmd_compare", "format_table"]


def _controllers(text: str) -> tuple[ControllerName, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in CONTROLLER_NAMES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"{bad[0] if bad else text!r} is not a controller "
                                         f"(one of {', '.join(CONTROLLER_NAMES)})")
    return names  # type: ignore[return-value]


def add_compare_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controllers", type=_controllers, default=CONTROLLER_NAMES, metavar="A,B,...",
                   help=f"which controllers (default all: {', '.join(CONTROLLER_NAMES)})")
    p.add_argument("--json", action="store_true", help="print the rows and the verdicts as one JSON object")
    p.add_argument("--figures", metavar="DIR", help="write the comparison's figures as PNG")


def _mm(value: float) -> str:
    return "—" if math.isnan(value) else f"{value:.2f}"


#: What each column of the table holds, printed once under it.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("x_r>L mm", "how far the reference x_r went beyond the box's half-width L"),
    ("ee>box mm", "how far the end-effector went beyond the box"),
    ("out s", "how long the end-effector was outside the box (by more than 0.1 mm)"),
    ("max|τ|", "the largest commanded joint torque [N·m; N for a prismatic joint's force]"),
    ("|τ|/τmax", "its largest ratio to the joint's limit (above 1 the actuator saturated)"),
    ("% sat", "the share of steps on which the actuators could not apply the command"),
    ("max|ẍ_r|", "the reference's largest acceleration [m/s²]"),
    ("filt rms", "the braking filter's RMS change of that acceleration [m/s²] (0.00: it never acted)"),
    ("effort N", "the RMS human force on the hand-driven inputs, the hand within 0.8 L (—: a force input)"),
)


class _Notes:
    """What stopped or refused runs, each told once: a row or a verdict names it by its number."""

    def __init__(self) -> None:
        self.causes: list[str] = []

    def mark(self, cause: str) -> str:
        if cause not in self.causes:
            self.causes.append(cause)
        return f"({self.causes.index(cause) + 1})"

    def status(self, status: RunStatus) -> str:
        if status.ok:
            return "ok"
        if status.kind == "stopped":
            return f"stopped {self.mark(status.detail)} at t = {status.time:.3f} s"
        return f"{status.kind} {self.mark(status.detail)}"

    def why(self, text: str) -> str:
        for cause in self.causes:
            text = text.replace(cause, self.mark(cause))
        return text

    def lines(self) -> list[str]:
        return [f"  ({k}) {cause}" for k, cause in enumerate(self.causes, 1)]


def format_table(rows: Sequence[Metrics]) -> str:
    """The comparison as a text table with its columns explained, one verdict line per controller (and why it
    is unsafe), and what stopped a run, told once."""
    notes = _Notes()
    head = (f"{'controller':<10} {'input':<18} {'x_r>L mm':>9} {'ee>box mm':>9} {'out s':>6} {'max|τ|':>8} "
            f"{'|τ|/τmax':>8} {'% sat':>6} {'max|ẍ_r|':>9} {'filt rms':>8} {'effort N':>8}  status")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r.controller:<10} {r.case:<18} {_mm(r.xr_beyond_mm):>9} {_mm(r.ee_beyond_mm):>9} "
                     f"{_mm(r.time_outside_s):>6} {r.max_tau:>8.4g} {r.max_torque_ratio:>8.3f} "
                     f"{100.0 * r.saturated_fraction:>6.1f} {r.max_xr_acc:>9.4g} {_mm(r.filter_rms):>8} "
                     f"{_mm(r.effort_rms):>8}  {notes.status(r.status)}")
    width = max(len(name) for name, _ in COLUMNS)
    lines += ["", "columns:", *(f"  {name:<{width}}  {meaning}" for name, meaning in COLUMNS)]
    lines += ["", f"{'controller':<10} {'safe on every force':>20} {'worst ee>box mm':>16} {'max |τ|/τmax':>13} "
                  f"{'% steps saturated':>18} {'effort on circles vs compliant':>31} {'passivity deficit J':>20}"
                  "  why unsafe"]
    for name, v in verdicts(rows).items():
        ratio = v["effort_vs_compliant"]
        effort = "—" if math.isnan(float(ratio)) else f"{float(ratio):.3f}×"
        lines.append(f"{name:<10} {'yes' if v['safe_on_every_force'] else 'NO':>20} "
                     f"{_mm(float(v['worst_ee_beyond_mm'])):>16} {float(v['max_torque_ratio']):>13.3f} "
                     f"{float(v['saturated_percent']):>18.1f} {effort:>31} {float(v['passivity_deficit_J']):>20.3g}"
                     f"  {notes.why(str(v['why_unsafe']))}".rstrip())
    if notes.causes:
        lines += ["", "what stopped or refused a run:", *notes.lines()]
    return "\n".join(lines)


def cmd_compare(args: argparse.Namespace) -> int:
    base = config_from_args(args)
    figures = pathlib.Path(args.figures) if args.figures else None
    if figures is not None:
        try:
            figures.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError("figures", args.figures, f"cannot be created ({exc.strerror or exc})") from exc
    total = len(args.controllers) * len(BATTERY)
    progress = ProgressBar(total) if sys.stderr.isatty() and not args.json else None
    rows = compare(base, args.controllers, progress=progress)
    if progress is not None:
        progress.close()
    if args.json:
        data = {"rows": [r.as_dict() for r in rows], "verdicts": verdicts(rows)}
        print(json.dumps(finite_json(data), allow_nan=False, default=json_default))
    else:
        print(f"SMRAC compare: {len(args.controllers)} controllers × {len(BATTERY)} inputs "
              f"(F_max = {base.f_max:g} N, dt = {base.dt:g} s, L = {base.limit:g} m)")
        print(format_table(rows))
    if figures is not None:
        from smrac.figures import write_comparison

        written = write_comparison(rows, figures)
        if not args.json:
            print(f"  wrote {', '.join(p.name for p in written)} to {figures}/")
    return 0
