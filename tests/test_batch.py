"""The batch axis wraps the one step function: a batch equals the same runs one by one."""

from __future__ import annotations

import numpy as np

from smrac.config import SimConfig
from smrac.layout import ADMITTANCE
from smrac.step import LOG_COLUMNS, OK, simulate, simulate_batch
from smrac.system import build


def test_batch_equals_sequential_runs() -> None:
    system = build(SimConfig(force="paper"))
    rng = np.random.default_rng(7)
    base = system.initial_state()
    states = np.tile(base, (4, 1))
    states[:, ADMITTANCE] += rng.normal(scale=0.05, size=states[:, ADMITTANCE].shape)  # different admittance states
    hands = np.array([[np.nan, np.nan], [0.2, 0.4], [-0.1, 0.2], [np.nan, np.nan]])
    expected = states.copy()
    for b in range(4):
        log = np.empty((500, len(LOG_COLUMNS)))
        done, code = simulate(system.model, system.table, expected[b], hands[b:b + 1].copy(), log)
        assert (done, code) == (500, OK)
    status = np.full(4, -1, dtype=np.int64)
    simulate_batch(system.model, system.table, states, hands, 500, status)
    assert np.all(status == OK)
    assert not np.any(np.isnan(states))
    np.testing.assert_array_equal(states, expected)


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
