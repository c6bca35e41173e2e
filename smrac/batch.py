"""Many scenarios at once: each with its own Model, stepped in parallel on every core.

The math is :func:`smrac.step.step`'s, not a copy: the batch is a loop over
scenarios around the same step that ``smrac run`` takes,
so a scenario stepped here is bit for bit the scenario run alone. Each scenario
carries a whole :class:`~smrac.model.Model` (an array of models, not a struct of
the swept fields: the Model is a flat value of floats, so there is nothing to
gain by splitting it, and every field can differ), its own force table, and
folds its log rows into the figures of :mod:`smrac.metrics` as it goes, so no
log is kept.

A batch needs models of one numba type: the same number of reference models and
of partition rows, i.e. one model family (:func:`model_family`). The seven
controllers share one (:data:`smrac.model.FAMILY`), on every arm of up to seven
joints, so a sweep over controllers is one batch.

In parallel: the kernel releases the GIL, and threads run it on slices of the
batch, taken from a shared queue as each thread frees up (scenarios that fail
early are cheap). numba's ``prange`` did as well (0.33 µs per scenario-step per
core on either) but compiled in 83 s instead of 15 s, which a fresh clone pays
once per model family.
"""

from __future__ import annotations

import dataclasses
import math
import os
import queue
import threading
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel, load_numba
from smrac.errors import ConfigError
from smrac.layout import log_offsets
from smrac.metrics import N_ACC, figures, fold_row
from smrac.model import Arm
from smrac.status import RunStatus, from_step
from smrac.step import OK, chain_workspace, step
from smrac.system import System

if TYPE_CHECKING:
    import numba

__all__ = ["BatchResult", "default_threads", "model_family", "run_batch", "simulate_batch"]

Arr = NDArray[np.float64]
SLICES_PER_THREAD = 8  # a thread takes 1/8 of its share at a time, so that the threads end together


@kernel
def simulate_batch(models: numba.typed.List, limits: Arr, tables_t: Arr, tables_f: Arr,
                   table_start: NDArray[np.int64], table_of: NDArray[np.int64], states: Arr,
                   n_steps: NDArray[np.int64], acc: Arr, status: NDArray[np.int64], done: NDArray[np.int64],
                   arm: Arm, lo: int, hi: int) -> None:
    """Step scenario b from ``states[b]`` for ``n_steps[b]`` steps under ``models[b]``, for lo ≤ b < hi.

    Its force table is number ``u = table_of[b]`` of the distinct tables, rows ``table_start[u]`` to
    ``table_start[u + 1]`` of ``tables_t`` (n,) and ``tables_f`` (n, 2), all of them end to end
    (scenarios share a recorded force without copies);
    ``limits[b]`` is its L [m] for the figures. Out: ``states[b]`` (the last good state),
    ``acc[b]`` (zeroed, then the folded figures), ``status[b]``, ``done[b]`` (steps taken).
    No hand is coupled. ``arm``: the chain every scenario runs (smrac.model.Arm), None for the two-link arm.
    """
    if hi <= lo:
        return
    ws = chain_workspace(models[lo])  # every scenario runs the same arm: one set of work arrays
    for b in range(lo, hi):
        m = models[b]
        u = table_of[b]
        table = (tables_t[table_start[u]:table_start[u + 1]], tables_f[table_start[u]:table_start[u + 1]])
        s = states[b].copy()
        buf = np.empty_like(s)
        row = np.empty(log_offsets(m.n_joints, m.n_axes)[10] + m.n_axes)
        mine = np.zeros(acc.shape[1])
        code, k = OK, 0
        while k < n_steps[b]:
            code = step(m, table, arm, s, math.nan, math.nan, math.nan, buf, row, ws)
            if code != OK:
                break
            s, buf = buf, s
            fold_row(mine, row, m.n_joints, m.n_axes, (m.xd_x, m.xd_y, m.xd_z), limits[b], m.tau_max)
            k += 1
        states[b, :] = s
        acc[b, :] = mine
        status[b] = code
        done[b] = k


def _arm_key(system: System) -> bytes:
    """What identifies the arrays of a system's arm (its model's and plant's masses, gravity); empty for the
    two-link arm."""
    return system.arm.key()


def model_family(system: System) -> tuple[int, int, int]:
    """What a batch's models must share: (reference models, partition rows, cells)."""
    m = system.model
    return len(m.A_m), len(m.H), len(m.cell_model)


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """Per scenario: its figures (:data:`smrac.metrics.FIGURES`), status, steps and final state."""

    figures: list[dict[str, float]]
    status: list[RunStatus]
    steps: NDArray[np.int64]
    states: Arr


def default_threads() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_batch(systems: Sequence[System], threads: int | None = None,
              progress: Callable[[int], None] | None = None) -> BatchResult:
    """Run each system for its own duration, from its initial state, in one batch on ``threads`` threads.

    ``progress(n)`` is called (from a worker thread) as each slice of n scenarios finishes.
    Raises ValueError when the systems are not of one :func:`model_family`.
    """
    if not systems:
        return BatchResult([], [], np.zeros(0, np.int64), np.zeros((0, 0)))
    groups: dict[bytes, list[int]] = {}  # by the arm the compiled step reads: each group is one batch
    for b, s in enumerate(systems):
        groups.setdefault(_arm_key(s), []).append(b)
    if len(groups) > 1:
        parts = [(members, run_batch([systems[b] for b in members], threads, progress)) for members in groups.values()]
        order = sorted((b, k, part) for members, part in parts for k, b in enumerate(members))
        return BatchResult(figures=[part.figures[k] for _, k, part in order],
                           status=[part.status[k] for _, k, part in order],
                           steps=np.array([part.steps[k] for _, k, part in order], np.int64),
                           states=np.array([part.states[k] for _, k, part in order]))
    if any(s.model.plant_external for s in systems):
        raise ConfigError("plant", "mujoco", "is stepped from Python one step at a time, which the compiled batch "
                                             "(sweep, worst) cannot do: use smrac run or smrac compare")
    families = {model_family(s) for s in systems}
    if len(families) > 1:
        raise ValueError(f"a batch needs one model family (reference models, rows, cells), got {sorted(families)}")
    B = len(systems)
    models = load_numba().typed.List([s.model for s in systems])
    distinct: dict[tuple[int, int], int] = {}  # ids of a table's times and forces -> its number
    table_of = np.array([distinct.setdefault((id(s.table[0]), id(s.table[1])), len(distinct)) for s in systems],
                        np.int64)
    tables = {u: systems[b].table for b, u in zip(range(B), table_of.tolist(), strict=True)}
    lengths = [tables[u][0].shape[0] for u in range(len(tables))]
    table_start = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    tables_t = np.concatenate([tables[u][0] for u in range(len(tables))]).astype(np.float64)
    width = max(tables[u][1].shape[1] for u in range(len(tables)))  # 3 if any table has f_z: the rest padded
    tables_f = np.concatenate([np.pad(tables[u][1], ((0, 0), (0, width - tables[u][1].shape[1])))
                               for u in range(len(tables))]).astype(np.float64)
    states = np.array([s.initial_state() for s in systems])
    n_steps = np.array([s.n_steps for s in systems], np.int64)
    limits = np.array([s.config.limit for s in systems])
    acc = np.zeros((B, N_ACC))
    status, done = np.zeros(B, np.int64), np.zeros(B, np.int64)
    arrays = (models, limits, tables_t, tables_f, table_start, table_of, states, n_steps, acc, status, done,
              systems[0].arm.arrays)
    workers = max(1, min(threads or default_threads(), B))
    size = max(1, B // (SLICES_PER_THREAD * workers))
    slices = queue.SimpleQueue[tuple[int, int]]()
    for lo in range(0, B, size):
        slices.put((lo, min(B, lo + size)))

    failed: list[BaseException] = []

    def work() -> None:
        while not failed:
            try:
                lo, hi = slices.get_nowait()
            except queue.Empty:
                return
            try:
                simulate_batch(*arrays, lo, hi)
                if progress is not None:
                    progress(hi - lo)
            except BaseException as exc:  # raised again in the caller: a dead thread must not leave "ok" rows
                failed.append(exc)
                return

    if workers == 1:
        work()
    else:
        pool = [threading.Thread(target=work, name=f"smrac-batch-{k}", daemon=True) for k in range(workers)]
        for thread in pool:
            thread.start()
        for thread in pool:
            thread.join()
    if failed:
        raise failed[0]
    unfinished = np.flatnonzero((status == OK) & (done != n_steps))
    if unfinished.size:  # cannot happen: every slice ran, or its failure was raised above
        raise AssertionError(f"scenario {int(unfinished[0])} of the batch was not run")
    return BatchResult(
        figures=[figures(acc[b], s.config.limit, s.config.dt, s.model.n_axes) for b, s in enumerate(systems)],
        status=[from_step(int(status[b]), int(done[b]), s.config.dt) for b, s in enumerate(systems)],
        steps=done, states=states)
