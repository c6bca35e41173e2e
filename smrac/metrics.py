"""The figures a comparison and a sweep report of one run, folded row by row from its log.

One compiled fold serves both faces: :func:`smrac.compare.metrics` folds a whole
log after the run, and the sweep's batch kernel (:mod:`smrac.batch`) folds each
row as it is stepped, so that a million scenarios need no logs at all. The fold
reads a log row of :data:`smrac.layout.LOG_COLUMNS` and keeps a small float
vector of running figures, laid out by the ``A_*`` offsets below.

The figures (:data:`FIGURES`, lengths in mm, times in s):

- ``xr_beyond_mm``: the largest ``|x_r − x_d|`` beyond L, over both axes;
- ``ee_beyond_mm``: the same for the end-effector;
- ``ee_max_mm``: the end-effector's largest ``|x − x_d|`` itself, inside the box too (what a
  search for the worst force climbs while no run leaves the box yet);
- ``time_outside_s``: time with the end-effector more than NUMERICAL outside the box;
- ``max_tau`` [N m]: the largest commanded |τ_j|;
- ``max_torque_ratio``: the largest commanded |τ_j| / τ_max,j (above 1: the actuator saturated);
- ``saturated_fraction``: the share of steps on which the applied torque was not the commanded one
  (a joint at its limit or its rate limit);
- ``max_xr_acc`` [m/s²]: the largest |ẍ_r|, from second differences of the logged x_r;
- ``filter_rms``, ``filter_max`` [m/s²]: the braking filter's intervention u_f − U;
- ``effort_rms`` [N]: RMS |F_ext| over the rows whose hand is inside EFFORT_REGION·L
  (NaN when no row has a hand there: every force-driven run);
- ``switches``: region changes, summed over the axes;
- ``energy_in`` [J]: the energy the human port has delivered, ``E_in = Σ_k F_kᵀ (x_k+1 − x_k)``, exact for
  the force held over each step (``x`` the end-effector, where the human pushes);
- ``passivity_deficit`` [J]: ``max(0, −min_t E_in(t))``, the most the arm has given back to the human beyond
  what it received, from rest (Hannaford and Ryu's time-domain passivity observer): 0 for a port that is
  passive on this run.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel
from smrac.layout import K_REGION, axis_col_of, log_offsets

__all__ = ["EFFORT_REGION", "FIGURES", "NUMERICAL", "N_ACC", "figures", "fold_log", "fold_row", "new_accumulator",
           "port_energy"]

NUMERICAL = 1e-4  # [m] 0.1 mm beyond the box counts as numerical, not a violation
EFFORT_REGION = 0.8  # effort is measured while the hand is inside this fraction of L

FIGURES: tuple[str, ...] = ("xr_beyond_mm", "ee_beyond_mm", "ee_max_mm", "time_outside_s", "max_tau",
                            "max_torque_ratio", "saturated_fraction", "max_xr_acc", "filter_rms", "filter_max",
                            "effort_rms", "switches", "energy_in", "passivity_deficit")

# The accumulator's slots.
A_ROWS = 0  # rows folded
A_XR = 1  # max |x_r − x_d|
A_EE = 2  # max |x − x_d|
A_OUTSIDE = 3  # rows outside the box
A_TAU = 4  # max |τ|
A_ACC = 5  # max |second difference of x_r − x_d| (divided by dt² at the end)
A_FILTER_SQ = 6  # Σ (u_f − U)²
A_FILTER_MAX = 7
A_EFFORT_SQ = 8  # Σ |F|² over the rows with the hand inside
A_EFFORT_N = 9
A_SWITCHES = 10
A_TAU_RATIO = 11  # max |τ_j| / τ_max,j
A_SATURATED = 12  # rows with the applied torque not the commanded one
A_PREV = 13  # per axis: x_r − x_d of the previous row, then of the one before
MAX_AXES = 3
A_REGION = A_PREV + 2 * MAX_AXES  # per axis: the previous row's region
A_ENERGY = A_REGION + MAX_AXES  # E_in so far [J]
A_ENERGY_MIN = A_ENERGY + 1  # its least value so far
A_PREV_F = A_ENERGY_MIN + 1  # per axis: the previous row's force (held over its step)
A_PREV_EE = A_PREV_F + MAX_AXES  # per axis: the previous row's end-effector position
N_ACC = A_PREV_EE + MAX_AXES


def new_accumulator() -> NDArray[np.float64]:
    """An empty accumulator."""
    return np.zeros(N_ACC)


@kernel
def fold_row(acc: NDArray[np.float64], row: NDArray[np.float64], n_joints: int, n_axes: int,
             x_d: tuple[float, float, float], limit: float, tau_max: tuple[float, ...]) -> None:
    """Fold one log row of an arm with ``n_joints`` joints and ``n_axes`` axes into ``acc``
    (``x_d`` [m], z unused with 2 axes; ``tau_max``: the actuators' limits per joint [N m])."""
    (C_F, _, C_XR, C_EE, _, C_TAU, C_HAND, C_TAU_APPLIED, _, C_FILTER, _) = log_offsets(n_joints, n_axes)
    n = acc[A_ROWS]
    outside = False
    for a in range(n_axes):
        xr = row[C_XR + a] - x_d[a]
        acc[A_XR] = max(acc[A_XR], abs(xr))
        ee = abs(row[C_EE + a] - x_d[a])
        acc[A_EE] = max(acc[A_EE], ee)
        outside = outside or ee > limit + NUMERICAL
        # numpy's diff(x, n=2): (x[k] − x[k−1]) − (x[k−1] − x[k−2])
        p1, p2 = acc[A_PREV + 2 * a], acc[A_PREV + 2 * a + 1]
        if n >= 2:
            acc[A_ACC] = max(acc[A_ACC], abs((xr - p1) - (p1 - p2)))
        acc[A_PREV + 2 * a + 1], acc[A_PREV + 2 * a] = p1, xr
        f = row[C_FILTER + a]
        acc[A_FILTER_SQ] += f * f
        acc[A_FILTER_MAX] = max(acc[A_FILTER_MAX], abs(f))
        region = row[axis_col_of(n_axes, a) + K_REGION]
        if n >= 1 and region != acc[A_REGION + a]:
            acc[A_SWITCHES] += 1.0
        acc[A_REGION + a] = region
    if outside:
        acc[A_OUTSIDE] += 1.0
    work = 0.0  # the human port: the previous step's held force over the step's displacement
    for a in range(n_axes):
        if n >= 1:
            work += acc[A_PREV_F + a] * (row[C_EE + a] - acc[A_PREV_EE + a])
        acc[A_PREV_F + a], acc[A_PREV_EE + a] = row[C_F + a], row[C_EE + a]
    acc[A_ENERGY] += work
    acc[A_ENERGY_MIN] = min(acc[A_ENERGY_MIN], acc[A_ENERGY])
    saturated = False
    for j in range(n_joints):
        acc[A_TAU] = max(acc[A_TAU], abs(row[C_TAU + j]))
        acc[A_TAU_RATIO] = max(acc[A_TAU_RATIO], abs(row[C_TAU + j]) / tau_max[j])
        saturated = saturated or row[C_TAU_APPLIED + j] != row[C_TAU + j]
    if saturated:
        acc[A_SATURATED] += 1.0
    hand_inside = True
    for a in range(n_axes):  # a NaN hand (none) is never inside
        if not abs(row[C_HAND + a] - x_d[a]) <= EFFORT_REGION * limit:
            hand_inside = False
    if hand_inside:
        force = math.hypot(row[C_F], row[C_F + 1])
        if n_axes == 3:
            force = math.hypot(force, row[C_F + 2])
        acc[A_EFFORT_SQ] += force * force
        acc[A_EFFORT_N] += 1.0
    acc[A_ROWS] = n + 1.0


@kernel
def fold_log(acc: NDArray[np.float64], log: NDArray[np.float64], n_joints: int, n_axes: int,
             x_d: tuple[float, float, float], limit: float, tau_max: tuple[float, ...]) -> None:
    """Fold every row of ``log`` (n, len(LOG_COLUMNS)) into ``acc``."""
    for k in range(log.shape[0]):
        fold_row(acc, log[k], n_joints, n_axes, x_d, limit, tau_max)


def port_energy(acc: NDArray[np.float64]) -> tuple[float, float]:
    """(energy_in, passivity_deficit) [J] of an accumulator: what the human port delivered, and the most the
    arm gave back beyond it."""
    return float(acc[A_ENERGY]), max(0.0, -float(acc[A_ENERGY_MIN]))


def figures(acc: NDArray[np.float64], limit: float, dt: float, n_axes: int = 2) -> dict[str, float]:
    """The :data:`FIGURES` of an accumulator, for a run with box half-width ``limit`` [m] and step ``dt`` [s]."""
    rows = float(acc[A_ROWS])
    filter_n = rows * n_axes
    return {
        "xr_beyond_mm": 1e3 * max(0.0, float(acc[A_XR]) - limit),
        "ee_beyond_mm": 1e3 * max(0.0, float(acc[A_EE]) - limit),
        "ee_max_mm": 1e3 * float(acc[A_EE]),
        "time_outside_s": float(acc[A_OUTSIDE]) * dt,
        "max_tau": float(acc[A_TAU]),
        "max_torque_ratio": float(acc[A_TAU_RATIO]),
        "saturated_fraction": float(acc[A_SATURATED]) / rows if rows else 0.0,
        "max_xr_acc": float(acc[A_ACC]) / dt**2,
        "filter_rms": math.sqrt(float(acc[A_FILTER_SQ]) / filter_n) if filter_n else math.nan,
        "filter_max": float(acc[A_FILTER_MAX]),
        "effort_rms": math.sqrt(float(acc[A_EFFORT_SQ]) / float(acc[A_EFFORT_N])) if acc[A_EFFORT_N] else math.nan,
        "switches": float(acc[A_SWITCHES]),
        "energy_in": port_energy(acc)[0],
        "passivity_deficit": port_energy(acc)[1],
    }
