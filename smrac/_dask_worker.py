"""Preloaded into each worker of the local cluster that :func:`smrac.distributed.local_cluster` starts.

A terminal's Ctrl-C reaches the whole process group, the workers too. They leave it
to the process that started them, which stops the sweep and closes them; without
this each worker would also print its own KeyboardInterrupt traceback.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """Dask's preload hook: ignore SIGINT in this worker process (signals are set in the main thread only)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
