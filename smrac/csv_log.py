"""The CSV files of a run: the log it writes (:func:`write_csv`, in the schema of its layout) and what it reads,
a recorded hand path (:func:`read_hand_csv`) and a recorded force (:func:`read_force_csv`, which reads back
what :func:`write_force_csv` writes: ``smrac worst``'s force). A file that is not
what it should be is a ConfigError naming the flag's field, never a traceback."""

from __future__ import annotations

import pathlib
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from smrac.errors import ConfigError
from smrac.files import write_atomically
from smrac.forces import ForceTable
from smrac.hand import HandWorkspace
from smrac.layout import PLANAR_TWO_LINK, Layout
from smrac.system import offline_steps

__all__ = ["CSV_FORMAT", "read_force_csv", "read_hand_csv", "write_csv", "write_force_csv"]

Arr = NDArray[np.float64]
CSV_FORMAT = "%.17g"  # round-trips every float64 exactly, so a replay sees the same hand
_MAX_HEADER = 1 << 20  # [characters] a CSV whose first line is longer is not a smrac log


def write_csv(target: str | pathlib.Path | TextIO, log: Arr, header: bool = True,
              layout: Layout = PLANAR_TWO_LINK) -> None:
    """Write log rows in the CSV schema of ``layout`` (the two-link's :data:`~smrac.step.CSV_COLUMNS`)."""
    rows = log[:, : len(layout.CSV_COLUMNS)]
    head = ",".join(layout.CSV_COLUMNS) if header else ""
    kwargs: dict[str, Any] = {"fmt": CSV_FORMAT, "delimiter": ",", "header": head, "comments": ""}
    if isinstance(target, (str, pathlib.Path)):
        with open(target, "w", encoding="ascii", newline="\n") as fh:
            np.savetxt(fh, rows, **kwargs)
    else:
        np.savetxt(target, rows, **kwargs)


def read_hand_csv(path: str | pathlib.Path, dt: float, n_steps: int | None = None,
                  workspace: HandWorkspace | None = None, n_axes: int = 2) -> Arr:
    """Hand points per step (n, n_axes) from a recorded CSV (columns t, hand_x, hand_y, and hand_z for a
    spatial arm's ``n_axes = 3``).

    Each step takes the latest recorded sample at or before its time (a
    zero-order hold, as the live loop holds the latest drag point). ``n_steps``
    defaults to the recording's length. A hand value of NaN means "no hand"; a
    finite point is clamped into ``workspace`` (default: the default arm's),
    the annulus the dashboard clamps a drag to, so that a replay drives the
    loop with a hand the live loop could have had.

    Raises:
        ConfigError: the file is missing or not a smrac CSV (no t/hand_x/hand_y
            columns, no rows), its times are negative, non-finite or go
            backwards, a hand value is infinite (naming the row), or the
            recording is too long for an offline run.
    """
    where = str(path)
    data = _read_columns(pathlib.Path(path), ("t", "hand_x", "hand_y", *(("hand_z",) if n_axes == 3 else ())))
    t_rec = data[:, 0]
    if not np.all(np.isfinite(t_rec)) or t_rec[0] < 0:
        raise ConfigError("hand-from", where, "has times that are negative or not finite")
    if np.any(np.diff(t_rec) < 0):
        raise ConfigError("hand-from", where, "has times that go backwards (a reset "
                          "during recording starts a new file)")
    infinite = np.flatnonzero(np.isinf(data[:, 1:]).any(axis=1))
    if infinite.size:
        k = int(infinite[0])
        raise ConfigError("hand-from", where,
                          f"row {k + 1} (t = {t_rec[k]:g} s) has hand ({', '.join(f'{v:g}' for v in data[k, 1:])}): "
                          "a hand point must be finite, or NaN for no hand")
    space = workspace or HandWorkspace()
    if n_axes == 3:  # NaN rows (no hand) stay; the rest into the shell, as the dashboard clamps a drag
        points = np.array([row if np.isnan(row).any() else space.clamp(tuple(row)) for row in data[:, 1:]],
                          dtype=np.float64).reshape(-1, 3)
    else:
        points = space.clamp_many(data[:, 1:])
    if n_steps is None:
        n_steps = offline_steps(float(t_rec[-1]), dt, field="hand-from", value=where) + 1
    t = np.arange(n_steps) * dt
    # Small tolerance so that t_k = k*dt picks row k of a log written at the same dt.
    idx = np.searchsorted(t_rec, t + 1e-9 * dt, side="right") - 1
    hands = np.full((n_steps, n_axes), np.nan)
    ok = idx >= 0
    hands[ok] = points[idx[ok]]
    return hands


def read_force_csv(path: str | pathlib.Path) -> ForceTable:
    """A recorded human force (columns t, f_x, f_y, and f_z if the file has one) as a zero-order-hold table.

    t starts at 0 and increases strictly; each sample holds until the next, and the
    force is zero after the last (the step saturates it at F_max like every source).

    Raises:
        ConfigError (field force-from): the file is missing or not such a CSV, its times do
            not start at 0 or do not increase, or a force is not finite (naming the row).
    """
    data = _read_columns(pathlib.Path(path), ("t", "f_x", "f_y"), field="force-from", optional=("f_z",))
    return ForceTable(data[:, 0], data[:, 1:], source=str(path))


def _read_columns(path: pathlib.Path, names: tuple[str, ...], field: str = "hand-from",
                  optional: tuple[str, ...] = ()) -> Arr:
    """The named columns (rows, len(names)) of a CSV with a header line, then those of ``optional`` it has;
    ConfigError (field hand-from) if none.

    Checks for data rows itself, so that numpy's "input contained no data" warning never appears.
    """
    where = str(path)
    if path.is_dir():
        raise ConfigError(field, where, "is a directory, not a CSV file")
    if not path.exists():
        raise ConfigError(field, where, "no such file")
    if not path.is_file():
        raise ConfigError(field, where, "is not a regular file")
    not_ours = f"is not a smrac CSV with {', '.join(names[:-1])} and {names[-1]} columns"
    try:
        with open(path, encoding="utf-8-sig") as fh:  # a BOM (spreadsheets write one) is not data
            header = fh.readline(_MAX_HEADER + 1)
            if len(header) > _MAX_HEADER:
                raise ConfigError(field, where, f"{not_ours} (its first line is over {_MAX_HEADER} characters)")
            # a column's name is read without case or surrounding spaces (" f_z" and "F_Z" are f_z), so that
            # no spelling of a column drops it silently
            columns = [name.strip().lower() for name in header.split(",")]
            if not all(name in columns for name in names):
                raise ConfigError(field, where, not_ours)
            for name in (*names, *optional):
                if columns.count(name) > 1:
                    raise ConfigError(field, where, f"has the column {name!r} twice (names are read without "
                                                    "case or surrounding spaces)")
            if not _skip_to_data(fh):
                raise ConfigError(field, where, "has no rows")
            wanted = [*names, *(n for n in optional if n in columns)]
            return np.loadtxt(fh, delimiter=",", usecols=[columns.index(n) for n in wanted], ndmin=2)
    except ConfigError:
        raise
    except UnicodeDecodeError as exc:  # before ValueError, which it is a kind of
        raise ConfigError(field, where, "is not a text CSV") from exc
    except ValueError as exc:
        raise ConfigError(field, where, not_ours) from exc
    except OSError as exc:
        raise ConfigError(field, where, f"cannot be read ({exc.strerror or exc})") from exc


def _skip_to_data(fh: TextIO) -> bool:
    """Move past blank and comment lines to the first data line; False when there is none."""
    while True:
        start = fh.tell()
        line = fh.readline()
        if not line:
            return False
        text = line.strip()
        if text and not text.startswith("#"):
            fh.seek(start)
            return True


def write_force_csv(path: str, force: ForceTable) -> None:
    """``force`` as a ``--force-from`` CSV (header ``t,f_x,f_y[,f_z]``), 17 significant digits: it reads back
    exactly.

    Written beside ``path`` and renamed into place (as a sweep's table is), so that a write that fails leaves
    an earlier file whole; a ``path`` that is there and is not a regular file (``/dev/stdout``, a pipe) is
    written directly, and a link to a file has the file replaced, not the link.
    """
    header = "t,f_x,f_y" + (",f_z" if force.f.shape[1] == 3 else "")

    def write(target: pathlib.Path) -> None:
        with open(target, "w", encoding="ascii", newline="\n") as fh:
            np.savetxt(fh, np.column_stack([force.t, force.f]), fmt=CSV_FORMAT, delimiter=",",
                       header=header, comments="")

    target = pathlib.Path(path)
    if target.exists() and not target.is_file():
        write(target)
        return
    write_atomically(target.resolve(), write)
