"""The real-time loop: a background thread that steps the closed loop at 1 kHz, paced to the wall clock.

It is the engine under the dashboard and its headless mode. The UI never steps
physics: it sends commands (thread-safe, applied at the next step boundary)
and reads immutable :class:`Snapshot` objects and a decimated :meth:`history`.

- Pacing: every tick runs the steps that are due, at most ``MAX_CATCHUP`` of
  sim time; when more are due the loop drops the backlog (no spiral of death)
  and raises ``behind`` for a second.
- Failures: a non-finite state, a state outside the partition or any exception
  in the step pauses the loop and sets ``error``; Reset recovers.
- Memory: a fixed ring buffer of the last ``history_s`` seconds and O(1) running summaries.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import pathlib
import queue
import threading
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from smrac.arm import _fk, _jacobian
from smrac.config import ForceKind, SimConfig
from smrac.errors import ConfigError, SmracError
from smrac.model import Q1, Q2, QD1, QD2, T, axis_slot, gain_slot
from smrac.reference import region_of
from smrac.sim import Summary, SummaryAccumulator, write_csv
from smrac.step import COL, CSV_COLUMNS, LOG_COLUMNS, OK, STATUS, simulate
from smrac.system import System, build

__all__ = ["RealtimeLoop", "Scenario", "Snapshot"]

Scenario = Literal["drag", "paper", "off"]
SCENARIOS: tuple[Scenario, ...] = ("drag", "paper", "off")
Arr = NDArray[np.float64]

TICK = 0.002  # [s] wall time between ticks; each tick runs the steps that are due
MAX_CATCHUP = 0.05  # [s] at most this much sim time per tick; beyond it the backlog is dropped
FLUSH_EVERY = 0.5  # [s] the recording is flushed at least this often (a crash loses < 1 s)
_RTF_WINDOW = 1.0  # [s] window of the reported real-time factor
_FAST_CHUNK = 5000  # steps per compiled call when running as fast as possible

#: Parameters the live GUI may change, with the SimConfig field each one sets.
LIVE_PARAMS = ("gamma1", "gamma2", "phi", "limit", "spring_k", "spring_d", "kp", "kd",
               "velocity_gain", "f_max")


@dataclasses.dataclass(frozen=True)
class Snapshot:
    """The loop's state at one step boundary, for display. Arrays are copies."""

    t: float
    rtf: float
    behind: bool
    paused: bool
    error: str | None
    q: Arr
    ee: Arr
    ee_vel: Arr
    xr: Arr
    x_d: Arr
    force: Arr
    region: tuple[int, int]
    hand: Arr | None
    kx: Arr  # (2, 2): per axis the active [stiffness, damping] entries of K_x
    lyap: Arr  # (2,) V per axis
    violation: float
    cqlf_ok: bool
    cqlf_message: str
    config: SimConfig
    scenario: str
    steps: int


class RealtimeLoop:
    """Step a SimConfig's closed loop in a background thread.

    Args:
        config: the parameters; the loop's force source follows ``scenario``.
        scenario: "drag" (force from the hand only), "paper" (the paper's force), "off".
        realtime: pace to the wall clock (True) or run as fast as possible.
        record: CSV path; every step is written in the ``smrac run`` schema.
        history_s: seconds of log kept for plots.
        stop_at: sim time [s] at which the loop pauses by itself (headless runs).

    Raises:
        ConfigError: when ``config`` or ``scenario`` is invalid.
    """

    def __init__(self, config: SimConfig, *, scenario: Scenario = "drag", realtime: bool = True,
                 record: str | pathlib.Path | None = None, history_s: float = 30.0,
                 stop_at: float | None = None) -> None:
        _check_scenario(scenario)
        self._scenario: str = scenario
        self._system = build(_with_scenario(config, scenario))
        self._realtime = realtime
        self._stop_at = stop_at
        self._commands: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._hand: tuple[float, float] | None = None
        cap = max(1, round(history_s / config.dt))
        self._ring = np.full((cap, len(LOG_COLUMNS)), np.nan)
        self._ring_n = 0  # rows written in total (the ring holds the last `cap`)
        self._record_path = pathlib.Path(record) if record is not None else None
        self._record_file: Any = None
        self._last_flush = 0.0
        self.recordings: list[pathlib.Path] = []  # files written, a new one after each reset
        self.events: collections.deque[tuple[float, str]] = collections.deque(maxlen=200)
        self._thread: threading.Thread | None = None
        self._pending_config: SimConfig | None = None
        self._anchor = (0.0, 0.0)  # (wall time, sim time) the pacing counts from
        self._running = threading.Event()
        self._wall_start = time.perf_counter()
        self._reset_state()
        self._warm_up()

    # --- commands (any thread) ---------------------------------------------

    def start(self) -> None:
        """Start the background thread (idempotent)."""
        if self._thread is not None:
            return
        if self._record_path is not None:
            self._open_record(self._record_path)
        self._running.set()
        self._wall_start = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="smrac-loop", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread and close the recording."""
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():  # still inside a step: it owns the file until it returns
                return
            self._thread = None
        self._close_record()

    def set_hand(self, point: tuple[float, float] | None) -> None:
        """Couple the hand spring to ``point`` [m] (base frame), or release it (None)."""
        if point is None:
            self._hand = None
            return
        x, y = float(point[0]), float(point[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ConfigError("hand", point, "must be two finite numbers")
        self._hand = (x, y)

    def set_params(self, **changes: float) -> SimConfig:
        """Validate ``changes`` now (ConfigError if bad, nothing applied); apply at the next step.

        Returns the new configuration.
        """
        unknown = sorted(set(changes) - set(LIVE_PARAMS))
        if unknown:
            raise ConfigError(unknown[0], changes[unknown[0]],
                              f"is not a live parameter (one of {', '.join(LIVE_PARAMS)})")
        with self._lock:
            base = self._pending_config or self._system.config
        config = dataclasses.replace(base, **changes)  # type: ignore[arg-type]
        system = build(config)
        with self._lock:
            self._pending_config = system.config
        self._commands.put(("system", system))
        return system.config

    def set_scenario(self, scenario: Scenario) -> None:
        _check_scenario(scenario)
        with self._lock:
            base = self._pending_config or self._system.config
        system = build(_with_scenario(base, scenario))
        with self._lock:
            self._pending_config = system.config
        self._commands.put(("scenario", (scenario, system)))

    def pause(self) -> None:
        self._commands.put(("pause", None))

    def resume(self) -> None:
        self._commands.put(("resume", None))

    def reset(self) -> None:
        """Back to the initial state (t = 0, K_x = 0); clears an error and resumes."""
        self._commands.put(("reset", None))

    # --- reading (any thread) ----------------------------------------------

    def snapshot(self) -> Snapshot:
        with self._lock:
            return self._snap

    def recent_log(self, window_s: float = 30.0) -> Arr:
        """A copy of the last ``window_s`` seconds of log rows, (n, len(LOG_COLUMNS)), oldest first."""
        with self._lock:
            cap = self._ring.shape[0]
            n = min(self._ring_n, cap, max(1, round(window_s / self._system.config.dt)))
            end = self._ring_n % cap
            return self._ring[np.arange(end - n, end) % cap]

    def history(self, window_s: float = 10.0, max_points: int = 600) -> dict[str, Arr]:
        """The last ``window_s`` seconds of the log, decimated to at most ``max_points`` rows.

        The newest row is always kept, so that plots end at the current time.
        """
        rows = self.recent_log(window_s)
        stride = max(1, math.ceil(rows.shape[0] / max_points))
        rows = rows[::-1][::stride][::-1]
        return {name: np.ascontiguousarray(rows[:, k]) for k, name in enumerate(LOG_COLUMNS)}

    def summary(self) -> Summary:
        """The running summary of everything stepped since start or the last reset."""
        with self._lock:
            return self._acc.summary(time.perf_counter() - self._wall_start,
                                     self._snap.error or "ok", sim_time=float(self._state[0]))

    def wait_until(self, t_sim: float, timeout: float,
                   progress: Callable[[int, int], None] | None = None) -> bool:
        """Block until sim time reaches ``t_sim`` or the loop pauses with an error.

        ``progress(steps done, steps in all)`` is called about every 0.2 s.
        """
        deadline = time.perf_counter() + timeout
        dt = self._system.config.dt
        total, shown = int(round(t_sim / dt)), 0.0
        while time.perf_counter() < deadline:
            snap = self.snapshot()
            done = snap.t >= t_sim - 0.5 * dt
            if progress is not None and (done or time.perf_counter() - shown > 0.2):
                progress(min(total, int(round(snap.t / dt))), total)
                shown = time.perf_counter()
            if done or snap.error is not None:
                return done
            time.sleep(0.005)
        return False

    @property
    def system(self) -> System:
        return self._system

    # --- the thread ----------------------------------------------------------

    def _warm_up(self) -> None:
        """Load (or compile) the step kernel now, so that the paced loop starts on time."""
        scratch = np.empty((1, len(LOG_COLUMNS)))
        simulate(self._system.model, self._state.copy(), np.full((1, 2), np.nan), scratch)

    def _reset_state(self) -> None:
        with self._lock:
            self._state = self._system.initial_state()
            self._wall_start = time.perf_counter()
            self._acc = SummaryAccumulator(self._system.config.limit,
                                           self._system.config.threshold, self._system.config.x_d)
            self._ring[:] = np.nan
            self._ring_n = 0
            self._paused = False
            self._error: str | None = None
            self._behind_until = 0.0
            self._rtf = 0.0
            self._pending_config = None
            self._last_row = np.full(len(LOG_COLUMNS), np.nan)
            self._rtf_samples: collections.deque[tuple[float, float]] = collections.deque()
            self._snap = self._make_snapshot()

    def _apply_commands(self) -> bool:
        """Apply queued commands at this step boundary; True if the pacing must restart."""
        restart = False
        while True:
            try:
                kind, arg = self._commands.get_nowait()
            except queue.Empty:
                return restart
            t = float(self._state[0])
            if kind == "system":
                self._swap_system(arg)
                self.events.append((t, "params"))
            elif kind == "scenario":
                self._scenario, system = arg
                self._swap_system(system)
                self.events.append((t, f"scenario {self._scenario}"))
            elif kind == "pause":
                self._paused = True
                self.events.append((t, "pause"))
            elif kind == "resume":
                if self._error is None:
                    self._paused = False
                self.events.append((t, "resume"))
                restart = True
            elif kind == "reset":
                self._reset_state()
                self._rotate_record()
                self.events.append((0.0, "reset"))
                restart = True

    def _swap_system(self, system: System) -> None:
        with self._lock:
            old = self._system
            self._system = system
            if system.model.n_models != old.model.n_models:
                self._state = system.initial_state()
            if self._pending_config is system.config:
                self._pending_config = None
            self._acc.set_limits(system.config.limit, system.config.threshold)

    def _run(self) -> None:
        chunk = np.empty((int(MAX_CATCHUP / self._system.config.dt) + _FAST_CHUNK,
                          len(LOG_COLUMNS)))
        self._anchor = (time.perf_counter(), float(self._state[T]))
        while self._running.is_set():
            tick = time.perf_counter()
            try:
                self._tick(tick, chunk)
            except Exception as exc:  # never let the thread die: pause and say why
                with self._lock:
                    self._paused = True
                    self._error = (f"{type(exc).__name__}: {exc} at t = {float(self._state[T]):.3f} s; "
                                   "paused (Reset recovers)")
                    self._snap = self._make_snapshot()
            if self._realtime:
                spare = TICK - (time.perf_counter() - tick)
                if spare > 0:
                    time.sleep(spare)

    def _tick(self, tick: float, chunk: Arr) -> None:
        """One tick: commands, then the steps that are due (wall-clock anchored)."""
        if self._apply_commands():
            self._anchor = (tick, float(self._state[T]))
        if self._paused or self._stopped_at_end():
            self._record(None)  # keep the flush promise while paused
            self._publish()
            time.sleep(TICK)
            self._anchor = (time.perf_counter(), float(self._state[T]))
            return
        dt = self._system.config.dt
        t_now = float(self._state[T])
        if self._realtime:
            wall0, sim0 = self._anchor
            due = int((sim0 + (tick - wall0) - t_now) / dt + 1e-9)
            cap = int(MAX_CATCHUP / dt)
            if due > cap:  # fell behind: drop the backlog rather than spiral
                self._behind_until = tick + 1.0
                self.events.append((t_now, f"behind: dropped {(due - cap) * dt:.3f} s"))
                due = cap
                self._anchor = (tick, t_now + due * dt)
        else:
            due = _FAST_CHUNK
        if self._stop_at is not None:
            due = min(due, round((self._stop_at - t_now) / dt))
        if due > 0:
            self._advance(chunk[:due])
            self._publish()

    def _stopped_at_end(self) -> bool:
        return self._stop_at is not None and float(self._state[0]) >= self._stop_at - 1e-9

    def _advance(self, rows: Arr) -> None:
        hand = self._hand if self._scenario == "drag" else None
        hands = np.array([hand if hand is not None else (math.nan, math.nan)])
        state = self._state.copy()
        try:
            done, status = simulate(self._system.model, state, hands, rows)
        except Exception as exc:  # a bug or a bad model must not kill the thread
            done, status = 0, -1
            state = self._state  # nothing of the failed call is kept
            message = f"{type(exc).__name__}: {exc}"
        else:
            message = STATUS.get(status, "unknown failure")
        good = rows[:done]
        with self._lock:
            self._state = state
            if done:
                self._acc.add(good)
                self._write_ring(good)
                self._last_row = good[-1].copy()
            if status != OK:
                self._paused = True
                self._error = (f"{message} at t = {float(state[T]):.3f} s; paused. Reset recovers "
                               "(undo the setting that caused it first)")
                self.events.append((float(state[0]), "error"))
        if done:
            self._record(good)

    def _write_ring(self, rows: Arr) -> None:
        cap = self._ring.shape[0]
        if rows.shape[0] >= cap:
            rows = rows[-cap:]
        start = self._ring_n % cap
        first = min(cap - start, rows.shape[0])
        self._ring[start:start + first] = rows[:first]
        self._ring[: rows.shape[0] - first] = rows[first:]
        self._ring_n += rows.shape[0]

    def _open_record(self, path: pathlib.Path) -> None:
        self._record_file = open(path, "w", encoding="ascii", newline="\n")  # noqa: SIM115 (closed in stop)
        self._record_file.write(",".join(CSV_COLUMNS) + "\n")
        self._record_file.flush()
        self._last_flush = time.perf_counter()
        self.recordings.append(path)

    def _close_record(self) -> None:
        if self._record_file is not None:
            self._record_file.flush()
            self._record_file.close()
            self._record_file = None

    def _rotate_record(self) -> None:
        """After a reset t starts again at 0: continue in a new file, so each one replays."""
        if self._record_file is None or self._record_path is None:
            return
        self._close_record()
        p = self._record_path
        self._open_record(p.with_name(f"{p.stem}-{len(self.recordings) + 1}{p.suffix}"))

    def _record(self, rows: Arr | None) -> None:
        """Append rows to the recording; flush at least every FLUSH_EVERY seconds."""
        if self._record_file is None:
            return
        if rows is not None and rows.shape[0]:
            write_csv(self._record_file, rows, header=False)
        now = time.perf_counter()
        if now - self._last_flush >= FLUSH_EVERY:
            self._record_file.flush()
            self._last_flush = now

    def _publish(self) -> None:
        """Update the real-time factor and the snapshot after a tick."""
        now = time.perf_counter()
        with self._lock:
            samples = self._rtf_samples
            samples.append((now, float(self._state[0])))
            while len(samples) > 2 and now - samples[0][0] > _RTF_WINDOW:
                samples.popleft()
            if not self._paused and len(samples) >= 2 and samples[-1][0] > samples[0][0]:
                self._rtf = (samples[-1][1] - samples[0][1]) / (samples[-1][0] - samples[0][0])
            elif self._paused:
                self._rtf = 0.0
            self._snap = self._make_snapshot()

    def _make_snapshot(self) -> Snapshot:
        """Build a Snapshot from the current state (caller holds the lock)."""
        sysm, s, row = self._system, self._state, self._last_row
        m = sysm.model
        x = np.array(_fk(m.l1, m.l2, s[Q1], s[Q2]))
        J = np.array(_jacobian(m.l1, m.l2, s[Q1], s[Q2])).reshape(2, 2)
        regions = []
        kx = np.zeros((2, 2))
        for a in range(2):
            base = axis_slot(a)
            i = region_of(m.H, m.strict, m.cell_start, m.cell_model, s[base], s[base + 1])
            regions.append(i + 1)
            if i >= 0:
                g = gain_slot(a, i, m.n_models)
                kx[a] = s[g], s[g + 1]
        hand = self._hand if self._scenario == "drag" else None
        cfg = sysm.config
        d1 = np.array([s[axis_slot(0) + 2], s[axis_slot(1) + 2]])
        return Snapshot(
            t=float(s[T]), rtf=self._rtf, behind=time.perf_counter() < self._behind_until,
            paused=self._paused, error=self._error, q=s[Q1:Q2 + 1].copy(), ee=x,
            ee_vel=J @ s[QD1:QD2 + 1], xr=np.array(cfg.x_d) + d1, x_d=np.array(cfg.x_d),
            force=np.nan_to_num(row[[COL["f_x"], COL["f_y"]]]), region=(regions[0], regions[1]),
            hand=None if hand is None else np.array(hand), kx=kx,
            lyap=np.array([row[COL["lyap_x"]], row[COL["lyap_y"]]]),
            violation=max(0.0, max(self._acc.violation)),
            cqlf_ok=sysm.cqlf.feasible, cqlf_message=sysm.cqlf.message, config=cfg,
            scenario=self._scenario, steps=self._acc.steps,
        )


def _check_scenario(scenario: str) -> None:
    if scenario not in SCENARIOS:
        raise ConfigError("scenario", scenario, f"must be one of {', '.join(SCENARIOS)}")


def _with_scenario(config: SimConfig, scenario: str) -> SimConfig:
    force: ForceKind = "paper" if scenario == "paper" else "off"
    return config if config.force == force else dataclasses.replace(config, force=force)


def run_headless(config: SimConfig, duration: float, *, scenario: Scenario = "paper",
                 realtime: bool = True, record: str | pathlib.Path | None = None,
                 progress: Callable[[int, int], None] | None = None) -> Summary:
    """Run the real-time loop without any UI for ``duration`` sim seconds and summarise it.

    Raises:
        SmracError: the loop stopped on an error before reaching ``duration``.
    """
    if not duration >= 0:
        raise ConfigError("duration", duration, "must be >= 0 s")
    loop = RealtimeLoop(config, scenario=scenario, realtime=realtime, record=record,
                        stop_at=duration)
    loop.start()
    try:
        timeout = (duration * 2.0 + 10.0) if realtime else (duration + 60.0)
        reached = loop.wait_until(duration, timeout, progress)
    finally:
        loop.stop()
    summary = loop.summary()
    if not reached:
        raise SmracError(f"headless run stopped early: {loop.snapshot().error or 'timed out'}")
    return summary
