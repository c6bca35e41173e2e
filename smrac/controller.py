"""Cartesian feedback-linearising PD controller (paper eq. `controleff`).

``F = M_x a + C_x ẋ + G_x − F_ext``, ``a = ẍ_r + K_d ė + K_p e``, ``e = x_r − x``,
``τ = Jᵀ F``. Multiplying out the Cartesian terms of eq. `cart` gives the
same torque without forming ``M_x`` or ``C_x``:

``τ = M J⁻¹ (a − J̇ q̇) + C q̇ + G − Jᵀ F_ext``,

which is what the kernel computes (the tests check it against the ``M_x``
form). With it the closed loop is ``ẍ = a`` at the start of each step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from smrac._jit import inline_kernel, kernel
from smrac.arm import coriolis_terms, fk_terms, gravity_terms, jacobian_dot_terms, jacobian_terms, mass_terms
from smrac.model import Model
from smrac.robot.dynamics import cholesky_factor, cholesky_solve, smallest_eigenvalue_pd

__all__ = ["ChainGains", "chain_control_work", "chain_gains", "chain_null_speed", "chain_torque", "control_torque",
           "dls_damping", "orientation_error"]


@inline_kernel
def control_torque(
    m: Model, q1: float, q2: float, qd1: float, qd2: float,
    xr: float, yr: float, vxr: float, vyr: float, axr: float, ayr: float,
    fx: float, fy: float,
) -> tuple[float, float]:
    """Joint torque τ [N m] tracking x_r, ẋ_r, ẍ_r under the measured external force F_ext."""
    l1, l2 = m.l1, m.l2
    J11, J12, J21, J22 = jacobian_terms(l1, l2, q1, q2)
    Jd11, Jd12, Jd21, Jd22 = jacobian_dot_terms(l1, l2, q1, q2, qd1, qd2)
    x, y = fk_terms(l1, l2, q1, q2)
    vx, vy = J11 * qd1 + J12 * qd2, J21 * qd1 + J22 * qd2
    # a = ẍ_r + K_d (ẋ_r − ẋ) + K_p (x_r − x)
    ax = axr + m.kd * (vxr - vx) + m.kp * (xr - x)
    ay = ayr + m.kd * (vyr - vy) + m.kp * (yr - y)
    # v = J⁻¹ (a − J̇ q̇): the joint acceleration that realises a
    bx = ax - (Jd11 * qd1 + Jd12 * qd2)
    by = ay - (Jd21 * qd1 + Jd22 * qd2)
    det = J11 * J22 - J12 * J21
    v1 = (J22 * bx - J12 * by) / det
    v2 = (J11 * by - J21 * bx) / det
    M11, M12, M22 = mass_terms(l1, l2, m.m1, m.m2, q2)
    C11, C12, C21, C22 = coriolis_terms(l1, l2, m.m2, q2, qd1, qd2)
    G1, G2 = gravity_terms(l1, l2, m.m1, m.m2, m.g, q1, q2)
    tau1 = M11 * v1 + M12 * v2 + C11 * qd1 + C12 * qd2 + G1 - (J11 * fx + J21 * fy)
    tau2 = M12 * v1 + M22 * v2 + C21 * qd1 + C22 * qd2 + G2 - (J12 * fx + J22 * fy)
    return tau1, tau2



@inline_kernel
def orientation_error(R: NDArray[np.float64], target: tuple[float, ...]) -> tuple[float, float, float]:
    """The orientation error e [rad] of R against R_d (``target``, row-major) in the base frame: twice the
    vector part of the unit quaternion of R_d Rᵀ, taken with a non-negative scalar part (the shorter way
    round). For small errors e is the rotation vector that takes R to R_d."""
    # E = R_d Rᵀ, element by element (scalars: no array to allocate)
    t = target
    E00 = t[0] * R[0, 0] + t[1] * R[0, 1] + t[2] * R[0, 2]
    E01 = t[0] * R[1, 0] + t[1] * R[1, 1] + t[2] * R[1, 2]
    E02 = t[0] * R[2, 0] + t[1] * R[2, 1] + t[2] * R[2, 2]
    E10 = t[3] * R[0, 0] + t[4] * R[0, 1] + t[5] * R[0, 2]
    E11 = t[3] * R[1, 0] + t[4] * R[1, 1] + t[5] * R[1, 2]
    E12 = t[3] * R[2, 0] + t[4] * R[2, 1] + t[5] * R[2, 2]
    E20 = t[6] * R[0, 0] + t[7] * R[0, 1] + t[8] * R[0, 2]
    E21 = t[6] * R[1, 0] + t[7] * R[1, 1] + t[8] * R[1, 2]
    E22 = t[6] * R[2, 0] + t[7] * R[2, 1] + t[8] * R[2, 2]
    tr = E00 + E11 + E22
    # Shepperd's method: take the largest of w, x, y, z first, for accuracy
    if tr >= max(E00, E11, E22):
        w = 0.5 * math.sqrt(max(1.0 + tr, 0.0))
        x, y, z = (E21 - E12) / (4.0 * w), (E02 - E20) / (4.0 * w), (E10 - E01) / (4.0 * w)
    elif E00 >= E11 and E00 >= E22:
        x = 0.5 * math.sqrt(max(1.0 + E00 - E11 - E22, 0.0))
        w, y, z = (E21 - E12) / (4.0 * x), (E01 + E10) / (4.0 * x), (E02 + E20) / (4.0 * x)
    elif E11 >= E22:
        y = 0.5 * math.sqrt(max(1.0 - E00 + E11 - E22, 0.0))
        w, x, z = (E02 - E20) / (4.0 * y), (E01 + E10) / (4.0 * y), (E12 + E21) / (4.0 * y)
    else:
        z = 0.5 * math.sqrt(max(1.0 - E00 - E11 + E22, 0.0))
        w, x, y = (E10 - E01) / (4.0 * z), (E02 + E20) / (4.0 * z), (E12 + E21) / (4.0 * z)
    sign = 2.0 if w >= 0.0 else -2.0
    return sign * x, sign * y, sign * z


@inline_kernel
def dls_damping(m: Model | ChainGains, smallest: float) -> float:
    """The damping λ² [m²/kg] added to J M⁻¹ Jᵀ before it is inverted, from its smallest eigenvalue: 0 above
    ``m.dls_threshold``, rising smoothly to ``m.dls_max`` at the singular point (Nakamura's schedule)."""
    if smallest >= m.dls_threshold or m.dls_threshold <= 0.0:
        return 0.0
    ratio = max(smallest, 0.0) / m.dls_threshold
    return m.dls_max * (1.0 - ratio * ratio)


@inline_kernel
def chain_control_work(m: Model | ChainGains, n: int) -> tuple[NDArray[np.float64], ...]:
    """The scratch of :func:`chain_torque` (and :func:`chain_null_speed`) for n joints, k task rows: L (n, n),
    Y (k + 2, n), Λ⁻¹ and its test copy (k, k) each, and the task vectors (4, k). Allocated once by a caller
    that steps many times; every call overwrites it."""
    k = m.n_axes + 3 if m.orient_on else m.n_axes
    return np.empty((n, n)), np.empty((k + 2, n)), np.empty((k, k)), np.empty((k, k)), np.empty((4, k))


class ChainGains(NamedTuple):
    """What :func:`chain_torque` reads of a Model (:func:`chain_gains`): its type depends neither on the
    model family nor on the arm (the posture is padded to seven joints), so the controller compiles once."""

    n_axes: int
    orient_on: bool
    kp: float
    kd: float
    orient_target: tuple[float, ...]
    orient_kp: float
    orient_kd: float
    posture: tuple[float, ...]
    posture_kp: float
    posture_kd: float
    dls_threshold: float
    dls_max: float


@inline_kernel
def chain_gains(m: Model) -> ChainGains:
    """The chain controller's fields of ``m``."""
    return ChainGains(m.n_axes, m.orient_on, m.kp, m.kd, m.orient_target, m.orient_kp, m.orient_kd, m.posture,
                      m.posture_kp, m.posture_kd, m.dls_threshold, m.dls_max)


@kernel
def chain_torque(
    m: ChainGains, q: NDArray[np.float64], qd: NDArray[np.float64], p: NDArray[np.float64], R: NDArray[np.float64],
    J: NDArray[np.float64], jdqd: NDArray[np.float64], M: NDArray[np.float64], h: NDArray[np.float64],
    xr: NDArray[np.float64], fm: NDArray[np.float64], work: tuple[NDArray[np.float64], ...] | None = None,
    out: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """τ (n,) [N m] of the operational-space form of eq. `controleff` for any chain (docs/decisions.md,
    "Redundant and spatial arms"): the task is the first n_a linear rows of the geometric Jacobian J (6, n),
    and with ``m.orient_on`` its three angular rows, held at ``m.orient_target`` by their own PD.

    ``a`` is the task acceleration (the paper's ``ẍ_r + K_d ė + K_p e`` on the position rows),
    ``q̈₀ = K_p,0 (q₀ − q) − K_d,0 q̇`` the posture's, and with Λ = (J_t M⁻¹ J_tᵀ + λ² I)⁻¹

        τ = J_tᵀ [Λ (a − J̇_t q̇ − J_t q̈₀) − F̂] + M q̈₀ + h,

    which is ``J_tᵀ F + Nᵀ τ₀`` with F = Λ(a − J̇q̇) + J̄ᵀh − F̂, τ₀ = M q̈₀ + h and the dynamically
    consistent N = I − J̄ J_t. For a square, non-singular J_t it is :func:`control_torque`'s law.
    ``p``, ``R``: the end-effector's position and orientation; ``xr``: (3, 3) x_r's position, velocity and
    acceleration per axis; ``fm``: (3,) the measured force. ``work``: :func:`chain_control_work`'s arrays,
    overwritten; ``out``: τ's array (n,), returned. Each None: allocated here. Small and dense: plain loops
    and Cholesky factorisations, no LAPACK; with M = L Lᵀ and Y = L⁻¹ J_tᵀ (forward substitutions only),
    J_t M⁻¹ J_tᵀ = Yᵀ Y. A kernel of its own, not inlined: compiled and cached once for every caller (the
    step's single runs and its batches), every arm and both model families (``m``: :class:`ChainGains`).
    """
    n = q.shape[0]
    na = m.n_axes
    k = na + 3 if m.orient_on else na
    rows = (0, 1, 2, 3, 4, 5) if na == 3 else (0, 1, 3, 4, 5, 5)  # J's rows of the task, in order
    L, Y, lam_inv, test, V = chain_control_work(m, n) if work is None else work
    tau = np.empty(n) if out is None else out
    b, F, qdd0 = V[0], V[1], Y[k]  # b = a − J̇_t q̇ − J_t q̈₀
    for a in range(na):
        v = 0.0
        for j in range(n):
            v += J[a, j] * qd[j]
        b[a] = xr[a, 2] + m.kd * (xr[a, 1] - v) + m.kp * (xr[a, 0] - p[a]) - jdqd[a]
    if m.orient_on:
        e0, e1, e2 = orientation_error(R, m.orient_target)
        for r in range(3):
            w = 0.0
            for j in range(n):
                w += J[3 + r, j] * qd[j]
            b[na + r] = m.orient_kp * (e0 if r == 0 else (e1 if r == 1 else e2)) - m.orient_kd * w - jdqd[3 + r]
    for j in range(n):
        qdd0[j] = 0.0
    if len(m.posture) >= n:  # () for none; padded past n (smrac.model.padded)
        for j in range(n):
            qdd0[j] = m.posture_kp * (m.posture[j] - q[j]) - m.posture_kd * qd[j]
    for r in range(k):
        t = b[r]
        for j in range(n):
            t -= J[rows[r], j] * qdd0[j]
        b[r] = t
    for i in range(n):
        for j in range(n):
            L[i, j] = M[i, j]
    if not cholesky_factor(L):  # M = L Lᵀ; a singular model M (a caller's own arrays): τ is NaN, reported as such
        for j in range(n):
            tau[j] = math.nan
        return tau
    for r in range(k):  # Y_r = L⁻¹ J_t,rᵀ
        jr = rows[r]
        for i in range(n):
            t = J[jr, i]
            for c in range(i):
                t -= L[i, c] * Y[r, c]
            Y[r, i] = t / L[i, i]
    for r in range(k):  # J_t M⁻¹ J_tᵀ = Yᵀ Y
        for c in range(r + 1):
            t = 0.0
            for j in range(n):
                t += Y[r, j] * Y[c, j]
            lam_inv[r, c] = lam_inv[c, r] = t
            test[r, c] = test[c, r] = t
        test[r, r] -= m.dls_threshold
    damping = 0.0
    if m.dls_threshold > 0.0 and not cholesky_factor(test):  # its smallest eigenvalue is under the threshold
        damping = dls_damping(m, smallest_eigenvalue_pd(lam_inv, test, V[2], V[3]))
    for r in range(k):
        lam_inv[r, r] += damping
    if not cholesky_factor(lam_inv):  # non-finite, or singular with no damping: τ is NaN, reported as such
        for j in range(n):
            tau[j] = math.nan
        return tau
    cholesky_solve(lam_inv, b, F)  # Λ (a − J̇_t q̇ − J_t q̈₀)
    for a in range(na):
        F[a] -= fm[a]
    for j in range(n):
        t = h[j]
        for r in range(k):
            t += J[rows[r], j] * F[r]
        for c in range(n):
            t += M[j, c] * qdd0[c]
        tau[j] = t
    return tau


@kernel
def chain_null_speed(m: ChainGains, qd: NDArray[np.float64], J: NDArray[np.float64],
                     work: tuple[NDArray[np.float64], ...]) -> float:
    """|N q̇| [rad/s]: the self-motion's speed, with N = I − M⁻¹J_tᵀ Λ J_t the law's own dynamically consistent
    null-space projector (its Λ damped as the law damped it). Read off the factors :func:`chain_torque` left in
    ``work`` (M = L Lᵀ, Y_r = L⁻¹ J_t,rᵀ, the factor of Λ⁻¹): call it right after, at the same q; NaN when that
    call found M or Λ singular. No allocation: its vectors are ``work``'s spare rows."""
    n = qd.shape[0]
    na = m.n_axes
    k = na + 3 if m.orient_on else na
    rows = (0, 1, 2, 3, 4, 5) if na == 3 else (0, 1, 3, 4, 5, 5)
    L, Y, lam_inv, _, V = work
    v, z, u = V[2], V[3], Y[k + 1]
    for r in range(k):  # v = J_t q̇
        t = 0.0
        for j in range(n):
            t += J[rows[r], j] * qd[j]
        v[r] = t
    cholesky_solve(lam_inv, v, z)  # z = Λ J_t q̇
    for i in range(n):  # u = L⁻¹ J_tᵀ z = Σ_r z_r Y_r, then M⁻¹ J_tᵀ z = L⁻ᵀ u
        t = 0.0
        for r in range(k):
            t += Y[r, i] * z[r]
        u[i] = t
    for i in range(n - 1, -1, -1):
        t = u[i]
        for c in range(i + 1, n):
            t -= L[c, i] * u[c]
        u[i] = t / L[i, i]
    s = 0.0
    for j in range(n):
        s += (qd[j] - u[j]) ** 2
    return math.sqrt(s)
