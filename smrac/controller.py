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

from smrac._jit import inline_kernel
from smrac.arm import _coriolis, _fk, _gravity, _jacobian, _jacobian_dot, _mass
from smrac.model import Model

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


@inline_kernel
def chain_control_torque(
    m: Model, q: NDArray[np.float64], qd: NDArray[np.float64], p: NDArray[np.float64], R: NDArray[np.float64],
    J: NDArray[np.float64],
    jdqd: NDArray[np.float64], M: NDArray[np.float64], h: NDArray[np.float64], xr: NDArray[np.float64],
    fm: NDArray[np.float64],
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
    acceleration per axis; ``fm``: (3,) the measured force.
    """
    n = q.shape[0]
    na = m.n_axes
    k = na + 3 if m.orient_on else na
    rows = np.empty(k, dtype=np.int64)
    for a in range(na):
        rows[a] = a
    if m.orient_on:
        rows[na], rows[na + 1], rows[na + 2] = 3, 4, 5
    Jt = np.empty((k, n))
    for r in range(k):
        Jt[r] = J[rows[r]]
    v = J @ qd
    b = np.empty(k)  # a − J̇_t q̇
    for a in range(na):
        b[a] = xr[a, 2] + m.kd * (xr[a, 1] - v[a]) + m.kp * (xr[a, 0] - p[a]) - jdqd[a]
    if m.orient_on:
        ex, ey, ez = orientation_error(R, m.orient_target)
        b[na] = m.orient_kp * ex - m.orient_kd * v[3] - jdqd[3]
        b[na + 1] = m.orient_kp * ey - m.orient_kd * v[4] - jdqd[4]
        b[na + 2] = m.orient_kp * ez - m.orient_kd * v[5] - jdqd[5]
    qdd0 = np.zeros(n)
    if len(m.posture) == n:
        for j in range(n):
            qdd0[j] = m.posture_kp * (m.posture[j] - q[j]) - m.posture_kd * qd[j]
    b -= Jt @ qdd0
    minv_jt = np.linalg.solve(M, Jt.T)  # M⁻¹ J_tᵀ (n, k)
    lam_inv = Jt @ minv_jt
    damping = dls_damping(m, np.linalg.eigvalsh(lam_inv)[0])
    for r in range(k):
        lam_inv[r, r] += damping
    F = np.linalg.solve(lam_inv, b)  # Λ (a − J̇_t q̇ − J_t q̈₀)
    for a in range(na):
        F[a] -= fm[a]
    return Jt.T @ F + M @ qdd0 + h
