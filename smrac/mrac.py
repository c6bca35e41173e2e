"""MRAC of one admittance axis toward the switched reference model (eqs. `sys`, `ctrl`, `delm`, `upd`).

Per Cartesian axis, with model i active (κ_i = 1):

- reference model  ``Δ̇_m = A_mi Δ_m + B r``                     (eq. `delm`, B_m = B)
- control input    ``U = K_x,i Δ + r``                            (eq. `ctrl`, K_r = 1)
- plant            ``Δ̇ = A Δ + B U``                              (eq. `sys`)
- update law       ``K̇_x,i = −κ_i (Bᵀ P e) Δᵀ Γ_i``, ``e = Δ − Δ_m`` (eq. `upd`, corrected;
  the printed ``−Γ_i Bᵀ P e xᵀ κ_i`` does not multiply, docs/decisions.md, "Update law")

The Lyapunov function of the proof (eq. `lyap`), with K̃_i = K_x,i − K*_i,
``V = ½ eᵀPe + ½ Σ_i K̃_i Γ_i⁻¹ K̃_iᵀ``, has ``V̇ = −½ eᵀ Q_i e ≤ 0`` for
symmetric Γ_i.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from smrac._jit import inline_kernel, kernel
from smrac.layout import gain_slot_of
from smrac.model import Model

__all__ = ["admittance_rk4", "lyapunov"]


#: What the admittance's derivative reads of a Model for model i: (A, B, P, A_mi, Γ_i, adaptive, hedge),
#: all floats and flags. The RK4 below takes these, not the Model, so that it is one compiled kernel for
#: every model family (its types do not depend on how many models there are) and a call copies ~20
#: numbers rather than the whole Model: numba's inliner took ~8 s of each step's first compile on it.
Coefficients = tuple


@inline_kernel
def coefficients(m: Model, i: int) -> Coefficients:
    """The fields of model ``m`` that :func:`_rhs` reads, with model i active."""
    return m.A, m.B, m.P, m.A_m[i], m.Gamma[i], m.adaptive, m.hedge


@kernel
def _rhs(
    c: Coefficients, r_ref: float, U: float,
    dm1: float, dm2: float, d1: float, d2: float, k1: float, k2: float,
) -> tuple[float, float, float, float, float, float]:
    """Time derivative of (Δ_m, Δ, K_x,i): reference model driven by ``r_ref``, plant by ``U``."""
    A, B, P, A_m, G, adaptive, _ = c
    # Δ̇_m = A_mi Δ_m + B r
    ddm1 = A_m[0][0] * dm1 + A_m[0][1] * dm2 + B[0] * r_ref
    ddm2 = A_m[1][0] * dm1 + A_m[1][1] * dm2 + B[1] * r_ref
    # Δ̇ = A Δ + B U
    dd1 = A[0][0] * d1 + A[0][1] * d2 + B[0] * U
    dd2 = A[1][0] * d1 + A[1][1] * d2 + B[1] * U
    if not adaptive:  # a fixed admittance: K_x,i stays at K*_i
        return ddm1, ddm2, dd1, dd2, 0.0, 0.0
    # K̇_x,i = −(Bᵀ P e) Δᵀ Γ_i
    e1, e2 = d1 - dm1, d2 - dm2
    bpe = B[0] * (P[0][0] * e1 + P[0][1] * e2) + B[1] * (P[1][0] * e1 + P[1][1] * e2)
    dk1 = -bpe * (d1 * G[0][0] + d2 * G[1][0])
    dk2 = -bpe * (d1 * G[0][1] + d2 * G[1][1])
    return ddm1, ddm2, dd1, dd2, dk1, dk2


@kernel
def _stage(
    c: Coefficients, r: float, r_ref: float, u_held: float, held: bool,
    dm1: float, dm2: float, d1: float, d2: float, k1: float, k2: float,
) -> tuple[float, float, float, float, float, float]:
    # U = K_x,i Δ + r (eq. `ctrl`), or the filtered acceleration held over the step
    if not held:
        return _rhs(c, r_ref, k1 * d1 + k2 * d2 + r, dm1, dm2, d1, d2, k1, k2)
    if c[6]:  # hedge: r + (u_f − U) with U at this stage (docs/safety.md eq. H2): H3 holds at every stage
        r_ref = u_held - (k1 * d1 + k2 * d2)
    return _rhs(c, r_ref, u_held, dm1, dm2, d1, d2, k1, k2)


@inline_kernel
def admittance_rk4(
    m: Model, i: int, r: float,
    dm1: float, dm2: float, d1: float, d2: float, k1: float, k2: float,
) -> tuple[float, float, float, float, float, float]:
    """One classic RK4 step of length m.dt with model i and force r held over it."""
    return rk4(coefficients(m, i), m.dt, r, r, 0.0, False, dm1, dm2, d1, d2, k1, k2)


@inline_kernel
def admittance_rk4_held(
    m: Model, i: int, r: float, r_ref: float, u_held: float, held: bool,
    dm1: float, dm2: float, d1: float, d2: float, k1: float, k2: float,
) -> tuple[float, float, float, float, float, float]:
    """One classic RK4 step of length m.dt, model i, force r held over it.

    ``r_ref``: the reference model's input (r; with ``m.hedge`` it is r + (u_f − U), U
    re-evaluated at each stage);
    ``held``: the plant's input is ``u_held`` over the step (the filtered
    acceleration) instead of U = K_x,i Δ + r. RK4 integrates the double
    integrator under a held input exactly.
    """
    return rk4(coefficients(m, i), m.dt, r, r_ref, u_held, held, dm1, dm2, d1, d2, k1, k2)


@kernel
def rk4(
    c: Coefficients, h: float, r: float, r_ref: float, u_held: float, held: bool,
    dm1: float, dm2: float, d1: float, d2: float, k1: float, k2: float,
) -> tuple[float, float, float, float, float, float]:
    """:func:`admittance_rk4_held` on the coefficients of model i (:func:`coefficients`), step ``h``."""
    a1, a2, a3, a4, a5, a6 = _stage(c, r, r_ref, u_held, held, dm1, dm2, d1, d2, k1, k2)
    b1, b2, b3, b4, b5, b6 = _stage(
        c, r, r_ref, u_held, held, dm1 + 0.5 * h * a1, dm2 + 0.5 * h * a2, d1 + 0.5 * h * a3,
        d2 + 0.5 * h * a4, k1 + 0.5 * h * a5, k2 + 0.5 * h * a6)
    c1, c2, c3, c4, c5, c6 = _stage(
        c, r, r_ref, u_held, held, dm1 + 0.5 * h * b1, dm2 + 0.5 * h * b2, d1 + 0.5 * h * b3,
        d2 + 0.5 * h * b4, k1 + 0.5 * h * b5, k2 + 0.5 * h * b6)
    e1, e2, e3, e4, e5, e6 = _stage(
        c, r, r_ref, u_held, held, dm1 + h * c1, dm2 + h * c2, d1 + h * c3, d2 + h * c4,
        k1 + h * c5, k2 + h * c6)
    w = h / 6.0
    return (
        dm1 + w * (a1 + 2.0 * b1 + 2.0 * c1 + e1),
        dm2 + w * (a2 + 2.0 * b2 + 2.0 * c2 + e2),
        d1 + w * (a3 + 2.0 * b3 + 2.0 * c3 + e3),
        d2 + w * (a4 + 2.0 * b4 + 2.0 * c4 + e4),
        k1 + w * (a5 + 2.0 * b5 + 2.0 * c5 + e5),
        k2 + w * (a6 + 2.0 * b6 + 2.0 * c6 + e6),
    )


@inline_kernel
def lyapunov(m: Model, state: NDArray[np.float64], a: int, dm1: float, dm2: float,
             d1: float, d2: float) -> float:
    """V of eq. `lyap` for axis ``a``, its K_x,i read from ``state`` at ``gain_slot_of(.., a, i, ..)``."""
    P, Gi = m.P, m.Gamma_inv
    e1, e2 = d1 - dm1, d2 - dm2
    V = 0.5 * (P[0][0] * e1 * e1 + 2.0 * P[0][1] * e1 * e2 + P[1][1] * e2 * e2)
    for i in range(len(m.A_m)):
        # K̃_i = K_x,i − K*_i ;  ½ K̃_i Γ_i⁻¹ K̃_iᵀ
        g = gain_slot_of(m.n_joints, m.n_axes, a, i, len(m.A_m))
        t1 = state[g] - m.K_star[i][0]
        t2 = state[g + 1] - m.K_star[i][1]
        V += 0.5 * (Gi[i][0][0] * t1 * t1 + (Gi[i][0][1] + Gi[i][1][0]) * t1 * t2
                    + Gi[i][1][1] * t2 * t2)
    return V
