"""Sweeps: a grid or a seeded random sample of scenarios, run in compiled batches, one row each.

A :class:`Sweep` is the whole description of a sweep: the base SimConfig, the
controllers, the force sources, the grid axes and the random axes. It is small
and picklable, and every scenario is a pure function of it and of its index
(:meth:`Sweep.config`), so a chunk of scenarios can be run anywhere (this
process, or a Dask worker) from the Sweep and the chunk's number alone.

Scenario order: controller, then force source, then the grid axes in the order
given (the last one fastest), then the random sample. A chunk is a run of
consecutive scenarios of one controller (one model family, one compiled batch).

Each row: ``scenario``, ``controller``, ``force``, the swept fields, then the
figures of :mod:`smrac.metrics`, ``status``, ``steps``, and ``certified``: whether
the certified controller's partition certificate holds at this scenario's L, φ,
F_max and dt (docs/safety.md), the region the safety maps outline.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import hashlib
import json
import math
import pathlib
import typing
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from smrac import forces
from smrac.batch import BatchResult, run_batch
from smrac.certify.verdict import certified_here
from smrac.config import SimConfig
from smrac.controllers import CONTROLLER_NAMES
from smrac.errors import ConfigError
from smrac.forces import ForceTable
from smrac.memory import available_memory
from smrac.metrics import FIGURES
from smrac.status import RunStatus
from smrac.system import System, build, offline_steps, workspace_warnings

__all__ = ["FORCE_SOURCES", "SWEEP_FIELDS", "Axis", "RandomAxis", "Sweep", "iter_chunks", "run_chunk"]

Arr = NDArray[np.float64]

_TYPES = typing.get_type_hints(SimConfig)  # once, not per field: each call evaluates every annotation (70 ms)
#: The fields a sweep can vary: every numeric SimConfig flag, and x_d by component.
SWEEP_FIELDS: tuple[str, ...] = (
    *(f.name for f in dataclasses.fields(SimConfig) if f.metadata.get("flag") and _TYPES[f.name] is float),
    "x_d_x", "x_d_y", "x_d_z",
)

#: Force sources by name: what each makes of (duration, dt, f_max). "paper" is the paper's
#: rotating force (force_amplitude, force_omega), "off" no force, the rest tables of smrac.forces.
FORCE_SOURCES: dict[str, Callable[[float, float, float], ForceTable] | None] = {
    "paper": None,
    "off": None,
    "step-x": lambda d, dt, f: forces.step_force(d, dt, f, (1.0, 0.0)),
    "step-diagonal": lambda d, dt, f: forces.step_force(d, dt, f, (1.0, 1.0)),
    "square": lambda d, dt, f: forces.square_wave(d, dt, f, 0.25),
    "chirp": lambda d, dt, f: forces.chirp(d, dt, f, 0.05, 3.0),
    "bang-bang-1": lambda d, dt, f: forces.bang_bang(d, dt, f, 1),
    "bang-bang-2": lambda d, dt, f: forces.bang_bang(d, dt, f, 2),
    "noise-1": lambda d, dt, f: forces.band_limited_noise(d, dt, f, 1),
    "noise-2": lambda d, dt, f: forces.band_limited_noise(d, dt, f, 2),
}
FILE_SOURCE = "file:"  # a force source read from a CSV: "file:PATH"
SAMPLERS = ("sobol", "lhs")
#: Bytes a scenario costs the driver: its row in the assembled table (and a copy while written).
ROW_BYTES = 2 * 8 * 48


@dataclasses.dataclass(frozen=True)
class Axis:
    """A grid axis: a swept field and its values."""

    field: str
    values: tuple[float, ...]


# Fields a random axis cannot draw (SimConfig refuses all but a few values), with what they take: each draw would
# be a "config error" row, and the sweep would exit 0.
_DISCRETE = {"sensor_seed": "whole numbers", "elbow": "+1 or -1"}


@dataclasses.dataclass(frozen=True)
class RandomAxis:
    """A random axis: a swept field drawn uniformly from [low, high] by the sweep's sampler."""

    field: str
    low: float
    high: float


@dataclasses.dataclass(frozen=True)
class Sweep:
    """The description of a sweep (see the module docstring for its order and its rows)."""

    base: SimConfig
    controllers: tuple[str, ...] = ("paper",)
    forces: tuple[str, ...] = ("paper",)
    grid: tuple[Axis, ...] = ()
    random: tuple[RandomAxis, ...] = ()
    samples: int = 0
    sampler: str = "sobol"
    seed: int = 0
    duration: float = 20.0
    chunk: int = 1000

    def __post_init__(self) -> None:
        for name in self.controllers:
            if name not in CONTROLLER_NAMES:
                raise ConfigError("controller", name, f"must be one of {', '.join(CONTROLLER_NAMES)}")
        if not self.controllers:
            raise ConfigError("controller", "", f"is empty: give one or more of {', '.join(CONTROLLER_NAMES)}")
        if len(set(self.controllers)) != len(self.controllers):
            raise ConfigError("controller", ",".join(self.controllers), "needs distinct controllers")
        for name in self.forces:
            if name not in FORCE_SOURCES and not name.startswith(FILE_SOURCE):
                raise ConfigError("force", name, f"must be one of {', '.join(FORCE_SOURCES)} or file:PATH")
            if name == FILE_SOURCE:
                raise ConfigError("force", name, "needs the CSV's path after file:")
        if not self.forces:
            raise ConfigError("force", "", f"is empty: give one or more of {', '.join(FORCE_SOURCES)} or file:PATH")
        if len(set(self.forces)) != len(self.forces):
            raise ConfigError("force", ",".join(self.forces), "needs distinct force sources")
        fields = [a.field for a in self.grid] + [a.field for a in self.random]
        twice = sorted({f for f in fields if fields.count(f) > 1})
        if twice:
            kind = "grid" if [a.field for a in self.grid].count(twice[0]) > 1 else "random"
            raise ConfigError(kind, twice[0], "is swept twice")
        if self.sampler not in SAMPLERS:
            raise ConfigError("sampler", self.sampler, f"must be one of {', '.join(SAMPLERS)}")
        if self.random and self.samples < 1:
            raise ConfigError("samples", self.samples, "a random axis needs --samples N >= 1")
        if not self.random and self.samples:
            raise ConfigError("samples", self.samples, "needs a --random FIELD=LOW:HIGH axis to sample")
        if self.chunk < 1:
            raise ConfigError("chunk", self.chunk, "must be at least 1")
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError("duration", self.duration, "must be a finite number > 0 s")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("seed", self.seed, "must be a whole number >= 0")
        self.check_memory()  # before the values are checked one by one: a huge grid is refused at once
        self._check_values()

    def _check_values(self) -> None:
        """Each value of each axis, alone on the base, must make a valid SimConfig and a duration that fits.

        The duration is checked first, against the base's dt (a duration that rounds to no step, or needs
        too many), unless dt is swept: then against each dt value, named as the axis's.
        """
        if "dt" not in self.fields:
            _with(self.base, {"duration": self.duration})
            offline_steps(self.duration, self.base.dt)
        for axis in self.grid:
            for value in axis.values:
                self._check(axis.field, value, "grid")
        for r in self.random:
            if r.field in _DISCRETE:  # its ends may be valid, every draw between them is not
                raise ConfigError(f"random {r.field}", f"{r.low:g}:{r.high:g}",
                                  f"takes {_DISCRETE[r.field]} only, and a random axis draws any number between "
                                  f"LOW and HIGH: give its values with --grid {r.field}=V1,V2,...")
            self._check(r.field, r.low, "random")
            self._check(r.field, r.high, "random")
        for name in self.forces:  # a file is read now, so that a bad one fails before the sweep starts
            self._table(name, self.base.dt, self.base.f_max)

    def _check(self, field: str, value: float, kind: str) -> None:
        """The value alone on the base: a valid SimConfig, an x_d the arm reaches with its box around it, and
        for dt a duration that fits; ``kind`` ("grid" or "random") names the axis in errors."""
        try:
            config = _with(self.base, {field: value, "duration": self.duration})
            workspace_warnings(config)
        except ConfigError as exc:
            raise ConfigError(f"{kind} {field}", value, f"{exc.field} = {exc.value!r}: {exc.reason}"
                              if exc.field != field else exc.reason) from None
        if field == "dt":
            offline_steps(self.duration, config.dt, field=f"{kind} dt", value=config.dt)

    # --- the scenarios ---------------------------------------------------------------

    @property
    def fields(self) -> tuple[str, ...]:
        """The swept fields, grid first, in the rows' order."""
        return (*(a.field for a in self.grid), *(a.field for a in self.random))

    @property
    def shape(self) -> tuple[int, ...]:
        """(controllers, forces, grid axis lengths..., samples or 1)."""
        return (len(self.controllers), len(self.forces), *(len(a.values) for a in self.grid),
                self.samples if self.random else 1)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def per_controller(self) -> int:
        return self.size // len(self.controllers)

    def chunks(self) -> list[tuple[int, int]]:
        """(first, end) scenario of each chunk; a chunk never spans two controllers."""
        out = []
        for c in range(len(self.controllers)):
            lo, end = c * self.per_controller, (c + 1) * self.per_controller
            out += [(k, min(k + self.chunk, end)) for k in range(lo, end, self.chunk)]
        return out

    @functools.cached_property
    def _sample(self) -> Arr:
        """(samples, random axes) points in [low, high], seeded."""
        if not self.random:
            return np.zeros((1, 0))
        from scipy.stats import qmc

        d = len(self.random)
        with warnings.catch_warnings():  # Sobol's balance warning for a count that is not a power of 2
            warnings.simplefilter("ignore", UserWarning)
            engine = qmc.Sobol(d, scramble=True, seed=self.seed) if self.sampler == "sobol" else \
                qmc.LatinHypercube(d, seed=self.seed)
            unit = engine.random(self.samples)
        low = np.array([r.low for r in self.random])
        high = np.array([r.high for r in self.random])
        return np.asarray(qmc.scale(unit, low, high))

    def params(self, index: int) -> dict[str, Any]:
        """The controller, force source and swept values of scenario ``index``."""
        if not 0 <= index < self.size:
            raise IndexError(index)
        where = np.unravel_index(index, self.shape)
        out: dict[str, Any] = {"controller": self.controllers[where[0]], "force": self.forces[where[1]]}
        for k, axis in enumerate(self.grid):
            out[axis.field] = axis.values[where[2 + k]]
        for k, r in enumerate(self.random):
            out[r.field] = float(self._sample[where[-1], k])
        return out

    def param_columns(self, first: int, end: int) -> Columns:
        """The columns ``scenario``, ``controller``, ``force`` and the swept fields of scenarios
        ``first .. end − 1``: what :meth:`params` gives each of them, at once."""
        if not 0 <= first <= end <= self.size:
            raise IndexError((first, end))
        index = np.arange(first, end)
        where = np.unravel_index(index, self.shape)
        out: Columns = {"scenario": index.tolist(), "controller": [self.controllers[i] for i in where[0]],
                        "force": [self.forces[i] for i in where[1]]}
        for k, axis in enumerate(self.grid):
            out[axis.field] = np.asarray(axis.values, dtype=np.float64)[where[2 + k]].tolist()
        for k, r in enumerate(self.random):
            out[r.field] = self._sample[where[-1], k].tolist()
        return out

    def config(self, index: int) -> SimConfig:
        """The SimConfig of scenario ``index`` (ConfigError if the combination is not valid)."""
        p = self.params(index)
        values: dict[str, Any] = {f: p[f] for f in self.fields}
        values.update(controller=p["controller"], duration=self.duration)
        source = p["force"]
        if source in ("paper", "off"):
            values["force"] = source
        else:  # the table is made for this scenario's dt and F_max (each swept, or the base's)
            dt, f_max = values.get("dt", self.base.dt), values.get("f_max", self.base.f_max)
            values.update(force="table", force_table=self._table(source, dt, f_max))
        return _with(self.base, values)

    def _table(self, source: str, dt: float, f_max: float) -> ForceTable | None:
        return _force_table(source, float(self.duration), float(dt), float(f_max))

    def digest(self) -> str:
        """A fingerprint of everything that decides the rows (a resumed sweep must match it)."""
        text = json.dumps(self.describe(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def describe(self) -> dict[str, Any]:
        """The sweep as plain data (the base config's fields as their repr)."""
        return {
            "base": {f.name: repr(getattr(self.base, f.name)) for f in dataclasses.fields(SimConfig)},
            "controllers": list(self.controllers), "forces": [_fingerprint(f) for f in self.forces],
            "grid": {a.field: list(a.values) for a in self.grid},
            "random": {r.field: [r.low, r.high] for r in self.random},
            "samples": self.samples, "sampler": self.sampler, "seed": self.seed,
            "duration": self.duration, "chunk": self.chunk, "size": self.size,
        }

    def check_memory(self, available: int | None = None) -> None:
        """ConfigError when the sweep would not fit in half of the memory available now: the assembled
        table, and, where each scenario gets a force table of its own (a table source with dt or
        F_max swept), three chunks' worth of those (one running, one being built, one being copied)."""
        free = available_memory() if available is None else available
        need = self.size * ROW_BYTES
        tables = [f for f in self.forces if f.startswith(FILE_SOURCE) or FORCE_SOURCES.get(f) is not None]
        if tables and {"dt", "f_max"} & set(self.fields):
            dts = [self.base.dt, *(v for a in self.grid if a.field == "dt" for v in a.values),
                   *(r.low for r in self.random if r.field == "dt")]
            rows = self.duration / max(min(dts), 1e-9) + 2.0  # the densest tables (chirp, noise): a row a step
            need += int(3 * min(self.chunk, self.per_controller) * rows * 24)
        if free and need > free // 2:
            raise ConfigError("grid", f"{self.size} scenarios",
                              f"need about {need / 2**30:.3g} GiB, more than half of the "
                              f"{free / 2**30:.3g} GiB available; sweep in parts, or in smaller chunks")


def _fingerprint(source: str) -> str:
    """A force source as the digest sees it: a file by its contents too, so that a resume of a sweep
    whose file has changed is refused."""
    if not source.startswith(FILE_SOURCE):
        return source
    try:
        data = pathlib.Path(source[len(FILE_SOURCE):]).read_bytes()
    except OSError:
        return source  # read_force_csv has already said why, or will
    return f"{source} sha256:{hashlib.sha256(data).hexdigest()}"


def _with(base: SimConfig, values: dict[str, Any]) -> SimConfig:
    """``base`` with swept values; x_d_x, x_d_y (and x_d_z for a spatial arm) set the components of x_d."""
    values = dict(values)
    x_d = [float(values.pop(f"x_d_{ax}", v)) for ax, v in zip("xyz", base.x_d, strict=False)]
    if "x_d_z" in values:
        raise ConfigError("x_d_z", values["x_d_z"], "is swept, but the arm is planar: its x_d has no z")
    return dataclasses.replace(base, **values, x_d=tuple(x_d))


@functools.lru_cache(maxsize=256)
def _force_table(source: str, duration: float, dt: float, f_max: float) -> ForceTable | None:
    """One table per (source, duration, dt, F_max): every scenario that shares them shares it."""
    if source.startswith(FILE_SOURCE):
        from smrac.csv_log import read_force_csv

        return read_force_csv(source[len(FILE_SOURCE):])
    make = FORCE_SOURCES[source]
    return None if make is None else make(duration, dt, f_max)


# --- running a chunk ---------------------------------------------------------------------


Columns = dict[str, list[Any]]


@dataclasses.dataclass
class _Prepared:
    """A chunk's rows so far (parameters; status for those that failed to build) and its systems.

    The rows are the table's: each status is its text (:class:`smrac.status.RunStatus` rendered), as the
    table on disk holds it."""

    rows: list[dict[str, Any]]
    systems: list[System]


def _prepare(sweep: Sweep, first: int, end: int) -> _Prepared:
    """Build the systems of scenarios ``first .. end − 1`` (plain Python: the chunk's serial part)."""
    systems: list[System] = []
    rows: list[dict[str, Any]] = []
    for index in range(first, end):
        row: dict[str, Any] = {"scenario": index, **sweep.params(index)}
        try:
            config = sweep.config(index)
            row["certified"] = certified_here(config)
            systems.append(build(config))
            row["_batch"] = len(systems) - 1
        except ConfigError as exc:
            row.update({"status": str(RunStatus.not_run(exc)), "certified": False, "steps": 0})
        rows.append(row)
    return _Prepared(rows, systems)


def _finish(sweep: Sweep, prepared: _Prepared, result: BatchResult) -> Columns:
    columns: Columns = {name: [] for name in ("scenario", "controller", "force", *sweep.fields, *FIGURES,
                                              "status", "steps", "certified")}
    for row in prepared.rows:
        b = row.pop("_batch", None)
        if b is not None:
            row.update(result.figures[b], status=str(result.status[b]), steps=int(result.steps[b]))
        else:
            row.update(dict.fromkeys(FIGURES, math.nan))
        for name, values in columns.items():
            values.append(row[name])
    return columns


def _run(prepared: _Prepared, threads: int | None, progress: Callable[[int], None] | None) -> BatchResult:
    skipped = len(prepared.rows) - len(prepared.systems)
    if progress is not None and skipped:
        progress(skipped)
    return run_batch(prepared.systems, threads=threads, progress=progress)


def run_chunk(sweep: Sweep, first: int, end: int, threads: int | None = None,
              progress: Callable[[int], None] | None = None) -> Columns:
    """The rows of scenarios ``first .. end − 1``: one compiled batch (ConfigError rows are kept, with
    their message as status and NaN figures)."""
    prepared = _prepare(sweep, first, end)
    return _finish(sweep, prepared, _run(prepared, threads, progress))


def iter_chunks(sweep: Sweep, todo: Sequence[int], threads: int | None = None,
                progress: Callable[[int], None] | None = None) -> Iterator[tuple[int, Columns]]:
    """In this process: the chunks numbered ``todo``, in order, each one parallel batch.

    Pipelined: while a chunk's batch runs (GIL-free threads), this thread builds the next
    chunk's systems, the serial Python part (~0.35 ms a scenario), instead of leaving it
    to stall every core between batches.
    """
    spans = sweep.chunks()
    if not todo:
        return
    pending = _prepare(sweep, *spans[todo[0]])
    with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="smrac-sweep") as pool:
        for n, k in enumerate(todo):
            batch = pool.submit(_run, pending, threads, progress)
            following = _prepare(sweep, *spans[todo[n + 1]]) if n + 1 < len(todo) else None
            yield k, _finish(sweep, pending, batch.result())
            if following is not None:
                pending = following
