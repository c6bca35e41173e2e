"""What the faces read of a running loop: an immutable :class:`Snapshot` at one step boundary.

:func:`take_snapshot` is a pure function of the system, the state, the last
log row and the loop's own status, so that it can be tested without a thread.
"""

from __future__ import annotations

import dataclasses
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from smrac.config import SimConfig
from smrac.layout import D1, DM1, DM2, T
from smrac.reference import region_of
from smrac.system import System

__all__ = ["LoopStatus", "Snapshot", "take_snapshot"]

Arr = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class LoopStatus:
    """The loop's own figures that a snapshot reports beside the physics."""

    rtf: float = 0.0
    behind: bool = False
    dropped: float = 0.0  # [s] of backlog dropped in all since start or reset
    paused: bool = False
    error: str | None = None
    hand: tuple[float, ...] | None = None
    scenario: str = "drag"
    violation: float = 0.0  # [m] largest |Δ_1| beyond L so far
    ee_violation: float = 0.0  # [m] largest end-effector distance beyond the box so far
    steps: int = 0


@dataclasses.dataclass(frozen=True)
class Snapshot:
    """The loop's state at one step boundary, for display. Arrays are copies.

    Shapes: ``q`` (n_joints,), Cartesian vectors (n_axes,), ``dm`` (n_axes, 2)
    per axis (Δ_m1, Δ_m2), ``kx`` (n_axes, 2) the active [stiffness, damping].
    """

    t: float
    rtf: float
    behind: bool
    dropped: float
    paused: bool
    error: str | None
    q: Arr
    ee: Arr
    ee_vel: Arr
    xr: Arr
    x_d: Arr
    dm: Arr
    force: Arr
    region: tuple[int, ...]
    hand: Arr | None
    kx: Arr
    lyap: Arr
    violation: float
    cqlf_ok: bool
    cqlf_message: str
    config: SimConfig
    scenario: str
    steps: int
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    threshold: float = 0.0  # [m] the switching threshold in force
    switching_gain: float | None = 0.0  # c of σ = Δ_m1 + c Δ_m2 in force; None: no single σ
    controller: str = "paper"
    ee_violation: float = 0.0  # [m] largest end-effector distance beyond the box so far
    filter_now: Arr | None = None  # (n_axes,) the filter's u_f − U over the last step [m/s²]; None: no filter
    filter_walls: tuple[tuple[float, float], ...] | None = None  # per axis (lo, hi) of Δ_1 [m]
    certificate: dict[str, object] | None = None  # the partition's certificate (velocity, certified)
    tau: Arr | None = None  # (n_joints,) the torque commanded over the last step [N m]
    tau_applied: Arr | None = None  # (n_joints,) what the actuators applied of it [N m]
    tau_max: tuple[float, ...] = ()  # (n_joints,) the actuators' limits [N m]
    tracking_margin: float | None = None  # [m] the certified controller's derived tracking margin ē


def take_snapshot(system: System, state: Arr, last_row: Arr, status: LoopStatus, *,
                  compiled: bool = True) -> Snapshot:
    """The snapshot of ``state`` (with the log row of the step before it) under ``status``.

    ``compiled=False`` runs the kinematics as plain Python (the kernels' ``py_func``), which needs
    no numba: the live loop's first snapshot, taken before a first run on a machine has compiled.
    """
    m, cfg, plan = system.model, system.config, system.plan
    lay = system.layout
    na, nj = lay.n_axes, lay.n_joints
    q, qd = state[lay.Q], state[lay.QD]
    region = region_of if compiled else cast(Any, region_of).py_func
    x, J = system.arm.kinematics(q, na, compiled)
    regions: list[int] = []
    kx = np.zeros((na, 2))
    dm = np.zeros((na, 2))
    d1 = np.zeros(na)
    for a in range(na):
        base = lay.axis_slot(a)
        dm[a] = state[base + DM1], state[base + DM2]
        d1[a] = state[base + D1]
        i = region(m.H, m.strict, m.cell_start, m.cell_model, dm[a, 0], dm[a, 1])
        regions.append(i + 1)
        if i >= 0:
            g = lay.gain_slot(a, i, m.n_models)
            kx[a] = state[g], state[g + 1]
    C_F, C_LYAP, C_FILTER, C_TAU, C_TAU_APPLIED = (
        lay.C_F, lay.C_LYAP, lay.C_FILTER, lay.C_TAU, lay.C_TAU_APPLIED)
    return Snapshot(
        t=float(state[T]), rtf=status.rtf, behind=status.behind, dropped=status.dropped,
        paused=status.paused, error=status.error, q=q.copy(), ee=x, ee_vel=J @ qd,
        xr=np.array(cfg.x_d) + d1, x_d=np.array(cfg.x_d), dm=dm,
        force=np.nan_to_num(last_row[C_F:C_F + na]), region=tuple(regions),
        hand=None if status.hand is None else np.array(status.hand), kx=kx,
        lyap=np.array(last_row[C_LYAP:C_LYAP + na]), violation=status.violation,
        cqlf_ok=system.cqlf.feasible, cqlf_message=system.cqlf.message, config=cfg,
        scenario=status.scenario, steps=status.steps, warnings=system.warnings, notes=system.notes,
        threshold=system.threshold, switching_gain=system.switching_gain, controller=cfg.controller,
        ee_violation=status.ee_violation,
        filter_now=None if plan is None or plan.filter_walls is None else np.nan_to_num(
            last_row[C_FILTER:C_FILTER + na]),
        filter_walls=None if plan is None else plan.filter_walls,
        certificate=None if plan is None or plan.certificate is None else plan.certificate.as_dict(),
        tau=np.nan_to_num(last_row[C_TAU:C_TAU + nj]),
        tau_applied=np.nan_to_num(last_row[C_TAU_APPLIED:C_TAU_APPLIED + nj]), tau_max=m.joint_limits,
        tracking_margin=None if plan is None or plan.tracking is None else plan.tracking.margin,
    )
