"""The worst human force: a search over forces |F| <= F_max for the largest violation of the safety box.

The certificate (docs/safety.md) bounds x_r for every force |F| <= F_max; that the
end-effector stays in the box |x − x_d| <= L (per axis) rests on tracking, which it
does not bound, and the paper's controller has no such bound at all. This module
asks the question directly: over a family of bounded forces, which one drives the
end-effector furthest out? The figure maximised is :mod:`smrac.metrics`' ``ee_max_mm``,
the excursion ``1e3 · max_t max_axis |x − x_d|``, inside the box too: while no candidate
leaves the box, the violation ``ee_beyond_mm = max(0, ee_max_mm − 1e3 L)`` is 0 for all and
gives the search nothing to climb, the excursion still does. The two order the runs that
leave the box alike; the result reports the violation.

The search space (:class:`PiecewiseConstant`) is K held segments with free switching
times, directions and magnitudes. Its decision vector ``z`` (3K,) is

=====================  ================  ==============================================
entries                bounds            meaning
=====================  ================  ==============================================
``z[0:K]`` = w_k       [0, 1]            segment k lasts T w_k / Σ w (all zero: T / K)
``z[K:2K]`` = θ_k      [−π, π]           its direction [rad] from +x
``z[2K:3K]`` = a_k     [0, F_max]        its magnitude [N]
=====================  ================  ==============================================

and the force is ``F(t) = a_k (cos θ_k, sin θ_k)`` on segment k, zero from T on, so
|F| <= F_max by construction (:func:`within`) and the step's saturation never acts. For a spatial
arm (``axes = 3``) an elevation ψ_k ∈ [−π/2, π/2] per segment comes after the azimuths, ``z`` is
(4K,), the force ``a_k (cos ψ_k cos θ_k, cos ψ_k sin θ_k, sin ψ_k)``, and the seeded pushes are
the compass and ±z.

The driver is :func:`scipy.optimize.differential_evolution` with
``vectorized=True, updating="deferred"``: each generation is one
:func:`smrac.batch.run_batch` over the whole population, every candidate a copy of
one compiled System with its force table replaced. The budget is the stopping rule
(scipy's convergence test is off): on a controller that no candidate pushes out
(``certified``), every figure is 0 and scipy would stop after the first generation.
The first generation may hold the eight constant pushes at F_max along the compass
directions (``compass=True``); the rest is a seeded Latin hypercube. Everything is
seeded: the same seed, budget and configuration give the same worst force (the
batch's threads only share the work). A run that stops before the horizon (the arm
at its singular point, a state going non-finite) scores 0 and is counted apart
(:func:`score`).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution

from smrac.batch import BatchResult, run_batch
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.forces import ForceTable
from smrac.model import FORCE_TABLE, table
from smrac.sim import RunResult, run
from smrac.status import RunStatus
from smrac.system import System, build

__all__ = ["COMPASS", "COMPASS_3D", "FIGURE", "MAX_POPSIZE", "MAX_SEGMENTS", "MIN_POPSIZE", "VIOLATION", "Budget",
           "Excursion", "ForceSpace", "PiecewiseConstant", "WorstForce", "base_system", "excursion", "replay", "score",
           "search", "within"]

Arr = NDArray[np.float64]
#: The figure the search maximises (smrac.metrics.FIGURES), and the violation it reports.
FIGURE = "ee_max_mm"
VIOLATION = "ee_beyond_mm"
#: The seeded constant pushes: F_max along these directions [rad] (+x first, counter-clockwise).
COMPASS: tuple[float, ...] = tuple(math.atan2(math.sin(k * math.pi / 4), math.cos(k * math.pi / 4)) for k in range(8))
#: A spatial arm's seeded pushes: (azimuth, elevation) [rad], the compass in the x, y plane, then up and down.
COMPASS_3D: tuple[tuple[float, float], ...] = (*((a, 0.0) for a in COMPASS), (0.0, math.pi / 2), (0.0, -math.pi / 2))
#: Segments at most: 3 decision variables each; beyond a few hundred the search is hopeless anyway.
MAX_SEGMENTS = 1000
#: scipy's differential evolution needs at least five candidates.
MIN_POPSIZE = 5
#: Candidates per generation at most: each is a System and a run of every generation's batch, and the
#: population and its trials are (popsize, 3 · segments) arrays; 10 000 is far beyond a useful search.
MAX_POPSIZE = 10_000


class ForceSpace(Protocol):
    """A family of forces |F| <= F_max over [0, horizon), parametrised by a box-bounded vector."""

    @property
    def horizon(self) -> float:
        """T [s]: the force is zero from T on."""
        ...

    @property
    def f_max(self) -> float:
        """F_max [N]: every force of the family has |F| <= F_max."""
        ...

    @property
    def dimension(self) -> int: ...

    @property
    def bounds(self) -> list[tuple[float, float]]: ...

    def table(self, z: Arr) -> tuple[Arr, Arr]:
        """The force of ``z`` as a table: times (n,) from 0 and forces (n, 2), a closing zero row at horizon."""
        ...

    def constant(self, angle: float, elevation: float = 0.0) -> Arr:
        """The ``z`` of a constant push at F_max along ``angle`` [rad] (and ``elevation`` above the x, y plane,
        3 axes) over the whole horizon."""
        ...

    def describe(self) -> str:
        """One line for a person."""
        ...

    def as_dict(self) -> dict[str, object]:
        """The family's name and parameters, for JSON."""
        ...


def _norms(f: Arr) -> tuple[Arr, Arr]:
    """Each row's norm as the compiled step's saturation computes it (libm's hypot, nested for 3 axes) and as
    Python's math.hypot does."""
    libm = np.hypot(f[:, 0], f[:, 1])
    if f.shape[1] == 3:
        libm = np.hypot(libm, f[:, 2])
        python = np.array([math.hypot(math.hypot(x, y), z) for x, y, z in f])
    else:
        python = np.array([math.hypot(x, y) for x, y in f])
    return libm, python


def within(f: Arr, f_max: float) -> Arr:
    """``f`` (n, 2) or (n, 3) with every row's norm at most ``f_max`` in floating point.

    A row above is scaled onto the circle, and then moved toward zero by ulps until its
    norm is at most ``f_max`` both as libm's ``hypot`` gives it (numba's ``math.hypot``,
    which the compiled step's saturation uses) and as Python's ``math.hypot`` does
    (SimConfig's check of a constant force); the two differ in the last bit for about
    one force in two hundred. ``a (cos θ, sin θ)`` with a = F_max comes out one ulp long
    for about one angle in sixteen. So the step's saturation never rescales a force of
    the space, and a replay's logged force is the table's.
    """
    f = np.array(f, dtype=np.float64)
    norm = _norms(f)[0]
    over = norm > f_max
    f[over] *= (f_max / norm[over])[:, None]
    for _ in range(8):  # an ulp or two suffice; the bound is a guard
        libm, python = _norms(f)
        over = (libm > f_max) | (python > f_max)
        if not over.any():
            return f
        f[over] = np.nextafter(f[over], 0.0)
    raise AssertionError("within: a force stayed above f_max after 8 ulps")


@dataclasses.dataclass(frozen=True)
class PiecewiseConstant:
    """K held segments with free switching times, directions and magnitudes (``z`` as the module's docstring
    lays it out).

    Attributes:
        segments: K >= 1.
        horizon: T [s], the length of the run; the force is zero from T on.
        f_max: F_max [N], the bound on |F|.
        axes: 2, directions on the circle; 3 (a spatial arm), on the sphere: each segment gains an
            elevation ψ_k ∈ [−π/2, π/2] above the x, y plane, after the azimuths, and
            F = a_k (cos ψ_k cos θ_k, cos ψ_k sin θ_k, sin ψ_k).
    """

    segments: int
    horizon: float
    f_max: float
    axes: int = 2

    def __post_init__(self) -> None:
        if isinstance(self.segments, bool) or not isinstance(self.segments, int) or self.segments < 1:
            raise ConfigError("segments", self.segments, "must be a whole number >= 1")
        if self.segments > MAX_SEGMENTS:
            raise ConfigError("segments", self.segments, f"must be at most {MAX_SEGMENTS} (3 decision variables "
                                                         "each, for differential evolution to search)")
        if not (math.isfinite(self.horizon) and self.horizon > 0.0):
            raise ConfigError("duration", self.horizon, "must be > 0 s")
        if not (math.isfinite(self.f_max) and self.f_max > 0.0):
            raise ConfigError("f_max", self.f_max, "must be > 0 N")
        if self.axes not in (2, 3):
            raise ConfigError("axes", self.axes, "must be 2 or 3")

    @property
    def dimension(self) -> int:
        return (self.axes + 1) * self.segments

    @property
    def bounds(self) -> list[tuple[float, float]]:
        K = self.segments
        elevation = [(-math.pi / 2, math.pi / 2)] * K if self.axes == 3 else []
        return [(0.0, 1.0)] * K + [(-math.pi, math.pi)] * K + elevation + [(0.0, self.f_max)] * K

    def table(self, z: Arr) -> tuple[Arr, Arr]:
        """Times (n,) and forces (n, axes) of ``z``: one row per segment of positive length, then (T, 0)."""
        K, T = self.segments, self.horizon
        z = np.asarray(z, dtype=np.float64)
        if z.shape != (self.dimension,):
            raise ValueError(f"z has shape {z.shape}, expected ({self.dimension},)")
        w = np.clip(z[:K], 0.0, None)
        share = w / w.sum() if w.sum() > 0.0 else np.full(K, 1.0 / K)
        ends = np.minimum(T * np.cumsum(share), T)
        ends[-1] = T  # exactly, whatever the rounding of the sum
        starts = np.concatenate([[0.0], ends[:-1]])
        keep = ends > starts  # a zero-length segment holds no step: drop it, so that t increases strictly
        theta, a = z[K:2 * K], np.clip(z[-K:], 0.0, self.f_max)
        if self.axes == 3:
            psi = z[2 * K:3 * K]
            rows = np.column_stack([a * np.cos(psi) * np.cos(theta), a * np.cos(psi) * np.sin(theta), a * np.sin(psi)])
        else:
            rows = np.column_stack([a * np.cos(theta), a * np.sin(theta)])
        f = within(rows[keep], self.f_max)
        return np.append(starts[keep], T), np.vstack([f, np.zeros((1, self.axes))])

    def constant(self, angle: float, elevation: float = 0.0) -> Arr:
        K = self.segments
        tilt = [np.full(K, elevation)] if self.axes == 3 else []
        return np.concatenate([np.ones(K), np.full(K, angle), *tilt, np.full(K, self.f_max)])

    def describe(self) -> str:
        where = "on the sphere" if self.axes == 3 else "in the x, y plane"
        return (f"{self.segments} held segments over {self.horizon:g} s (free switching times, directions "
                f"{where}, magnitudes in [0, {self.f_max:g}] N)")

    def as_dict(self) -> dict[str, object]:
        return {"family": "piecewise-constant", "segments": self.segments, "horizon_s": self.horizon,
                "f_max": self.f_max, "axes": self.axes}


@dataclasses.dataclass(frozen=True)
class Budget:
    """How much the search may evaluate: ``popsize`` candidates per generation, ``maxiter`` generations
    after the first (so at most popsize · (maxiter + 1) runs). ``popsize`` is the population itself,
    not scipy's multiplier of the dimension."""

    popsize: int = 60
    maxiter: int = 50

    def __post_init__(self) -> None:
        for name, least in (("popsize", MIN_POPSIZE), ("maxiter", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ConfigError(name, value, f"must be a whole number >= {least}")
        if self.popsize > MAX_POPSIZE:
            raise ConfigError("popsize", self.popsize, f"must be at most {MAX_POPSIZE} (candidates per generation, "
                                                       "each one run in every generation's batch)")

    @property
    def evaluations(self) -> int:
        return self.popsize * (self.maxiter + 1)


@dataclasses.dataclass(frozen=True)
class WorstForce:
    """What a search found.

    Attributes:
        controller: the controller searched (SimConfig.controller).
        violation_mm: the violation ``ee_beyond_mm`` [mm] of the candidate with the largest excursion
            ``ee_max_mm`` among the runs that reached the horizon (ties: the first found).
        force: that candidate's force as a table (the ``--force-from`` CSV of :func:`smrac.csv_log.write_force_csv`).
        z: its decision vector (space.dimension,).
        figures: its run's :data:`smrac.metrics.FIGURES`; status: how its run ended (ok, or what stopped it).
        evaluations: runs made; generations: generations evaluated, the first one included.
        wall_time: [s] of the search, the kernel already compiled.
        best_per_generation: the best violation so far [mm] after each generation (the first: the initial one).
        stopped: runs that stopped before the horizon, by reason (the arm at its singular point, a
            non-finite state); they score 0, and are not candidates for the worst.
        seeded: the compass pushes in the first generation (0, 8, or 10 for a spatial arm).
        compass_mm: the violation [mm] of each seeded push, along :data:`COMPASS` (:data:`COMPASS_3D` for a
            spatial arm; 0 for one whose run stopped).
        space, budget, seed: what was searched, with which budget and seed.
    """

    controller: str
    violation_mm: float
    force: ForceTable
    z: Arr
    figures: dict[str, float]
    status: RunStatus
    evaluations: int
    generations: int
    wall_time: float
    best_per_generation: tuple[float, ...]
    stopped: dict[str, int]
    seeded: int
    compass_mm: tuple[float, ...]
    space: ForceSpace
    budget: Budget
    seed: int


def base_system(config: SimConfig, duration: float) -> System:
    """``config`` with a (zero) force table over ``duration`` [s], compiled once: each candidate is a copy
    of it with its own table (the model's force kind is then FORCE_TABLE, as a ``--force-from`` run's)."""
    placeholder = ForceTable(np.array([0.0, duration]), np.zeros((2, len(config.x_d))), source="worst-force search")
    return build(dataclasses.replace(config, force="table", force_table=placeholder, duration=duration))


def _latin_hypercube(rng: np.random.Generator, n: int, bounds: list[tuple[float, float]]) -> Arr:
    """n points (n, d), one in each of n equal strata of every coordinate's range."""
    low, high = np.array(bounds).T
    strata = np.column_stack([rng.permutation(n) for _ in bounds])
    return low + (strata + rng.uniform(size=strata.shape)) / n * (high - low)


def search(system: System, space: ForceSpace, budget: Budget = Budget(), seed: int = 0,
           threads: int | None = None, compass: bool = True,
           progress: Callable[[int, int], None] | None = None) -> WorstForce:
    """The force of ``space`` that maximises the end-effector's violation of the box under ``system``.

    Args:
        system: from :func:`base_system` (FORCE_TABLE, duration = space.horizon, F_max = space.f_max).
        budget: popsize candidates per generation, maxiter generations after the first.
        seed: seeds the initial population and the evolution.
        threads: for :func:`smrac.batch.run_batch` (None: every core).
        compass: seed the first generation with the constant pushes at F_max along :data:`COMPASS`.
        progress: called as ``progress(done, total)`` runs, from the batch's worker threads.
    """
    if system.model.force_kind != FORCE_TABLE:
        raise ValueError("search needs a System with a force table (base_system)")
    if system.config.duration != space.horizon or system.config.f_max != space.f_max:
        raise ValueError(f"the space's horizon and F_max ({space.horizon}, {space.f_max}) must be the "
                         f"system's ({system.config.duration}, {system.config.f_max})")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ConfigError("threads", threads, "must be a whole number >= 1")
    pushes = COMPASS_3D if getattr(space, "axes", 2) == 3 else tuple((a, 0.0) for a in COMPASS)
    seeded = len(pushes) if compass else 0
    if 2 * seeded > budget.popsize:
        raise ConfigError("popsize", budget.popsize, f"must be >= {2 * seeded} with the {seeded} compass "
                                                     "pushes seeded (they fill at most half the first generation)")
    rng = np.random.default_rng(seed)
    init = _latin_hypercube(rng, budget.popsize, space.bounds)
    for k, (angle, elevation) in enumerate(pushes[:seeded]):
        init[k] = space.constant(angle) if elevation == 0.0 else space.constant(angle, elevation)

    done, lock = [0], threading.Lock()

    def tick(n: int) -> None:  # from the batch's worker threads
        with lock:
            done[0] += n
            if progress is not None:
                progress(done[0], budget.evaluations)

    record = _Record()
    compass_mm: list[float] = []

    def objective(population: Arr) -> Arr:
        """−excursion [mm] of each column of ``population`` (d, S), the vectorized form scipy passes."""
        candidates = np.asarray(population).T
        batch = run_batch([dataclasses.replace(system, table=table(*space.table(z))) for z in candidates],
                          threads=threads, progress=tick)
        scores, beyond = record.add(candidates, batch)
        if record.generations == 1:  # the first generation holds the seeded pushes (scipy keeps their order,
            for pushed in init[:seeded]:  # but find each by its value rather than rely on it)
                compass_mm.append(float(beyond[int(np.argmin(np.abs(candidates - pushed).max(axis=1)))]))
        return -scores

    run_batch([system], threads=1)  # load or compile the kernel before timing (a fresh cache compiles ~15 s)
    start = time.perf_counter()
    differential_evolution(objective, space.bounds, maxiter=budget.maxiter, init=init, rng=rng,
                           vectorized=True, updating="deferred", polish=False,
                           tol=0.0, atol=-1.0)  # never "converged": a standard deviation is >= 0 > −1
    wall = time.perf_counter() - start
    if record.z is None:  # cannot happen: scipy evaluates the first generation whatever the budget
        raise AssertionError("search: no candidate was evaluated")
    t, f = space.table(record.z)
    controller = system.config.controller
    return WorstForce(
        controller=controller, violation_mm=record.violation,
        force=ForceTable(t, f, source=f"worst force ({controller}, seed {seed})"),
        z=record.z, figures=record.figures, status=record.status, evaluations=record.runs,
        generations=record.generations, wall_time=wall, best_per_generation=tuple(record.history),
        stopped=dict(sorted(record.stopped.items())), seeded=seeded, compass_mm=tuple(compass_mm),
        space=space, budget=budget, seed=seed)


def score(figures: dict[str, float], status: RunStatus, figure: str = FIGURE) -> float:
    """What a run scores [mm]: its ``figure`` (:data:`FIGURE`) if it reached the horizon, else 0.

    A run that stopped early (the arm at its singular point, a state going non-finite)
    scores nothing: the last rows before a non-finite state measure the integration
    failing, not the arm. The search counts such runs by reason instead.
    """
    value = figures[figure] if status.ok else 0.0
    return value if math.isfinite(value) else 0.0


@dataclasses.dataclass
class _Record:
    """What the search has seen: the best run so far (ties: the first, a run that reached the horizon
    before one that stopped), the best after each generation, the stopped runs by reason."""

    value: float = -math.inf  # the first run beats it, however it ended
    z: Arr | None = None
    figures: dict[str, float] = dataclasses.field(default_factory=dict)
    status: RunStatus = dataclasses.field(default_factory=RunStatus)
    history: list[float] = dataclasses.field(default_factory=list)
    stopped: dict[str, int] = dataclasses.field(default_factory=dict)
    runs: int = 0

    @property
    def generations(self) -> int:
        return len(self.history)

    def add(self, candidates: Arr, batch: BatchResult) -> tuple[Arr, Arr]:
        """Fold in one generation, ``candidates`` (S, d) and their batch; return their scores and their
        violations (S,) [mm]."""
        scores = np.array([score(f, s) for f, s in zip(batch.figures, batch.status, strict=True)])
        beyond = np.array([score(f, s, VIOLATION) for f, s in zip(batch.figures, batch.status, strict=True)])
        for k, status in enumerate(batch.status):
            if not status.ok:
                self.stopped[status.cause] = self.stopped.get(status.cause, 0) + 1
            if (scores[k], status.ok) > (self.value, self.status.ok):
                self.value, self.z = float(scores[k]), candidates[k].copy()
                self.figures, self.status = dict(batch.figures[k]), status
        self.runs += len(candidates)
        self.history.append(self.violation)
        return scores, beyond

    @property
    def violation(self) -> float:
        """The best run's violation [mm] (0 for a run that stopped)."""
        return score(self.figures, self.status, VIOLATION) if self.figures else 0.0


def replay(system: System, force: ForceTable) -> RunResult:
    """One run of ``system`` under ``force`` (what ``smrac run --force-from`` does), its log kept."""
    return run(dataclasses.replace(system, table=table(force.t, force.f)), raise_on_failure=False)


@dataclasses.dataclass(frozen=True)
class Excursion:
    """Where a run's end-effector went furthest from x_d, per axis against L.

    Attributes:
        axis: "x", "y" or "z"; sign: +1 or −1 (the side of x_d).
        time: [s] of the row; beyond_mm: |x − x_d| − L there [mm] (negative: inside the box).
    """

    axis: str
    sign: int
    time: float
    beyond_mm: float


def excursion(result: RunResult) -> Excursion:
    """The row and axis of the largest |x − x_d| in ``result``'s log (the first, if several)."""
    x_d, limit = result.system.config.x_d, result.system.config.limit
    if result.log.shape[0] == 0:
        return Excursion("x", 1, 0.0, -1e3 * limit)
    lay = result.system.layout
    offsets = np.column_stack([result.log[:, lay.column("ee", a)] - x_d[a] for a in range(lay.n_axes)])
    row, a = np.unravel_index(int(np.argmax(np.abs(offsets))), offsets.shape)
    value = float(offsets[row, a])
    return Excursion(lay.AXES[a], 1 if value >= 0.0 else -1, float(result.log[row, lay.COL["t"]]),
                     1e3 * (abs(value) - limit))
