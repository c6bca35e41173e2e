"""``smrac worst``: search for the human force, |F| <= F_max, that drives the end-effector furthest out of the box.

The search is :func:`smrac.worst.search`; this face checks the flags, shows a progress
bar, replays the worst force once through :func:`smrac.sim.run` (which also checks that
the batch and a single run agree), and writes the force as a ``--force-from`` CSV and
its figure (:func:`smrac.figures.write_worst`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import shlex
import sys
from typing import TYPE_CHECKING, Any

from smrac.cli._commands import EXIT_FAILED
from smrac.cli._flags import config_fields, config_from_args, flag_of, number
from smrac.cli._output import ProgressBar, finite_json, json_default
from smrac.cli._paths import check_output_paths, probe_directory, probe_out
from smrac.errors import ConfigError

if TYPE_CHECKING:
    from smrac.worst import Excursion, WorstForce

__all__ = ["REPLAY_TOLERANCE_MM", "add_worst_arguments", "cmd_worst", "figure_name"]

#: [mm] the replay must give the search's figure to this: both are the same compiled step on the same
#: table, so they agree bit for bit; anything more is a bug, reported rather than hidden.
REPLAY_TOLERANCE_MM = 1e-9


def add_worst_arguments(p: argparse.ArgumentParser) -> None:
    """The search's own flags (``--controller`` and the other parameters come from add_config_arguments)."""
    p.add_argument("--segments", type=int, default=8,
                   help="held segments of the force: free switching times, directions, magnitudes (8)")
    p.add_argument("--duration", type=number, default=10.0, help="the horizon of every run [s] (10)")
    p.add_argument("--popsize", type=int, default=60,
                   help="candidates per generation: the population itself, not scipy's multiplier (60)")
    p.add_argument("--maxiter", type=int, default=50, help="generations after the first (50)")
    p.add_argument("--seed", type=int, default=0, help="seeds the initial population and the evolution (0)")
    p.add_argument("--threads", type=int, help="threads of the batch (default: every core)")
    p.add_argument("--no-compass", dest="compass", action="store_false",
                   help="do not seed the first generation with the 8 constant pushes at F_max")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--out", metavar="FILE.csv",
                   help="write the worst force as a t,f_x,f_y CSV (smrac run --force-from replays it)")
    p.add_argument("--figures", metavar="DIR",
                   help="write DIR/worst-CONTROLLER.png: the force and the end-effector's excursion")


def figure_name(controller: str) -> str:
    return f"worst-{controller}.png"


def cmd_worst(args: argparse.Namespace) -> int:
    from smrac.batch import default_threads
    from smrac.csv_log import write_force_csv
    from smrac.figures import write_worst
    from smrac.system import offline_steps
    from smrac.worst import Budget, PiecewiseConstant, base_system, excursion, replay, search

    if args.seed < 0:
        raise ConfigError("seed", args.seed, "must be a whole number >= 0")
    if args.threads is not None and args.threads < 1:
        raise ConfigError("threads", args.threads, "must be a whole number >= 1")
    config = config_from_args(args)
    space = PiecewiseConstant(args.segments, float(args.duration), float(config.f_max), axes=len(config.x_d))
    budget = Budget(args.popsize, args.maxiter)
    check_output_paths(args.out, args.figures)
    system = base_system(config, space.horizon)
    offline_steps(space.horizon, config.dt)  # ConfigError now, not after the search, if the replay would not fit
    if args.out:  # beside it, as the sweep's: an earlier file stays whole until the new one replaces it
        probe_out(args.out, probe=_probe_beside(args.out))
    if args.figures:
        probe_directory(args.figures)
    progress = None if args.json or not sys.stderr.isatty() else ProgressBar(budget.evaluations, unit="runs", rate=True)
    try:
        result = search(system, space, budget, seed=args.seed, threads=args.threads, compass=args.compass,
                        progress=progress)
    finally:
        if progress is not None:
            progress.close()
    replayed = replay(system, result.force)
    where = excursion(replayed)
    replay_mm = replayed.summary.ee_violation * 1e3
    png = pathlib.Path(args.figures) / figure_name(config.controller) if args.figures else None
    failures, wrote = [], []
    if not abs(replay_mm - result.violation_mm) <= REPLAY_TOLERANCE_MM:
        failures.append(f"the replay gives {replay_mm:.12g} mm, the search {result.violation_mm:.12g} mm")
    if args.out:
        try:
            write_force_csv(args.out, result.force)
            wrote.append(f"{args.out} ({result.force.t.shape[0]} rows of t,f_x,f_y)")
        except OSError as exc:
            failures.append(f"out = {args.out!r}: writing failed ({exc.strerror or exc})")
    if png is not None:
        try:
            write_worst(result, replayed, where, png)
            wrote.append(str(png))
        except OSError as exc:
            failures.append(f"figures = {args.figures!r}: writing failed ({exc.strerror or exc})")
    threads = args.threads or default_threads()
    notes = system.notes
    if args.json:
        print(json.dumps(finite_json(_as_dict(result, where, replay_mm, threads, notes, system.warnings)),
                         allow_nan=False, default=json_default))
    else:
        command = _replay_command(args, config.controller)
        print(_text(result, where, threads, command if args.out else f"write it with --out FILE.csv, then {command}"))
        for note in notes:
            print(f"  note: {note}")
        for warning in system.warnings:
            print(f"  warning: {warning}")
        for path in wrote:
            print(f"  wrote {path}")
    for failure in failures:
        print(f"smrac: error: {failure}", file=sys.stderr)
    return EXIT_FAILED if failures else 0


def _where(result: WorstForce, where: Excursion) -> str:
    side = f"{'+' if where.sign > 0 else '−'}{where.axis}"
    if result.violation_mm > 0.0:
        return f"{result.violation_mm:.2f} mm beyond L, on the {side} side at t = {where.time:.3f} s"
    return (f"none: no run of {result.evaluations} left the box; the force kept is the one that came "
            f"closest, within {-where.beyond_mm:.2f} mm of it ({side} side, t = {where.time:.3f} s)")


def _text(result: WorstForce, where: Excursion, threads: int, command: str) -> str:
    budget = result.budget
    every = max(1, result.generations // 10)
    history = ", ".join(f"{v:.2f}" for v in result.best_per_generation[::every])
    lines = [
        f"SMRAC worst force, controller {result.controller}: {result.space.describe()}",
        f"  end-effector beyond the safety box: {_where(result, where)}"
        + ("" if result.status.ok else f"; that run stopped: {result.status}"),
    ]
    if result.compass_mm:
        from smrac.worst import COMPASS_3D

        best = max(range(len(result.compass_mm)), key=lambda k: result.compass_mm[k])
        azimuth, elevation = COMPASS_3D[best]
        along = (f"{math.degrees(azimuth):.0f}°" if elevation == 0.0
                 else ("+z" if elevation > 0.0 else "−z"))
        if result.compass_mm[best] > 0.0:
            lines.append(f"  the best constant push at F_max (seeded): {result.compass_mm[best]:.2f} mm, along "
                         f"{along}")
        else:
            lines.append("  the constant pushes at F_max (seeded): none left the box")
    lines += [
        f"  search: {result.evaluations} runs (population {budget.popsize} × {result.generations} generations, "
        f"seed {result.seed}) in {result.wall_time:.1f} s on {threads} thread{'s' if threads > 1 else ''}",
        f"  best so far [mm], every {every} generation{'s' if every > 1 else ''}: {history}",
    ]
    if result.stopped:
        counts = "; ".join(f"{n}: {reason}" for reason, n in result.stopped.items())
        lines.append(f"  runs stopped before the horizon (scored 0 mm): {counts}")
    lines.append(f"  replay: {command}")
    return "\n".join(lines)


def _as_dict(result: WorstForce, where: Excursion, replay_mm: float, threads: int,
             notes: tuple[str, ...], warnings: tuple[str, ...]) -> dict[str, Any]:
    return {
        "controller": result.controller,
        "violation_mm": result.violation_mm,
        "replay_violation_mm": replay_mm,
        "axis": where.axis, "side": where.sign, "time_s": where.time, "excursion_beyond_mm": where.beyond_mm,
        "status": str(result.status),
        "figures": result.figures,
        "force": {"t": result.force.t.tolist(), "f_x": result.force.f[:, 0].tolist(),
                  "f_y": result.force.f[:, 1].tolist()},
        "z": result.z.tolist(),
        "space": result.space.as_dict(),
        "budget": {"popsize": result.budget.popsize, "maxiter": result.budget.maxiter},
        "seed": result.seed, "compass_seeded": result.seeded, "compass_mm": list(result.compass_mm),
        "evaluations": result.evaluations, "generations": result.generations,
        "wall_time_s": result.wall_time, "threads": threads,
        "best_per_generation_mm": list(result.best_per_generation),
        "stopped": result.stopped,
        "notes": list(notes), "warnings": list(warnings),
    }


def _probe_beside(out: str) -> pathlib.Path | None:
    """Where to probe ``--out`` (smrac.csv_log.write_force_csv writes there and renames): beside the file it
    names, or, for a ``out`` that is there and is not a regular file (``/dev/stdout``), ``out`` itself."""
    path = pathlib.Path(out)
    if path.exists() and not path.is_file():
        return None
    path = path.resolve()
    return path.with_name(f".{path.name}.probe-{os.getpid()}")


def _replay_command(args: argparse.Namespace, controller: str) -> str:
    """``smrac run --force-from FILE`` with the parameters this search ran with, so that it replays it."""
    parts = ["smrac", "run", "--force-from", shlex.quote(args.out or "FILE.csv"), "--controller", controller]
    if getattr(args, "config", None):
        parts += ["--config", shlex.quote(args.config)]
    for field in config_fields():
        value = getattr(args, field.name, None)
        if value is None or field.name == "controller":
            continue
        values = value if isinstance(value, list) else [value]
        parts += [flag_of(field), *(shlex.quote(repr(v) if isinstance(v, float) else str(v)) for v in values)]
    return " ".join(parts)
