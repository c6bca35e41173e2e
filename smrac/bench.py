"""Per-step cost of the full closed loop, compiled versus the plain-numpy formulation.

The numpy formulation is a speed baseline and a test oracle, not part of the
library: it lives in ``benchmarks/numpy_loop.py`` of the source tree and is
loaded from there. Installed without the source tree, the bench times the
compiled loop alone and says so.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import pathlib
import statistics
import time
from typing import Any

import numpy as np

from smrac.config import SimConfig
from smrac.step import LOG_COLUMNS, simulate
from smrac.system import System, build

__all__ = ["BenchResult", "bench"]

TARGET_US = 15.0  # the core's speed target: at most 15 µs per step
BASELINE = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "numpy_loop.py"


def numpy_baseline() -> Any:
    """The ``NumpyLoop`` class of ``benchmarks/numpy_loop.py``, or None outside a source checkout."""
    if not BASELINE.is_file():
        return None
    spec = importlib.util.spec_from_file_location("smrac_numpy_baseline", BASELINE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.NumpyLoop


@dataclasses.dataclass(frozen=True)
class BenchResult:
    compiled_us: float  # median µs per step of the compiled loop
    compiled_runs_us: tuple[float, ...]
    numpy_us: float  # median µs per step of the numpy 2×2 formulation (NaN: not in this install)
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
    simulate(system.model, system.table, system.initial_state(), hands, log[:10])  # load or compile
    compiled = []
    for _ in range(repeats):
        state = system.initial_state()
        t0 = time.perf_counter()
        simulate(system.model, system.table, state, hands, log)
        compiled.append((time.perf_counter() - t0) / steps * 1e6)
    slow = _time_numpy(system, max(1, repeats // 2), numpy_steps)
    c, s = statistics.median(compiled), statistics.median(slow)
    return BenchResult(c, tuple(compiled), s, tuple(slow), s / c, steps, numpy_steps,
                       paper_run_s=c * 60_000 / 1e6)


def _time_numpy(system: System, repeats: int, steps: int) -> list[float]:
    """µs per step of the numpy formulation, per repeat; [NaN] when it is not installed."""
    baseline = numpy_baseline()
    if baseline is None:
        return [math.nan]
    loop = baseline(system)
    times = []
    for _ in range(repeats):
        state = system.initial_state()
        t0 = time.perf_counter()
        for _ in range(steps):
            state = loop.step(state)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return times
