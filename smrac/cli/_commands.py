"""``smrac run``, ``smrac certify`` and ``smrac bench``: each takes parsed arguments and returns an exit status.

User errors are raised as ConfigError; :func:`smrac.cli.main` turns them into one line and status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pathlib
import sys
from typing import TYPE_CHECKING, Any

from smrac.cli._flags import config_from_args
from smrac.cli._output import ProgressBar, finite_json, format_summary, json_default, summary_json
from smrac.cli._paths import check_output_paths, probe_directory
from smrac.errors import ConfigError, SmracError

if TYPE_CHECKING:
    from smrac.recorder import CsvRecorder
    from smrac.sim import RunResult

__all__ = ["EXIT_FAILED", "cmd_bench", "cmd_certify", "cmd_run"]

EXIT_FAILED = 1
#: smrac certify: the common Lyapunov matrix and the partition are valid, but the certified controller's
#: guarantee does NOT hold here (a run of --controller certified would refuse it), so ``certify && run`` stops.
EXIT_NOT_CERTIFIED = 4


def cmd_run(args: argparse.Namespace) -> int:
    from smrac.csv_log import read_hand_csv
    from smrac.recorder import CsvRecorder
    from smrac.sim import run
    from smrac.system import build, hand_workspace, offline_steps

    extra: dict[str, Any] = {}
    scenario = args.scenario
    extra["force"] = {"paper": "paper", "constant": "constant"}.get(scenario, "off")
    if args.force is not None:
        extra["constant_force"] = tuple(args.force)
    if args.step_time is not None:
        extra["step_time"] = args.step_time
    if args.duration is not None:
        extra["duration"] = args.duration
    if args.force_from is not None:
        if scenario != "paper":
            raise ConfigError("force-from", args.force_from,
                              f"replaces the scenario's force; drop --scenario {scenario}")
        from smrac.csv_log import read_force_csv

        table = read_force_csv(args.force_from)
        scenario = "force-from"
        extra.update(force="table", force_table=table)
        extra.setdefault("duration", table.end)
    if scenario == "replay" and not args.hand_from:
        raise ConfigError("hand-from", None, "scenario replay needs --hand-from FILE.csv")
    if scenario != "replay" and args.hand_from:
        raise ConfigError("hand-from", args.hand_from, "is only used with --scenario replay")
    check_output_paths(args.out, args.figures)
    config = config_from_args(args, **extra)
    hands = None
    if scenario == "replay":
        n = offline_steps(config.duration, config.dt) if args.duration is not None else None
        hands = read_hand_csv(args.hand_from, config.dt, n, workspace=hand_workspace(config), n_axes=len(config.x_d))
        if args.duration is None:
            config = dataclasses.replace(config, duration=hands.shape[0] * config.dt)
    system = build(config)
    steps = system.n_steps  # ConfigError now, not after the run, if it would not fit in memory
    # Both outputs are really written to before the run (the CSV's header is flushed), so that a
    # full disk, /dev/full or a read-only place fails here rather than after minutes of running.
    out = CsvRecorder(args.out, field="out", layout=system.layout) if args.out else None
    if args.figures:
        probe_directory(args.figures)
    if out is not None:
        out.open()
    try:
        progress = None if args.json or not sys.stderr.isatty() else ProgressBar(steps)
        result = run(system, hands=hands, progress=progress, raise_on_failure=False)
        if progress is not None:
            progress.close()
        failure, wrote = _write_outputs(result, out, args.figures)
    finally:
        if out is not None and out.is_open:
            out.close()
    if args.json:
        print(summary_json(result.summary, scenario=scenario, P_source=system.P_source,
                           warnings=list(system.warnings), controller=config.controller, notes=list(system.notes)))
    else:
        print(format_summary(result.summary, scenario=scenario, controller=config.controller,
                             units=system.arm.effort_units))
        for note in system.notes:
            print(f"  note: {note}")
        for warning in system.warnings:
            print(f"  warning: {warning}")
        if args.out and failure is None:
            print(f"  wrote {args.out} ({result.log.shape[0]} rows)")
        if wrote is not None:
            print(f"  {wrote}")
    if failure is not None:  # the run itself went through: its summary is above, the error on stderr
        print(f"smrac: error: {failure}", file=sys.stderr)
        return EXIT_FAILED
    return 0 if result.status.ok else EXIT_FAILED


def _write_outputs(result: RunResult, out: CsvRecorder | None, figures: str | None) -> tuple[str | None, str | None]:
    """Write the log into the open ``out`` recorder and the figures: (the one-line failure or None, the line
    that says which figures were written or None)."""
    if out is not None:
        try:
            out.write(result.log)
            out.close()
        except SmracError as exc:  # the disk filled up: whole rows kept
            return str(exc), None
    if figures:
        from smrac.figures import write_figures

        try:
            written = write_figures(result, figures)
        except OSError as exc:
            return f"figures = {figures!r}: writing failed ({exc.strerror or exc})", None
        return None, f"wrote {', '.join(p.name for p in written)} to {pathlib.Path(figures)}/"
    return None, None


def cmd_certify(args: argparse.Namespace) -> int:
    import numpy as np

    from smrac._result_cache import cached
    from smrac.urdf import DEFAULT_URDF

    config = config_from_args(args)
    # the largest-box search's progress, on a terminal only (as the other commands' progress bars)
    tell = (lambda line: print(line, file=sys.stderr, flush=True)) if sys.stderr.isatty() and not args.json else None
    urdf = pathlib.Path(config.urdf) if config.urdf else DEFAULT_URDF
    if config.arm is not None:
        from smrac.robot.catalog import resolve_arm

        urdf = resolve_arm(config.arm).urdf
    # The same inputs, URDF and code give the same figures: kept on disk (smrac/_result_cache.py), a repeat
    # needs neither numba nor cvxpy. Kept as data, and checked again on a hit (smrac/cli/_certify_cache.py).
    from smrac.cli import _certify_cache

    warnings, safety, partition_report, hurwitz, used, source, solved = cached(
        "certify", lambda: _certify_figures(config, tell), config, files=[urdf] if urdf.is_file() else [],
        encode=_certify_cache.encode, decode=_certify_cache.decode,
        check=lambda figures: _certify_cache.mismatch(figures, config))
    data = {
        "feasible": bool(used.feasible),
        "P": used.P.tolist(),
        "P_source": source,
        "max_eig": list(used.max_eig),
        "hurwitz": hurwitz,
        "checked": used.as_dict(),
        "solved": solved.as_dict(),
        "partition": partition_report,
        "warnings": list(warnings),
        "safety": safety.as_dict(),
    }
    if not (used.feasible and partition_report["valid"]):
        code = EXIT_FAILED
    else:
        code = 0 if safety.feasible else EXIT_NOT_CERTIFIED
    if args.json:
        print(json.dumps(finite_json(data), allow_nan=False, default=json_default))
        return code
    print(_headline(config, used.feasible, partition_report["valid"], safety, code))
    print(f"stability (every controller): {len(hurwitz)} models, Hurwitz: {', '.join(map(str, hurwitz))}")
    print(f"  P ({source}): {used.message}")
    print(f"  cvxpy: {solved.message}")
    verdict = "a run would use" if used.feasible else "fails; a run would refuse"
    print(f"  P ({verdict}): {np.round(used.P, 4).tolist()}")
    verdict = "valid" if partition_report["valid"] else "invalid; a run would refuse"
    print(f"  partition ({verdict}): {partition_report['message']}")
    for warning in warnings:
        print(f"warning: {warning}")
    from smrac.arm_models import arm_chain
    from smrac.robot.arms import effort_units

    _print_safety(safety, args.details, effort_units(arm_chain(config)))
    return code


def _headline(config: Any, p_holds: bool, partition_valid: bool, safety: Any, code: int) -> str:
    """``smrac certify``'s first line: the verdict in plain words, and its exit status."""
    if not p_holds or not partition_valid:  # a P given in the configuration is checked, not solved for
        why = ("the partition is not valid" if p_holds else "the given P is not a common Lyapunov function for the "
               "models" if config.P is not None else "no common Lyapunov function P for the models")
        return f"smrac certify: does NOT hold: {why}; every run would refuse (exit {code})"
    t, line = safety.tracking, f"smrac certify: the certified controller's guarantee does NOT hold here (exit {code})"
    if not safety.feasible:
        return line + (f": {safety.failures[0]}" if safety.failures else "")
    ratio = max((b / lim for b, lim in zip(t["torque_bound"], t["torque_limit"], strict=True)
                 if 0.0 < lim < math.inf), default=math.nan) if t else math.nan  # no finite limit: nothing to say
    where = " on sampled configurations" if safety.sampled else ""
    line = (f"smrac certify: holds{where} (exit {code}): for every human force |F| ≤ {config.f_max:g} N, "
            f"--controller certified keeps the end-effector inside the box ±{config.limit:g} m around x_d (the "
            f"reference within its walls, the arm within {t['margin'] * 1e3:.4g} mm of it)")
    if math.isfinite(ratio):
        line += f" and every torque within {ratio:.3g} of its limit"
    if config.controller != "certified":
        line += f"; the configured controller, {config.controller}, has no such guarantee"
    return line


def _certify_figures(config: Any, progress: Any) -> tuple[Any, ...]:
    """What ``smrac certify`` reports for ``config``: (warnings, safety report, partition report, Hurwitz per
    model, the P a run would use, its source, cvxpy's P). A pure function of the configuration, its URDF and
    the code."""
    import numpy as np

    from smrac.certify.report import safety_report
    from smrac.lyapunov import check_partition, lyapunov_matrix, solve_lmi
    from smrac.reference import as_matrix
    from smrac.system import workspace_warnings

    warnings = tuple(workspace_warnings(config))
    safety = safety_report(config, progress=progress)
    partition = config.resolved_partition()
    try:
        check_partition(config)  # exactly the check a run makes
        partition_report = {"valid": True, "message": f"{len(partition.cells)} cells: every point of the "
                                                      "plane lies in exactly one (checked exactly)"}
    except ConfigError as exc:
        partition_report = {"valid": False, "message": str(exc)}
    models = [as_matrix(A, f"models[{i}]") for i, A in enumerate(config.models)]
    hurwitz = [bool(np.all(np.linalg.eigvals(A).real < 0)) for A in models]
    used, source = lyapunov_matrix(config)  # exactly the P a run would use
    solved = used if source == "cvxpy" else solve_lmi(models, config.Q_matrices())
    return warnings, safety, partition_report, hurwitz, used, source, solved


def _print_safety(report: Any, details: bool, units: tuple[str, ...]) -> None:
    """The certified controller's section of ``smrac certify``; ``details``: its assumptions too, what is
    sampled and what the run checks; ``units``: each joint's unit of effort."""
    p, t = report.partition, report.tracking
    verdict = ("holds on sampled configurations" if report.sampled else "holds") if report.feasible else "does NOT hold"
    print(f"safety (controller certified, F_max = {p['f_max']:g} N, dt = {p['dt']:g} s): {verdict}")
    for line in report.uncovered:
        print(f"  not covered: {line}")
    line = (f"  partition: velocity gain c = 1/|λ_f| = {p['velocity_gain']:.6g} s, x* = F_max/K_2 = "
            f"{p['x_star']:.6g} m, threshold {p['threshold']:.6g} m")
    if math.isfinite(p["overshoot"]) and math.isfinite(p["position_bound"]):
        line += f", one-step overshoot {p['overshoot'] * 1e3:.4g} mm, reference bound {p['position_bound']:.7g} m"
    print(line)
    if report.filter_walls:
        walls = ", ".join(f"[{lo:+.4g}, {hi:+.4g}] m" for lo, hi in report.filter_walls)
        print(f"  filter: walls of Δ_1 per axis {walls}; a_b = {report.brake_decel:g} m/s²; "
              f"extra margin {report.inner_margin * 1e3:g} mm")
    if t and math.isfinite(t["margin"]):
        print(f"  tracking (eq. T4): |x − x_r| ≤ {t['margin'] * 1e3:.4g} mm per axis (velocity "
              f"{t['velocity_margin']:.4g} m/s), from |ẍ_r| ≤ {t['accel_limit']:g} m/s² (loop TV gain "
              f"{t['tv_gain'][0] * 1e3:.4g} mm per m/s²) and the plant's residual per step "
              f"{t['residual'][0] * 1e6:.3g} µm, {t['residual'][1] * 1e3:.3g} mm/s (sampled, {t['samples']} samples)")
        one = len(set(units)) == 1
        bounds = ", ".join(f"{b:.4g}/{lim:g}" + ("" if one else f" {unit}")
                           for b, lim, unit in zip(t["torque_bound"], t["torque_limit"], units, strict=True))
        found = ", ".join(f"{f:.4g}" for f in t["torque_found"])
        eq = "T9, sampled configurations" if report.sampled else "T6"
        print(f"  torque (eq. {eq}): bound/limit per joint {bounds}{f' {units[0]}' if one else ''} (largest found "
              f"in the samples: {found}); |x| from {t['radii'][0]:.3g} to {t['radii'][1]:.3g} m, |ẋ| ≤ "
              f"{t['speed_bound']:.3g} m/s, PD command ≤ {t['command_accel']:.4g} m/s²; rate up to "
              f"{t['rate_bound']:.3g} {'/s or '.join(sorted(set(units)))}/s")
    if report.feasible:
        print(f"  guaranteed: {report.guarantee}")
    else:
        for failure in report.failures:
            print(f"  fails: {failure}")
        if math.isfinite(report.largest_box):
            print(f"  the largest box around x_d that holds with these settings: L = {report.largest_box:.3f} m")
        elif not t:
            print("  no smaller box was searched: the end-effector certificate could not be evaluated here")
        else:
            print("  no box around x_d holds with these settings (lower accel_limit or speed_limit, or raise K_p)")
    if not details:
        counts = [f"it rests on {len(report.assumptions)} assumptions"]
        if report.sampled:
            counts.append(f"{len(report.sampled)} of its parts are sampled, not proven")
        if report.checked:
            counts.append(f"{len(report.checked)} are checked at run time")
        print(f"  {'; '.join(counts)}: smrac certify --details lists them (docs/safety.md)")
        return
    print("  assuming:")
    for assumption in report.assumptions:
        print(f"    - {assumption}")
    if report.sampled:
        print("  sampled, not proven (a chain: docs/safety.md, section 9):")
        for line in report.sampled:
            print(f"    - {line}")
    if report.checked:
        print("  checked at run time (the step stops the arm otherwise):")
        for line in report.checked:
            print(f"    - {line}")


def cmd_bench(args: argparse.Namespace) -> int:
    from smrac.bench import bench

    if args.repeats < 1:
        raise ConfigError("repeats", args.repeats, "must be >= 1")
    if args.sweep:
        return _bench_sweep(args)
    if args.controller_object:
        return _bench_controller_object(args)
    if args.arm is not None or args.urdf is not None:
        return _bench_arm(args)
    r = bench(repeats=args.repeats)
    if args.json:
        print(json.dumps(r.as_dict()))
    else:
        print(f"closed loop, compiled: {r.compiled_us:.3f} µs/step (median of "
              f"{len(r.compiled_runs_us)} x {r.steps_compiled} steps; target ≤ {r.target_us} µs)")
        print(f"closed loop, numpy 2×2: {r.numpy_us:.1f} µs/step (median of "
              f"{len(r.numpy_runs_us)} x {r.steps_numpy} steps)")
        print(f"ratio numpy / compiled: {r.ratio:.0f}x;  60 s of the paper run: "
              f"{r.paper_run_s * 1e3:.1f} ms")
        if math.isfinite(r.mujoco_us):
            print(f"plant, through smrac run: ours {r.run_us:.2f} µs/step, MuJoCo {r.mujoco_us:.1f} µs/step "
                  f"({r.mujoco_us / r.run_us:.0f}x; MuJoCo is stepped from Python, one mj_step a step)")
    return 0


def _bench_controller_object(args: argparse.Namespace) -> int:
    from smrac.bench import CONTROLLER_ARMS, CONTROLLER_GOAL_US, CONTROLLER_REQUIRED_US, bench_controller_object

    arms = tuple(name.strip() for name in args.arms.split(",") if name.strip())
    unknown = [name for name in arms if name not in CONTROLLER_ARMS]
    if unknown or not arms:
        raise ConfigError("arms", args.arms, f"must be a comma list of {', '.join(CONTROLLER_ARMS)}")

    def progress(arm: str) -> None:
        if not args.json:
            print(f"timing {arm}: {args.calls} calls ...", file=sys.stderr, flush=True)

    r = bench_controller_object(arms, calls=args.calls, burners=args.burners, fifo=args.fifo, progress=progress)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"controller.update, {args.calls} calls per arm beside {args.burners} burner(s)"
          f"{' under SCHED_FIFO' if args.fifo else ''}; load {r['load_before']:.2f} before, "
          f"{r['load_after']:.2f} after ({r['cpus']} CPUs)")
    print(f"  {'arm':<11} {'median µs':>10} {'p99 µs':>8} {'p99.9 µs':>9} {'max µs':>9}")
    for arm in arms:
        f = r[arm]
        print(f"  {arm:<11} {f['median_us']:>10.2f} {f['p99_us']:>8.2f} {f['p999_us']:>9.2f} {f['max_us']:>9.1f}")
    if "panda" in r:
        print(f"  the Panda's p99.9: {r['panda']['p999_us']:.2f} µs; required ≤ {CONTROLLER_REQUIRED_US:g} µs: "
              f"{'yes' if r['required_ok'] else 'NO'}; goal ≤ {CONTROLLER_GOAL_US:g} µs: "
              f"{'yes' if r['goal_ok'] else 'no'}")
    return 0


def _bench_arm(args: argparse.Namespace) -> int:
    from smrac.bench import bench_arm
    from smrac.cli._flags import config_from_args

    config = config_from_args(argparse.Namespace(arm=args.arm, urdf=args.urdf, ee_frame=args.ee_frame,
                                                 x_d=args.x_d, limit=args.limit))
    r = bench_arm(config, repeats=args.repeats)
    if args.json:
        print(json.dumps(finite_json(r.as_dict()), allow_nan=False))
        return 0
    print(f"{r.arm} ({r.joints} joints, {r.axes} task axes), closed loop, compiled: {r.step_us:.2f} µs/step "
          f"(median of {r.repeats} x {r.steps} steps; required ≤ 50 µs, goal ≤ 10 µs)")
    if math.isfinite(r.pinocchio_us):
        print(f"pinocchio's crba + nonLinearEffects + computeFrameJacobian from Python, same states: "
              f"{r.pinocchio_us:.2f} µs/state; ratio ours / pinocchio {r.ratio:.2f} (goal ≤ 1.0)")
    else:
        print("pinocchio is not installed: no ratio (pip install 'smrac[test]')")
    return 0


def _bench_sweep(args: argparse.Namespace) -> int:
    from smrac.bench import bench_sweep
    from smrac.distributed import INSTALL

    r = bench_sweep(scenarios=args.scenarios, duration=args.duration, repeats=args.repeats,
                    dask_scenarios=args.dask_scenarios, dask_duration=args.dask_duration)
    if args.json:
        print(json.dumps(finite_json(r.as_dict()), allow_nan=False))
        return 0
    print(f"sweep: a batch of {r.scenarios} paper scenarios x {r.duration_s:g} s ({r.steps} scenario-steps), "
          f"median of {r.repeats}; load average {r.load_average:.2f} on {os.cpu_count()} cores")
    print(f"  1 thread:  {r.us_1_thread:.3f} µs per scenario-step per core (target ≤ {r.target_us:g})")
    print(f"  2 threads: {r.us_2_threads:.3f} µs per scenario-step per core (target ≤ {r.target_us:g})")
    print(f"  scaling 1 → 2 threads: {r.scaling:.2f}x (target ≥ {r.target_scaling:g}x); the 2 threads had "
          f"{r.cores_2_threads:.2f} cores (CPU time / wall time)")
    if r.dask_overhead_pct is None:
        print(f"  Dask: not installed ({INSTALL})")
        return 0
    print(f"  Dask overhead: {r.dask_overhead_pct:+.1f} % wall time (target ≤ {r.target_dask_pct:g} %): "
          f"{r.dask_s:.3f} s against {r.in_process_s:.3f} s")
    print(f"    the same sweep of {r.dask_scenarios} scenarios x {r.dask_duration_s:g} s in {r.chunks} chunks, "
          f"{r.dask}; not counted: the cluster's start-up "
          f"{r.dask_start_s:.1f} s, the workers' first load {r.dask_first_load_s:.1f} s")
    return 0
