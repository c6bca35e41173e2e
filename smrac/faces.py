"""What both faces of the live loop share, the command line (``smrac dashboard``) and the dashboard
(``app``): the web origins a served page accepts, and SIGTERM that stops a loop as Ctrl-C does.

It is public so that ``app`` need not reach into :mod:`smrac.cli`'s private modules; like the rest of
the library it imports neither viser nor ``app``.
"""

from __future__ import annotations

import signal
import threading
import time
import urllib.parse

__all__ = ["install_sigterm", "normalize_origin", "wait_for_stop"]

#: [s] the longest a stop signal waits for the main thread to notice it
STOP_POLL_S = 0.1


def normalize_origin(origin: str) -> str:
    """``origin`` as browsers send it (``scheme://host[:port]``, lower case); ``ValueError`` if it is not one."""
    parts = urllib.parse.urlsplit(origin.strip().rstrip("/").lower())
    if parts.scheme not in ("http", "https") or not parts.netloc or parts.path or parts.query or parts.fragment:
        raise ValueError(f"not an origin (scheme://host[:port]): {origin!r}")
    return f"{parts.scheme}://{parts.netloc}"


def install_sigterm() -> None:
    """SIGTERM unwinds like Ctrl-C (KeyboardInterrupt), so every ``finally`` runs."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, signal.default_int_handler)


def wait_for_stop(seconds: float | None) -> None:
    """Block for ``seconds`` (None: until Ctrl-C or SIGTERM raises KeyboardInterrupt), in waits of
    STOP_POLL_S. One long wait is not enough: the kernel may hand a process's signal to any of its
    threads, and Python raises KeyboardInterrupt only when the main thread next runs, which a thread
    blocked on a lock never does (tests/test_app_cli.py sends the signal to another thread)."""
    end = None if seconds is None else time.monotonic() + seconds
    while True:
        left = STOP_POLL_S if end is None else min(STOP_POLL_S, end - time.monotonic())
        if left <= 0.0:
            return
        time.sleep(left)
