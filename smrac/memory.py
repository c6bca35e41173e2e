"""How much memory this machine has free now: what a sweep checks its size against before it starts."""

from __future__ import annotations

__all__ = ["available_memory"]

_MEMINFO = "/proc/meminfo"


def available_memory() -> int:
    """The memory [bytes] the kernel says is available without swapping (``MemAvailable``); 0 where it does
    not say (not Linux, or no ``/proc``): then nothing is checked against it."""
    try:
        with open(_MEMINFO, encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0
