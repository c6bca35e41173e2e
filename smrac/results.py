"""A sweep's table on disk, written chunk by chunk so that an interrupted sweep resumes.

While a sweep runs, each finished chunk is one Parquet file in ``OUT.parts/``,
written to a temporary name and renamed, so a part is either whole or absent:
an interruption loses at most the chunks in flight, and the table can never hold
a partial or a duplicated row. ``OUT.parts/sweep.json`` holds the sweep's
description and fingerprint; ``--resume`` continues only the same sweep, and first
checks every part: one that does not read back, or holds other scenarios than its
chunk's, is redone (named in one line). When the last chunk is in, the parts are
joined in scenario order into ``OUT`` (Parquet, or CSV for ``*.csv``), also through
a rename, and the parts are removed.
"""

from __future__ import annotations

import contextlib
import json
import math
import pathlib
import shutil
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import pyarrow as pa
import pyarrow.compute
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from smrac.errors import ConfigError
from smrac.files import write_atomically
from smrac.metrics import FIGURES
from smrac.sweep import Columns, Sweep, iter_chunks

__all__ = ["FORMATS", "Runner", "TableWriter", "check_out", "local_runner", "read_table", "run_sweep", "schema"]

FORMATS = {".parquet": "parquet", ".pq": "parquet", ".csv": "csv"}
_INTS = ("scenario", "steps", "switches")
_TEXT = ("controller", "force", "status")


def schema(sweep: Sweep) -> pa.Schema:
    """The rows' columns and types."""
    names = ("scenario", "controller", "force", *sweep.fields, *FIGURES, "status", "steps", "certified")
    types = {"certified": pa.bool_(), **dict.fromkeys(_INTS, pa.int64()), **dict.fromkeys(_TEXT, pa.string())}
    return pa.schema([(name, types.get(name, pa.float64())) for name in names])


def check_out(out: str | pathlib.Path) -> str:
    """The format of an output path ("parquet" or "csv"), or ConfigError naming it."""
    path = pathlib.Path(out)
    kind = FORMATS.get(path.suffix.lower())
    if kind is None:
        raise ConfigError("out", str(out), f"must end in {', '.join(FORMATS)}")
    if path.is_dir():
        raise ConfigError("out", str(out), "is a directory")
    if not path.parent.is_dir():
        raise ConfigError("out", str(out), f"its folder {path.parent} does not exist")
    return kind


def _arrow(columns: Columns, sweep: Sweep) -> pa.Table:
    data: dict[str, Any] = dict(columns)
    for name in _INTS:
        data[name] = [-1 if isinstance(v, float) and math.isnan(v) else int(v) for v in data[name]]
    return pa.table(data, schema=schema(sweep))


class TableWriter:
    """The parts of one sweep's table (see the module docstring)."""

    def __init__(self, out: str | pathlib.Path, sweep: Sweep, resume: bool = False,
                 notify: Callable[[str], None] | None = None) -> None:
        self.out = pathlib.Path(out)
        self.format = check_out(out)
        self.sweep = sweep
        self.parts = self.out.with_name(self.out.name + ".parts")
        self.resumed = 0
        self._done: set[int] = set()
        stamp = self.parts / "sweep.json"
        if self.parts.exists():
            if not resume:
                raise ConfigError("out", str(out), f"has an unfinished sweep in {self.parts}: pass --resume to "
                                                   "continue it, or remove that folder")
            try:
                digest = json.loads(stamp.read_text(encoding="utf-8"))["digest"]
            except (OSError, ValueError, KeyError, TypeError):
                raise ConfigError("resume", str(self.parts), "has no readable sweep.json: remove the folder") from None
            if digest != sweep.digest():
                raise ConfigError("resume", str(out), "was started with another sweep (other axes, controllers, "
                                                      "forces, base parameters or chunk size)")
            self._done = self._check_parts(notify)
            self.resumed = len(self._done)
        else:
            self.parts.mkdir()
            text = json.dumps({"digest": sweep.digest(), "sweep": sweep.describe()}, indent=1, default=str)
            write_atomically(stamp, lambda p: p.write_text(text, encoding="utf-8"))

    def _part(self, k: int) -> pathlib.Path:
        return self.parts / f"part-{k:06d}.parquet"

    def done(self) -> set[int]:
        """The chunks whose part is on disk and holds exactly that chunk's scenarios."""
        return set(self._done)

    def _check_parts(self, notify: Callable[[str], None] | None) -> set[int]:
        """The chunks whose part on disk reads back and holds exactly its chunk's scenarios (their
        numbers, controllers, forces and swept values). Any other part is removed, its chunk to be
        redone, and ``notify`` is told why in one line."""
        done = set()
        for k, (first, end) in enumerate(self.sweep.chunks()):
            path = self._part(k)
            if not path.is_file():
                continue
            wrong = self._wrong(path, first, end)
            if wrong is None:
                done.add(k)
            else:
                self._reject(path, k, first, end, wrong, notify)
        return done

    def _wrong(self, path: pathlib.Path, first: int, end: int) -> str | None:
        """What is wrong with ``path`` as the part of scenarios ``first .. end − 1``, or None."""
        try:
            table = pq.read_table(path, schema=schema(self.sweep))
        except (pa.ArrowException, OSError, ValueError) as exc:
            reason = " ".join(str(exc).split())
            return f"cannot be read as a part ({reason[:100]}{'...' if len(reason) > 100 else ''})"
        expected = self.sweep.param_columns(first, end)
        if table.num_rows != end - first:
            return f"holds {table.num_rows} rows, not the chunk's {end - first}"
        for name, values in expected.items():
            if table.column(name).to_pylist() != values:
                return f"holds other scenarios than the chunk's (its {name} column differs)"
        return None

    def _reject(self, path: pathlib.Path, k: int, first: int, end: int, why: str,
                notify: Callable[[str], None] | None) -> None:
        with contextlib.suppress(OSError):  # a part that stays is replaced when its chunk is written
            path.unlink()
        if notify is not None:
            notify(f"part {path} {why}: redoing chunk {k} (scenarios {first} to {end - 1})")

    def write(self, k: int, columns: Columns) -> None:
        """Chunk ``k``'s rows, whole or not at all."""
        table = _arrow(columns, self.sweep)
        write_atomically(self._part(k), lambda p: pq.write_table(table, p))
        self._done.add(k)

    def finish(self) -> pa.Table:
        """Join the parts in order into ``out`` and remove them; the whole table."""
        n = len(self.sweep.chunks())
        missing = [k for k in range(n) if not self._part(k).is_file()]
        if missing:
            raise ConfigError("out", str(self.out), f"misses chunk {missing[0]} of {n}")
        table = pa.concat_tables([pq.read_table(self._part(k), schema=schema(self.sweep)) for k in range(n)])
        if self.format == "csv":
            write_atomically(self.out, lambda p: pa_csv.write_csv(table, p))
        else:
            write_atomically(self.out, lambda p: pq.write_table(table, p))
        shutil.rmtree(self.parts)
        return table


def read_table(path: str | pathlib.Path, columns: Sequence[str] | None = None) -> pa.Table:
    """A sweep's table from Parquet or CSV (ConfigError naming the file when it is not one).

    A CSV is read back with the table's own types: whole-valued floats (a grid of 0, 5, 10 N)
    stay floats, and the empty cells that CSV writes for NaN are NaN again.
    """
    file = pathlib.Path(path)
    if not file.is_file():
        raise ConfigError("table", str(path), "no such file")
    try:
        if FORMATS.get(file.suffix.lower()) != "csv":
            return pq.read_table(file, columns=list(columns) if columns else None)
        table = pa_csv.read_csv(file)
        if columns:
            table = table.select(list(columns))
    except (pa.ArrowException, OSError, KeyError) as exc:
        raise ConfigError("table", str(path), f"is not a sweep table ({exc})") from None
    fields = []
    arrays = []
    for name, column in zip(table.column_names, table.columns, strict=True):
        kind = pa.int64() if name in _INTS else pa.string() if name in _TEXT else \
            pa.bool_() if name == "certified" else pa.float64()
        column = column.cast(kind)
        if kind == pa.float64():
            column = pa.compute.fill_null(column, math.nan)
        fields.append(pa.field(name, kind))
        arrays.append(column)
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


#: Runs chunks: ``runner(sweep, chunk numbers, progress)`` yields (chunk number, rows) as each is done,
#: in any order; ``progress(n)`` is told of every n scenarios finished.
Runner = Callable[[Sweep, Sequence[int], Callable[[int], None] | None], Iterator[tuple[int, Columns]]]


def local_runner(threads: int | None = None) -> Runner:
    """Chunks one after the other in this process, each a batch on ``threads`` threads (all cores)."""
    def runner(sweep: Sweep, todo: Sequence[int], progress: Callable[[int], None] | None) -> Iterator[
            tuple[int, Columns]]:
        return iter_chunks(sweep, todo, threads=threads, progress=progress)
    return runner


def run_sweep(sweep: Sweep, out: str | pathlib.Path, resume: bool = False, runner: Runner | None = None,
              progress: Callable[[int], None] | None = None,
              notify: Callable[[str], None] | None = None) -> tuple[pa.Table, int]:
    """Run every chunk not on disk yet, then join the table; returns it and the chunks resumed from disk.

    On a resume every part is checked first, before any chunk runs: one that does not read back, or
    holds other scenarios than its chunk's, is redone, and ``notify`` gets a line naming it.
    """
    writer = TableWriter(out, sweep, resume, notify)
    spans = sweep.chunks()
    done = writer.done()
    if progress is not None and done:
        progress(sum(spans[k][1] - spans[k][0] for k in done))
    todo = [k for k in range(len(spans)) if k not in done]
    for k, columns in (runner or local_runner())(sweep, todo, progress):
        writer.write(k, columns)
    return writer.finish(), writer.resumed
