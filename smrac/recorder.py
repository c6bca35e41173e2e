"""The live loop's CSV recording: every step in the ``smrac run`` schema, flushed often, one file per reset.

A restart from rest that is not a Reset (a switch to a controller of another model
family) continues the same file: its clock goes on from the last row written, so
that the file's times still increase and it still replays.

An output that cannot be written is found when the file is opened, not at the
end: :func:`open_csv` writes and flushes the header at once (so ``/dev/full``,
a read-only or a missing place fail there, as a ConfigError). A write that
fails later (the disk filled up) stops the recording with one SmracError and
leaves the file with the complete rows that reached it, so it still replays.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import stat
import time
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from smrac.csv_log import write_csv
from smrac.errors import ConfigError, SmracError
from smrac.layout import CSV_COLUMNS, PLANAR_TWO_LINK, Layout

__all__ = ["FLUSH_EVERY", "CsvRecorder", "keep_whole_rows", "open_csv"]

FLUSH_EVERY = 0.5  # [s] the file is flushed at least this often (a crash loses < 1 s)
_TAIL = 1 << 16  # [bytes] read back from the end of a failed file to find its last whole row
_T = CSV_COLUMNS.index("t")


def open_csv(path: str | pathlib.Path, field: str = "record", layout: Layout = PLANAR_TWO_LINK) -> TextIO:
    """Open ``path`` for writing with the CSV header written and flushed: the file is known to be writable.

    Raises:
        ConfigError: naming ``field`` and the path, when it cannot be opened or written.
    """
    fh: TextIO | None = None
    try:
        fh = open(path, "w", encoding="ascii", newline="\n")  # noqa: SIM115 (the caller closes it)
        fh.write(",".join(layout.CSV_COLUMNS) + "\n")
        fh.flush()
    except OSError as err:
        if fh is not None:
            keep_whole_rows(fh)
        raise ConfigError(field, str(path), f"cannot be written ({_reason(err)})") from err
    return fh


class CsvRecorder:
    """Append log rows to ``path``; after a reset continue in ``STEM-2.SUFFIX``, ``STEM-3``, ...

    Each file starts at t = 0 with its own header, so every file replays on its own.
    ``files`` lists the paths written, in order. Not thread-safe: one writer.
    ``field`` names the output in error messages (``record``, ``out``).
    """

    def __init__(self, path: str | pathlib.Path, field: str = "record", layout: Layout = PLANAR_TWO_LINK) -> None:
        self.path = pathlib.Path(path)
        self.field = field
        self.layout = layout
        self.files: list[pathlib.Path] = []
        self._file: TextIO | None = None
        self._last_flush = 0.0
        self._shift = 0.0  # [s] added to the rows' t: the file's clock, continued over restarts (carry_on)
        self._t_last: float | None = None  # the t of the current file's last row written (shifted)

    @property
    def is_open(self) -> bool:
        return self._file is not None

    def open(self) -> None:
        """Start the first file (idempotent); ConfigError if it cannot be written."""
        if self._file is None and not self.files:
            self._open(self.path)

    def write(self, rows: NDArray[np.float64] | None) -> None:
        """Append rows (n, ≥ len(CSV_COLUMNS)); flush when FLUSH_EVERY has passed. None only flushes.

        Raises:
            SmracError: the write failed (e.g. the disk is full). The file is
                closed, cut back to its last complete row, and nothing more is
                written until :meth:`rotate`.
        """
        if self._file is None:
            return
        try:
            if rows is not None and rows.shape[0]:
                if self._shift:
                    rows = rows.copy()
                    rows[:, _T] += self._shift
                write_csv(self._file, rows, header=False, layout=self.layout)
                self._t_last = float(rows[-1, _T])
            now = time.perf_counter()
            if now - self._last_flush >= FLUSH_EVERY:
                self._file.flush()
                self._last_flush = now
        except OSError as err:
            self._fail(err)

    def rotate(self) -> None:
        """Close the current file and continue in the next one (after a reset), even after a failed write."""
        if not self.files:
            return
        self.close()
        p = self.path
        self._open(p.with_name(f"{p.stem}-{len(self.files) + 1}{p.suffix}"))

    def carry_on(self, dt: float) -> None:
        """The loop restarted from t = 0 without a Reset (a controller switch): keep writing this file,
        its clock going on, so that the next row (the loop's t = 0) is written at the last row's t + ``dt``."""
        if self._t_last is not None:
            self._shift = self._t_last + dt

    def close(self) -> None:
        """Flush and close; SmracError (rows up to the last whole one kept) if the last flush fails."""
        if self._file is None:
            return
        try:
            self._file.flush()
            self._file.close()
        except OSError as err:
            self._fail(err)
        self._file = None

    def _open(self, path: pathlib.Path) -> None:
        self._shift, self._t_last = 0.0, None
        self._file = open_csv(path, self.field, self.layout)
        self._last_flush = time.perf_counter()
        self.files.append(path)

    def _fail(self, err: OSError) -> None:
        fh, self._file = self._file, None
        assert fh is not None
        path = self.files[-1] if self.files else self.path
        keep_whole_rows(fh)
        raise SmracError(f"{self.field} = {str(path)!r}: writing failed ({_reason(err)}); "
                         "the rows written before it are kept") from err


def keep_whole_rows(fh: TextIO) -> None:
    """Close ``fh`` after a failed write, and cut its file back to the end of its last complete line.

    Whatever of the buffer reached the disk is a prefix of what was meant; a
    partial last row would make the file unreadable as CSV. Only a regular
    file is cut; a device (``/dev/full``) is just closed.
    """
    name = getattr(fh, "name", None)
    with contextlib.suppress(OSError):
        fh.close()  # flushes once more; closes the descriptor even when that fails
    if not isinstance(name, str):
        return
    try:
        fd = os.open(name, os.O_RDWR)
    except OSError:
        return
    try:
        info = os.fstat(fd)
        if stat.S_ISREG(info.st_mode):
            start = max(0, info.st_size - _TAIL)
            tail = os.pread(fd, info.st_size - start, start)
            cut = start + tail.rfind(b"\n") + 1  # 0 when there is no newline at all (start is 0 then)
            if cut < info.st_size:
                os.ftruncate(fd, cut)
    except OSError:
        pass
    finally:
        os.close(fd)


def _reason(err: OSError) -> str:
    return err.strerror or str(err)
