"""``smrac sweep``: a grid or a seeded random sample of scenarios, a table of figures and safety maps."""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys
import threading
import time
from typing import Any

from smrac.cli._axes import parse_grid, parse_random
from smrac.cli._flags import config_from_args, number
from smrac.cli._output import EXIT_CLUSTER, EXIT_USAGE, ProgressBar, finite_json
from smrac.cli._paths import probe_directory, probe_out
from smrac.controller_names import CONTROLLER_NAMES
from smrac.errors import ConfigError
from smrac.metrics import FIGURES, NUMERICAL
from smrac.status import RunStatus
from smrac.sweep import FILE_SOURCE, FORCE_SOURCES, SAMPLERS, SWEEP_FIELDS, Sweep

__all__ = ["add_sweep_arguments", "cmd_sweep", "make_runner", "sweep_from_args"]


def _names(text: str) -> tuple[str, ...]:
    return tuple(n.strip() for n in text.split(",") if n.strip())


def _sources(text: str) -> tuple[str, ...]:
    """Force sources, split on commas, but a ``file:`` path may hold commas: a comma ends it only where
    a source name or another ``file:`` follows (``file:a,b.csv,paper`` is the file ``a,b.csv``, then paper)."""
    out: list[str] = []
    for piece in text.split(","):
        name = piece.strip()
        if not name:
            continue  # an empty piece (a trailing comma) is nothing, as in --controller
        if out and out[-1].startswith(FILE_SOURCE) and name not in FORCE_SOURCES and not name.startswith(FILE_SOURCE):
            out[-1] = f"{out[-1]},{piece.rstrip()}"
        else:
            out.append(name)
    return tuple(out)


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Run every scenario of a grid (--grid) or of a seeded random sample (--random, --samples) for each "
        "controller and force source, in compiled parallel batches, and write one row per scenario: its "
        "parameters, then the figures of `smrac compare`. Example: smrac sweep --controller paper,certified "
        "--grid force_amplitude=0:20:41 --grid force_omega=0.05:3:30 --duration 20 --out sweep.parquet "
        "--figures maps/")
    p.epilog = (
        f"Exit status: 0 when the table is written; {EXIT_USAGE} for bad input (one line naming the flag and "
        f"value); {EXIT_CLUSTER} when the Dask cluster fails under the sweep (its scheduler lost, a chunk given "
        "up after its workers died): the chunks done are kept in FILE.parts/, rerun the same command with "
        "--resume to complete the table.")
    p.add_argument("--controller", dest="controllers", type=_names, default=("paper",), metavar="A,B,...",
                   help=f"controllers (paper): {', '.join(CONTROLLER_NAMES)}")
    p.add_argument("--force", dest="forces", type=_sources, default=("paper",), metavar="S,...",
                   help=f"force sources (paper): {', '.join(FORCE_SOURCES)}, or {FILE_SOURCE}PATH for a "
                        "t,f_x,f_y CSV (PATH may hold commas: only a comma followed by a source name or "
                        f"{FILE_SOURCE} ends it); paper uses --force-amplitude and --force-omega")
    p.add_argument("--grid", action="append", default=[], metavar="FIELD=START:STOP:COUNT",
                   help="a grid axis, COUNT values from START to STOP, or FIELD=V1,V2,...; repeat for more axes. "
                        f"Fields: {', '.join(SWEEP_FIELDS)}")
    p.add_argument("--random", action="append", default=[], metavar="FIELD=LOW:HIGH",
                   help="a random axis, drawn by --sampler; repeat for more")
    p.add_argument("--samples", type=int, default=0, help="random points (with --random)")
    p.add_argument("--sampler", choices=SAMPLERS, default="sobol", help="scrambled Sobol or Latin hypercube (sobol)")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed (0)")
    p.add_argument("--duration", type=number, default=20.0, help="simulated time of each scenario [s] (20)")
    p.add_argument("--chunk", type=int, default=1000, help="scenarios per compiled batch and per part on disk (1000)")
    p.add_argument("--out", default="sweep.parquet", metavar="FILE",
                   help="the table: .parquet, or .csv (sweep.parquet); its parts go to FILE.parts/ while it runs")
    p.add_argument("--resume", action="store_true", help="continue the unfinished sweep in FILE.parts/")
    p.add_argument("--figures", metavar="DIR", help="write the safety maps as PNG")
    p.add_argument("--map", action="append", default=[], metavar="X,Y",
                   help="the two axes of a map (default: the first two swept fields); repeat for more")
    p.add_argument("--metric", choices=FIGURES, default="ee_beyond_mm", help="what the maps show (ee_beyond_mm)")
    p.add_argument("--threads", type=int, help="threads of the in-process batch (all cores)")
    p.add_argument("--workers", type=int, help="start a local Dask cluster of N worker processes")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask cluster")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def sweep_from_args(args: argparse.Namespace) -> Sweep:
    """The Sweep the flags describe (ConfigError naming the bad flag and value)."""
    base = config_from_args(args)
    return Sweep(base=base, controllers=args.controllers, forces=args.forces,
                 grid=tuple(parse_grid(g) for g in args.grid), random=tuple(parse_random(r) for r in args.random),
                 samples=args.samples, sampler=args.sampler, seed=args.seed, duration=args.duration,
                 chunk=args.chunk)


def _maps(args: argparse.Namespace, sweep: Sweep) -> list[tuple[str, str]]:
    pairs = []
    for text in args.map:
        names = [n.strip().replace("-", "_") for n in text.split(",")]
        if len(names) != 2:
            raise ConfigError("map", text, "must be X,Y: two swept fields")
        for name in names:
            if name not in sweep.fields:
                swept = ", ".join(sweep.fields) or "none"
                raise ConfigError("map", text, f"{name!r} is not swept here (swept: {swept})")
        if names[0] == names[1]:
            raise ConfigError("map", text, "needs two different fields")
        pairs.append((names[0], names[1]))
    if not pairs and args.figures:
        if len(sweep.fields) < 2:
            raise ConfigError("figures", args.figures, "a map needs two swept fields (--grid or --random)")
        pairs.append((sweep.fields[0], sweep.fields[1]))
    return pairs


def make_runner(args: argparse.Namespace) -> Any:
    """The runner of the chunks: in this process, or on Dask (--scheduler, --workers)."""
    if args.threads is not None and args.threads < 1:
        raise ConfigError("threads", args.threads, "must be at least 1")
    if args.threads is not None and (args.scheduler or args.workers):
        raise ConfigError("threads", args.threads, "sets the in-process batch's threads: a Dask worker runs on "
                                                   "the threads it was started with")
    if args.scheduler is not None and not args.scheduler.strip():
        raise ConfigError("scheduler", args.scheduler, "is empty: give tcp://HOST:PORT, or leave --scheduler out "
                                                       "to run in this process")
    if args.scheduler and args.workers:
        raise ConfigError("workers", args.workers, "starts a local cluster: leave out --scheduler, or this")
    if args.workers is not None and args.workers < 1:
        raise ConfigError("workers", args.workers, "must be at least 1")
    if args.scheduler or args.workers:
        from smrac.distributed import dask_runner

        return dask_runner(scheduler=args.scheduler, workers=args.workers)
    from smrac.results import local_runner

    return local_runner(args.threads)


def summarize(table: Any, metric: str = "ee_beyond_mm") -> dict[str, dict[str, Any]]:
    """Per controller: scenarios; for a violation metric (``*_beyond_mm``) how many violate (beyond
    0.1 mm); how many runs stopped, and how many were not run (a configuration error); the worst and where."""
    rows = table.to_pylist()
    out: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == name]
        finite = [r for r in mine if not math.isnan(r[metric])]
        worst = max(finite, key=lambda r: r[metric]) if finite else None
        ended = [RunStatus.parse(r["status"]) for r in mine]  # the table's text: it may come from disk
        not_run = sum(s.kind == "config error" for s in ended)
        out[name] = {
            "scenarios": len(mine),
            "violating": sum(r[metric] > 1e3 * NUMERICAL for r in finite) if is_violation(metric) else None,
            "stopped": sum(not s.ok for s in ended) - not_run,
            "not_run": not_run,
            f"worst_{metric}": None if worst is None else worst[metric],
            "worst_scenario": None if worst is None else {k: v for k, v in worst.items() if k not in FIGURES},
        }
    return out


def is_violation(metric: str) -> bool:
    """Whether ``metric`` measures a violation of the box (in mm), so that > 0.1 mm means "violates"."""
    return metric.endswith("_beyond_mm")


def cmd_sweep(args: argparse.Namespace) -> int:
    sweep = sweep_from_args(args)
    sweep.check_memory()
    pairs = _maps(args, sweep)
    from smrac.results import check_out, run_sweep

    check_out(args.out)
    out = pathlib.Path(args.out)
    probe_out(args.out, probe=out.with_name(f".{out.name}.probe-{os.getpid()}"))
    if args.figures:
        probe_directory(args.figures)
    runner = make_runner(args)
    parts = pathlib.Path(args.out).with_name(pathlib.Path(args.out).name + ".parts")
    if args.resume and not parts.exists() and not args.json:
        print(f"sweep: nothing to resume in {parts}: starting from the first chunk", file=sys.stderr)

    bar = ProgressBar(sweep.size, unit="scenarios", rate=True)
    done = [0]

    quiet = args.json and not sys.stderr.isatty()  # a script reading the JSON wants no progress lines

    lock = threading.Lock()

    def progress(n: int) -> None:  # from the batch's threads
        with lock:
            done[0] += n
            if not quiet:
                bar(done[0], sweep.size)

    if not args.json:
        print(f"sweep: {sweep.size} scenarios ({' × '.join(map(str, sweep.shape))}: controllers, forces, "
              f"{', '.join(sweep.fields) or 'no axes'}) × {sweep.duration:g} s, in {len(sweep.chunks())} chunks",
              file=sys.stderr)
    t0 = time.perf_counter()
    try:
        table, resumed = run_sweep(sweep, args.out, resume=args.resume, runner=runner, progress=progress,
                                   notify=lambda line: print(f"sweep: {line}", file=sys.stderr))
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    written = []
    if args.figures:
        from smrac.maps import write_map

        for x, y in pairs:
            written.append(str(write_map(table, x, y, pathlib.Path(args.figures) / f"map-{x}-{y}.png", args.metric)))
    summary = summarize(table, args.metric)
    if args.json:
        print(json.dumps(finite_json({"out": args.out, "scenarios": sweep.size, "wall_s": wall,
                                      "resumed_chunks": resumed, "figures": written, "controllers": summary}),
                         allow_nan=False))
        return 0
    steps = int(sum(table["steps"].to_pylist()))
    rate = "" if resumed else f" ({steps / wall / 1e6:.2f} M steps/s)"
    print(f"wrote {args.out}: {table.num_rows} rows in {wall:.1f} s{rate}"
          f"{f'; {resumed} chunks resumed from disk' if resumed else ''}")
    for name, s in summary.items():
        worst = s[f"worst_{args.metric}"]
        where = s["worst_scenario"] or {}
        at = ", ".join(f"{k} = {v:g}" for k, v in where.items() if k in sweep.fields)
        if len(sweep.forces) > 1:
            at = f"{at}, force {where.get('force')}" if at else f"force {where.get('force')}"
        shown = "—" if worst is None else f"{worst:.3f}"
        counts = [f"{s['violating']:>6}/{s['scenarios']} violate"] if s["violating"] is not None else \
            [f"{s['scenarios']} scenarios"]
        counts.append(f"{s['stopped']} stopped")
        if s["not_run"]:
            counts.append(f"{s['not_run']} not run (config error)")
        print(f"  {name:<10} {', '.join(counts)}; worst {args.metric} = {shown}{f' at {at}' if at else ''}")
    for path in written:
        print(f"wrote {path}")
    return 0
