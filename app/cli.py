"""The dashboard's half of the ``smrac`` command line: :func:`serve`.

The one parser lives in :mod:`smrac.cli` (``smrac dashboard`` and its flags);
it finds :func:`serve` through the ``smrac.faces`` entry point, so that the
library never imports this package. ``python -m app`` is ``smrac dashboard``.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import Any, cast

from smrac.cli import build_parser, format_summary, main
from smrac.config import SimConfig
from smrac.faces import install_sigterm, wait_for_stop

__all__ = ["build_parser", "main", "serve"]


def _say_when_compiled(loop: Any) -> None:
    """In the terminal: that the controller compiles (when it takes more than a moment) or only loads (a busy
    machine reading numba's cache), and when the loop runs."""
    from app.dashboard import compile_estimate

    def say(line: str) -> None:
        print(f"smrac dashboard: {line}", file=sys.stderr, flush=True)

    def watch() -> None:
        if not loop.compiling.wait(0.0) or _cleared(loop.compiling, 1.5):
            say("the loop runs (its controller was compiled before)")
            return
        while loop.compiling.is_set() and getattr(loop, "from_cache", False) is None:
            time.sleep(0.05)  # a load or a compile: known once numba has looked in its cache
        loading = bool(getattr(loop, "from_cache", False))
        say("loading the compiled controller (slow: the machine is busy); the page already answers" if loading
            else f"compiling the controller (first run on this machine, {compile_estimate(loop)}); the page "
                 "already answers")
        said = time.monotonic()
        while loop.compiling.is_set():
            time.sleep(0.2)
            if time.monotonic() - said >= 10.0 and loop.compile_started is not None:
                said = time.monotonic()
                say(f"{'loading' if loading else 'compiling'}, {time.perf_counter() - loop.compile_started:.0f} s "
                    "so far")
        say(f"{'loaded' if loading else 'compiled'} in {loop.compile_seconds:.0f} s; the loop runs")

    threading.Thread(target=watch, name="smrac-compile-watch", daemon=True).start()


def _cleared(event: threading.Event, timeout: float) -> bool:
    """Whether ``event`` is cleared within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not event.is_set():
            return True
        time.sleep(0.05)
    return not event.is_set()


def serve(args: argparse.Namespace, config: SimConfig) -> int:
    """Serve the dashboard for ``args.duration`` seconds, or until Ctrl-C / SIGTERM."""
    from app._robot import dashboard_arm
    from app._server import exposure_warning
    from app.dashboard import Dashboard
    from smrac.realtime import RealtimeLoop, Scenario

    warning = exposure_warning(args.host)
    if warning is not None:
        print(warning, file=sys.stderr)
    scenario = cast(Scenario, args.scenario or "drag")
    # warm=False: the page answers at once; a first run on a machine compiles in the loop's thread
    loop = RealtimeLoop(config, scenario=scenario, realtime=True, record=args.record, warm=False)
    arm = dashboard_arm(loop.system)
    if arm.terminal_line is not None:  # a plain shape drawn, or collision meshes: one line
        print(arm.terminal_line, file=sys.stderr)
    install_sigterm()
    dashboard = None
    try:
        dashboard = Dashboard(loop, arm, host=args.host, port=args.port,
                              allow_origins=tuple(args.allow_origin or ()))
        loop.start()
        dashboard.start()
        shown = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
        busy = "" if dashboard.port == args.port else f" (port {args.port} was busy)"
        print(f"SMRAC dashboard: http://{shown}:{dashboard.port}{busy}  (Ctrl-C stops)", flush=True)
        _say_when_compiled(loop)
        wait_for_stop(args.duration)  # None: until Ctrl-C or SIGTERM
    except KeyboardInterrupt:
        print("\nsmrac dashboard: stopping", file=sys.stderr)
    finally:
        if dashboard is not None:
            dashboard.stop()
        loop.stop()
    if args.duration is not None:
        print(format_summary(loop.summary(), scenario=scenario, controller=config.controller,
                             units=loop.system.arm.effort_units))
    return 0
