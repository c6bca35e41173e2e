"""The ``smrac`` command line, one parser for every subcommand: ``run``, ``certify``, ``compare``, ``sweep``,
``worst``, ``bench``, ``dashboard``, ``franka``, ``franka-sim``, ``identify``.

Both entry points, the ``smrac`` script and ``python -m smrac``, call :func:`main`
(and ``python -m app`` is ``smrac dashboard``). Bad input never shows a
traceback: it prints one line naming the field and value and exits with status 2.
A Dask cluster that fails under a sweep (its scheduler lost, a chunk given up) is
one line too, with status 3: rerun with ``--resume``.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from smrac.cli._axes import parse_grid, parse_random
from smrac.cli._commands import EXIT_FAILED, cmd_bench, cmd_certify, cmd_run
from smrac.cli._compare import add_compare_arguments, cmd_compare
from smrac.cli._dashboard import PROG as DASHBOARD_PROG
from smrac.cli._dashboard import add_dashboard_arguments, cmd_dashboard
from smrac.cli._flags import add_config_arguments, add_field_arguments, config_from_args, load_toml, number
from smrac.cli._franka import add_franka_arguments, cmd_franka
from smrac.cli._franka_sim import add_franka_sim_arguments, cmd_franka_sim
from smrac.cli._identify import add_identify_arguments, cmd_identify
from smrac.cli._output import EXIT_CLUSTER, EXIT_USAGE, ProgressBar, fail, format_summary, summary_json
from smrac.cli._sweep import add_sweep_arguments, cmd_sweep
from smrac.cli._worst import add_worst_arguments, cmd_worst
from smrac.errors import ClusterError, ConfigError, SimulationError, SmracError
from smrac.robot.catalog import ARMS

__all__ = [
    "EXIT_CLUSTER",
    "EXIT_FAILED",
    "EXIT_USAGE",
    "ProgressBar",
    "add_config_arguments",
    "build_parser",
    "config_from_args",
    "dispatch",
    "fail",
    "format_summary",
    "load_toml",
    "main",
    "parse_grid",
    "parse_random",
    "summary_json",
]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The one parser of the ``smrac`` command."""
    parser = _Parser(prog="smrac", description="Switched model reference admittance control.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="simulate a scenario offline and summarise it")
    run.add_argument("--scenario", choices=("paper", "constant", "replay", "off"), default="paper",
                     help="paper: F = (7.5 sin 0.5t, 7.5 cos 0.5t) N; constant: --force from "
                          "--step-time on; replay: the hand of --hand-from through the spring")
    run.add_argument("--duration", type=number,
                     help="simulated time [s] (60; replay: the recording's length)")
    run.add_argument("--force", type=number, nargs=2, metavar=("FX", "FY"),
                     help="constant force [N] (scenario constant)")
    run.add_argument("--step-time", type=number, help="when the constant force starts [s]")
    run.add_argument("--hand-from", metavar="FILE.csv", help="recorded hand (scenario replay)")
    run.add_argument("--force-from", metavar="FILE.csv",
                     help="a human force: columns t, f_x, f_y [s, N], t from 0 strictly increasing, each "
                          "sample held until the next, saturated at F_max; the force is zero after the last "
                          "row, so the last row must be zero, at the time the push ends (with the default "
                          "scenario; duration: the file's last t)")
    run.add_argument("--out", metavar="FILE.csv", help="write every step as CSV")
    run.add_argument("--figures", metavar="DIR", help="write the paper's four figures as PNG")
    run.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    add_config_arguments(run)

    cert = sub.add_parser("certify", help="check the models and P; solve for a CQLF with cvxpy")
    cert.add_argument("--json", action="store_true")
    cert.add_argument("--details", action="store_true",
                      help="list every assumption the guarantee rests on, what is sampled and what a run checks")
    add_config_arguments(cert)

    comp = sub.add_parser("compare", help="every controller on one battery of human inputs, side by side")
    add_compare_arguments(comp)
    add_config_arguments(comp)

    sweep = sub.add_parser("sweep", help="a grid or a random sample of scenarios: a table of figures and safety maps")
    add_sweep_arguments(sweep)
    add_config_arguments(sweep, skip=("controller",))

    worst = sub.add_parser("worst", help="search for the human force, |F| <= F_max, that pushes the arm furthest out")
    add_worst_arguments(worst)
    add_config_arguments(worst)

    bench = sub.add_parser("bench", help="µs per step of the closed loop, compiled vs numpy (--sweep: of a sweep)")
    bench.add_argument("--json", action="store_true")
    bench.add_argument("--repeats", type=int, default=5)
    bench.add_argument("--arm", default=None, help=f"time this arm's closed loop ({', '.join(ARMS)}) beside "
                                                   "pinocchio's dynamics terms on the same states")
    bench.add_argument("--urdf", default=None, help="time the arm of this URDF (with --ee-frame)")
    bench.add_argument("--ee-frame", dest="ee_frame", default=None, help="the URDF's end-effector link")
    add_field_arguments(bench, ("x_d", "limit"))  # an arm whose reach is not the two-link's needs its own box
    bench.add_argument("--sweep", action="store_true",
                       help="instead: µs per scenario-step per core of a batch on 1 and 2 threads, the scaling, "
                            "and a local Dask cluster's overhead (with Dask installed)")
    bench.add_argument("--scenarios", type=int, default=1000, help="scenarios of the batch, with --sweep (1000)")
    bench.add_argument("--duration", type=number, default=2.0,
                       help="simulated time of each scenario [s], with --sweep (2)")
    bench.add_argument("--dask-scenarios", type=int, default=200,
                       help="scenarios of the sweep the Dask comparison runs, with --sweep (200)")
    bench.add_argument("--dask-duration", type=number, default=20.0,
                       help="simulated time of each of its scenarios [s], with --sweep (20)")
    bench.add_argument("--controller-object", action="store_true",
                       help="instead: the latency of the controller object's update per arm beside a CPU burner "
                            "(median, p99, p99.9, max), the Panda's p99.9 against 100 µs required, 20 µs goal")
    bench.add_argument("--calls", type=int, default=1_000_000, help="calls per arm, with --controller-object (10⁶)")
    bench.add_argument("--burners", type=int, default=1, help="spinning processes beside it (1)")
    bench.add_argument("--arms", default="two_link,three_link,panda", help="the arms, a comma list")
    bench.add_argument("--fifo", action="store_true", help="time under SCHED_FIFO (root), as a robot's loop runs")

    dash = sub.add_parser(
        "dashboard", help="live browser dashboard (--headless: the same loop without a server)",
        description="Serve the live SMRAC dashboard on http://127.0.0.1:8080, or run its loop headless.")
    add_dashboard_arguments(dash)
    add_config_arguments(dash)

    franka = sub.add_parser("franka", help="any controller on a Franka arm (or franka-sim) through pylibfranka")
    add_franka_arguments(franka)
    franka_sim = sub.add_parser("franka-sim", help="a simulated Franka you can push, on 127.0.0.1 (franka-sim)",
                                description="franka-sim serving the arm made from its URDF on 127.0.0.1:1337, "
                                            "pushed by --force-from, optionally not the controller's model; "
                                            "then: smrac franka --robot 127.0.0.1 --ignore-realtime")
    add_franka_sim_arguments(franka_sim)
    identify = sub.add_parser("identify", help="the payload a run's log shows (mass, centre of mass), as tool flags",
                              description="Least squares of the payload's mass and centre of mass over a run's "
                                          "log, against the model the PARAMETERS describe.")
    add_identify_arguments(identify)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``smrac`` and ``python -m smrac``; returns the exit status."""
    try:
        args = build_parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    except SystemExit as exit_:  # argparse has printed help, or a one-line error
        return exit_.code if isinstance(exit_.code, int) else EXIT_USAGE
    return dispatch(args)


_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "run": cmd_run, "certify": cmd_certify, "compare": cmd_compare, "sweep": cmd_sweep, "worst": cmd_worst,
    "bench": cmd_bench, "dashboard": cmd_dashboard, "franka": cmd_franka,
    "franka-sim": cmd_franka_sim, "identify": cmd_identify,
}


def dispatch(args: argparse.Namespace) -> int:
    """Run a parsed subcommand, turning user errors into one line and status 2 (a failed Dask cluster: 3)."""
    prog = DASHBOARD_PROG if args.command == "dashboard" else "smrac"
    try:
        command = _COMMANDS.get(args.command)
        if command is not None:
            return command(args)
        raise ConfigError("command", args.command, "is not a smrac command")
    except ConfigError as exc:
        return fail(str(exc), prog)
    except SimulationError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except ClusterError as exc:  # not a usage error: the same command, with --resume, completes it
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_CLUSTER
    except SmracError as exc:
        return fail(str(exc), prog)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout closed early (`smrac sweep --help | head`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so that the exit's flush is quiet
        return 141
