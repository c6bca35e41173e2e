"""The ``smrac`` command: ``smrac.cli``'s subcommands plus ``dashboard``.

``smrac dashboard`` (also ``python -m app``) serves the live dashboard on
http://127.0.0.1:8080; ``--headless`` runs the very same loop without a
server and prints the summary of ``smrac run``. Every other subcommand is
handed to ``smrac.cli`` unchanged.
"""

from __future__ import annotations

import argparse
import signal
import socket
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

from smrac import cli as smrac_cli
from smrac.errors import ConfigError, SmracError
from smrac.realtime import SCENARIOS

EXIT_USAGE = 2
EXIT_FAILED = 1


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    raise RuntimeError("smrac.cli.build_parser() has no subcommands")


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
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"duration must be positive and finite, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """``smrac.cli.build_parser()`` with the ``dashboard`` subcommand added.

    The subparser inherits smrac's parser class, whose errors are one line
    with exit status 2.
    """
    parser = smrac_cli.build_parser()
    dash = _subparsers(parser).add_parser(
        "dashboard",
        help="live browser dashboard (--headless: the same loop without a server)",
        description="Serve the live SMRAC dashboard on http://127.0.0.1:8080, or run its loop headless.",
    )
    dash.set_defaults(_dashboard=True)
    dash.add_argument("--host", default="127.0.0.1",
                      help="interface to bind (default 127.0.0.1: this machine only)")
    dash.add_argument("--port", type=_port, default=8080, help="port (default 8080; the next free one if busy)")
    dash.add_argument("--record", type=Path, metavar="FILE.csv",
                      help="write every physics step to FILE.csv (the smrac run schema)")
    dash.add_argument("--headless", action="store_true", help="run the loop without a server and print the summary")
    dash.add_argument("--duration", type=_duration, metavar="S",
                      help="sim seconds to run (required with --headless; otherwise serve until Ctrl-C)")
    dash.add_argument("--scenario", choices=SCENARIOS, default=None,
                      help="force source: drag (the hand only; default), paper (the paper's force; "
                           "default with --headless), off")
    dash.add_argument("--fast", action="store_true",
                      help="with --headless: as fast as possible instead of real time")
    smrac_cli.add_config_arguments(dash)
    return parser


def _check(args: argparse.Namespace) -> str | None:
    """Cross-option checks argparse cannot express; the message, or None."""
    if args.fast and not args.headless:
        return "--fast needs --headless"
    if args.headless and args.duration is None:
        return "--headless needs --duration S"
    if args.record is not None:
        if args.record.is_dir():
            return f"--record = {str(args.record)!r}: is a directory"
        parent = args.record.expanduser().absolute().parent
        if not parent.is_dir():
            return f"--record = {str(args.record)!r}: directory {str(parent)!r} does not exist"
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


def _fail(message: str) -> int:
    print(f"smrac dashboard: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``smrac`` console script. Returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse has printed help, or a one-line error
        return exit_.code if isinstance(exit_.code, int) else EXIT_USAGE
    if not getattr(args, "_dashboard", False):
        return int(smrac_cli.dispatch(args))
    problem = _check(args)
    if problem is not None:
        return _fail(problem)
    try:
        config = smrac_cli.config_from_args(args)
        if args.headless:
            return _headless(args, config)
        return _serve(args, config)
    except ConfigError as err:
        return _fail(str(err))


def _install_sigterm() -> None:
    """SIGTERM unwinds like Ctrl-C (KeyboardInterrupt), so every ``finally`` runs."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, signal.default_int_handler)


def _headless(args: argparse.Namespace, config: Any) -> int:
    from smrac.realtime import Scenario, run_headless

    scenario = cast(Scenario, args.scenario or "paper")
    _install_sigterm()
    try:
        total = int(round(args.duration / config.dt))
        progress = smrac_cli.ProgressBar(total) if sys.stderr.isatty() else None
        summary = run_headless(config, args.duration, scenario=scenario,
                               realtime=not args.fast, record=args.record, progress=progress)
        if progress is not None:
            progress.close()
    except KeyboardInterrupt:
        print("smrac dashboard: interrupted", file=sys.stderr)
        return 130
    except ConfigError:
        raise
    except SmracError as err:
        print(f"smrac dashboard: {err}", file=sys.stderr)
        return EXIT_FAILED
    print(smrac_cli.format_summary(summary, scenario=scenario))
    return 0


def _serve(args: argparse.Namespace, config: Any) -> int:
    from app._server import exposure_warning
    from app.dashboard import Dashboard
    from smrac.realtime import RealtimeLoop, Scenario
    from smrac.urdf import DEFAULT_URDF

    warning = exposure_warning(args.host)
    if warning is not None:
        print(warning, file=sys.stderr)
    scenario = cast(Scenario, args.scenario or "drag")
    loop = RealtimeLoop(config, scenario=scenario, realtime=True, record=args.record)
    urdf = Path(config.urdf) if config.urdf else DEFAULT_URDF
    _install_sigterm()
    dashboard = None
    try:
        dashboard = Dashboard(loop, urdf, host=args.host, port=args.port)
        loop.start()
        dashboard.start()
        shown = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
        busy = "" if dashboard.port == args.port else f" (port {args.port} was busy)"
        print(f"SMRAC dashboard: http://{shown}:{dashboard.port}{busy}  (Ctrl-C stops)", flush=True)
        threading.Event().wait(timeout=args.duration)  # None: until Ctrl-C or SIGTERM
    except KeyboardInterrupt:
        print("\nsmrac dashboard: stopping", file=sys.stderr)
    finally:
        if dashboard is not None:
            dashboard.stop()
        loop.stop()
    if args.duration is not None:
        print(smrac_cli.format_summary(loop.summary(), scenario=scenario))
    return 0
