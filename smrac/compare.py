"""``smrac compare``: every controller on one battery of human inputs, side by side.

The battery (all forces |F| ≤ F_max, all seeded): the paper's force, a step on x
and on the diagonal, a ±F_max square wave at 0.25 Hz, a chirp from 0.05 to 3 Hz,
random bang-bang, band-limited noise; and three hand paths through the spring
(a slow and a fast circle of radius L/2 through x_d, and a push out to 1.3 L and back;
for a spatial arm they lie in the x-y plane at x_d's height).
The battery is fixed here and never tuned to a controller.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Collection, Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from smrac import forces
from smrac.config import SimConfig
from smrac.controllers import CONTROLLER_NAMES, ControllerName
from smrac.errors import ConfigError
from smrac.metrics import NUMERICAL, fold_log, new_accumulator
from smrac.metrics import figures as run_figures
from smrac.sim import RunResult, run
from smrac.status import RunStatus
from smrac.system import build

__all__ = ["BATTERY", "Case", "Metrics", "compare", "metrics"]

Arr = NDArray[np.float64]
FORCE_S = 20.0  # [s] each force input
PATH_S = 20.0  # [s] each hand path
SEEDS = (1, 2)  # bang-bang and noise seeds


@dataclasses.dataclass(frozen=True)
class Case:
    """One input of the battery: a force source or a hand path, as a function of the config."""

    name: str
    kind: str  # "force" or "path"
    configure: Callable[[SimConfig], SimConfig]
    hands: Callable[[SimConfig], Arr | None] = lambda cfg: None


def _table(make: Callable[[float, float, float], forces.ForceTable]) -> Callable[[SimConfig], SimConfig]:
    return lambda cfg: dataclasses.replace(cfg, force="table", force_table=make(FORCE_S, cfg.dt, cfg.f_max),
                                           duration=FORCE_S)


def _in_plane(cfg: SimConfig, x: Arr, y: Arr) -> Arr:
    """Hand points (n, n_axes): x, y, and a spatial arm's z held at x_d's."""
    columns = [x, y] if len(cfg.x_d) == 2 else [x, y, np.full_like(x, cfg.x_d[2])]
    return np.column_stack(columns)


def _circle(hz: float) -> Callable[[SimConfig], Arr]:
    def hands(cfg: SimConfig) -> Arr:
        """A circle of radius L/2 through x_d (0.5 m in the paper's box), in the x, y plane."""
        t = np.arange(round(PATH_S / cfg.dt)) * cfg.dt
        w = 2.0 * math.pi * hz
        radius = 0.5 * cfg.limit
        return _in_plane(cfg, cfg.x_d[0] + radius * np.sin(w * t), cfg.x_d[1] + radius * (1.0 - np.cos(w * t)))
    return hands


def _push(cfg: SimConfig) -> Arr:
    """Out along +x to 1.3 L in PATH_S/2 and back, smoothly (a raised cosine)."""
    t = np.arange(round(PATH_S / cfg.dt)) * cfg.dt
    reach = 1.3 * cfg.limit * 0.5 * (1.0 - np.cos(2.0 * math.pi * t / PATH_S))
    return _in_plane(cfg, cfg.x_d[0] + reach, np.full_like(t, cfg.x_d[1]))


def _seeded(make: Callable[..., forces.ForceTable], seed: int, duration: float, dt: float,
            f_max: float) -> forces.ForceTable:
    return make(duration, dt, f_max, seed)


def _path(cfg: SimConfig) -> SimConfig:
    return dataclasses.replace(cfg, force="off", duration=PATH_S)


BATTERY: tuple[Case, ...] = (
    Case("paper force", "force", lambda cfg: dataclasses.replace(cfg, force="paper", duration=60.0)),
    Case("step x", "force", _table(lambda d, dt, f: forces.step_force(d, dt, f, (1.0, 0.0)))),
    Case("step diagonal", "force", _table(lambda d, dt, f: forces.step_force(d, dt, f, (1.0, 1.0)))),
    Case("square 0.25 Hz", "force", _table(lambda d, dt, f: forces.square_wave(d, dt, f, 0.25))),
    Case("chirp 0.05-3 Hz", "force", _table(lambda d, dt, f: forces.chirp(d, dt, f, 0.05, 3.0))),
    *(Case(f"bang-bang seed {s}", "force", _table(functools.partial(_seeded, forces.bang_bang, s))) for s in SEEDS),
    *(Case(f"noise seed {s}", "force", _table(functools.partial(_seeded, forces.band_limited_noise, s)))
      for s in SEEDS),
    Case("circle 0.1 Hz", "path", _path, _circle(0.1)),
    Case("circle 0.3 Hz", "path", _path, _circle(0.3)),
    Case("push to 1.3 L", "path", _path, _push),
)


@dataclasses.dataclass(frozen=True)
class Metrics:
    """One controller on one input. Lengths in mm, times in s."""

    controller: str
    case: str
    kind: str
    xr_beyond_mm: float  # largest |x_r − x_d| beyond L (Δ_1 for all but the clamp)
    ee_beyond_mm: float  # largest end-effector |x − x_d| beyond L, per axis
    time_outside_s: float  # time with the end-effector outside the box
    max_tau: float  # [N m] largest commanded |τ_j|
    max_torque_ratio: float  # largest commanded |τ_j| / τ_max,j (above 1: saturated)
    saturated_fraction: float  # share of steps with the applied torque not the commanded one
    max_xr_acc: float  # [m/s²] largest |ẍ_r| (second differences of the logged x_r)
    filter_rms: float  # [m/s²] the filter's intervention u_f − U
    filter_max: float
    effort_rms: float  # [N] RMS |F_ext| while the hand is inside 0.8 L (paths only; NaN for forces)
    passivity_deficit: float  # [J] the most the arm gave back to the human beyond what it received (0: passive)
    status: RunStatus

    def as_dict(self) -> dict[str, object]:
        """The row as plain data, its status as text."""
        return {**dataclasses.asdict(self), "status": str(self.status)}


def metrics(result: RunResult, controller: str, case: Case) -> Metrics:
    """The comparison's figures, folded from one run's log (the fold a sweep runs in its batch)."""
    cfg = result.system.config
    acc = new_accumulator()
    m = result.system.model
    fold_log(acc, result.log, m.n_joints, m.n_axes, (m.xd_x, m.xd_y, m.xd_z), float(cfg.limit), m.tau_max)
    figures = run_figures(acc, cfg.limit, cfg.dt, m.n_axes)
    return Metrics(
        controller=controller, case=case.name, kind=case.kind,
        xr_beyond_mm=figures["xr_beyond_mm"], ee_beyond_mm=figures["ee_beyond_mm"],
        time_outside_s=figures["time_outside_s"], max_tau=figures["max_tau"],
        max_torque_ratio=figures["max_torque_ratio"], saturated_fraction=figures["saturated_fraction"],
        max_xr_acc=figures["max_xr_acc"],
        filter_rms=figures["filter_rms"], filter_max=figures["filter_max"], effort_rms=figures["effort_rms"],
        passivity_deficit=figures["passivity_deficit"], status=result.status,
    )


def compare(base: SimConfig, controllers: Sequence[ControllerName] = tuple(CONTROLLER_NAMES),
            cases: Sequence[Case] = BATTERY,
            progress: Callable[[int, int], None] | None = None) -> list[Metrics]:
    """Every controller on every case, from ``base`` (its dt, L, F_max, gains...)."""
    rows: list[Metrics] = []
    total = len(controllers) * len(cases)
    for name in controllers:
        for case in cases:
            config = case.configure(dataclasses.replace(base, controller=name))
            try:
                system = build(config)
            except ConfigError as exc:  # e.g. certified without a certificate here: a row that says so
                if name == "paper" or not isinstance(exc, ConfigError) or exc.field != "controller":
                    raise
                rows.append(refused(name, case, str(exc)))
            else:
                result = run(system, hands=case.hands(config), raise_on_failure=False)
                rows.append(metrics(result, name, case))
            if progress is not None:
                progress(len(rows), total)
    return rows


def refused(controller: str, case: Case, reason: str) -> Metrics:
    """The row of a controller that cannot run on this configuration: NaN figures, the reason as its status."""
    nan = math.nan
    return Metrics(controller=controller, case=case.name, kind=case.kind, xr_beyond_mm=nan, ee_beyond_mm=nan,
                   time_outside_s=nan, max_tau=nan, max_torque_ratio=nan, saturated_fraction=nan, max_xr_acc=nan,
                   filter_rms=nan, filter_max=nan, effort_rms=nan, passivity_deficit=nan,
                   status=RunStatus.refused(reason))


def _why_unsafe(ended: Collection[RunStatus]) -> str:
    """Why a controller is not safe on every force, from how its runs that did not end ok ended: it could
    not run, some runs stopped, or the arm left the box."""
    refused = sorted(s.cause for s in ended if s.kind == "refused")
    if refused:
        return refused[0]
    stopped = sorted({s.cause for s in ended})
    if stopped:
        return "some runs stopped: " + "; ".join(stopped) + " (0.00 mm is not safe when the run ends early)"
    return "the end-effector left the box"


def _nanmax(values: Iterable[float]) -> float:
    """The largest of the values that are not NaN; NaN if none is (every row refused)."""
    kept = [v for v in values if not math.isnan(v)]
    return max(kept) if kept else math.nan


def verdicts(rows: Sequence[Metrics]) -> dict[str, dict[str, float | bool | str]]:
    """Per controller: safe on every force (end-effector within 0.1 mm of the box), the
    effort on the circles relative to ``compliant`` (1.0 = as light), and the largest passivity deficit [J]
    over every input (0: the human port was passive on each)."""
    out: dict[str, dict[str, float | bool | str]] = {}
    circles = [r for r in rows if r.case.startswith("circle")]
    base = {r.case: r.effort_rms for r in circles if r.controller == "compliant"}
    for name in dict.fromkeys(r.controller for r in rows):
        mine = [r for r in rows if r.controller == name]
        safe = all(r.ee_beyond_mm <= 1e3 * NUMERICAL and r.status.ok for r in mine if r.kind == "force")
        ratios = [r.effort_rms / base[r.case] for r in circles if r.controller == name and base.get(r.case)]
        ended = {r.status for r in mine if r.kind == "force" and not r.status.ok}
        out[name] = {"safe_on_every_force": safe,
                     "worst_ee_beyond_mm": _nanmax(r.ee_beyond_mm for r in mine if r.kind == "force"),
                     "max_torque_ratio": _nanmax(r.max_torque_ratio for r in mine),
                     "saturated_percent": 100.0 * _nanmax(r.saturated_fraction for r in mine),
                     "effort_vs_compliant": max(ratios) if ratios else math.nan,
                     "passivity_deficit_J": _nanmax(r.passivity_deficit for r in mine),
                     "why_unsafe": "" if safe else _why_unsafe(ended)}
    return out
