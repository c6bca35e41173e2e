"""The compiled model (fixed parameters) and the layout of the state vector.

Like MuJoCo's ``MjModel``/``MjData`` split: :class:`Model` holds everything
fixed during a run, as plain floats and arrays the compiled step can read;
the state is one flat float64 vector whose slots are named below. A batch of
states is a ``(B, n_state)`` array of the same layout.

State slots (``s`` reference models):

=============  ===================  =======================================
index          symbol               meaning
=============  ===================  =======================================
``T``          t                    time [s]
``Q1, Q2``     q                    joint angles [rad]
``QD1, QD2``   q̇                    joint rates [rad/s]
``axis(a)+0``  Δ_m1                 reference-model position, axis a [m]
``axis(a)+1``  Δ_m2                 reference-model velocity [m/s]
``axis(a)+2``  Δ_1                  adapted admittance position [m]
``axis(a)+3``  Δ_2                  adapted admittance velocity [m/s]
``gain(a,i)``  K_x,i                (2,) gains of model i on axis a
=============  ===================  =======================================
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "AXIS0",
    "N_FIXED",
    "Q1",
    "Q2",
    "QD1",
    "QD2",
    "Model",
    "T",
    "axis_slot",
    "gain_slot",
    "n_state",
]

T, Q1, Q2, QD1, QD2 = 0, 1, 2, 3, 4
AXIS0 = 5  # first slot of axis 0; each axis has 4 slots (Δ_m1, Δ_m2, Δ_1, Δ_2)
N_FIXED = AXIS0 + 8

# Force sources (Model.force_kind).
FORCE_OFF, FORCE_PAPER, FORCE_CONSTANT = 0, 1, 2


def axis_slot(a: int) -> int:
    """First state slot (Δ_m1) of Cartesian axis a (0 = x, 1 = y)."""
    return AXIS0 + 4 * a


def gain_slot(a: int, i: int, n_models: int) -> int:
    """Slot of K_x,i[0] (stiffness entry) on axis a; K_x,i[1] follows."""
    return N_FIXED + 2 * (a * n_models + i)


def n_state(n_models: int) -> int:
    return N_FIXED + 4 * n_models


class Model(NamedTuple):
    """Fixed parameters of the closed loop, in the form the compiled step reads.

    Built by :func:`smrac.system.build` from a validated SimConfig; do not edit.
    Shapes use s = number of reference models, R = partition rows, C = cells.
    """

    l1: float  # link 1 length [m]
    l2: float  # link 2 length [m]
    m1: float  # tip mass of link 1 [kg]
    m2: float  # tip mass of link 2 [kg]
    g: float  # gravity along −y [m/s²], 0 in the horizontal plane
    kp: float  # K_p [1/s²]
    kd: float  # K_d [1/s]
    dt: float  # step [s]
    xd_x: float  # desired location x_d [m]
    xd_y: float
    A: NDArray[np.float64]  # (2, 2) admittance plant
    B: NDArray[np.float64]  # (2,) input vector, B_m = B
    P: NDArray[np.float64]  # (2, 2) common Lyapunov matrix
    A_m: NDArray[np.float64]  # (s, 2, 2) reference models
    Gamma: NDArray[np.float64]  # (s, 2, 2) adaptation gains
    Gamma_inv: NDArray[np.float64]  # (s, 2, 2)
    K_star: NDArray[np.float64]  # (s, 2) matching gains, A_mi = A + B K*_i
    H: NDArray[np.float64]  # (R, 3) partition rows
    strict: NDArray[np.bool_]  # (R,) strict flags
    cell_start: NDArray[np.int64]  # (C + 1,) row offsets per cell
    cell_model: NDArray[np.int64]  # (C,) model index per cell
    force_kind: int  # FORCE_OFF / FORCE_PAPER / FORCE_CONSTANT
    force_a: float  # paper: amplitude [N]; constant: f_x [N]
    force_b: float  # paper: ω [rad/s]; constant: f_y [N]
    force_t0: float  # constant: switch-on time [s]
    spring_k: float  # hand spring k_s [N/m]
    spring_d: float  # hand damper d_s [N s/m]
    f_max: float  # saturation [N]

    @property
    def n_models(self) -> int:
        return int(self.A_m.shape[0])
