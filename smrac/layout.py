"""The one description of the state vector and of the log row.

Every index into a state or a log row is derived here, from the number of
joints n_j (the arm's, :mod:`smrac.robot`), of Cartesian axes n_a (2 for a planar
arm, 3 for a spatial one) and of reference models; no other module does index
arithmetic. A :class:`Layout` holds the slots and columns of one (n_j, n_a) for
plain Python; the compiled kernels call :func:`state_offsets` and
:func:`log_offsets` with the Model's ``n_joints`` and ``n_axes`` (the same
functions: one copy of the arithmetic). The module-level names are the two-link,
two-axis layout of the paper's arm, :data:`PLANAR_TWO_LINK`.

State (one flat float64 vector; a batch is ``(B, n_state)``):

====================  ========  =========================================
slot                  symbol    meaning
====================  ========  =========================================
``T``                 t         time [s]
``Q0 + j``            q_j       joint angle [rad] (or position [m]), j = 0 .. n_j−1
``QD0 + j``           q̇_j       joint rate [rad/s]
``ACT0 + j``          τ_j       the torque applied over the last step [N m]
``SENSE0 + a``        F̂_a       the force sensor's filter state, axis a [N]
``axis_slot(a)+DM1``  Δ_m1      reference-model position, axis a [m]
``axis_slot(a)+DM2``  Δ_m2      reference-model velocity [m/s]
``axis_slot(a)+D1``   Δ_1       adapted admittance position [m]
``axis_slot(a)+D2``   Δ_2       adapted admittance velocity [m/s]
``gain_slot(a,i,s)``  K_x,i     (2,) [stiffness, damping] gains of model i on axis a
====================  ========  =========================================

Log row (:data:`LOG_COLUMNS`; the CSV schema :data:`CSV_COLUMNS` is its
prefix): the state at the start of a step together with what was applied
over it. Per axis a block of :data:`AXIS_COLUMNS`, at ``axis_col(a)``.
"""

from __future__ import annotations

import dataclasses
import functools

from smrac._jit import inline_kernel

__all__ = [
    "ACT0",
    "ADMITTANCE",
    "ARM",
    "AXES",
    "AXIS0",
    "AXIS_COLUMNS",
    "AXIS_COL_WIDTH",
    "AXIS_NAMES",
    "AXIS_SLOTS",
    "AXIS_WIDTH",
    "COL",
    "CSV_COLUMNS",
    "C_AXIS0",
    "C_EE",
    "C_F",
    "C_FILTER",
    "C_FM",
    "C_HAND",
    "C_LYAP",
    "C_Q",
    "C_T",
    "C_TAU",
    "C_TAU_APPLIED",
    "C_XR",
    "D1",
    "D2",
    "DM1",
    "DM2",
    "GAINS",
    "GAIN_SLOTS",
    "K_D1",
    "K_D2",
    "K_DM1",
    "K_DM2",
    "K_KX1",
    "K_KX2",
    "K_REGION",
    "LOG_COLUMNS",
    "N_AXES",
    "N_FIXED",
    "N_JOINTS",
    "PLANAR_TWO_LINK",
    "Q0",
    "Q1",
    "Q2",
    "QD",
    "QD0",
    "QD1",
    "QD2",
    "SENSE0",
    "Layout",
    "Q",
    "T",
    "axis_col",
    "axis_col_of",
    "axis_slot",
    "axis_slot_of",
    "column",
    "d_slice",
    "dm_slice",
    "gain_slot",
    "gain_slot_of",
    "gain_vector",
    "layout",
    "log_offsets",
    "n_state",
    "state_offsets",
]


# --- the sizes -------------------------------------------------------------------

AXIS_NAMES = "xyz"
AXIS_SLOTS = ("dm1", "dm2", "d1", "d2")  # per axis: Δ_m1, Δ_m2, Δ_1, Δ_2
AXIS_WIDTH = len(AXIS_SLOTS)
DM1, DM2, D1, D2 = range(AXIS_WIDTH)
GAIN_SLOTS = 2  # K_x,i ∈ R^{1×2} per model and axis
#: Per axis, in this order: Δ_m1, Δ_m2, Δ_1, Δ_2, the active K_x,i, the region (1-based).
AXIS_COLUMNS = (*AXIS_SLOTS, "kx1", "kx2", "region")
AXIS_COL_WIDTH = len(AXIS_COLUMNS)
K_DM1, K_DM2, K_D1, K_D2, K_KX1, K_KX2, K_REGION = range(AXIS_COL_WIDTH)
T = 0
Q0 = T + 1  # q_j at Q0 + j, for every arm


def _state_offsets(n_joints: int, n_axes: int) -> tuple[int, int, int, int, int]:
    """(QD0, ACT0, SENSE0, AXIS0, N_FIXED): the first slot of q̇, of the applied τ, of the sensor's
    state, of axis 0's (Δ_m, Δ), and of the gains (the slots before them)."""
    qd0 = Q0 + n_joints
    act0 = qd0 + n_joints
    sense0 = act0 + n_joints
    axis0 = sense0 + n_axes
    return qd0, act0, sense0, axis0, axis0 + AXIS_WIDTH * n_axes


def _log_offsets(n_joints: int, n_axes: int) -> tuple[int, int, int, int, int, int, int, int, int, int, int]:
    """The first log column of each block: (C_F, C_AXIS0, C_XR, C_EE, C_Q, C_TAU, C_HAND, C_TAU_APPLIED,
    C_LYAP, C_FILTER, C_FM); the row's width is C_FM + n_axes. The CSV schema is the prefix up to
    C_LYAP. Keep in step with :func:`_column_names`."""
    c_f = T + 1
    c_axis0 = c_f + n_axes
    c_xr = c_axis0 + AXIS_COL_WIDTH * n_axes
    c_ee = c_xr + n_axes
    c_q = c_ee + n_axes
    c_tau = c_q + n_joints
    c_hand = c_tau + n_joints
    c_tau_applied = c_hand + n_axes
    c_lyap = c_tau_applied + n_joints
    c_filter = c_lyap + n_axes
    return c_f, c_axis0, c_xr, c_ee, c_q, c_tau, c_hand, c_tau_applied, c_lyap, c_filter, c_filter + n_axes


def _column_names(n_joints: int, n_axes: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(CSV columns, log columns) in order."""
    axes = AXIS_NAMES[:n_axes]

    def per_axis(name: str) -> list[str]:
        return [f"{name}_{ax}" for ax in axes]

    def per_joint(name: str) -> list[str]:
        return [f"{name}{j + 1}" for j in range(n_joints)]

    csv = ("t", *per_axis("f"), *(f"{name}_{ax}" for ax in axes for name in AXIS_COLUMNS),
           *per_axis("xr"), *per_axis("ee"), *per_joint("q"), *per_joint("tau"), *per_axis("hand"),
           *per_joint("tau_applied"))
    # then the Lyapunov function V per axis, the safety filter's intervention u_f − U [m/s²] per axis
    # (0 where it does not act), and the force the controller measured (the sensor's output) per axis
    return csv, (*csv, *per_axis("lyap"), *per_axis("filter"), *per_axis("fm"))


#: The compiled step's offsets, from the Model's n_joints and n_axes (numba folds them per call).
state_offsets = inline_kernel(_state_offsets)
log_offsets = inline_kernel(_log_offsets)


@inline_kernel
def axis_slot_of(n_joints: int, n_axes: int, a: int) -> int:
    """First slot (Δ_m1) of Cartesian axis a; add DM1, DM2, D1 or D2."""
    return state_offsets(n_joints, n_axes)[3] + AXIS_WIDTH * a


@inline_kernel
def gain_slot_of(n_joints: int, n_axes: int, a: int, i: int, n_models: int) -> int:
    """Slot of K_x,i[0] (stiffness entry) on axis a; K_x,i[1] (damping) follows."""
    return state_offsets(n_joints, n_axes)[4] + GAIN_SLOTS * (a * n_models + i)


@inline_kernel
def axis_col_of(n_axes: int, a: int) -> int:
    """First log column of axis a's block; add K_DM1 .. K_REGION."""
    return T + 1 + n_axes + AXIS_COL_WIDTH * a


@dataclasses.dataclass(frozen=True)
class Layout:
    """The state slots and log columns of an arm with ``n_joints`` joints and ``n_axes`` Cartesian axes."""

    n_joints: int
    n_axes: int

    def __post_init__(self) -> None:
        qd0, act0, sense0, axis0, n_fixed = _state_offsets(self.n_joints, self.n_axes)
        (c_f, c_axis0, c_xr, c_ee, c_q, c_tau, c_hand, c_tau_applied, c_lyap, c_filter,
         c_fm) = _log_offsets(self.n_joints, self.n_axes)
        csv, log = _column_names(self.n_joints, self.n_axes)
        values = {
            "AXES": AXIS_NAMES[:self.n_axes], "QD0": qd0, "ACT0": act0, "SENSE0": sense0, "AXIS0": axis0,
            "N_FIXED": n_fixed, "Q": slice(Q0, Q0 + self.n_joints), "QD": slice(qd0, qd0 + self.n_joints),
            "ARM": slice(Q0, qd0 + self.n_joints), "ADMITTANCE": slice(axis0, n_fixed),
            "GAINS": slice(n_fixed, None), "CSV_COLUMNS": csv, "LOG_COLUMNS": log,
            "COL": {name: k for k, name in enumerate(log)}, "C_T": T, "C_F": c_f, "C_AXIS0": c_axis0,
            "C_XR": c_xr, "C_EE": c_ee, "C_Q": c_q, "C_TAU": c_tau, "C_HAND": c_hand,
            "C_TAU_APPLIED": c_tau_applied, "C_LYAP": c_lyap, "C_FILTER": c_filter, "C_FM": c_fm,
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)

    AXES: str = dataclasses.field(init=False, repr=False)
    QD0: int = dataclasses.field(init=False, repr=False)
    ACT0: int = dataclasses.field(init=False, repr=False)
    SENSE0: int = dataclasses.field(init=False, repr=False)
    AXIS0: int = dataclasses.field(init=False, repr=False)
    N_FIXED: int = dataclasses.field(init=False, repr=False)
    Q: slice = dataclasses.field(init=False, repr=False)
    QD: slice = dataclasses.field(init=False, repr=False)
    ARM: slice = dataclasses.field(init=False, repr=False)
    ADMITTANCE: slice = dataclasses.field(init=False, repr=False)
    GAINS: slice = dataclasses.field(init=False, repr=False)
    CSV_COLUMNS: tuple[str, ...] = dataclasses.field(init=False, repr=False)
    LOG_COLUMNS: tuple[str, ...] = dataclasses.field(init=False, repr=False)
    COL: dict[str, int] = dataclasses.field(init=False, repr=False, compare=False, hash=False)
    C_T: int = dataclasses.field(init=False, repr=False)
    C_F: int = dataclasses.field(init=False, repr=False)
    C_AXIS0: int = dataclasses.field(init=False, repr=False)
    C_XR: int = dataclasses.field(init=False, repr=False)
    C_EE: int = dataclasses.field(init=False, repr=False)
    C_Q: int = dataclasses.field(init=False, repr=False)
    C_TAU: int = dataclasses.field(init=False, repr=False)
    C_HAND: int = dataclasses.field(init=False, repr=False)
    C_TAU_APPLIED: int = dataclasses.field(init=False, repr=False)
    C_LYAP: int = dataclasses.field(init=False, repr=False)
    C_FILTER: int = dataclasses.field(init=False, repr=False)
    C_FM: int = dataclasses.field(init=False, repr=False)

    def axis_slot(self, a: int) -> int:
        """First slot (Δ_m1) of Cartesian axis a; add DM1, DM2, D1 or D2."""
        return self.AXIS0 + AXIS_WIDTH * a

    def gain_slot(self, a: int, i: int, n_models: int) -> int:
        """Slot of K_x,i[0] on axis a; K_x,i[1] follows."""
        return self.N_FIXED + GAIN_SLOTS * (a * n_models + i)

    def dm_slice(self, a: int) -> slice:
        """(Δ_m1, Δ_m2) of axis a, for numpy code."""
        return slice(self.axis_slot(a) + DM1, self.axis_slot(a) + DM2 + 1)

    def d_slice(self, a: int) -> slice:
        """(Δ_1, Δ_2) of axis a, for numpy code."""
        return slice(self.axis_slot(a) + D1, self.axis_slot(a) + D2 + 1)

    def gain_vector(self, a: int, i: int, n_models: int) -> slice:
        """K_x,i (2,) of model i on axis a, for numpy code."""
        return slice(self.gain_slot(a, i, n_models), self.gain_slot(a, i, n_models) + GAIN_SLOTS)

    def n_state(self, n_models: int) -> int:
        """Length of the state vector with ``n_models`` reference models per axis."""
        return self.N_FIXED + GAIN_SLOTS * self.n_axes * n_models

    def axis_col(self, a: int) -> int:
        """First log column of axis a's block; add K_DM1 .. K_REGION."""
        return self.C_AXIS0 + AXIS_COL_WIDTH * a

    def column(self, name: str, axis: int | None = None) -> int:
        """Log column of ``name`` (``column("d1", 0)`` is ``COL["d1_x"]``)."""
        return self.COL[name if axis is None else f"{name}_{self.AXES[axis]}"]

    def columns(self, name: str) -> list[int]:
        """The log columns of a per-axis (``"ee"``) or per-joint (``"tau"``) quantity, in order."""
        per_axis = [self.COL[f"{name}_{ax}"] for ax in self.AXES if f"{name}_{ax}" in self.COL]
        return per_axis or [self.COL[f"{name}{j + 1}"] for j in range(self.n_joints)]


@functools.cache
def layout(n_joints: int, n_axes: int) -> Layout:
    """The layout of an arm with ``n_joints`` joints and ``n_axes`` Cartesian axes (2 or 3)."""
    return Layout(n_joints, n_axes)


#: The paper's arm: two joints, two axes. The module-level names below are its slots and columns.
PLANAR_TWO_LINK = layout(2, 2)

N_JOINTS = PLANAR_TWO_LINK.n_joints
N_AXES = PLANAR_TWO_LINK.n_axes
AXES = PLANAR_TWO_LINK.AXES
QD0, ACT0, SENSE0, AXIS0, N_FIXED = (PLANAR_TWO_LINK.QD0, PLANAR_TWO_LINK.ACT0, PLANAR_TWO_LINK.SENSE0,
                                     PLANAR_TWO_LINK.AXIS0, PLANAR_TWO_LINK.N_FIXED)
Q1, Q2 = Q0, Q0 + 1  # the two-link arm's joints by name
QD1, QD2 = QD0, QD0 + 1
Q, QD, ARM = PLANAR_TWO_LINK.Q, PLANAR_TWO_LINK.QD, PLANAR_TWO_LINK.ARM
ADMITTANCE, GAINS = PLANAR_TWO_LINK.ADMITTANCE, PLANAR_TWO_LINK.GAINS
#: The CSV schema of ``smrac run --out``, in order (two-link arm).
CSV_COLUMNS: tuple[str, ...] = PLANAR_TWO_LINK.CSV_COLUMNS
LOG_COLUMNS: tuple[str, ...] = PLANAR_TWO_LINK.LOG_COLUMNS
#: Column index by name.
COL: dict[str, int] = PLANAR_TWO_LINK.COL
C_T, C_F, C_AXIS0, C_XR, C_EE = (PLANAR_TWO_LINK.C_T, PLANAR_TWO_LINK.C_F, PLANAR_TWO_LINK.C_AXIS0,
                                 PLANAR_TWO_LINK.C_XR, PLANAR_TWO_LINK.C_EE)
C_Q, C_TAU, C_TAU_APPLIED, C_FM, C_HAND = (PLANAR_TWO_LINK.C_Q, PLANAR_TWO_LINK.C_TAU,
                                           PLANAR_TWO_LINK.C_TAU_APPLIED, PLANAR_TWO_LINK.C_FM,
                                           PLANAR_TWO_LINK.C_HAND)
C_LYAP, C_FILTER = PLANAR_TWO_LINK.C_LYAP, PLANAR_TWO_LINK.C_FILTER
axis_slot = PLANAR_TWO_LINK.axis_slot
gain_slot = PLANAR_TWO_LINK.gain_slot
dm_slice = PLANAR_TWO_LINK.dm_slice
d_slice = PLANAR_TWO_LINK.d_slice
gain_vector = PLANAR_TWO_LINK.gain_vector
n_state = PLANAR_TWO_LINK.n_state
axis_col = PLANAR_TWO_LINK.axis_col
column = PLANAR_TWO_LINK.column
