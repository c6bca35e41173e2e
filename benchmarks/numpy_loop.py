"""The same closed loop written plainly with numpy 2×2 matrices: the speed baseline of
``smrac bench`` and an independent cross-check of the compiled step.

It follows the paper's matrix notation literally — ``M_x = J⁻ᵀ M J⁻¹``,
``C_x = J⁻ᵀ (C − M J⁻¹ J̇) J⁻¹``, ``F = M_x a + C_x ẋ + G_x − F_ext``, ``τ = Jᵀ F``
(eqs. `cart`, `controleff`) and ``K̇_x,i = −(Bᵀ P e) Δᵀ Γ_i`` (eq. `upd`) —
with none of the compiled kernels' hand expansion.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from smrac.layout import ACT0, QD, SENSE0, Q, T, d_slice, dm_slice, gain_vector
from smrac.system import System

__all__ = ["NumpyLoop"]

Arr = NDArray[np.float64]


class NumpyLoop:
    """Step a System with numpy matrices; ``state`` has the layout of :mod:`smrac.model`."""

    def __init__(self, system: System) -> None:
        m = system.model
        self.m = m
        # the Model holds tuples (smrac.model); the matrix notation wants arrays
        self.A, self.B = np.asarray(m.A), np.asarray(m.B).reshape(2, 1)
        self.P = np.asarray(m.P)
        self.A_m, self.Gamma = np.asarray(m.A_m), np.asarray(m.Gamma)
        self.H, self.strict = np.asarray(m.H).reshape(-1, 3), np.asarray(m.strict, dtype=bool)
        self.cell_start, self.cell_model = np.asarray(m.cell_start), np.asarray(m.cell_model)
        self.s = m.n_models

    # -- arm, matrix form (Sec. 5.1) --
    def _terms(self, q: Arr, qd: Arr) -> tuple[Arr, Arr, Arr, Arr, Arr, Arr]:
        m = self.m
        l1, l2, m1, m2 = m.l1, m.l2, m.m1, m.m2
        c1, s1, c2, s2 = np.cos(q[0]), np.sin(q[0]), np.cos(q[1]), np.sin(q[1])
        c12, s12 = np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
        p1, p2 = m2 * l2**2, m2 * l1 * l2 * c2
        M = np.array([[p1 + 2 * p2 + (m1 + m2) * l1**2, p1 + p2], [p1 + p2, p1]])
        h = m2 * l1 * l2 * s2
        C = np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])
        G = m.g * np.array([m2 * l2 * c12 + (m1 + m2) * l1 * c1, m2 * l2 * c12])
        J = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
        w = qd[0] + qd[1]
        Jd = np.array([[-l1 * c1 * qd[0] - l2 * c12 * w, -l2 * c12 * w],
                       [-l1 * s1 * qd[0] - l2 * s12 * w, -l2 * s12 * w]])
        x = np.array([l1 * c1 + l2 * c12, l1 * s1 + l2 * s12])
        return M, C, G, J, Jd, x

    def _qdd(self, q: Arr, qd: Arr, tau: Arr, f: Arr) -> Arr:
        M, C, G, J, _, _ = self._terms(q, qd)
        return np.linalg.solve(M, tau + J.T @ f - C @ qd - G)

    def _region(self, dm: Arr) -> int:
        z = np.array([dm[0], dm[1], 1.0])
        for c in range(self.cell_model.shape[0]):
            rows = slice(self.cell_start[c], self.cell_start[c + 1])
            v = self.H[rows] @ z
            ok = np.where(self.strict[rows], v < 0.0, v <= 0.0)
            if ok.all():
                return int(self.cell_model[c])
        raise RuntimeError("no region")

    def _adm_rhs(self, i: int, r: float, dm: Arr, d: Arr, K: Arr) -> tuple[Arr, Arr, Arr]:
        ddm = self.A_m[i] @ dm + self.B[:, 0] * r
        U = K @ d + r
        dd = self.A @ d + self.B[:, 0] * U
        e = d - dm
        dK = -(self.B.T @ self.P @ e) * (d @ self.Gamma[i])
        return ddm, dd, dK

    def step(self, state: Arr, hand: Arr | None = None) -> Arr:
        """One step of the closed loop (same order as :func:`smrac.step.step`)."""
        m, h = self.m, self.m.dt
        s = state.copy()
        t, q, qd = state[T], state[Q], state[QD]
        M, C, G, J, Jd, x = self._terms(q, qd)
        xdot = J @ qd
        f = np.zeros(2)
        if m.force_kind == 1:
            f = m.force_a * np.array([np.sin(m.force_b * t), np.cos(m.force_b * t)])
        elif m.force_kind == 2 and t >= m.force_t0:
            f = np.array([m.force_a, m.force_b])
        if hand is not None and np.all(np.isfinite(hand)):
            f = f + m.spring_k * (hand - x) - m.spring_d * xdot
        if np.linalg.norm(f) > m.f_max:
            f = f * (m.f_max / np.linalg.norm(f))
        xr, vr, ar = np.zeros(2), np.zeros(2), np.zeros(2)
        for a in range(2):
            dm, d = state[dm_slice(a)], state[d_slice(a)]
            i = self._region(dm)
            g = gain_vector(a, i, self.s)
            K = state[g]
            y = (dm, d, K)
            k1 = self._adm_rhs(i, f[a], *y)
            k2 = self._adm_rhs(i, f[a], *(u + 0.5 * h * k for u, k in zip(y, k1, strict=False)))
            k3 = self._adm_rhs(i, f[a], *(u + 0.5 * h * k for u, k in zip(y, k2, strict=False)))
            k4 = self._adm_rhs(i, f[a], *(u + h * k for u, k in zip(y, k3, strict=False)))
            dm, d, K = (u + h / 6 * (p + 2 * q_ + 2 * r_ + w)
                        for u, p, q_, r_, w in zip(y, k1, k2, k3, k4, strict=False))
            s[dm_slice(a)], s[d_slice(a)], s[g] = dm, d, K
            xr[a] = (m.xd_x, m.xd_y)[a] + d[0]
            vr[a] = d[1]
            ar[a] = (self.A @ d + self.B[:, 0] * (K @ d + f[a]))[1]
        # eq. `cart` and `controleff` in matrix form
        J_inv = np.linalg.inv(J)
        M_x = J_inv.T @ M @ J_inv
        C_x = J_inv.T @ (C - M @ J_inv @ Jd) @ J_inv
        G_x = J_inv.T @ G
        acc = ar + m.kd * (vr - xdot) + m.kp * (xr - x)
        tau = J.T @ (M_x @ acc + C_x @ xdot + G_x - f)
        tau = np.clip(tau, -np.array(m.joint_limits), np.array(m.joint_limits))  # what the actuators apply
        z = np.concatenate([q, qd])

        def rhs(z: Arr) -> Arr:
            return np.concatenate([z[2:], self._qdd(z[:2], z[2:], tau, f)])

        z1 = rhs(z)
        z2 = rhs(z + 0.5 * h * z1)
        z3 = rhs(z + 0.5 * h * z2)
        z4 = rhs(z + h * z3)
        z = z + h / 6 * (z1 + 2 * z2 + 2 * z3 + z4)
        s[Q], s[QD] = z[:2], z[2:]
        s[T] = (round(t / h) + 1) * h
        s[ACT0:ACT0 + 2] = tau
        s[SENSE0:SENSE0 + 2] = f  # an ideal sensor's state: the force itself
        return s
