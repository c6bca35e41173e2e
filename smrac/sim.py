"""The offline loop: step a System for its duration and summarise the run (its CSV files: smrac.csv_log)."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from smrac.errors import ConfigError, SimulationError
from smrac.layout import PLANAR_TWO_LINK, Layout
from smrac.status import RunStatus, from_step
from smrac.step import NOT_FINITE, OK, simulate
from smrac.system import System

__all__ = ["RunResult", "Summary", "SummaryAccumulator", "run"]

Arr = NDArray[np.float64]
_CHUNK = 10_000  # steps per compiled call: a progress update every 10 s of a 1 ms run


@dataclasses.dataclass(frozen=True)
class Summary:
    """What a run did, measured on its log.

    Per axis (x, y, and z for a spatial arm): ``max_abs_d1`` = max |Δ_1| and ``max_abs_dm1`` = max |Δ_m1| [m],
    ``switches`` = region changes. ``violation`` [m] is the largest excess of |Δ_1|
    over L on either axis (0 when the admittance stayed inside); ``ref_violation``
    the same for Δ_m1 over the threshold (1−φ)L; ``switching_excess`` the same for the
    partition's own switching variable σ = Δ_m1 + c Δ_m2 (None for a custom partition;
    equal to ``ref_violation`` when c = 0); ``ee_violation`` the end-effector's
    excess of |x − x_d| over L. ``max_tracking_error`` = max ‖x_r(t) − x(t)‖ [m] at the
    same instant; ``max_command_error`` = max ‖x_r(t + dt) − x(t)‖ [m], against the target
    the arm is commanded over each step (it leads x_r by one step, docs/decisions.md,
    "Step order"). ``max_abs_tau`` = per joint max commanded |τ| [N m]; ``max_torque_ratio`` the
    largest commanded |τ_j| / τ_max,j (above 1 the actuator saturated), ``saturated_fraction`` the
    share of steps on which the applied torque was not the commanded one; ``max_sensor_error``
    = max ‖F_meas − F‖ [N], what the controller measured against the true force. ``energy_in`` [J]: the
    energy the human port delivered, and ``passivity_deficit`` [J] the most the arm gave back beyond it
    (0: passive on this run; :mod:`smrac.metrics`). ``status``: how the run
    ended, as text: its :class:`~smrac.status.RunStatus` rendered, offline or live (``RunStatus.parse`` reads
    it back).
    """

    steps: int
    sim_time: float
    wall_time: float
    realtime_factor: float
    limit: float
    threshold: float
    max_abs_d1: tuple[float, ...]
    max_abs_dm1: tuple[float, ...]
    violation: float
    violation_axis: str
    ref_violation: float
    switching_excess: float | None
    ee_violation: float
    max_tracking_error: float
    max_command_error: float
    max_abs_tau: tuple[float, ...]
    max_abs_force: float
    max_torque_ratio: float
    saturated_fraction: float
    max_sensor_error: float
    energy_in: float
    passivity_deficit: float
    switches: tuple[int, ...]
    status: str

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


class SummaryAccumulator:
    """Running maxima over log chunks, so that a live loop can summarise hours in O(1) memory."""

    def __init__(self, limit: float, threshold: float, x_d: tuple[float, ...],
                 switching_gain: float | None = 0.0, tau_max: tuple[float, ...] = (math.inf, math.inf),
                 layout: Layout = PLANAR_TWO_LINK) -> None:
        self.limit, self.threshold, self.x_d = limit, threshold, x_d
        self.layout = lay = layout
        na, nj = lay.n_axes, lay.n_joints
        self._xr, self._ee, self._f, self._fm = (lay.columns(name) for name in ("xr", "ee", "f", "fm"))
        self._tau, self._tau_applied = lay.columns("tau"), lay.columns("tau_applied")
        self.switching_gain = switching_gain
        self.switching_excess = 0.0
        self.steps = 0
        self.sim_time = 0.0
        self.max_abs_d1 = [0.0] * na
        self.max_abs_dm1 = [0.0] * na
        self.violation = [0.0] * na
        self.ref_violation = 0.0
        self.ee_violation = 0.0
        self.max_tracking_error = 0.0
        self.max_command_error = 0.0
        self._last_ee: Arr | None = None  # x of the previous chunk's last row
        self.max_abs_tau = [0.0] * nj
        self.max_abs_force = 0.0
        self.tau_max = tau_max
        self.max_torque_ratio = 0.0
        self.saturated_steps = 0
        self.max_sensor_error = 0.0
        self.switches = [0] * na
        self._last_region: list[float | None] = [None] * na
        self.energy_in = 0.0  # the human port (smrac.metrics' energy_in and passivity_deficit, chunk by chunk)
        self._energy_min = 0.0
        self._last_port: Arr | None = None  # the previous chunk's last row: its force and end-effector

    def add(self, log: Arr) -> None:
        """Fold log rows (n, len(LOG_COLUMNS)) into the running figures."""
        if log.shape[0] == 0:
            return
        COL = self.layout.COL
        self.steps += log.shape[0]
        self.sim_time = float(log[-1, COL["t"]])
        for a, ax in enumerate(self.layout.AXES):
            d1 = float(np.abs(log[:, COL[f"d1_{ax}"]]).max())
            dm1 = float(np.abs(log[:, COL[f"dm1_{ax}"]]).max())
            self.max_abs_d1[a] = max(self.max_abs_d1[a], d1)
            self.max_abs_dm1[a] = max(self.max_abs_dm1[a], dm1)
            self.violation[a] = max(self.violation[a], d1 - self.limit)
            self.ref_violation = max(self.ref_violation, dm1 - self.threshold)
            if self.switching_gain is not None:
                sigma = log[:, COL[f"dm1_{ax}"]] + self.switching_gain * log[:, COL[f"dm2_{ax}"]]
                self.switching_excess = max(self.switching_excess,
                                            float(np.abs(sigma).max()) - self.threshold)
            ee = float(np.abs(log[:, COL[f"ee_{ax}"]] - self.x_d[a]).max())
            self.ee_violation = max(self.ee_violation, ee - self.limit)
            region = log[:, COL[f"region_{ax}"]]
            self.switches[a] += int(np.count_nonzero(np.diff(region)))
            last = self._last_region[a]
            if last is not None and region[0] != last:
                self.switches[a] += 1
            self._last_region[a] = float(region[-1])
        xr_rows, ee_rows = log[:, self._xr], log[:, self._ee]
        gap = np.linalg.norm(xr_rows - ee_rows, axis=1)
        self.max_tracking_error = max(self.max_tracking_error, float(gap.max()))
        # x_r(t_k+1) − x(t_k): row k+1's x_r against row k's x, across chunk boundaries too
        before = ee_rows[:-1] if self._last_ee is None else np.vstack([self._last_ee, ee_rows[:-1]])
        after = xr_rows[1:] if self._last_ee is None else xr_rows
        if after.shape[0]:
            self.max_command_error = max(self.max_command_error,
                                         float(np.linalg.norm(after - before, axis=1).max()))
        self._last_ee = ee_rows[-1:].copy()
        for j, col in enumerate(self._tau):
            self.max_abs_tau[j] = max(self.max_abs_tau[j], float(np.abs(log[:, col]).max()))
        force = np.hypot(log[:, COL["f_x"]], log[:, COL["f_y"]])
        if self.layout.n_axes == 3:
            force = np.hypot(force, log[:, COL["f_z"]])
        self.max_abs_force = max(self.max_abs_force, float(force.max()))
        commanded, applied = log[:, self._tau], log[:, self._tau_applied]
        self.max_torque_ratio = max(self.max_torque_ratio, float((np.abs(commanded) / np.array(self.tau_max)).max()))
        self.saturated_steps += int(np.count_nonzero(np.any(applied != commanded, axis=1)))
        error = np.linalg.norm(log[:, self._fm] - log[:, self._f], axis=1)
        self.max_sensor_error = max(self.max_sensor_error, float(error.max()))
        # in numpy, not through metrics.fold_log: a kernel's first compile would stall a live loop's thread
        port = np.column_stack([log[:, self._f], ee_rows])
        if self._last_port is not None:
            port = np.vstack([self._last_port, port])
        na = self.layout.n_axes
        work = np.sum(port[:-1, :na] * np.diff(port[:, na:], axis=0), axis=1)
        energy = np.cumsum(np.concatenate([[self.energy_in], work]))[1:]  # left to right: any chunking, one sum
        if energy.size:
            self.energy_in = float(energy[-1])
            self._energy_min = min(self._energy_min, float(energy.min()))
        self._last_port = port[-1:].copy()

    @classmethod
    def for_system(cls, system: System) -> SummaryAccumulator:
        return cls(system.config.limit, system.threshold, system.config.x_d, system.switching_gain,
                   system.model.joint_limits, system.layout)

    def set_limits(self, system: System) -> None:
        """A live change of L, φ or c: the running maxima are measured against the new ones from now on."""
        self.limit, self.threshold = system.config.limit, system.threshold
        self.switching_gain = system.switching_gain

    def summary(self, wall_time: float, status: RunStatus | None = None, sim_time: float | None = None) -> Summary:
        """The summary so far, after ``wall_time`` [s], of a run that ended as ``status`` (None: ok), which it
        holds as text."""
        sim = self.sim_time if sim_time is None else sim_time
        worst = int(np.argmax(self.violation))
        return Summary(
            steps=self.steps, sim_time=sim, wall_time=wall_time,
            realtime_factor=sim / wall_time if wall_time > 0 else math.inf,
            limit=self.limit, threshold=self.threshold,
            max_abs_d1=tuple(self.max_abs_d1), max_abs_dm1=tuple(self.max_abs_dm1),
            violation=max(0.0, self.violation[worst]),
            violation_axis=self.layout.AXES[worst] if self.violation[worst] > 0 else "none",
            ref_violation=max(0.0, self.ref_violation),
            switching_excess=None if self.switching_gain is None else max(0.0, self.switching_excess),
            ee_violation=max(0.0, self.ee_violation),
            max_tracking_error=self.max_tracking_error,
            max_command_error=self.max_command_error,
            max_abs_tau=tuple(self.max_abs_tau),
            max_abs_force=self.max_abs_force,
            max_torque_ratio=self.max_torque_ratio,
            saturated_fraction=self.saturated_steps / self.steps if self.steps else 0.0,
            max_sensor_error=self.max_sensor_error,
            energy_in=self.energy_in, passivity_deficit=max(0.0, -self._energy_min),
            switches=tuple(self.switches), status=str(RunStatus() if status is None else status),
        )


@dataclasses.dataclass(frozen=True)
class RunResult:
    """An offline run: its log (n, len(LOG_COLUMNS)), final state, summary and status (the summary's
    ``status`` is its text)."""

    system: System
    log: Arr
    state: Arr
    summary: Summary
    status: RunStatus

    def column(self, name: str) -> Arr:
        return self.log[:, self.system.layout.COL[name]]


def run(
    system: System,
    hands: Arr | None = None,
    progress: Callable[[int, int], None] | None = None,
    raise_on_failure: bool = True,
) -> RunResult:
    """Step ``system`` for ``system.n_steps`` from its initial state.

    Args:
        hands: (n, n_axes) hand point per step [m] (NaN: no hand), e.g. from
            :func:`read_hand_csv`; None for no hand.
        progress: called as ``progress(done, total)`` after each chunk.
        raise_on_failure: raise SimulationError when the state leaves every
            region or turns non-finite; otherwise the summary's status says so
            and the log stops at the last good step.
    """
    n = system.n_steps  # ConfigError when it would not fit in memory
    lay = system.layout
    if hands is not None and hands.shape != (n, lay.n_axes):
        raise ConfigError("hands", hands.shape, f"must have shape ({n}, {lay.n_axes}), one point per step")
    if hands is None:
        hands = np.full((1, lay.n_axes), np.nan)
    state = system.initial_state()
    log = np.empty((n, len(lay.LOG_COLUMNS)))
    if n:  # load or compile before timing (no steps, no kernel: numba is not even imported)
        simulate(system.model, system.table, state.copy(), hands[:1], log[:1], system.arm.arrays)
    cfg = system.config
    acc = SummaryAccumulator.for_system(system)
    status, done = OK, 0
    start = time.perf_counter()
    if system.model.plant_external:
        done, status = _run_mujoco(system, state, hands, log, progress)
    while done < n and status == OK:
        stop = min(n, done + _CHUNK)
        chunk_hands = hands if hands.shape[0] == 1 else np.ascontiguousarray(hands[done:stop])
        k, status = simulate(system.model, system.table, state, chunk_hands, log[done:stop], system.arm.arrays)
        done += k
        if progress is not None:
            progress(done, n)
    wall = time.perf_counter() - start
    log = log[:done]
    acc.add(log)
    ended = from_step(status, done, cfg.dt)
    if not ended.ok and raise_on_failure:
        raise SimulationError(f"simulation stopped: {ended}")
    summary = acc.summary(wall, ended, sim_time=done * cfg.dt)
    return RunResult(system=system, log=log, state=state, summary=summary, status=ended)


def _run_mujoco(system: System, state: Arr, hands: Arr, log: Arr,
                progress: Callable[[int, int], None] | None) -> tuple[int, int]:
    """Every step of ``log`` with MuJoCo as the plant: the compiled step computes the admittance and the
    applied torque and leaves the arm, MuJoCo moves it (smrac.mujoco_plant). Returns (steps, status)."""
    from smrac.mujoco_plant import MujocoPlant

    plant_ = MujocoPlant(system)
    m, table, n, lay = system.model, system.table, log.shape[0], system.layout
    applied, force = lay.columns("tau_applied"), lay.columns("f")
    arm = np.r_[lay.Q, lay.QD]
    for k in range(n):
        h = 0 if hands.shape[0] == 1 else k
        _, status = simulate(m, table, state, hands[h:h + 1], log[k:k + 1], system.arm.arrays)
        if status != OK:
            return k, status
        q, qd = plant_.advance(state[lay.Q], state[lay.QD], log[k, applied], log[k, force])
        state[arm] = np.concatenate([q, qd])
        if not np.all(np.isfinite(state[arm])):
            return k, NOT_FINITE
        if progress is not None and (k + 1) % _CHUNK == 0:
            progress(k + 1, n)
    return n, OK


