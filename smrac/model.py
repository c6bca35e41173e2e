"""The compiled model: the fixed parameters of a run.

Like MuJoCo's ``MjModel``/``MjData`` split: :class:`Model` holds everything
fixed during a run, as plain floats and tuples of floats the compiled step can
read; the changing state is one flat float64 vector laid out by :mod:`smrac.layout`.

The Model holds no arrays, on purpose: numba reference-counts every array of a
tuple each time the tuple is passed to an inlined kernel, and the step passes the
Model a dozen times. With arrays inside, those atomic counts were two thirds of
the step's cost, and they are shared memory that parallel threads contend for.
A recorded force, the one input whose size is not small and fixed, travels next
to the Model as a :data:`Table`.

numba compiles the step once for each distinct type of the Model, and a tuple's
length is part of its type. So the per-joint and per-axis tuples are padded to
:data:`PAD_JOINTS` and :data:`PAD_AXES` entries (:func:`padded`), with values that
never act: every arm of up to seven joints, planar or spatial, then runs one
compiled step per model family, not one per arm (docs/decisions.md, "Compile
time"). Python reads the limits through :attr:`Model.joint_limits`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ARM_NONE",
    "FAMILY",
    "FORCE_CONSTANT",
    "FORCE_OFF",
    "FORCE_PAPER",
    "FORCE_TABLE",
    "NO_TABLE",
    "PAD_AXES",
    "PAD_JOINTS",
    "Arm",
    "ChainArrays",
    "Mat2",
    "Model",
    "Table",
    "matrix",
    "pad_family",
    "padded",
    "table",
]

# Force sources (Model.force_kind).
FORCE_OFF, FORCE_PAPER, FORCE_CONSTANT, FORCE_TABLE = 0, 1, 2, 3

Mat2 = tuple[tuple[float, float], tuple[float, float]]
#: A recorded force for FORCE_TABLE: times (n,) strictly increasing from 0 [s] and forces (n, 2) or (n, 3) [N];
#: sample k holds on [t[k], t[k+1]), zero after the last.
Table = tuple[NDArray[np.float64], NDArray[np.float64]]
NO_TABLE: Table = (np.zeros(0), np.zeros((0, 2)))

#: A chain's arrays as the compiled step reads them (smrac.robot.chain.Chain.arrays):
#: (jtype, axis, origin_R, origin_p, mass, com, inertia, ee_R, ee_p, rotor).
ChainArrays = tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                    NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                    NDArray[np.float64], NDArray[np.float64]]
#: What the step needs of a chain beside the Model: (the controller's model, the plant, gravity (3,) [m/s²]).
#: None for the two-link closed form, which numba compiles as its own, unchanged step.
Arm = tuple[ChainArrays, ChainArrays, NDArray[np.float64]] | None
ARM_NONE: Arm = None


#: The lengths the Model's per-joint and per-axis tuples are padded to (a longer arm keeps its own length).
PAD_JOINTS = 7
PAD_AXES = 3


def padded(values: tuple[float, ...] | list[float], length: int, fill: float) -> tuple[float, ...]:
    """``values`` as Python floats, then ``fill`` up to ``length`` entries (none cut)."""
    out = tuple(float(v) for v in values)
    return out + (float(fill),) * (length - len(out))


#: The switched controllers' model family (smrac.batch.model_family): two reference models, and a partition
#: of four rows in three cells (smrac.reference.Partition.velocity_aware). The fixed controllers' one model
#: in one cell is padded to it (:func:`pad_family`): all seven controllers run one compiled step.
FAMILY = (2, 4, 3)


def pad_family(fields: dict[str, Any]) -> dict[str, Any]:
    """The Model's fields with its models and partition padded to :data:`FAMILY` where they fit.

    Added: copies of model 0 (A_m, Γ, K*) that no cell selects, with Γ⁻¹ = 0 so that their gains,
    never adapted, add nothing to V (smrac.mrac.lyapunov sums over every model); rows that hold every
    point (0·Δ_m − 1 ≤ 0) at the end of the last cell; and cells that hold none (one row 0·Δ_m + 1 ≤ 0
    each). So the model that holds each finite point (smrac.reference.region_of), and with it every
    step and every logged value, is unchanged. More models or cells than FAMILY, or too few spare rows
    to give each added cell one, leave the fields as they are.
    """
    s, rows, cells = len(fields["A_m"]), len(fields["H"]), len(fields["cell_model"])
    s_to, rows_to, cells_to = FAMILY
    if (s, rows, cells) == FAMILY or s > s_to or cells > cells_to or rows_to - rows < cells_to - cells:
        return fields
    every = rows_to - rows - (cells_to - cells)  # rows that hold every point, on the last cell
    end = rows + every
    out = dict(fields)
    for name in ("A_m", "Gamma", "K_star"):
        out[name] = tuple(fields[name]) + (fields[name][0],) * (s_to - s)
    out["Gamma_inv"] = tuple(fields["Gamma_inv"]) + (((0.0, 0.0), (0.0, 0.0)),) * (s_to - s)
    out["H"] = tuple(fields["H"]) + ((0.0, 0.0, -1.0),) * every + ((0.0, 0.0, 1.0),) * (cells_to - cells)
    out["strict"] = tuple(fields["strict"]) + (False,) * (rows_to - rows)
    out["cell_start"] = (*fields["cell_start"][:-1], end, *range(end + 1, rows_to + 1))
    out["cell_model"] = tuple(fields["cell_model"]) + (0,) * (cells_to - cells)
    return out


def matrix(value: NDArray[np.float64] | Mat2) -> Mat2:
    """A 2×2 matrix as the Model holds it: a tuple of row tuples of Python floats."""
    (a, b), (c, d) = np.asarray(value, dtype=np.float64).tolist()
    return (a, b), (c, d)


def table(t: NDArray[np.float64], f: NDArray[np.float64]) -> Table:
    """A force table as the compiled step reads it: contiguous float64 arrays (n,) and (n, 2)."""
    f = np.ascontiguousarray(f, dtype=np.float64)
    return np.ascontiguousarray(t, dtype=np.float64), f.reshape(f.shape[0], -1) if f.ndim == 2 else f.reshape(-1, 2)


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
    A: Mat2  # admittance plant
    B: tuple[float, float]  # input vector, B_m = B
    P: Mat2  # common Lyapunov matrix
    A_m: tuple[Mat2, ...]  # (s,) reference models
    Gamma: tuple[Mat2, ...]  # (s,) adaptation gains
    Gamma_inv: tuple[Mat2, ...]  # (s,)
    K_star: tuple[tuple[float, float], ...]  # (s,) matching gains, A_mi = A + B K*_i
    H: tuple[tuple[float, float, float], ...]  # (R,) partition rows
    strict: tuple[bool, ...]  # (R,) strict flags
    cell_start: tuple[int, ...]  # (C + 1,) row offsets per cell
    cell_model: tuple[int, ...]  # (C,) model index per cell
    force_kind: int  # FORCE_OFF / FORCE_PAPER / FORCE_CONSTANT / FORCE_TABLE
    force_a: float  # paper: amplitude [N]; constant: f_x [N]
    force_b: float  # paper: ω [rad/s]; constant: f_y [N]
    force_t0: float  # constant: switch-on time [s]
    spring_k: float  # hand spring k_s [N/m]
    spring_d: float  # hand damper d_s [N s/m]
    f_max: float  # saturation [N]
    # The controller variant (smrac.controllers); the defaults are the paper's SMRAC.
    adaptive: bool = True  # K_x,i adapt (eq. `upd`); False: held at their initial K*_i
    filter_on: bool = False  # the braking-curve filter on the plant's acceleration (smrac.brake)
    filter_lo: tuple[float, ...] = (-math.inf,) * PAD_AXES  # (PAD_AXES,) [m]: the filter keeps lo ≤ Δ_1 ≤ hi
    filter_hi: tuple[float, ...] = (math.inf,) * PAD_AXES
    brake: float = 1.0  # a_b [m/s²]: the filter's braking deceleration
    hedge: bool = False  # the reference model sees r + (u_f − U) (pseudo-control hedging)
    clamp_on: bool = False  # x_r clipped to x_d ± clamp_bound (the industrial clamp)
    clamp_bound: float = math.inf  # [m]
    # The certified controller's cap on |ẍ_r| per axis [m/s²] and its held step (docs/safety.md, section 8).
    accel_cap: float = math.inf
    speed_cap: float = math.inf  # [m/s] its cap on |ẋ_r| per axis
    # The plant: what the controller's model (l1, l2, m1, m2) does not know. The defaults are that model.
    pm1: float = math.nan  # the plant's tip masses [kg]; build() sets them (m1, m2 scaled, plus the payload)
    pm2: float = math.nan
    armature: float = 0.0  # [kg m²] rotor inertia per joint
    damping: float = 0.0  # [N m s/rad] viscous
    friction: float = 0.0  # [N m] Coulomb (regularised: smrac.arm.FRICTION_SPEED)
    tau_max: tuple[float, ...] = (math.inf,) * PAD_JOINTS  # (≥ n_joints,) [N m] the actuators' limits, then inf
    tau_rate: float = math.inf  # [N m/s]
    # The force sensor between the human and the controller (the plant feels the true force).
    sensor_on: bool = False  # False: the controller measures the true force, bit for bit
    sensor_noise: float = 0.0  # σ [N] per axis
    sensor_bias_x: float = 0.0  # [N]
    sensor_bias_y: float = 0.0
    sensor_alpha: float = 1.0  # the low-pass's per-step gain 1 − exp(−2π f_c dt); 1: no filter
    sensor_deadband: float = 0.0  # [N] on |F|
    sensor_seed: int = 0
    plant_external: bool = False  # the step leaves the arm where it is: another plant moves it (MuJoCo)
    # The arm's dimensions (smrac.layout): the two-link closed form is 2 joints, 2 axes. Any other arm is a
    # chain (smrac.robot), whose arrays travel beside the Model as an :data:`Arm`; l1, l2, m1, m2 are then unused.
    n_joints: int = 2
    n_axes: int = 2  # 2: the task is the base's x, y; 3: x, y, z, with the orientation held (below)
    xd_z: float = 0.0  # [m] x_d's z, 3 axes only
    sensor_bias_z: float = 0.0  # [N]
    # A chain's controller (smrac.controller.chain_torque): the posture task in the null space of a
    # redundant arm, the orientation task of a spatial one, and the damped least squares near a singularity.
    posture: tuple[float, ...] = ()  # (≥ n_joints,) q_0 [rad], then 0; () for none (the two-link closed form)
    posture_kp: float = 0.0  # [1/s²]
    posture_kd: float = 0.0  # [1/s]
    orient_on: bool = False  # 3 axes: the orientation is held at orient_target by a stiff PD of its own
    orient_target: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)  # R_d, row-major
    orient_kp: float = 0.0  # [1/s²]
    orient_kd: float = 0.0  # [1/s]
    dls_threshold: float = 0.0  # [m²/kg]: below this eigenvalue of J M⁻¹ Jᵀ, Λ is damped
    dls_max: float = 0.0  # [m²/kg]: the damping's value at the singular point
    # The certified controller on a chain (docs/safety.md, section 9): the joint range its certificate covers.
    # The step stops the arm at its faces (LEFT_RANGE); ±inf (every other controller): no check.
    joint_lo: tuple[float, ...] = (-math.inf,) * PAD_JOINTS  # (≥ n_joints,) [rad or m]
    joint_hi: tuple[float, ...] = (math.inf,) * PAD_JOINTS
    # [rad/s] and its self-motion's speed |N q̇| on a redundant arm: the step stops the arm past it (NULL_SPEED);
    # inf: no check.
    null_speed_max: float = math.inf

    @property
    def n_models(self) -> int:
        return len(self.A_m)

    @property
    def joint_limits(self) -> tuple[float, ...]:
        """τ_max per joint [N m], without the padding."""
        return self.tau_max[:self.n_joints]
