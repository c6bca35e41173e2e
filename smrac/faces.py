"""What both faces of the live loop share, the command line (``smrac dashboard``) and the dashboard
(``app``): the web origins a served page accepts, and SIGTERM that stops a loop as Ctrl-C does.

It is public so that ``app`` need not reach into :mod:`smrac.cli`'s private modules; like the rest of
the library it imports neither viser nor ``app``.
"""

from __future__ import annotations

import signal
import threading
import urllib.parse

__all__ = ["install_sigterm", "normalize_origin"]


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
