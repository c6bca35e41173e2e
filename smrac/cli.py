"""The ``smrac`` command line: ``run``, ``certify`` and ``bench`` (the dashboard adds ``dashboard``).

Bad input never shows a traceback: it prints one line naming the field and
value and exits with status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import sys
import time
from collections.abc import Sequence
from typing import Any, NoReturn

from smrac.errors import ConfigError, SimulationError, SmracError

__all__ = [
    "ProgressBar",
    "add_config_arguments",
    "build_parser",
    "config_from_args",
    "dispatch",
    "format_summary",
    "main",
    "summary_json",
]

EXIT_USAGE = 2
EXIT_FAILED = 1


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _number(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


def add_config_arguments(p: argparse.ArgumentParser) -> None:
    """The parameter flags shared by every subcommand that builds a SimConfig."""
    g = p.add_argument_group("parameters (override --config)")
    g.add_argument("--config", metavar="FILE.toml", help="any SimConfig field, as TOML")
    g.add_argument("--gamma1", type=_number, help="Γ1 = γ1·I, compliant region (200)")
    g.add_argument("--gamma2", type=_number, help="Γ2 = γ2·I, stiff region (1000)")
    g.add_argument("--phi", type=_number, help="switching margin φ (0.002)")
    g.add_argument("--limit", type=_number, help="safety limit L [m] (1)")
    g.add_argument("--velocity-gain", type=_number,
                   help="c of the surface |Δ_m1 + c Δ_m2| = (1−φ)L [s] (0)")
    g.add_argument("--kp", type=_number, help="K_p [1/s²] (400)")
    g.add_argument("--kd", type=_number, help="K_d [1/s] (40)")
    g.add_argument("--dt", type=_number, help="step [s] (0.001)")
    g.add_argument("--plane", choices=("horizontal", "vertical"), help="gravity (horizontal: G = 0)")
    g.add_argument("--urdf", help="the arm's URDF (urdf/two_link.urdf)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="smrac", description="Switched model reference admittance control.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="simulate a scenario offline and summarise it")
    run.add_argument("--scenario", choices=("paper", "constant", "replay", "off"), default="paper",
                     help="paper: F = (7.5 sin 0.5t, 7.5 cos 0.5t) N; constant: --force from "
                          "--step-time on; replay: the hand of --hand-from through the spring")
    run.add_argument("--duration", type=_number,
                     help="simulated time [s] (60; replay: the recording's length)")
    run.add_argument("--force", type=_number, nargs=2, metavar=("FX", "FY"),
                     help="constant force [N] (scenario constant)")
    run.add_argument("--step-time", type=_number, help="when the constant force starts [s]")
    run.add_argument("--hand-from", metavar="FILE.csv", help="recorded hand (scenario replay)")
    run.add_argument("--out", metavar="FILE.csv", help="write every step as CSV")
    run.add_argument("--figures", metavar="DIR", help="write the paper's four figures as PNG")
    run.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    add_config_arguments(run)

    cert = sub.add_parser("certify", help="check the models and P; solve for a CQLF with cvxpy")
    cert.add_argument("--json", action="store_true")
    add_config_arguments(cert)

    bench = sub.add_parser("bench", help="µs per step of the closed loop, compiled vs numpy")
    bench.add_argument("--json", action="store_true")
    bench.add_argument("--repeats", type=int, default=5)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    return dispatch(args)


def dispatch(args: argparse.Namespace) -> int:
    """Run a parsed smrac subcommand, turning user errors into one line and status 2."""
    try:
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "certify":
            return _cmd_certify(args)
        if args.command == "bench":
            return _cmd_bench(args)
        raise ConfigError("command", args.command, "is not a smrac command")
    except ConfigError as exc:
        return fail(str(exc))
    except SimulationError as exc:
        print(f"smrac: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except SmracError as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        print("smrac: interrupted", file=sys.stderr)
        return 130


def fail(message: str) -> int:
    print(f"smrac: error: {message}", file=sys.stderr)
    return EXIT_USAGE


# --- configuration ---------------------------------------------------------

_FLAG_FIELDS = {"gamma1": "gamma1", "gamma2": "gamma2", "phi": "phi", "limit": "limit",
                "velocity_gain": "velocity_gain", "kp": "kp", "kd": "kd", "dt": "dt",
                "plane": "plane", "urdf": "urdf"}


def config_from_args(args: argparse.Namespace, **extra: Any) -> Any:
    """A SimConfig from --config TOML, then the flags, then ``extra``."""
    from smrac.config import SimConfig

    values: dict[str, Any] = {}
    if getattr(args, "config", None):
        values.update(load_toml(args.config))
    for flag, field in _FLAG_FIELDS.items():
        value = getattr(args, flag, None)
        if value is not None:
            values[field] = value
    values.update(extra)
    try:
        return SimConfig(**values)
    except TypeError as exc:  # a wrongly typed TOML value deep in a field
        raise ConfigError("config", getattr(args, "config", None), str(exc)) from exc


def load_toml(path: str) -> dict[str, Any]:
    """SimConfig fields from a TOML file; lists become tuples, [[partition]] becomes cells."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    from smrac.config import SimConfig
    from smrac.reference import Cell, Partition

    file = pathlib.Path(path)
    if not file.is_file():
        raise ConfigError("config", path, "no such file")
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError("config", path, f"is not valid TOML ({exc})") from exc
    fields = {f.name for f in dataclasses.fields(SimConfig)}
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(f"config key {key!r}", value, f"is not a parameter (see {path})")
        if key == "partition":
            try:
                cells = tuple(Cell(rows=_tuples(c["rows"]), strict=tuple(c["strict"]),
                                   model=int(c["model"])) for c in value)
            except (KeyError, TypeError, ValueError) as exc:
                raise ConfigError("partition", value,
                                  "each [[partition]] needs rows, strict and model") from exc
            out[key] = Partition(cells=cells)
        else:
            out[key] = _tuples(value)
    return out


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


# --- run ---------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace) -> int:
    from smrac.sim import read_hand_csv, run, write_csv
    from smrac.system import build

    extra: dict[str, Any] = {}
    scenario = args.scenario
    extra["force"] = {"paper": "paper", "constant": "constant"}.get(scenario, "off")
    if args.force is not None:
        extra["constant_force"] = tuple(args.force)
    if args.step_time is not None:
        extra["step_time"] = args.step_time
    if args.duration is not None:
        extra["duration"] = args.duration
    if scenario == "replay" and not args.hand_from:
        raise ConfigError("hand-from", None, "scenario replay needs --hand-from FILE.csv")
    if scenario != "replay" and args.hand_from:
        raise ConfigError("hand-from", args.hand_from, "is only used with --scenario replay")
    _check_output_paths(args.out, args.figures)
    config = config_from_args(args, **extra)
    hands = None
    if scenario == "replay":
        n = round(config.duration / config.dt) if args.duration is not None else None
        hands = read_hand_csv(args.hand_from, config.dt, n)
        if args.duration is None:
            config = dataclasses.replace(config, duration=hands.shape[0] * config.dt)
    system = build(config)
    progress = None if args.json or not sys.stderr.isatty() else ProgressBar(system.n_steps)
    result = run(system, hands=hands, progress=progress, raise_on_failure=False)
    if progress is not None:
        progress.close()
    if args.out:
        write_csv(args.out, result.log)
    if args.figures:
        from smrac.figures import write_figures

        write_figures(result, args.figures)
    if args.json:
        print(summary_json(result.summary, scenario=scenario, P_source=system.P_source))
    else:
        print(format_summary(result.summary, scenario=scenario))
        if args.out:
            print(f"  wrote {args.out} ({result.log.shape[0]} rows)")
        if args.figures:
            print(f"  wrote 4 figures to {args.figures}/")
    return 0 if result.summary.status == "ok" else EXIT_FAILED


def _check_output_paths(out: str | None, figures: str | None) -> None:
    """Refuse unwritable outputs before a long run, not after it."""
    if out is not None:
        path = pathlib.Path(out)
        if path.is_dir():
            raise ConfigError("out", out, "is a directory; give a file name")
        if not path.parent.is_dir():
            raise ConfigError("out", out, f"its folder {str(path.parent)!r} does not exist")
    if figures is not None and pathlib.Path(figures).exists() and not pathlib.Path(figures).is_dir():
        raise ConfigError("figures", figures, "exists and is not a directory")


class ProgressBar:
    """A one-line progress bar on stderr (only when it is a terminal)."""

    def __init__(self, total: int) -> None:
        self.total = max(total, 1)
        self.start = time.perf_counter()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        if time.perf_counter() - self.start < 0.5 and done < total:
            return  # short runs show nothing
        frac = done / self.total
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r  [{bar:<30}] {100 * frac:5.1f}%  {done}/{self.total} steps")
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")


def format_summary(summary: Any, scenario: str = "") -> str:
    """The run summary as a short table for a person."""
    s = summary
    lines = [
        f"SMRAC {scenario + ' ' if scenario else ''}run: {s.sim_time:.3f} s simulated in "
        f"{s.wall_time:.3f} s (real-time factor {s.realtime_factor:.3g}), {s.steps} steps",
        f"  {'axis':<5}{'max|Δ_1| [m]':>14}{'max|Δ_m1| [m]':>15}{'L [m]':>8}"
        f"{'(1−φ)L [m]':>12}{'switches':>10}",
    ]
    for a, ax in enumerate("xy"):
        lines.append(f"  {ax:<5}{s.max_abs_d1[a]:>14.4f}{s.max_abs_dm1[a]:>15.4f}{s.limit:>8.3f}"
                     f"{s.threshold:>12.4f}{s.switches[a]:>10d}")
    if s.violation > 0:
        lines.append(f"  largest boundary violation: {s.violation * 1e3:.2f} mm "
                     f"(|Δ_1{s.violation_axis}| beyond L; the admittance output left the safe box)")
    else:
        lines.append("  largest boundary violation: none (|Δ_1| stayed within L)")
    lines += [
        f"  reference model beyond the threshold: {s.ref_violation * 1e3:.2f} mm",
        f"  end-effector beyond the safety box:  {s.ee_violation * 1e3:.2f} mm",
        f"  max tracking error |x_r − x|: {s.max_tracking_error * 1e3:.3f} mm",
        f"  max |τ|: {s.max_abs_tau[0]:.2f}, {s.max_abs_tau[1]:.2f} N·m;  "
        f"max |F_ext|: {s.max_abs_force:.2f} N",
        f"  status: {s.status}",
    ]
    return "\n".join(lines)


def summary_json(summary: Any, **extra: Any) -> str:
    """The run summary as one JSON object."""
    data = summary.as_dict()
    data.update(extra)
    return json.dumps(data, allow_nan=False, default=_json_default)


def _json_default(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(type(value).__name__)


# --- certify and bench -------------------------------------------------------


def _cmd_certify(args: argparse.Namespace) -> int:
    import numpy as np

    from smrac import cqlf
    from smrac.reference import as_matrix
    from smrac.system import lyapunov_matrix

    config = config_from_args(args)
    models = [as_matrix(A, f"models[{i}]") for i, A in enumerate(config.models)]
    hurwitz = [bool(np.all(np.linalg.eigvals(A).real < 0)) for A in models]
    used, source = lyapunov_matrix(config)  # exactly the P a run would use
    solved = used if source == "cvxpy" else cqlf.solve(models, config.Q_matrices())
    data = {
        "feasible": bool(used.feasible),
        "P": used.P.tolist(),
        "P_source": source,
        "max_eig": list(used.max_eig),
        "hurwitz": hurwitz,
        "checked": used.as_dict(),
        "solved": solved.as_dict(),
    }
    if args.json:
        print(json.dumps(data, allow_nan=False, default=_json_default))
    else:
        print(f"models: {len(models)}, Hurwitz: {', '.join(map(str, hurwitz))}")
        print(f"P ({source}): {used.message}")
        print(f"cvxpy: {solved.message}")
        verdict = "a run would use" if used.feasible else "fails; a run would refuse"
        print(f"P ({verdict}): {np.array2string(used.P, precision=4)}")
    return 0 if used.feasible else EXIT_FAILED


def _cmd_bench(args: argparse.Namespace) -> int:
    from smrac.bench import bench

    if args.repeats < 1:
        raise ConfigError("repeats", args.repeats, "must be >= 1")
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
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
