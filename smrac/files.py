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


def write_atomically(path: str | pathlib.Path, write: Callable[[pathlib.Path], object], mode: int = 0o666) -> None:
    """Call ``write`` on a new file beside ``path``, then rename it onto ``path``.

    The temporary file is created first, exclusively and without following a link (``mode``, less the umask),
    so that ``write`` writes into a regular file of its own even where something else had taken its name; the
    name holds the process and the thread, so that two writers of one path never share it. It is removed if
    ``write`` or the rename fails, and the error propagates. A link at ``path`` is replaced, not followed
    (resolve it first to replace its file).
    """
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{threading.get_ident()}")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    try:
        try:
            fd = os.open(tmp, flags, mode)
        except FileExistsError:  # left by a writer of this process and thread that died: not ours to trust
            tmp.unlink()
            fd = os.open(tmp, flags, mode)
        os.close(fd)
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
