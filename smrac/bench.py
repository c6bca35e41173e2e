"""Per-step cost of the full closed loop, compiled versus the plain-numpy formulation."""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

from smrac.config import SimConfig
from smrac.numpy_loop import NumpyLoop
from smrac.step import LOG_COLUMNS, simulate
from smrac.system import build

__all__ = ["BenchResult", "bench"]

TARGET_US = 15.0  # issue #2: at most 15 µs per step


@dataclasses.dataclass(frozen=True)
class BenchResult:
    compiled_us: float  # median µs per step of the compiled loop
    compiled_runs_us: tuple[float, ...]
    numpy_us: float  # median µs per step of the numpy 2×2 formulation
    numpy_runs_us: tuple[float, ...]
    ratio: float  # numpy / compiled
    steps_compiled: int
    steps_numpy: int
    paper_run_s: float  # wall time of 60 s of the paper scenario at the compiled speed
    target_us: float = TARGET_US

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


def bench(repeats: int = 5, steps: int = 60_000, numpy_steps: int = 2_000) -> BenchResult:
    """Time the paper scenario's closed loop (both axes, controller, arm) per step."""
    system = build(SimConfig(duration=steps * 1e-3))
    hands = np.full((1, 2), np.nan)
    log = np.empty((steps, len(LOG_COLUMNS)))
    simulate(system.model, system.initial_state(), hands, log[:10])  # load or compile
    compiled = []
    for _ in range(repeats):
        state = system.initial_state()
        t0 = time.perf_counter()
        simulate(system.model, state, hands, log)
        compiled.append((time.perf_counter() - t0) / steps * 1e6)
    loop = NumpyLoop(system)
    slow = []
    for _ in range(max(1, repeats // 2)):
        state = system.initial_state()
        t0 = time.perf_counter()
        for _ in range(numpy_steps):
            state = loop.step(state)
        slow.append((time.perf_counter() - t0) / numpy_steps * 1e6)
    c, s = statistics.median(compiled), statistics.median(slow)
    return BenchResult(c, tuple(compiled), s, tuple(slow), s / c, steps, numpy_steps,
                       paper_run_s=c * 60_000 / 1e6)
