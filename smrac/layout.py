"""The one description of the state vector and of the log row.

Every index into a state or a log row is derived here, from the number of
joints, of Cartesian axes and of reference models; no other module does index
arithmetic. The compiled kernels read the module-level integers (numba freezes
them as constants) and call the small compiled helpers below; plain Python
reads the same integers, the slices and :data:`COL`.

State (one flat float64 vector; a batch is ``(B, n_state)``):

====================  ========  =========================================
slot                  symbol    meaning
====================  ========  =========================================
``T``                 t         time [s]
``q_slot(j)``         q_j       joint angle [rad], j = 0 .. N_JOINTS−1
``qd_slot(j)``        q̇_j       joint rate [rad/s]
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

from smrac._jit import kernel

__all__ = [
    "ACT0",
    "ADMITTANCE",
    "ARM",
    "AXES",
    "AXIS0",
    "AXIS_COLUMNS",
    "AXIS_SLOTS",
    "COL",
    "CSV_COLUMNS",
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
    "Q1",
    "Q2",
    "QD",
    "QD1",
    "QD2",
    "SENSE0",
    "Q",
    "T",
    "axis_col",
    "axis_slot",
    "column",
    "d_slice",
    "dm_slice",
    "gain_slot",
    "gain_vector",
    "n_state",
    "q_slot",
    "qd_slot",
]

# --- the sizes -------------------------------------------------------------------

N_JOINTS = 2  # joints of the arm
N_AXES = 2  # Cartesian axes of the admittance, each with its own switched model
AXES = "xy"[:N_AXES]  # axis names in column names
AXIS_SLOTS = ("dm1", "dm2", "d1", "d2")  # per axis: Δ_m1, Δ_m2, Δ_1, Δ_2
GAIN_SLOTS = 2  # K_x,i ∈ R^{1×2} per model and axis

# --- the state -------------------------------------------------------------------

T = 0
Q0 = T + 1  # q_j at Q0 + j
QD0 = Q0 + N_JOINTS  # q̇_j at QD0 + j
ACT0 = QD0 + N_JOINTS  # τ applied over the last step, per joint (the torque rate limit starts from it)
SENSE0 = ACT0 + N_JOINTS  # the force sensor's filter state, per axis
AXIS0 = SENSE0 + N_AXES  # first slot of axis 0
AXIS_WIDTH = len(AXIS_SLOTS)
DM1, DM2, D1, D2 = range(AXIS_WIDTH)
N_FIXED = AXIS0 + AXIS_WIDTH * N_AXES  # slots before the gains

Q1, Q2 = Q0, Q0 + 1  # the two-link arm's joints by name
QD1, QD2 = QD0, QD0 + 1
Q = slice(Q0, Q0 + N_JOINTS)
QD = slice(QD0, QD0 + N_JOINTS)
ARM = slice(Q0, QD0 + N_JOINTS)  # (q, q̇)
ADMITTANCE = slice(AXIS0, N_FIXED)  # every axis's (Δ_m, Δ)
GAINS = slice(N_FIXED, None)  # every K_x,i


@kernel
def q_slot(j: int) -> int:
    """Slot of joint angle q_j (0-based)."""
    return Q0 + j


@kernel
def qd_slot(j: int) -> int:
    """Slot of joint rate q̇_j (0-based)."""
    return QD0 + j


@kernel
def axis_slot(a: int) -> int:
    """First slot (Δ_m1) of Cartesian axis a; add DM1, DM2, D1 or D2."""
    return AXIS0 + AXIS_WIDTH * a


@kernel
def gain_slot(a: int, i: int, n_models: int) -> int:
    """Slot of K_x,i[0] (stiffness entry) on axis a; K_x,i[1] (damping) follows."""
    return N_FIXED + GAIN_SLOTS * (a * n_models + i)


def dm_slice(a: int) -> slice:
    """(Δ_m1, Δ_m2) of axis a, for numpy code."""
    return slice(axis_slot(a) + DM1, axis_slot(a) + DM2 + 1)


def d_slice(a: int) -> slice:
    """(Δ_1, Δ_2) of axis a, for numpy code."""
    return slice(axis_slot(a) + D1, axis_slot(a) + D2 + 1)


def gain_vector(a: int, i: int, n_models: int) -> slice:
    """K_x,i (2,) of model i on axis a, for numpy code."""
    return slice(gain_slot(a, i, n_models), gain_slot(a, i, n_models) + GAIN_SLOTS)


def n_state(n_models: int) -> int:
    """Length of the state vector with ``n_models`` reference models per axis."""
    return N_FIXED + GAIN_SLOTS * N_AXES * n_models


# --- the log row -----------------------------------------------------------------

#: Per axis, in this order: Δ_m1, Δ_m2, Δ_1, Δ_2, the active K_x,i, the region (1-based).
AXIS_COLUMNS = (*AXIS_SLOTS, "kx1", "kx2", "region")
AXIS_COL_WIDTH = len(AXIS_COLUMNS)
K_DM1, K_DM2, K_D1, K_D2, K_KX1, K_KX2, K_REGION = range(AXIS_COL_WIDTH)


def _per_axis(name: str) -> list[str]:
    return [f"{name}_{ax}" for ax in AXES]


def _per_joint(name: str) -> list[str]:
    return [f"{name}{j + 1}" for j in range(N_JOINTS)]


#: The CSV schema of ``smrac run --out``, in order.
CSV_COLUMNS: tuple[str, ...] = (
    "t", *_per_axis("f"),
    *(f"{name}_{ax}" for ax in AXES for name in AXIS_COLUMNS),
    *_per_axis("xr"), *_per_axis("ee"), *_per_joint("q"), *_per_joint("tau"), *_per_axis("hand"),
    *_per_joint("tau_applied"),
)
#: Log columns: the CSV schema, then the Lyapunov function V per axis, then the safety
#: filter's intervention u_f − U [m/s²] per axis (0 where it does not act), then the force
#: the controller measured (the sensor's output) per axis.
LOG_COLUMNS: tuple[str, ...] = (*CSV_COLUMNS, *_per_axis("lyap"), *_per_axis("filter"), *_per_axis("fm"))
#: Column index by name.
COL: dict[str, int] = {name: k for k, name in enumerate(LOG_COLUMNS)}

C_T = COL["t"]
C_F = COL[f"f_{AXES[0]}"]  # F_ext per axis from here
C_AXIS0 = COL[f"{AXIS_COLUMNS[0]}_{AXES[0]}"]
C_XR = COL[f"xr_{AXES[0]}"]  # x_r per axis
C_EE = COL[f"ee_{AXES[0]}"]  # end-effector x per axis
C_Q = COL["q1"]  # q per joint
C_TAU = COL["tau1"]  # τ per joint, as commanded
C_TAU_APPLIED = COL["tau_applied1"]  # τ per joint, as the actuator applied it
C_FM = COL[f"fm_{AXES[0]}"]  # the measured force per axis
C_HAND = COL[f"hand_{AXES[0]}"]  # hand point per axis
C_LYAP = COL[f"lyap_{AXES[0]}"]  # V per axis
C_FILTER = COL[f"filter_{AXES[0]}"]  # u_f − U per axis


@kernel
def axis_col(a: int) -> int:
    """First log column of axis a's block; add K_DM1 .. K_REGION."""
    return C_AXIS0 + AXIS_COL_WIDTH * a


def column(name: str, axis: int | None = None) -> int:
    """Log column of ``name`` (``column("d1", 0)`` is ``COL["d1_x"]``)."""
    return COL[name if axis is None else f"{name}_{AXES[axis]}"]
