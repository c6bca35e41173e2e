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

import numpy as np
from numpy.typing import NDArray

from smrac._jit import inline_kernel, kernel
from smrac.arm import _coriolis, _fk, _gravity, _jacobian, _jacobian_dot, _mass
from smrac.model import Model
from smrac.robot.dynamics import cholesky_factor, cholesky_solve, smallest_eigenvalue

__all__ = ["chain_control_torque", "control_torque", "dls_damping", "orientation_error"]


@inline_kernel
def control_torque(
    m: Model, q1: float, q2: float, qd1: float, qd2: float,
    xr: float, yr: float, vxr: float, vyr: float, axr: float, ayr: float,
    fx: float, fy: float,
) -> tuple[float, float]:
    """Joint torque τ [N m] tracking x_r, ẋ_r, ẍ_r under the measured external force F_ext."""
    l1, l2 = m.l1, m.l2
    J11, J12, J21, J22 = _jacobian(l1, l2, q1, q2)
    Jd11, Jd12, Jd21, Jd22 = _jacobian_dot(l1, l2, q1, q2, qd1, qd2)
    x, y = _fk(l1, l2, q1, q2)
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
    M11, M12, M22 = _mass(l1, l2, m.m1, m.m2, q2)
    C11, C12, C21, C22 = _coriolis(l1, l2, m.m2, q2, qd1, qd2)
    G1, G2 = _gravity(l1, l2, m.m1, m.m2, m.g, q1, q2)
    tau1 = M11 * v1 + M12 * v2 + C11 * qd1 + C12 * qd2 + G1 - (J11 * fx + J21 * fy)
    tau2 = M12 * v1 + M22 * v2 + C21 * qd1 + C22 * qd2 + G2 - (J12 * fx + J22 * fy)
    return tau1, tau2



@inline_kernel
def orientation_error(R: NDArray[np.float64], target: tuple[float, ...]) -> tuple[float, float, float]:
    """The orientation error e [rad] of R against R_d (``target``, row-major) in the base frame: twice the
    vector part of the unit quaternion of R_d Rᵀ, taken with a non-negative scalar part (the shorter way
    round). For small errors e is the rotation vector that takes R to R_d."""
    E = np.empty((3, 3))
    for i in range(3):
        for k in range(3):
            E[i, k] = target[3 * i] * R[k, 0] + target[3 * i + 1] * R[k, 1] + target[3 * i + 2] * R[k, 2]
    tr = E[0, 0] + E[1, 1] + E[2, 2]
    # Shepperd's method: take the largest of w, x, y, z first, for accuracy
    if tr >= max(E[0, 0], E[1, 1], E[2, 2]):
        w = 0.5 * math.sqrt(max(1.0 + tr, 0.0))
        x, y, z = (E[2, 1] - E[1, 2]) / (4.0 * w), (E[0, 2] - E[2, 0]) / (4.0 * w), (E[1, 0] - E[0, 1]) / (4.0 * w)
    elif E[0, 0] >= E[1, 1] and E[0, 0] >= E[2, 2]:
        x = 0.5 * math.sqrt(max(1.0 + E[0, 0] - E[1, 1] - E[2, 2], 0.0))
        w, y, z = (E[2, 1] - E[1, 2]) / (4.0 * x), (E[0, 1] + E[1, 0]) / (4.0 * x), (E[0, 2] + E[2, 0]) / (4.0 * x)
    elif E[1, 1] >= E[2, 2]:
        y = 0.5 * math.sqrt(max(1.0 - E[0, 0] + E[1, 1] - E[2, 2], 0.0))
        w, x, z = (E[0, 2] - E[2, 0]) / (4.0 * y), (E[0, 1] + E[1, 0]) / (4.0 * y), (E[1, 2] + E[2, 1]) / (4.0 * y)
    else:
        z = 0.5 * math.sqrt(max(1.0 - E[0, 0] - E[1, 1] + E[2, 2], 0.0))
        w, x, y = (E[1, 0] - E[0, 1]) / (4.0 * z), (E[0, 2] + E[2, 0]) / (4.0 * z), (E[1, 2] + E[2, 1]) / (4.0 * z)
    sign = 2.0 if w >= 0.0 else -2.0
    return sign * x, sign * y, sign * z


@inline_kernel
def dls_damping(m: Model, smallest: float) -> float:
    """The damping λ² [m²/kg] added to J M⁻¹ Jᵀ before it is inverted, from its smallest eigenvalue: 0 above
    ``m.dls_threshold``, rising smoothly to ``m.dls_max`` at the singular point (Nakamura's schedule)."""
    if smallest >= m.dls_threshold or m.dls_threshold <= 0.0:
        return 0.0
    ratio = max(smallest, 0.0) / m.dls_threshold
    return m.dls_max * (1.0 - ratio * ratio)


@kernel
def chain_control_torque(
    m: Model, q: NDArray[np.float64], qd: NDArray[np.float64], p: NDArray[np.float64], R: NDArray[np.float64],
    J: NDArray[np.float64], jdqd: NDArray[np.float64], M: NDArray[np.float64], h: NDArray[np.float64],
    xr: NDArray[np.float64], fm: NDArray[np.float64],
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
    acceleration per axis; ``fm``: (3,) the measured force. Small and dense: plain loops and Cholesky
    factorisations, no LAPACK. A kernel of its own, not inlined: compiled and cached once for every caller
    (the step's single runs and its batches), which halves a chain's first compile.
    """
    n = q.shape[0]
    na = m.n_axes
    k = na + 3 if m.orient_on else na
    rows = (0, 1, 2, 3, 4, 5) if na == 3 else (0, 1, 3, 4, 5, 5)  # J's rows of the task, in order
    work = np.empty(k * n + 2 * k * k + 2 * k + 2 * n + n * n)
    at = 0
    Jt = work[at:at + k * n].reshape((k, n))
    at += k * n
    for r in range(k):
        for j in range(n):
            Jt[r, j] = J[rows[r], j]
    b = work[at:at + k]  # a − J̇_t q̇ − J_t q̈₀
    at += k
    for a in range(na):
        v = 0.0
        for j in range(n):
            v += J[a, j] * qd[j]
        b[a] = xr[a, 2] + m.kd * (xr[a, 1] - v) + m.kp * (xr[a, 0] - p[a]) - jdqd[a]
    if m.orient_on:
        e = orientation_error(R, m.orient_target)
        for r in range(3):
            w = 0.0
            for j in range(n):
                w += J[3 + r, j] * qd[j]
            b[na + r] = m.orient_kp * e[r] - m.orient_kd * w - jdqd[3 + r]
    qdd0 = work[at:at + n]
    at += n
    qdd0[:] = 0.0
    if len(m.posture) == n:
        for j in range(n):
            qdd0[j] = m.posture_kp * (m.posture[j] - q[j]) - m.posture_kd * qd[j]
    for r in range(k):
        for j in range(n):
            b[r] -= Jt[r, j] * qdd0[j]
    L = work[at:at + n * n].reshape((n, n))  # M = L Lᵀ
    at += n * n
    L[:, :] = M
    cholesky_factor(L)
    lam_inv = work[at:at + k * k].reshape((k, k))  # J_t M⁻¹ J_tᵀ
    at += k * k
    col = work[at:at + n]
    at += n
    for r in range(k):
        cholesky_solve(L, Jt[r], col)  # M⁻¹ J_tᵀ e_r
        for c in range(k):
            s = 0.0
            for j in range(n):
                s += Jt[c, j] * col[j]
            lam_inv[c, r] = s
    test = work[at:at + k * k].reshape((k, k))
    at += k * k
    test[:, :] = lam_inv
    for r in range(k):
        test[r, r] -= m.dls_threshold
    damping = 0.0
    if m.dls_threshold > 0.0 and not cholesky_factor(test):  # its smallest eigenvalue is under the threshold
        damping = dls_damping(m, smallest_eigenvalue(lam_inv))
    for r in range(k):
        lam_inv[r, r] += damping
    cholesky_factor(lam_inv)
    F = work[at:at + k]
    cholesky_solve(lam_inv, b, F)  # Λ (a − J̇_t q̇ − J_t q̈₀)
    for a in range(na):
        F[a] -= fm[a]
    tau = np.empty(n)
    for j in range(n):
        s = h[j]
        for r in range(k):
            s += Jt[r, j] * F[r]
        for c in range(n):
            s += M[j, c] * qdd0[c]
        tau[j] = s
    return tau
