"""``smrac dashboard``: serve the live dashboard, or run its very loop headless.

Headless needs only :mod:`smrac.realtime`. Serving needs the viser page of the
``app`` package, which this library never imports: it is found through the
``smrac.faces`` entry point that the project declares (``dashboard =
app.cli:serve``), so the layers keep pointing one way.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
from importlib.metadata import entry_points
from typing import Any, cast

from smrac.cli._output import ProgressBar, fail, format_summary
from smrac.commands import SCENARIOS
from smrac.config import SimConfig
from smrac.errors import ConfigError, SmracError
from smrac.faces import install_sigterm, normalize_origin

__all__ = ["PROG", "add_dashboard_arguments", "cmd_dashboard"]

PROG = "smrac dashboard"
EXIT_FAILED = 1
FACES_GROUP = "smrac.faces"


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be an integer, got {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 1..65535, got {value}")
    return value


def _duration(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"duration must be a number of seconds, got {text!r}") from None
    if not 0.0 < value < math.inf:
        raise argparse.ArgumentTypeError(f"duration must be positive and finite, got {text}")
    return value


def _origin(text: str) -> str:
    try:
        return normalize_origin(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_dashboard_arguments(dash: argparse.ArgumentParser) -> None:
    dash.add_argument("--host", default="127.0.0.1",
                      help="interface to bind (default 127.0.0.1: this machine only)")
    dash.add_argument("--port", type=_port, default=8080, help="port (default 8080; the next free one if busy)")
    dash.add_argument("--record", metavar="FILE.csv",
                      help="write every physics step to FILE.csv (the smrac run schema)")
    dash.add_argument("--headless", action="store_true", help="run the loop without a server and print the summary")
    dash.add_argument("--duration", type=_duration, metavar="S",
                      help="sim seconds to run (required with --headless; otherwise serve until Ctrl-C)")
    dash.add_argument("--scenario", choices=SCENARIOS, default=None,
                      help="force source: drag (the hand only; default), paper (the paper's force; "
                           "default with --headless), off")
    dash.add_argument("--allow-origin", type=_origin, action="append", metavar="ORIGIN",
                      help="another web origin whose pages may open the dashboard (repeatable), "
                           "e.g. http://192.168.1.5:8080; by default only the dashboard's own page may")
    dash.add_argument("--fast", action="store_true",
                      help="with --headless: as fast as possible instead of real time")


def _check(args: argparse.Namespace) -> str | None:
    """Cross-option checks argparse cannot express; the message, or None."""
    import pathlib

    if args.fast and not args.headless:
        return "--fast needs --headless"
    if args.headless and args.duration is None:
        return "--headless needs --duration S"
    if args.record is not None:
        record = pathlib.Path(args.record)
        if record.is_dir():
            return f"--record = {args.record!r}: is a directory"
        parent = record.expanduser().absolute().parent
        if not parent.is_dir():
            return f"--record = {args.record!r}: directory {str(parent)!r} does not exist"
    if not args.headless:
        return _check_host(args.host)
    return None


def _check_host(host: str) -> str | None:
    """viser blocks forever on an address this machine does not have: try it first."""
    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as err:
        return f"--host = {host!r}: cannot be resolved ({err})"
    family, _, _, _, address = infos[0]
    try:
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.bind(address)
    except OSError as err:
        return f"--host = {host!r}: cannot be bound on this machine ({err.strerror})"
    return None


def cmd_dashboard(args: argparse.Namespace) -> int:
    """Run ``smrac dashboard``; ConfigError for a bad parameter."""
    from smrac.cli._flags import config_from_args
    from smrac.realtime import check_live_run
    from smrac.recorder import open_csv

    problem = _check(args)
    if problem is not None:
        return fail(problem, PROG)
    config = config_from_args(args)
    check_live_run(config.dt, args.duration)  # before a server starts, or a step is taken
    if args.record is not None:
        open_csv(args.record, "--record").close()  # really writable: /dev/full fails here, not mid-run
    if args.headless:
        return _headless(args, config)
    serve = _face("dashboard")
    return int(serve(args, config))


def _face(name: str) -> Any:
    for entry in entry_points(group=FACES_GROUP):
        if entry.name == name:
            return entry.load()
    raise SmracError(f"the {name} is not installed (pip install -e . in the source tree)")


def _headless(args: argparse.Namespace, config: SimConfig) -> int:
    from smrac.realtime import Scenario, run_headless

    scenario = cast(Scenario, args.scenario or "paper")
    install_sigterm()
    try:
        total = round(args.duration / config.dt)  # bounded: cmd_dashboard checked the live run
        progress = ProgressBar(total) if sys.stderr.isatty() else None
        summary = run_headless(config, args.duration, scenario=scenario,
                               realtime=not args.fast, record=args.record, progress=progress)
        if progress is not None:
            progress.close()
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except ConfigError:
        raise
    except SmracError as err:
        print(f"{PROG}: {err}", file=sys.stderr)
        return EXIT_FAILED
    from smrac.arm_models import arm_chain
    from smrac.robot.arms import effort_units

    print(format_summary(summary, scenario=scenario, controller=config.controller,
                         units=effort_units(arm_chain(config))))
    return 0
