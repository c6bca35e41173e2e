"""The batch axis wraps the one step function: a batch equals the same runs one by one."""

from __future__ import annotations

import numba
import numpy as np

from smrac.batch import simulate_batch
from smrac.config import SimConfig
from smrac.layout import ADMITTANCE
from smrac.metrics import N_ACC, fold_log
from smrac.model import NO_TABLE
from smrac.step import LOG_COLUMNS, OK, simulate
from smrac.system import build


def test_batch_equals_sequential_runs() -> None:
    """Four scenarios, each with its own model (K_p, x_d, F_max) and its own start, stepped by the batch
    kernel in two slices: each ends where `simulate` ends it, bit for bit, with the same folded figures."""
    systems = [build(SimConfig(force="paper", kp=kp, x_d=(x, 0.3), f_max=f))
               for kp, x, f in ((400.0, 0.0, 20.0), (250.0, 0.05, 10.0), (800.0, -0.05, 20.0), (400.0, 0.0, 5.0))]
    rng = np.random.default_rng(7)
    states = np.array([s.initial_state() for s in systems])
    states[:, ADMITTANCE] += rng.normal(scale=0.05, size=states[:, ADMITTANCE].shape)  # different admittance states
    expected, folded = states.copy(), np.zeros((4, N_ACC))
    for b, system in enumerate(systems):
        log = np.empty((500, len(LOG_COLUMNS)))
        done, code = simulate(system.model, system.table, expected[b], np.full((1, 2), np.nan), log)
        assert (done, code) == (500, OK)
        fold_log(folded[b], log, 2, 2, (system.config.x_d[0], system.config.x_d[1], 0.0), system.config.limit,
                 system.model.tau_max)
    models = numba.typed.List([s.model for s in systems])
    limits = np.array([s.config.limit for s in systems])
    acc, status, done = np.zeros((4, N_ACC)), np.full(4, -1, np.int64), np.zeros(4, np.int64)
    arrays = (models, limits, NO_TABLE[0], NO_TABLE[1], np.zeros(2, np.int64), np.zeros(4, np.int64),
              states, np.full(4, 500, np.int64), acc, status, done, None)
    simulate_batch(*arrays, 0, 1)
    simulate_batch(*arrays, 1, 4)
    assert np.all(status == OK) and np.all(done == 500)
    np.testing.assert_array_equal(states, expected)
    np.testing.assert_array_equal(acc, folded)
    assert len({s.model for s in systems}) == 4  # four models, not one shared


def test_numpy_matrix_formulation_agrees_with_the_compiled_step() -> None:
    """benchmarks/numpy_loop.py writes the loop in the paper's matrix notation (M_x, C_x, G_x,
    np.linalg); the compiled step expands it by hand. They must agree to rounding."""
    from benchmarks.numpy_loop import NumpyLoop

    system = build(SimConfig(force="paper"))
    loop = NumpyLoop(system)
    slow = system.initial_state()
    fast = system.initial_state()
    log = np.empty((3000, len(LOG_COLUMNS)))
    assert simulate(system.model, system.table, fast, np.full((1, 2), np.nan), log) == (3000, OK)
    for _ in range(3000):
        slow = loop.step(slow)
    assert not np.any(np.isnan(slow))
    np.testing.assert_allclose(slow, fast, rtol=0, atol=1e-12)  # float rounding over 3000 steps
    assert np.abs(fast[ADMITTANCE]).max() > 0.5  # the admittance really moved
