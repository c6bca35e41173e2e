"""The real-time loop: a background thread that steps the closed loop at 1 kHz, paced to the wall clock.

It is the engine under the dashboard and its headless mode. The UI never steps
physics: it sends commands (thread-safe, applied at the next step boundary)
and reads immutable :class:`~smrac.snapshot.Snapshot` objects and a decimated
:meth:`RealtimeLoop.history`. Its parts, one module each:

- :mod:`smrac.pacing`: the steps due at each tick, counted from an anchor, and the real-time factor;
- :mod:`smrac.ringlog`: the bounded history for plots;
- :mod:`smrac.recorder`: the CSV recording, one file per reset;
- :mod:`smrac.snapshot`: what the faces read;
- :mod:`smrac.commands`: what the faces send.

Failures: a non-finite state, a state outside the partition, a safety stop or any exception
in the step pauses the loop; its :attr:`RealtimeLoop.status` (a :class:`~smrac.status.RunStatus`) says
what stopped it and when, and the snapshot's ``error`` is that status's text, which
:meth:`RunStatus.parse <smrac.status.RunStatus.parse>` reads back. Reset recovers; the faces say so where
they show a paused run. So does an exception while a reader's thread makes the snapshot (a bug): the reader
gets the last good one.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import pathlib
import pickle
import queue
import threading
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from typing_extensions import assert_never

from smrac.batch import model_family
from smrac.commands import SCENARIOS, Command, Pause, Reset, Resume, Scenario, SetScenario, SwapSystem
from smrac.config import ForceKind, SimConfig
from smrac.controllers import ControllerName
from smrac.errors import ConfigError, SmracError
from smrac.layout import T
from smrac.pacing import Pacer, RateMeter
from smrac.recorder import CsvRecorder
from smrac.ringlog import RingLog
from smrac.sim import Summary, SummaryAccumulator
from smrac.snapshot import LoopStatus, Snapshot, take_snapshot
from smrac.status import RunStatus
from smrac.step import OK, STATUS, simulate
from smrac.system import System, build
from smrac.warmup import Helper, compile_loop, is_compiled, start_helper

__all__ = ["MAX_LIVE_DURATION", "MIN_LIVE_DT", "RealtimeLoop", "Scenario", "Snapshot", "check_live_run",
           "run_headless"]

#: A switched and a fixed controller: one family for the built-in models and partition (smrac.model.FAMILY),
#: two for a custom partition or set of models. The loop loads the kernels of each before it starts.
FAMILY_REPRESENTATIVES: tuple[ControllerName, ...] = ("paper", "compliant")

Arr = NDArray[np.float64]

TICK = 0.002  # [s] wall time between ticks; each tick runs the steps that are due
#: [s] at most this much sim time per tick; beyond it the backlog is dropped. Sized to the
#: cost of a step (~1 µs): a whole second of catch-up is ~1 ms of CPU, so any stall short of
#: a suspended process (GIL hand-offs, a busy core, a garbage collection) is made up, not lost.
MAX_CATCHUP = 1.0
#: [s] how often :meth:`RealtimeLoop.wait_until` reads the snapshot; each read after a tick folds the new rows
#: and makes one. A paced paper run waited on took 16–20 % of a core, loop included, at 5 ms; at 20 ms it takes
#: 10–12 %, and the wait returns at most 20 ms late.
WAIT_POLL = 0.02
#: [s] the longest wait for a compile helper (smrac.warmup) before this process compiles the family itself
HELPER_TIMEOUT = 600.0
_RTF_WINDOW = 1.0  # [s] window of the reported real-time factor
_BEHIND_SHOWN = 1.0  # [s] how long a dropped backlog keeps ``behind`` raised
_FAST_CHUNK = 5000  # steps per compiled call when running as fast as possible
#: Rows folded into the running summary at once. A fold costs about the same for 2 rows as for 250
#: (~120 µs of numpy calls), and a snapshot ~70 µs: done at every 2 ms tick they took most of the
#: loop thread (a third of a core for the two-link). Both are now made when read (snapshot, summary),
#: and the fold at least every FOLD_ROWS steps.
FOLD_ROWS = 256
#: [s] the smallest live step: the loop keeps every step of its 30 s plot history and sizes a
#: tick's rows for MAX_CATCHUP, so below 0.1 ms its buffers pass 70 MB (and real time is out of reach).
MIN_LIVE_DT = 1e-4
#: [s] the longest live run (~32 years): it is waited for on the wall clock, and threading's waits take
#: at most TIMEOUT_MAX (~292 years); anything longer is a typo, not a plan.
MAX_LIVE_DURATION = 1e9

#: Parameters the live GUI may change, with the SimConfig field each one sets.
LIVE_PARAMS = ("gamma1", "gamma2", "phi", "limit", "spring_k", "spring_d", "kp", "kd",
               "velocity_gain", "f_max", "payload", "sensor_noise")


class RealtimeLoop:
    """Step a SimConfig's closed loop in a background thread.

    Args:
        config: the parameters; the loop's force source follows ``scenario``.
        scenario: "drag" (force from the hand only), "paper" (the paper's force), "off".
        realtime: pace to the wall clock (True) or run as fast as possible.
        record: CSV path; every step is written in the ``smrac run`` schema.
        history_s: seconds of log kept for plots.
        stop_at: sim time [s] at which the loop pauses by itself (headless runs).
        warm: load or compile the kernels now (True), or in the loop's thread before its first step
            (False: a server can answer while a first run on a machine compiles; see ``compiling``).

    Raises:
        ConfigError: when ``config`` or ``scenario`` is invalid.
    """

    def __init__(self, config: SimConfig, *, scenario: Scenario = "drag", realtime: bool = True,
                 record: str | pathlib.Path | None = None, history_s: float = 30.0,
                 stop_at: float | None = None, warm: bool = True) -> None:
        _check_scenario(scenario)
        check_live_run(config.dt, stop_at)
        self._scenario: Scenario = scenario
        self._system = build(_with_scenario(config, scenario))
        self._realtime = realtime
        self._stop_at = stop_at
        self._commands: queue.SimpleQueue[Command] = queue.SimpleQueue()
        self._lock = threading.Lock()  # guards the state, the ring, the summary and the snapshot
        self._hand: tuple[float, ...] | None = None
        self._width = len(self._system.layout.LOG_COLUMNS)  # the arm's; a live change keeps the arm
        self._ring = RingLog(max(1, round(history_s / config.dt)), self._width)
        self._recorder = CsvRecorder(record, layout=self._system.layout) if record is not None else None
        self.events: collections.deque[tuple[float, str]] = collections.deque(maxlen=200)
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self._pending_config: SimConfig | None = None
        self._pacer = Pacer(config.dt, MAX_CATCHUP)
        self._rate = RateMeter(_RTF_WINDOW)
        # Set by _reset_state:
        self._state: Arr = np.empty(0)
        self._wall_start = 0.0
        self._acc = SummaryAccumulator.for_system(self._system)
        self._unfolded: list[Arr] = []  # rows stepped and not yet in the summary, oldest first
        self._unfolded_rows = 0
        self._stale = False  # the state moved on since the snapshot was made
        self._paused = False  # by a Pause, or by a failure (then the status is not ok)
        self._status = RunStatus()  # ok, or what stopped the run and when
        self._behind_until = 0.0
        self._dropped = 0.0
        self._last_row: Arr = np.full(self._width, np.nan)
        self._snap: Snapshot
        self.compiling = threading.Event()
        """Set while the loop's thread loads or compiles its kernels (``warm=False``), before its first step."""
        if not warm:
            self.compiling.set()  # done by the thread, so that a server can answer meanwhile
        self._reset_state()
        self.compile_started: float | None = None
        self.compile_seconds: float | None = None
        """How long that took [s], once done."""
        self.from_cache: bool | None = None
        """Whether the loop's own kernels were in numba's disk cache then (a load, not a compile); None: not yet."""
        self._helpers: dict[tuple[int, int, int], Helper] = {}  # model family -> its compiling helper
        if warm:
            self._warm_up()

    # --- commands (any thread) ---------------------------------------------

    def start(self) -> None:
        """Start the background thread (idempotent)."""
        if self._thread is not None:
            return
        if self._recorder is not None:
            self._recorder.open()
        self._running.set()
        self._wall_start = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="smrac-loop", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread and close the recording."""
        self._running.clear()
        self._stop_helpers()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():  # still inside a step: it owns the file until it returns
                return
            self._thread = None
        if self._recorder is not None:
            self._recorder.close()

    def set_hand(self, point: tuple[float, ...] | None) -> None:
        """Couple the hand spring to ``point`` [m] (base frame; x, y, and z for a spatial arm, where a
        point without z keeps the end-effector's), or release it (None)."""
        if point is None:
            self._hand = None
            return
        n_axes = self._system.model.n_axes
        values = tuple(float(v) for v in point)
        if n_axes == 3 and len(values) == 2:
            values = (*values, float(self.snapshot().ee[2]))
        if len(values) != n_axes or not all(math.isfinite(v) for v in values):
            raise ConfigError("hand", point, f"must be {n_axes} finite numbers")
        self._hand = values

    def check_params(self, **changes: float) -> SimConfig:
        """The configuration ``changes`` would give, validated field by field (ConfigError if bad).

        Nothing is applied and nothing is built (no LMI, no URDF): a quick first check.
        """
        unknown = sorted(set(changes) - set(LIVE_PARAMS))
        if unknown:
            raise ConfigError(unknown[0], changes[unknown[0]],
                              f"is not a live parameter (one of {', '.join(LIVE_PARAMS)})")
        with self._lock:
            base = self._pending_config or self._system.config
        return dataclasses.replace(base, **changes)  # type: ignore[arg-type]

    def set_params(self, **changes: float) -> SimConfig:
        """Validate ``changes`` now (ConfigError if bad, nothing applied); apply at the next step.

        Returns the new configuration.
        """
        system = build(self.check_params(**changes))
        with self._lock:
            self._pending_config = system.config
        self._commands.put(SwapSystem(system))
        return system.config

    def set_controller(self, name: str) -> SimConfig:
        """Switch controller (ConfigError if it cannot run here); it takes over at the next step
        boundary, from the current state where the states agree, from rest otherwise.

        Returns the new configuration.
        """
        with self._lock:
            base = self._pending_config or self._system.config
        system = build(dataclasses.replace(base, controller=name))  # type: ignore[arg-type]
        with self._lock:
            self._pending_config = system.config
        self._commands.put(SwapSystem(system))
        return system.config

    def set_scenario(self, scenario: Scenario) -> None:
        _check_scenario(scenario)
        with self._lock:
            base = self._pending_config or self._system.config
        system = build(_with_scenario(base, scenario))
        with self._lock:
            self._pending_config = system.config
        self._commands.put(SetScenario(scenario, system))

    def pause(self) -> None:
        self._commands.put(Pause())

    def resume(self) -> None:
        self._commands.put(Resume())

    def reset(self) -> None:
        """Back to the initial state (t = 0, K_x = 0); clears an error and resumes."""
        self._commands.put(Reset())

    # --- reading (any thread) ----------------------------------------------

    @property
    def recordings(self) -> list[pathlib.Path]:
        """The recording's files so far, a new one after each reset."""
        return list(self._recorder.files) if self._recorder is not None else []

    def snapshot(self) -> Snapshot:
        """The loop's state now, made when asked for (once per tick at most).

        The reader's thread makes it (the display's, a page's handler, a headless wait). If that fails,
        which would be a bug, the loop pauses and says why, as for a failing step, and the reader gets
        the last good snapshot marked so: it never raises in a reader.
        """
        with self._lock:
            if self._stale:
                self._refresh()
            return self._snap

    def recent_log(self, window_s: float = 30.0) -> Arr:
        """A copy of the last ``window_s`` seconds of log rows, (n, len(LOG_COLUMNS)), oldest first."""
        with self._lock:
            return self._ring.last(round(window_s / self._system.config.dt))

    def history(self, window_s: float = 10.0, max_points: int = 600) -> dict[str, Arr]:
        """The last ``window_s`` seconds of the log, decimated to at most ``max_points`` rows.

        The newest row is always kept, so that plots end at the current time.
        """
        rows = self.recent_log(window_s)
        stride = max(1, math.ceil(rows.shape[0] / max_points))
        rows = rows[::-1][::stride][::-1]
        return {name: np.ascontiguousarray(rows[:, k]) for k, name in enumerate(self._system.layout.LOG_COLUMNS)}

    @property
    def status(self) -> RunStatus:
        """How the run stands: ok while it runs (or is paused by hand), or what stopped it and when; a Reset
        makes it ok again."""
        with self._lock:
            return self._status

    def summary(self) -> Summary:
        """The running summary of everything stepped since start or the last reset; its ``status`` is
        :attr:`status`'s text."""
        with self._lock:
            self._fold()
            return self._acc.summary(time.perf_counter() - self._wall_start,
                                     self._status, sim_time=float(self._state[T]))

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
            time.sleep(WAIT_POLL)
        return False

    @property
    def system(self) -> System:
        return self._system

    # --- the thread ----------------------------------------------------------

    def _warm_up(self) -> None:
        """Load (or compile) the step kernel now, so that the paced loop starts on time.

        For every model family a switch of controller can reach (:func:`smrac.batch.model_family`; each is
        a type of its own, whose first switch would compile for 10–40 s while someone drags the arm). The
        seven controllers share one (:data:`smrac.model.FAMILY`); a custom partition or set of models gives
        the switched ones another. Where they are not compiled yet, the other family compiles in a helper
        process (:mod:`smrac.warmup`) on the other core while this thread compiles its own. In the loop's
        thread (``warm=False``) the loop then starts when its own is ready, and a first switch to the other
        family waits for the helper (:meth:`_await_family`) and loads its kernels from the cache; from the
        constructor (``warm=True``) both are waited for here. ``from_cache``: no compile in this thread."""
        self.from_cache = is_compiled(self._system)
        others: list[System] = []
        for name in FAMILY_REPRESENTATIVES:
            try:
                other = build(dataclasses.replace(self._system.config, controller=name, force="off",
                                                  force_table=None))
            except SmracError:  # e.g. a custom partition: that family cannot be switched to anyway
                continue
            family = model_family(other)
            if family != model_family(self._system) and family not in (model_family(o) for o in others):
                others.append(other)
        try:
            for other in others:
                if is_compiled(other):
                    continue
                try:
                    self._helpers[model_family(other)] = start_helper(other.config)
                except (OSError, pickle.PicklingError):  # no helper here: this thread compiles it below
                    self.from_cache = False
                    continue
                if self._thread is not None and not self._running.is_set():
                    return  # stopped meanwhile (the finally stops the helper)
            compile_loop(self._system)
            for other in others:
                if model_family(other) not in self._helpers:
                    compile_loop(other)
                elif self._thread is None:  # warm=True: the caller wants every family ready on return
                    self._await_family(other)
        finally:
            if self._thread is None or not self._running.is_set():
                self._stop_helpers()

    def _stop_helpers(self) -> None:
        while self._helpers:
            try:
                _, helper = self._helpers.popitem()
            except KeyError:  # the other thread took the last one
                return
            helper.stop()

    def _await_family(self, system: System | None = None) -> bool:
        """Before the first step of a family that a helper compiles (``system``'s, by default the loop's):
        wait for it, then load its kernels from the cache (or, if it failed, name the failure in the
        events and compile them here), saying so on ``compiling`` (in the loop's thread) unless it is
        only a load. Whether it waited: the caller then restarts its pacing."""
        system = self._system if system is None else system
        helper = self._helpers.pop(model_family(system), None)
        if helper is None:
            return False
        slow = self._thread is not None and (not helper.done() or helper.failure() is not None)
        if slow:
            self.compile_started, self.from_cache = time.perf_counter(), False  # the helper compiles it
            self.compiling.set()
            self._publish()
        deadline = time.monotonic() + HELPER_TIMEOUT
        try:
            while (self._running.is_set() or self._thread is None) and not helper.wait(0.1):
                if time.monotonic() > deadline:
                    self.events.append((float(self._state[T]), f"the compile helper took over {HELPER_TIMEOUT:.0f} s;"
                                        " compiling here"))
                    break
            if not (self._running.is_set() or self._thread is None):
                return slow  # stopped: nothing to load, no failure to report
            failure = helper.failure()
            if failure is not None:
                self.events.append((float(self._state[T]), f"the compile helper failed: {failure}"))
            compile_loop(system)
        finally:
            helper.stop()
            if slow:
                self.compile_seconds = time.perf_counter() - (self.compile_started or 0.0)
                self.compiling.clear()
        return slow

    def _reset_state(self) -> None:
        with self._lock:
            self._state = self._system.initial_state()
            self._wall_start = time.perf_counter()
            self._acc = SummaryAccumulator.for_system(self._system)
            self._unfolded.clear()
            self._unfolded_rows = 0
            self._ring.clear()
            self._paused = False
            self._status = RunStatus()
            self._behind_until = 0.0
            self._dropped = 0.0
            self._rate.clear()
            self._pending_config = None
            self._last_row = np.full(self._width, np.nan)
            self._refresh()

    def _apply_commands(self) -> bool:
        """Apply queued commands at this step boundary; True if the pacing must restart."""
        restart = False
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return restart
            t = float(self._state[T])
            if isinstance(command, SwapSystem):
                if self._swap_system(command.system):
                    self._restart_from_rest()
                    restart = True
                self.events.append((t, "params"))
            elif isinstance(command, SetScenario):
                self._scenario = command.scenario
                if self._swap_system(command.system):
                    self._restart_from_rest()
                    restart = True
                self.events.append((t, f"scenario {self._scenario}"))
            elif isinstance(command, Pause):
                with self._lock:  # a reader that fails to make the snapshot writes these too
                    self._paused = True
                self.events.append((t, "pause"))
            elif isinstance(command, Resume):
                with self._lock:
                    if self._status.ok:  # a stopped run stays paused until a Reset
                        self._paused = False
                self.events.append((t, "resume"))
                restart = True
            elif isinstance(command, Reset):
                self._restart_from_rest(new_file=True)
                self.events.append((0.0, "reset"))
                restart = True
            else:
                assert_never(command)

    def _swap_system(self, system: System) -> bool:
        """Run on with ``system``; True when its state cannot continue the old one (a controller
        with another number of models, or fixed gains): the caller then starts from rest."""
        with self._lock:
            old = self._system
            self._system = system
            if self._pending_config is system.config:
                self._pending_config = None
            self._fold()  # the rows so far against the limits they ran under
            self._acc.set_limits(system)
            self._pacer.dt = system.config.dt
            return (system.model.n_models != old.model.n_models
                    or system.model.adaptive != old.model.adaptive)

    def _restart_from_rest(self, new_file: bool = False) -> None:
        """t = 0 and the initial state; the recording goes on in a new file after a Reset (``new_file``:
        each file replays), and in the same one, its clock going on, after a controller switch."""
        self._reset_state()
        if self._recorder is not None:
            if new_file:
                self._recorder.rotate()
            else:
                self._recorder.carry_on(self._system.config.dt)

    def _run(self) -> None:
        if self.compiling.is_set():
            self.compile_started = time.perf_counter()
            try:
                self._warm_up()
            finally:
                self.compile_seconds = time.perf_counter() - self.compile_started
                self.compiling.clear()
        chunk = np.empty((self._pacer.max_steps + _FAST_CHUNK, self._width))
        self._pacer.restart(time.perf_counter(), float(self._state[T]))
        while self._running.is_set():
            tick = time.perf_counter()
            try:
                self._tick(tick, chunk)
            except Exception as exc:  # never let the thread die: pause and say why
                with self._lock:
                    self._stop(_what_failed(exc, words=isinstance(exc, SmracError)))
                    self._stale = True
            if self._realtime:
                spare = TICK - (time.perf_counter() - tick)
                if spare > 0:
                    time.sleep(spare)

    def _tick(self, tick: float, chunk: Arr) -> None:
        """One tick: commands, then the steps that are due (wall-clock anchored)."""
        if self._apply_commands():
            self._pacer.restart(tick, float(self._state[T]))
        if self._await_family():  # a first step of a family its helper compiles: the wait is not a backlog
            tick = time.perf_counter()
            self._pacer.restart(tick, float(self._state[T]))
        if self._paused or self._stopped_at_end():
            if self._recorder is not None:
                self._recorder.write(None)  # keep the flush promise while paused
            self._publish()
            time.sleep(TICK)
            self._pacer.restart(time.perf_counter(), float(self._state[T]))
            return
        dt = self._system.config.dt
        t_now = float(self._state[T])
        if self._realtime:
            due = self._pacer.due(tick, t_now)
            steps = due.steps
            if due.dropped > 0.0:  # fell further behind than catch-up allows: drop, never spiral
                self._behind_until = tick + _BEHIND_SHOWN
                self._dropped += due.dropped
                self.events.append((t_now, f"behind: dropped {due.dropped:.3f} s"))
        else:
            steps = _FAST_CHUNK
        if self._stop_at is not None:
            steps = min(steps, round((self._stop_at - t_now) / dt))
        if steps > 0:
            self._advance(chunk[:steps])
            self._publish()

    def _stopped_at_end(self) -> bool:
        return self._stop_at is not None and float(self._state[T]) >= self._stop_at - 1e-9

    def _advance(self, rows: Arr) -> None:
        hand = self._hand if self._scenario == "drag" else None
        hands = np.array([hand if hand is not None else (math.nan,) * self._system.model.n_axes])
        state = self._state.copy()
        try:
            done, status = simulate(self._system.model, self._system.table, state, hands, rows, self._system.arm.arrays)
        except Exception as exc:  # a bug or a bad model must not kill the thread
            done, status = 0, -1
            state = self._state  # nothing of the failed call is kept
            message = _what_failed(exc)
        else:
            message = STATUS.get(status, "unknown failure")
        good = rows[:done]
        with self._lock:
            self._state = state
            if done:
                self._unfolded.append(good.copy())  # ``rows`` is the thread's buffer, reused next tick
                self._unfolded_rows += done
                if self._unfolded_rows >= FOLD_ROWS:
                    self._fold()
                self._ring.extend(good)
                self._last_row = good[-1].copy()
            if status != OK:
                self._stop(message)
                self.events.append((float(state[T]), "error"))
        if done and self._recorder is not None:
            self._recorder.write(good)

    def _publish(self) -> None:
        """Update the real-time factor after a tick; the snapshot is made when it is read."""
        now = time.perf_counter()
        with self._lock:
            self._rate.add(now, float(self._state[T]), paused=self._paused)
            self._stale = True

    def _fold(self) -> None:
        """Fold the rows stepped since the last fold into the running summary (caller holds the lock).
        One fold of consecutive chunks is the folds of each (SummaryAccumulator carries the last row)."""
        if self._unfolded:
            rows = self._unfolded[0] if len(self._unfolded) == 1 else np.concatenate(self._unfolded)
            self._unfolded.clear()
            self._unfolded_rows = 0
            self._acc.add(rows)

    def _refresh(self) -> None:
        """Fold the new rows and make the snapshot (caller holds the lock). If that fails, which would be a
        bug, pause with the error and keep the last good snapshot, marked so; the constructor's first one
        has none to keep and raises."""
        try:
            self._fold()
            self._snap = self._make_snapshot()
        except Exception as exc:
            if not hasattr(self, "_snap"):
                raise
            if self._status.ok:
                self._stop(f"{_what_failed(exc)} (making the loop's snapshot)")
                self.events.append((float(self._state[T]), "error"))
            self._paused = True
            self._snap = dataclasses.replace(self._snap, paused=True, error=self._error_text())
        self._stale = False

    def _stop(self, detail: str) -> None:
        """Pause on a failure at the current sim time (caller holds the lock): ``detail`` says what stopped
        the run. A Reset recovers."""
        self._paused = True
        self._status = RunStatus.stopped(detail, float(self._state[T]))

    def _error_text(self) -> str | None:
        """The snapshot's ``error``: the status's text (RunStatus.parse reads it back), None while ok."""
        return None if self._status.ok else str(self._status)

    def _make_snapshot(self) -> Snapshot:
        """The snapshot of the current state (caller holds the lock)."""
        status = LoopStatus(
            rtf=self._rate.rate, behind=time.perf_counter() < self._behind_until, dropped=self._dropped,
            paused=self._paused, error=self._error_text(),
            hand=self._hand if self._scenario == "drag" else None, scenario=self._scenario,
            violation=max(0.0, max(self._acc.violation)), ee_violation=max(0.0, self._acc.ee_violation),
            steps=self._acc.steps,
        )
        return take_snapshot(self._system, self._state, self._last_row, status,
                             compiled=not self.compiling.is_set())


def check_live_run(dt: float, duration: float | None) -> None:
    """ConfigError unless the live loop can step ``dt`` [s] for ``duration`` sim seconds (None: until stopped).

    The one check of a live run's length, for the served dashboard (before it
    starts a server) and for :class:`RealtimeLoop` and :func:`run_headless`.
    """
    if not dt >= MIN_LIVE_DT:
        raise ConfigError("dt", dt, f"is below the live loop's smallest step, {MIN_LIVE_DT:g} s "
                                    "(it keeps every step of its plot history)")
    if duration is None:
        return
    if not duration >= 0:
        raise ConfigError("duration", duration, "must be >= 0 s")
    if not duration <= MAX_LIVE_DURATION:
        raise ConfigError("duration", duration, f"is longer than a live run may be ({MAX_LIVE_DURATION:.0e} s)")


def _what_failed(exc: Exception, *, words: bool = False) -> str:
    """An exception as a stopped run's detail: its own words (``words``: a SmracError's message says it all),
    else its type and words; never empty."""
    text = str(exc)
    return text if words and text else f"{type(exc).__name__}: {text}" if text else type(exc).__name__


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
    check_live_run(config.dt, duration)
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
        raise SmracError(f"headless run stopped early: {loop.status if not loop.status.ok else 'timed out'}")
    return summary
