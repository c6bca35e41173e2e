"""The dashboard's CSV download: the loop's last 30 s, every step, in the smrac run schema."""

from __future__ import annotations

import io

import numpy as np

from app._controls import export_csv
from smrac.config import SimConfig
from smrac.layout import C_HAND, C_T, COL, CSV_COLUMNS, N_AXES, N_JOINTS
from smrac.realtime import RealtimeLoop


def test_export_is_every_recent_step_in_the_run_schema() -> None:
    loop = RealtimeLoop(SimConfig(), scenario="paper", realtime=False, stop_at=40.0)
    loop.start()
    try:
        assert loop.wait_until(40.0, 60.0)
        blob = export_csv(loop)
    finally:
        loop.stop()
    text = blob.decode("ascii")
    assert text.splitlines()[0] == ",".join(CSV_COLUMNS)
    data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
    assert not np.any(np.isnan(data[:, :C_HAND]))  # only the hand columns may be NaN (no hand)
    assert not np.any(np.isnan(data[:, C_HAND + N_AXES:]))  # the applied torque after them
    assert len(CSV_COLUMNS) == C_HAND + N_AXES + N_JOINTS
    assert data.shape == (30_000, len(CSV_COLUMNS))  # the ring's 30 s at dt = 1 ms
    t = data[:, C_T]
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=0, atol=1e-9)
    assert t[-1] == 39.999  # the last step's row (the state before it)
    np.testing.assert_allclose(data[:, COL["f_x"]], 7.5 * np.sin(0.5 * t), atol=1e-12)
