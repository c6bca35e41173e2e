"""A file written whole or not at all.

:func:`write_atomically` writes beside the target and renames onto it, so that a write that fails (a full
disk, an interrupt, a bad value half-way) leaves an earlier file as it was. The sweep's parts and table, the
force CSVs and the result cache write through it.
"""

from __future__ import annotations

import os
import pathlib
import threading
from collections.abc import Callable

__all__ = ["write_atomically"]


def write_atomically(path: str | pathlib.Path, write: Callable[[pathlib.Path], object]) -> None:
    """Call ``write`` on a temporary file beside ``path``, then rename it onto ``path``.

    The temporary name holds the process and the thread, so that two writers of one path never share it; it is
    removed if ``write`` or the rename fails, and the error propagates. A link at ``path`` is replaced, not
    followed (resolve it first to replace its file).
    """
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{threading.get_ident()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
