"""The real-time loop under the dashboard: pacing, commands at step boundaries, pause/reset, failures."""

from __future__ import annotations

import dataclasses
import math
import pathlib
import time

import numpy as np
import pytest

from smrac.commands import SwapSystem
from smrac.config import SimConfig
from smrac.csv_log import read_hand_csv, write_csv
from smrac.errors import ConfigError
from smrac.layout import T
from smrac.realtime import RealtimeLoop, run_headless
from smrac.sim import run
from smrac.status import RunStatus
from smrac.step import COL, CSV_COLUMNS, NOT_FINITE, OK, STATUS, simulate
from smrac.system import build

_RTF_TOL = 0.02  # the dashboard's target: the real-time factor stays within 2 %
_POLL = 10.0  # [s] generous: CI machines are shared


def _poll(predicate, timeout: float = _POLL) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return False


@pytest.fixture
def loop():  # type: ignore[no-untyped-def]
    loops: list[RealtimeLoop] = []

    def make(**kwargs):  # type: ignore[no-untyped-def]
        lp = RealtimeLoop(SimConfig(), **kwargs)
        loops.append(lp)
        lp.start()
        return lp

    yield make
    for lp in loops:
        lp.stop()


def test_pacing_keeps_real_time(loop) -> None:  # type: ignore[no-untyped-def]
    lp = loop(scenario="paper")
    assert lp.wait_until(0.5, _POLL)
    t0, w0 = lp.snapshot().t, time.perf_counter()
    time.sleep(3.0)
    t1, w1 = lp.snapshot().t, time.perf_counter()
    rtf = (t1 - t0) / (w1 - w0)
    assert abs(rtf - 1.0) <= _RTF_TOL, f"real-time factor {rtf:.4f}"
    assert abs(lp.snapshot().rtf - 1.0) <= 0.05


def test_headless_fast_matches_the_offline_run() -> None:
    """The loop's chunked stepping is the offline run's stepping: same summary figures."""
    cfg = SimConfig(duration=5.0)
    live = run_headless(cfg, 5.0, scenario="paper", realtime=False)
    offline = run(build(cfg)).summary
    assert live.steps == offline.steps == 5000
    assert live.max_abs_d1 == offline.max_abs_d1
    assert live.max_abs_tau == offline.max_abs_tau
    assert live.switches == offline.switches


def test_params_apply_at_a_step_boundary(loop) -> None:  # type: ignore[no-untyped-def]
    """The loop's log equals an offline run whose Γ1 changes at exactly the step it reports."""
    lp = loop(scenario="paper")
    assert lp.wait_until(0.2, _POLL)
    new = lp.set_params(gamma1=321.0)
    assert new.gamma1 == 321.0
    assert _poll(lambda: lp.snapshot().config.gamma1 == 321.0)
    t_applied = next(t for t, what in list(lp.events) if what == "params")
    assert lp.wait_until(t_applied + 0.3, _POLL)
    live = lp.recent_log(30.0)
    k = round(t_applied / 1e-3)
    assert live[0, COL["t"]] == 0.0 and live.shape[0] > k + 200
    # offline: k steps with Γ1 = 200, then the rest with Γ1 = 321, from the same state
    old_sys, new_sys = build(SimConfig(force="paper")), build(SimConfig(force="paper", gamma1=321.0))
    state = old_sys.initial_state()
    hands = np.full((1, 2), np.nan)
    offline = np.empty_like(live)
    assert simulate(old_sys.model, old_sys.table, state, hands, offline[:k]) == (k, OK)
    assert simulate(new_sys.model, new_sys.table, state, hands, offline[k:]) == (live.shape[0] - k, OK)
    assert not np.any(np.isnan(offline[:, : COL["hand_x"]]))
    np.testing.assert_array_equal(live, offline)
    # and the change mattered: with Γ1 = 200 throughout, the rows after k differ
    state = old_sys.initial_state()
    unchanged = np.empty_like(live)
    simulate(old_sys.model, old_sys.table, state, hands, unchanged)
    assert np.array_equal(unchanged[:k], live[:k], equal_nan=True)
    assert not np.array_equal(unchanged[k:], live[k:], equal_nan=True)


def test_bad_params_are_refused_and_nothing_changes(loop) -> None:  # type: ignore[no-untyped-def]
    lp = loop(scenario="paper")
    with pytest.raises(ConfigError, match=r"^phi = 0.6: must lie in \[0, 0.5\)$"):
        lp.set_params(phi=0.6)
    with pytest.raises(ConfigError, match="beyond the arm's reach"):
        lp.set_params(limit=1.3)
    with pytest.raises(ConfigError, match="is not a live parameter"):
        lp.set_params(dt=0.002)
    time.sleep(0.05)
    assert lp.snapshot().config.phi == 0.002 and lp.snapshot().config.limit == 1.0


def test_pause_resume_and_reset(loop) -> None:  # type: ignore[no-untyped-def]
    lp = loop(scenario="paper")
    assert lp.wait_until(0.3, _POLL)
    lp.pause()
    assert _poll(lambda: lp.snapshot().paused)
    t_paused = lp.snapshot().t
    time.sleep(0.2)
    assert lp.snapshot().t == t_paused
    lp.resume()
    assert _poll(lambda: lp.snapshot().t > t_paused + 0.05)
    lp.reset()
    assert _poll(lambda: lp.snapshot().t < 0.1)
    snap = lp.snapshot()
    assert np.all(np.isfinite(snap.q))
    assert snap.violation == 0.0


def test_error_pauses_and_reset_recovers(loop) -> None:  # type: ignore[no-untyped-def]
    lp = loop(scenario="paper")
    assert lp.wait_until(0.1, _POLL)
    # K_p = 1e9 is refused by set_params now (smrac.stability: the sampled PD loop diverges at
    # dt = 1 ms), so the diverging model is injected behind it, as a bug would bring it in.
    with pytest.raises(ConfigError, match="sampled PD loop unstable"):
        lp.set_params(kp=1e9)
    system = lp.system
    # (without torque limits: at the URDF's the saturated arm drifts into the base instead of diverging)
    unlimited = system.model._replace(kp=1e9, tau_max=(math.inf,) * len(system.model.tau_max))  # its padded length
    lp._commands.put(SwapSystem(dataclasses.replace(system, model=unlimited)))
    assert _poll(lambda: lp.snapshot().error is not None)
    snap = lp.snapshot()
    assert snap.paused
    # The status is a value, and the snapshot's and the summary's text read back to it: the step's own
    # words and the time it stopped at (the hint that Reset recovers is the faces', test_app_views.py).
    status = lp.status
    assert status.kind == "stopped" and status.detail == STATUS[NOT_FINITE]
    assert status.time == snap.t > 0.1
    assert snap.error == lp.summary().status == str(status)
    assert RunStatus.parse(snap.error) == RunStatus.stopped(STATUS[NOT_FINITE], round(snap.t, 4))
    lp.resume()  # a stopped run stays paused until a Reset
    time.sleep(0.05)
    assert lp.snapshot().paused and lp.snapshot().t == snap.t
    assert lp._thread is not None and lp._thread.is_alive()  # the thread survived
    assert np.all(np.isfinite(snap.q))  # the last good state is kept
    lp.set_params(kp=410.0)  # a valid setting rebuilds the model
    lp.reset()
    assert _poll(lambda: lp.snapshot().error is None and lp.snapshot().t > 0.2)
    assert lp.status == RunStatus() and lp.summary().status == "ok"


def test_a_snapshot_that_fails_pauses_the_loop_and_never_raises_in_its_reader(
        loop, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    """The snapshot is made by the thread that reads it; a failure there (a bug, injected here) pauses the
    loop with the error shown, as a failing step does, and the reader gets the last good state."""
    from smrac import realtime

    lp = loop(scenario="paper")
    assert lp.wait_until(0.1, _POLL)

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("a broken snapshot")

    monkeypatch.setattr(realtime, "take_snapshot", broken)
    assert _poll(lambda: lp.snapshot().paused)
    snap = lp.snapshot()
    assert snap.error is not None and snap.error == str(lp.status)
    assert RunStatus.parse(snap.error).detail == "RuntimeError: a broken snapshot (making the loop's snapshot)"
    assert np.all(np.isfinite(snap.q)) and snap.t >= 0.1
    assert "error" in [e for _, e in lp.events]
    time.sleep(0.05)  # a tick that began before the pause may end after it
    t_paused = lp._state[T]
    time.sleep(0.2)
    assert lp._state[T] == t_paused  # the loop does not step on
    lp.reset()  # still broken: the loop's own thread makes the reset's snapshot, and fails the same way
    assert _poll(lambda: lp._state[T] < t_paused and lp.snapshot().paused and lp.snapshot().error is not None)
    assert lp.status.detail == "RuntimeError: a broken snapshot (making the loop's snapshot)"
    assert lp._thread is not None and lp._thread.is_alive()
    monkeypatch.undo()
    lp.reset()
    assert _poll(lambda: lp.snapshot().error is None and lp.snapshot().t > 0.2)


def test_drag_hand_pushes_and_release_stops(loop) -> None:  # type: ignore[no-untyped-def]
    lp = loop(scenario="drag")
    assert lp.wait_until(0.05, _POLL)
    ee0 = lp.snapshot().ee.copy()
    assert np.all(lp.snapshot().force == 0.0)
    lp.set_hand((ee0[0] + 0.2, ee0[1]))
    assert _poll(lambda: lp.snapshot().force[0] > 1.0)
    assert _poll(lambda: lp.snapshot().ee[0] > ee0[0] + 0.05)
    lp.set_hand(None)
    assert _poll(lambda: np.all(lp.snapshot().force == 0.0))


def test_drag_force_saturates_at_f_max(loop) -> None:  # type: ignore[no-untyped-def]
    lp = loop(scenario="drag")
    assert lp.wait_until(0.05, _POLL)
    ee0 = lp.snapshot().ee.copy()
    lp.set_hand((ee0[0] + 5.0, ee0[1] + 5.0))  # k_s · 7 m = 280 N before saturation
    assert _poll(lambda: np.linalg.norm(lp.snapshot().force) > 19.0)
    assert np.linalg.norm(lp.snapshot().force) == pytest.approx(20.0, rel=1e-12)
    lp.set_hand(None)


def test_history_is_bounded_and_decimated(loop) -> None:  # type: ignore[no-untyped-def]
    lp = loop(scenario="paper", history_s=1.0)
    assert lp.wait_until(1.5, _POLL)
    hist = lp.history(window_s=10.0, max_points=100)
    assert set(hist) >= set(CSV_COLUMNS) | {"lyap_x", "lyap_y"}
    n = len(hist["t"])
    assert 0 < n <= 100
    assert np.all(np.diff(hist["t"]) > 0)
    assert hist["t"][-1] - hist["t"][0] <= 1.0  # only the ring's one second is kept
    assert lp._ring.capacity == 1000


def test_recording_is_flushed_and_replayable(tmp_path: pathlib.Path) -> None:
    """A live drag recorded to CSV replays offline through the same spring, byte for byte."""
    path = tmp_path / "rec.csv"
    lp = RealtimeLoop(SimConfig(), scenario="drag", record=path)
    lp.start()
    try:
        assert lp.wait_until(0.2, _POLL)
        ee = lp.snapshot().ee
        lp.set_hand((ee[0] + 0.1, ee[1]))
        assert lp.wait_until(1.2, _POLL)
        # FLUSH_EVERY is 0.5 s: the file on disk catches up without stop()
        assert _poll(lambda: path.read_text(encoding="ascii").count("\n") - 1 >= 1000)
        lp.set_hand(None)
        assert lp.wait_until(lp.snapshot().t + 0.2, _POLL)
    finally:
        lp.stop()
    text = path.read_text(encoding="ascii")
    assert text.splitlines()[0] == ",".join(CSV_COLUMNS)
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(np.diff(data[:, COL["t"]]), 1e-3, rtol=0, atol=1e-9)
    hand = data[:, CSV_COLUMNS.index("hand_x")]
    assert np.isnan(hand[0]) and np.isfinite(hand).any() and np.isnan(hand[-1])
    hands = read_hand_csv(path, 1e-3)
    replay = run(build(SimConfig(force="off", duration=hands.shape[0] * 1e-3)), hands=hands)
    out = tmp_path / "replay.csv"
    write_csv(out, replay.log)
    assert out.read_bytes() == path.read_bytes()


def test_reset_starts_a_new_recording(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "rec.csv"
    lp = RealtimeLoop(SimConfig(), scenario="paper", record=path)
    lp.start()
    try:
        assert lp.wait_until(0.3, _POLL)
        lp.reset()
        assert _poll(lambda: len(lp.recordings) == 2)
        assert lp.wait_until(0.3, _POLL)
    finally:
        lp.stop()
    assert lp.recordings == [path, tmp_path / "rec-2.csv"]
    for file in lp.recordings:
        t = np.loadtxt(file, delimiter=",", skiprows=1, usecols=COL["t"])
        assert t[0] == 0.0 and np.all(np.diff(t) > 0)  # each file replays on its own


def test_a_controller_switch_continues_the_recording(tmp_path: pathlib.Path) -> None:
    """A switch to a controller of the other family restarts the loop from rest, and used to start a new
    file each time (200 switches, 201 files): now the file goes on, its clock with it, and only a Reset
    starts FILE-2.csv."""
    path = tmp_path / "rec.csv"
    lp = RealtimeLoop(SimConfig(), scenario="paper", record=path)
    lp.start()
    try:
        assert lp.wait_until(0.1, _POLL)
        for name in ("compliant", "paper", "stiff", "certified"):
            before = lp.snapshot().t
            lp.set_controller(name)
            assert _poll(lambda before=before: lp.snapshot().t < before)  # restarted from rest: the other family
            assert lp.wait_until(0.05, _POLL)
        assert lp.recordings == [path]
        lp.reset()
        assert _poll(lambda: len(lp.recordings) == 2)
        assert lp.wait_until(0.05, _POLL)
    finally:
        lp.stop()
    assert lp.recordings == [path, tmp_path / "rec-2.csv"]
    t = np.loadtxt(path, delimiter=",", skiprows=1, usecols=COL["t"])
    # the five segments waited for (0.1 s, then 0.05 s after each switch) are all in it, each perhaps ending a
    # step before its wait saw the target (an idle machine has no time to spare between them)
    assert t[0] == 0.0 and t[-1] >= 0.3 - 5e-3
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=0, atol=1e-9)  # one clock over the four restarts
    assert read_hand_csv(path, 1e-3).shape[0] == t.shape[0]  # so it still replays
    t2 = np.loadtxt(tmp_path / "rec-2.csv", delimiter=",", skiprows=1, usecols=COL["t"])
    assert t2[0] == 0.0 and np.all(np.diff(t2) > 0)


def test_headless_rejects_negative_duration() -> None:
    with pytest.raises(ConfigError, match=r"^duration = -1.0: must be >= 0 s$"):
        run_headless(SimConfig(), -1.0)


def test_force_column_matches_spring_law(loop) -> None:  # type: ignore[no-untyped-def]
    """F = k_s (p_hand − x) − d_s ẋ, recomputed at every step from the latest hand point."""
    lp = loop(scenario="drag")
    assert lp.wait_until(0.05, _POLL)
    ee0 = lp.snapshot().ee.copy()
    lp.set_hand((ee0[0] + 0.1, ee0[1]))
    assert lp.wait_until(lp.snapshot().t + 0.5, _POLL)
    h = lp.history(window_s=0.3, max_points=10_000)
    ok = np.isfinite(h["hand_x"])
    fx = h["f_x"][ok]
    x = h["ee_x"][ok]
    # velocity from the logged positions (central differences) is close enough for the damper term
    vx = np.gradient(x, h["t"][ok])
    expected = 40.0 * (h["hand_x"][ok] - x) - 2.0 * vx
    assert not np.any(np.isnan(fx))
    np.testing.assert_allclose(fx[1:-1], expected[1:-1], atol=2e-3)
    assert math.isclose(float(h["hand_x"][ok][-1]), float(ee0[0] + 0.1))
    assert COL["hand_x"] == CSV_COLUMNS.index("hand_x")


def test_the_live_summary_is_the_whole_log_folded_at_once() -> None:
    """The loop folds its rows lazily (a few ticks at a time, or when read): its summary equals one fold of
    the whole log, and a loop nobody reads makes no snapshot per tick."""
    from smrac import realtime
    from smrac.sim import SummaryAccumulator

    made: list[float] = []
    lp = RealtimeLoop(SimConfig(), scenario="paper", stop_at=1.5)
    original = lp._make_snapshot

    def counted():  # type: ignore[no-untyped-def]
        made.append(1.0)
        return original()

    lp._make_snapshot = counted  # type: ignore[method-assign]
    lp.start()
    try:
        time.sleep(0.6)  # about 300 ticks that nobody reads
        assert len(made) <= 2, f"{len(made)} snapshots made in 300 ticks"
        assert lp.wait_until(1.5, _POLL)
        live = lp.summary()
        log = lp.recent_log(30.0)
    finally:
        lp.stop()
    assert log.shape[0] == 1500 and realtime.FOLD_ROWS < 1500
    once = SummaryAccumulator.for_system(lp.system)
    once.add(log)
    want = once.summary(live.wall_time, sim_time=live.sim_time).as_dict()
    assert live.as_dict() == want


def test_the_loop_says_whether_its_kernels_came_from_the_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    """A second loop of one configuration loads the kernels the first compiled (or loaded): from_cache is True,
    so the faces say "loading", not "first run on this machine". Where numba finds nothing in its cache (made
    to here: the kernels then load all the same), it is False, and the faces say that it compiles."""
    import smrac.realtime

    RealtimeLoop(SimConfig(duration=1.0), scenario="paper", realtime=False)
    again = RealtimeLoop(SimConfig(duration=1.0), scenario="paper", realtime=False)
    assert again.from_cache is True
    monkeypatch.setattr(smrac.realtime, "is_compiled", lambda system: False)
    cold = RealtimeLoop(SimConfig(duration=1.0), scenario="paper", realtime=False)
    assert cold.from_cache is False
