"""Compiled kinematics and dynamics of a serial :class:`~smrac.robot.chain.Chain`, in the base frame.

Joint space: ``M(q) q̈ + h(q, q̇) = τ + J_linᵀ f_ee`` with ``h = C(q, q̇) q̇ + G(q)``.

========  ===========================================  ==============
code      symbol                                       unit
========  ===========================================  ==============
q, qd     q, q̇ (n,)                                    rad or m, /s
p, R      ee position (3,), orientation (3, 3)         m
J         geometric Jacobian at the ee point (6, n):   m/rad, 1
          rows 0–2 linear, 3–5 angular velocity
jdqd      J̇ q̇ (6,): the ee point's classical linear    m/s², rad/s²
          and angular acceleration at q̈ = 0
M, h      M(q) (n, n), h = C q̇ + G (n,)                kg m², N m
gravity   g (3,), e.g. (0, 0, −9.81)                   m/s²
f_ee      force at the ee point (3,)                   N
========  ===========================================  ==============

:func:`chain_terms` computes all of them in one forward and one backward sweep over the joints
(Featherstone, *Rigid Body Dynamics Algorithms*, 2008): the forward sweep carries each joint frame's
pose, angular velocity ω_i, and, at q̈ = 0, its angular acceleration α_i and its origin's classical
acceleration a_i (written for points in the base frame rather than as spatial vectors in link frames);
the backward sweep is the recursive Newton–Euler algorithm for h (RNEA, ch. 5, with gravity as
``f_i = m_i (a_ci − g)``) interleaved with the composite-rigid-body algorithm for M (CRBA, ch. 6, each
composite inertia kept about the base origin so that it adds without transforms). J̇q̇ is the ee
point's acceleration in the same forward sweep, without gravity.

Why our own kernels and not pinocchio's: the closed-loop step is compiled numba, which cannot call
pinocchio's bindings at all, and the sweeps below compile into it (0.6–1.3 µs a call for two to seven
joints). From Python, numba's dispatch of the 18 arguments (about 1.7 µs) dominates: one
``chain_terms`` call, all six terms, costs about as much as pinocchio's ``crba + nonLinearEffects +
computeFrameJacobian`` for two and three joints and less for the Panda (``python -m
benchmarks.bench_chain``). The tests hold them to pinocchio and MuJoCo to 1e-9 (4e-15 seen).
:func:`chain_forward_dynamics` solves ``M q̈ = b`` with a Cholesky factorisation written here: M is
symmetric positive definite and n is small, where it is 4–10 times faster than ``np.linalg.solve``
in numba (measured for n = 2, 3, 7: 0.09, 0.13, 0.43 µs against 0.95, 0.76, 1.6 µs, on a loaded
machine; LAPACK's call, its checks and its allocations dominate at this size).

Each kernel allocates its few work arrays with ``np.empty`` per call; the wrappers at the end allocate
numpy results for everyone else.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel
from smrac.robot.chain import Chain, ChainArrays

__all__ = [
    "bias",
    "chain_fk",
    "chain_forward_dynamics",
    "chain_terms",
    "cholesky_factor",
    "cholesky_solve",
    "forward_dynamics",
    "forward_kinematics",
    "jacobian",
    "jacobian_dot_qd",
    "mass_matrix",
    "smallest_eigenvalue",
]

Arr = NDArray[np.float64]


@kernel
def _poses(c: ChainArrays, q: Arr, Rw: Arr, o: Arr, z: Arr) -> None:
    """Each moving joint's frame in the base frame: rotation Rw (n, 3, 3), origin o (n, 3), axis z (n, 3).

    ``T_i = T_{i−1} · T_origin,i · T_motion,i(q_i)``; the axis is fixed in the frame before the motion,
    and the motion is a rotation by Rodrigues' formula ``c 1 + s [a]× + (1 − c) a aᵀ`` or a translation.
    (Elements are indexed in place throughout: a view such as ``Rw[i]`` costs a reference count each.)
    """
    jtype, axis, origin_R, origin_p = c[0], c[1], c[2], c[3]
    n = jtype.shape[0]
    for i in range(n):
        if i == 0:  # T_{−1} is the base frame
            for k in range(3):
                Rw[0, k, 0], Rw[0, k, 1], Rw[0, k, 2] = origin_R[0, k, 0], origin_R[0, k, 1], origin_R[0, k, 2]
                o[0, k] = origin_p[0, k]
        else:
            for k in range(3):
                p0, p1, p2 = Rw[i - 1, k, 0], Rw[i - 1, k, 1], Rw[i - 1, k, 2]
                Rw[i, k, 0] = p0 * origin_R[i, 0, 0] + p1 * origin_R[i, 1, 0] + p2 * origin_R[i, 2, 0]
                Rw[i, k, 1] = p0 * origin_R[i, 0, 1] + p1 * origin_R[i, 1, 1] + p2 * origin_R[i, 2, 1]
                Rw[i, k, 2] = p0 * origin_R[i, 0, 2] + p1 * origin_R[i, 1, 2] + p2 * origin_R[i, 2, 2]
                o[i, k] = o[i - 1, k] + p0 * origin_p[i, 0] + p1 * origin_p[i, 1] + p2 * origin_p[i, 2]
        x, y, w = axis[i, 0], axis[i, 1], axis[i, 2]
        for k in range(3):
            z[i, k] = Rw[i, k, 0] * x + Rw[i, k, 1] * y + Rw[i, k, 2] * w
        if jtype[i] == 0:  # revolute: Rw[i] ← Rw[i] · Rot(a, q_i)
            cq, sq = math.cos(q[i]), math.sin(q[i])
            t = 1.0 - cq
            r00, r01, r02 = cq + t * x * x, t * x * y - sq * w, t * x * w + sq * y
            r10, r11, r12 = t * x * y + sq * w, cq + t * y * y, t * y * w - sq * x
            r20, r21, r22 = t * x * w - sq * y, t * y * w + sq * x, cq + t * w * w
            for k in range(3):
                a0, a1, a2 = Rw[i, k, 0], Rw[i, k, 1], Rw[i, k, 2]
                Rw[i, k, 0] = a0 * r00 + a1 * r10 + a2 * r20
                Rw[i, k, 1] = a0 * r01 + a1 * r11 + a2 * r21
                Rw[i, k, 2] = a0 * r02 + a1 * r12 + a2 * r22
        else:  # prismatic: translate along the axis
            for k in range(3):
                o[i, k] += z[i, k] * q[i]


@kernel
def _ee_pose(c: ChainArrays, Rw: Arr, o: Arr, p: Arr, R: Arr) -> None:
    """p, R of the ee frame from the last joint frame's pose: ``T_ee = T_{n−1} · (ee_R, ee_p)``."""
    ee_R, ee_p = c[7], c[8]
    i = Rw.shape[0] - 1
    for k in range(3):
        p[k] = o[i, k] + Rw[i, k, 0] * ee_p[0] + Rw[i, k, 1] * ee_p[1] + Rw[i, k, 2] * ee_p[2]
        for m in range(3):
            R[k, m] = Rw[i, k, 0] * ee_R[0, m] + Rw[i, k, 1] * ee_R[1, m] + Rw[i, k, 2] * ee_R[2, m]


@kernel
def _cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """a × b."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@kernel
def chain_fk(c: ChainArrays, q: Arr, p: Arr, R: Arr) -> None:
    """Forward kinematics: fills the ee position p (3,) [m] and orientation R (3, 3) in the base frame."""
    n = c[0].shape[0]
    work = np.empty(15 * n)
    Rw, o, z = work[: 9 * n].reshape((n, 3, 3)), work[9 * n : 12 * n].reshape((n, 3)), work[12 * n :].reshape((n, 3))
    _poses(c, q, Rw, o, z)
    _ee_pose(c, Rw, o, p, R)


@kernel
def chain_terms(c: ChainArrays, q: Arr, qd: Arr, gravity: Arr, p: Arr, R: Arr, J: Arr, jdqd: Arr, M: Arr,
                h: Arr) -> None:
    """One pass filling p (3,), R (3, 3), J (6, n), jdqd = J̇q̇ (6,), M (n, n) and h = C q̇ + G (n,).

    The forward sweep (q̈ = 0, no gravity), for joint i with axis z_i through o_i, r = o_i − o_{i−1}:
        ω_i = ω_{i−1} + z_i q̇_i                                   (revolute)
        α_i = α_{i−1} + ω_{i−1} × z_i q̇_i                         (revolute)
        a_i = a_{i−1} + α_{i−1} × r + ω_{i−1} × (ω_{i−1} × r) [+ 2 ω_{i−1} × z_i q̇_i, prismatic]
    Body i, mass m_i, centre of mass c_i, inertia I_i (base axes), d = c_i − o_i:
        f_i = m_i (a_i + α_i × d + ω_i × (ω_i × d) − g),   n_i = I_i α_i + ω_i × I_i ω_i  (about c_i)
    Backward (RNEA): F_i = f_i + F_{i+1}, N_i = n_i + d × f_i + N_{i+1} + (o_{i+1} − o_i) × F_{i+1},
        h_i = z_i · N_i (revolute) or z_i · F_i (prismatic).
    CRBA: with the composite inertia of bodies i..n−1 about the base origin (mass m, first moment
        η = Σ m c, rotational I_O), the force of a unit q̈_j, motion (ω, v_O) = (z_j, o_j × z_j)
        (revolute) or (0, z_j) (prismatic), is n_O = I_O ω + η × v_O, F = m v_O − η × ω, and
        M_ij = z_i · n_O + (o_i × z_i) · F (revolute i) or z_i · F (prismatic i), for i ≤ j.
    """
    jtype, mass, com, inertia = c[0], c[4], c[5], c[6]
    n = jtype.shape[0]
    work = np.empty(33 * n)  # one allocation for the work arrays
    Rw, o, z = work[: 9 * n].reshape((n, 3, 3)), work[9 * n : 12 * n].reshape((n, 3)), work[12 * n : 15 * n].reshape(
        (n, 3))
    _poses(c, q, Rw, o, z)
    _ee_pose(c, Rw, o, p, R)
    # per body: its f (0:3), n about its com (3:6), d = c_i − o_i (6:9), world inertia (9:18)
    B = work[15 * n :].reshape((n, 18))
    w0 = w1 = w2 = 0.0  # ω_{i−1}
    al0 = al1 = al2 = 0.0  # α_{i−1}
    a0 = a1 = a2 = 0.0  # a_{i−1}
    op0 = op1 = op2 = 0.0  # o_{i−1}
    g0, g1, g2 = gravity[0], gravity[1], gravity[2]
    for i in range(n):
        z0, z1, z2 = z[i, 0], z[i, 1], z[i, 2]
        r0, r1, r2 = o[i, 0] - op0, o[i, 1] - op1, o[i, 2] - op2
        # a_i = a_{i−1} + α × r + ω × (ω × r)
        x0, x1, x2 = _cross(al0, al1, al2, r0, r1, r2)
        y0, y1, y2 = _cross(w0, w1, w2, r0, r1, r2)
        y0, y1, y2 = _cross(w0, w1, w2, y0, y1, y2)
        a0, a1, a2 = a0 + x0 + y0, a1 + x1 + y1, a2 + x2 + y2
        u0, u1, u2 = z0 * qd[i], z1 * qd[i], z2 * qd[i]
        if jtype[i] == 0:
            x0, x1, x2 = _cross(w0, w1, w2, u0, u1, u2)
            al0, al1, al2 = al0 + x0, al1 + x1, al2 + x2
            w0, w1, w2 = w0 + u0, w1 + u1, w2 + u2
        else:
            x0, x1, x2 = _cross(w0, w1, w2, u0, u1, u2)
            a0, a1, a2 = a0 + 2.0 * x0, a1 + 2.0 * x1, a2 + 2.0 * x2
        op0, op1, op2 = o[i, 0], o[i, 1], o[i, 2]
        # the body: d = Rw c, I = Rw I Rwᵀ, f and n
        d0 = Rw[i, 0, 0] * com[i, 0] + Rw[i, 0, 1] * com[i, 1] + Rw[i, 0, 2] * com[i, 2]
        d1 = Rw[i, 1, 0] * com[i, 0] + Rw[i, 1, 1] * com[i, 1] + Rw[i, 1, 2] * com[i, 2]
        d2 = Rw[i, 2, 0] * com[i, 0] + Rw[i, 2, 1] * com[i, 1] + Rw[i, 2, 2] * com[i, 2]
        for r in range(3):
            t0 = Rw[i, r, 0] * inertia[i, 0, 0] + Rw[i, r, 1] * inertia[i, 1, 0] + Rw[i, r, 2] * inertia[i, 2, 0]
            t1 = Rw[i, r, 0] * inertia[i, 0, 1] + Rw[i, r, 1] * inertia[i, 1, 1] + Rw[i, r, 2] * inertia[i, 2, 1]
            t2 = Rw[i, r, 0] * inertia[i, 0, 2] + Rw[i, r, 1] * inertia[i, 1, 2] + Rw[i, r, 2] * inertia[i, 2, 2]
            for s in range(3):
                B[i, 9 + 3 * r + s] = t0 * Rw[i, s, 0] + t1 * Rw[i, s, 1] + t2 * Rw[i, s, 2]
        x0, x1, x2 = _cross(al0, al1, al2, d0, d1, d2)
        y0, y1, y2 = _cross(w0, w1, w2, d0, d1, d2)
        y0, y1, y2 = _cross(w0, w1, w2, y0, y1, y2)
        m = mass[i]
        B[i, 0] = m * (a0 + x0 + y0 - g0)
        B[i, 1] = m * (a1 + x1 + y1 - g1)
        B[i, 2] = m * (a2 + x2 + y2 - g2)
        Iw0 = B[i, 9] * w0 + B[i, 10] * w1 + B[i, 11] * w2
        Iw1 = B[i, 12] * w0 + B[i, 13] * w1 + B[i, 14] * w2
        Iw2 = B[i, 15] * w0 + B[i, 16] * w1 + B[i, 17] * w2
        y0, y1, y2 = _cross(w0, w1, w2, Iw0, Iw1, Iw2)
        B[i, 3] = B[i, 9] * al0 + B[i, 10] * al1 + B[i, 11] * al2 + y0
        B[i, 4] = B[i, 12] * al0 + B[i, 13] * al1 + B[i, 14] * al2 + y1
        B[i, 5] = B[i, 15] * al0 + B[i, 16] * al1 + B[i, 17] * al2 + y2
        B[i, 6], B[i, 7], B[i, 8] = d0, d1, d2

    # The ee point: J's columns and J̇q̇ = (a_ee, α_{n−1}), r = p − o_{n−1}.
    r0, r1, r2 = p[0] - op0, p[1] - op1, p[2] - op2
    x0, x1, x2 = _cross(al0, al1, al2, r0, r1, r2)
    y0, y1, y2 = _cross(w0, w1, w2, r0, r1, r2)
    y0, y1, y2 = _cross(w0, w1, w2, y0, y1, y2)
    jdqd[0], jdqd[1], jdqd[2] = a0 + x0 + y0, a1 + x1 + y1, a2 + x2 + y2
    jdqd[3], jdqd[4], jdqd[5] = al0, al1, al2
    for j in range(n):
        z0, z1, z2 = z[j, 0], z[j, 1], z[j, 2]
        if jtype[j] == 0:
            x0, x1, x2 = _cross(z0, z1, z2, p[0] - o[j, 0], p[1] - o[j, 1], p[2] - o[j, 2])
            J[0, j], J[1, j], J[2, j] = x0, x1, x2
            J[3, j], J[4, j], J[5, j] = z0, z1, z2
        else:
            J[0, j], J[1, j], J[2, j] = z0, z1, z2
            J[3, j] = J[4, j] = J[5, j] = 0.0

    # Backward: RNEA for h, CRBA for M.
    F0 = F1 = F2 = 0.0  # F_{i+1}
    N0 = N1 = N2 = 0.0  # N_{i+1}, about o_{i+1}
    mc = 0.0  # composite mass, first moment η and inertia I_O about the base origin
    e0 = e1 = e2 = 0.0
    I00 = I01 = I02 = I11 = I12 = I22 = 0.0
    for i in range(n - 1, -1, -1):
        f0, f1, f2 = B[i, 0], B[i, 1], B[i, 2]
        d0, d1, d2 = B[i, 6], B[i, 7], B[i, 8]
        # N_i = n_i + d × f_i + N_{i+1} + (o_{i+1} − o_i) × F_{i+1}
        x0, x1, x2 = _cross(d0, d1, d2, f0, f1, f2)
        N0, N1, N2 = B[i, 3] + x0 + N0, B[i, 4] + x1 + N1, B[i, 5] + x2 + N2
        if i + 1 < n:
            y0, y1, y2 = _cross(o[i + 1, 0] - o[i, 0], o[i + 1, 1] - o[i, 1], o[i + 1, 2] - o[i, 2], F0, F1, F2)
            N0, N1, N2 = N0 + y0, N1 + y1, N2 + y2
        F0, F1, F2 = F0 + f0, F1 + f1, F2 + f2
        z0, z1, z2 = z[i, 0], z[i, 1], z[i, 2]
        h[i] = z0 * N0 + z1 * N1 + z2 * N2 if jtype[i] == 0 else z0 * F0 + z1 * F1 + z2 * F2

        # add body i to the composite: I_O += I_c + m (|c|² 1 − c cᵀ), c = o_i + d
        m = mass[i]
        c0, c1, c2 = o[i, 0] + d0, o[i, 1] + d1, o[i, 2] + d2
        mcc = m * (c0 * c0 + c1 * c1 + c2 * c2)
        I00 += B[i, 9] + mcc - m * c0 * c0
        I11 += B[i, 13] + mcc - m * c1 * c1
        I22 += B[i, 17] + mcc - m * c2 * c2
        I01 += B[i, 10] - m * c0 * c1
        I02 += B[i, 11] - m * c0 * c2
        I12 += B[i, 14] - m * c1 * c2
        mc += m
        e0, e1, e2 = e0 + m * c0, e1 + m * c1, e2 + m * c2
        # the composite's force under a unit q̈_i
        if jtype[i] == 0:
            s0, s1, s2 = z0, z1, z2
            v0, v1, v2 = _cross(o[i, 0], o[i, 1], o[i, 2], z0, z1, z2)
        else:
            s0 = s1 = s2 = 0.0
            v0, v1, v2 = z0, z1, z2
        x0, x1, x2 = _cross(e0, e1, e2, v0, v1, v2)
        n0 = I00 * s0 + I01 * s1 + I02 * s2 + x0
        n1 = I01 * s0 + I11 * s1 + I12 * s2 + x1
        n2 = I02 * s0 + I12 * s1 + I22 * s2 + x2
        x0, x1, x2 = _cross(e0, e1, e2, s0, s1, s2)
        Fx0, Fx1, Fx2 = mc * v0 - x0, mc * v1 - x1, mc * v2 - x2
        for k in range(i + 1):
            zk0, zk1, zk2 = z[k, 0], z[k, 1], z[k, 2]
            if jtype[k] == 0:
                y0, y1, y2 = _cross(o[k, 0], o[k, 1], o[k, 2], zk0, zk1, zk2)
                Mki = zk0 * n0 + zk1 * n1 + zk2 * n2 + y0 * Fx0 + y1 * Fx1 + y2 * Fx2
            else:
                Mki = zk0 * Fx0 + zk1 * Fx1 + zk2 * Fx2
            M[k, i] = Mki
            M[i, k] = Mki


@kernel
def cholesky_factor(A: Arr) -> bool:
    """A = L Lᵀ in place (L in the lower triangle) for symmetric A (k, k); False, A half-overwritten, when A
    is not positive definite. The test is exact for the factorisation as computed: a pivot ≤ 0 fails."""
    k = A.shape[0]
    for j in range(k):
        s = A[j, j]
        for i in range(j):
            s -= A[j, i] * A[j, i]
        if not s > 0.0:
            return False
        ljj = math.sqrt(s)
        A[j, j] = ljj
        for i in range(j + 1, k):
            t = A[i, j]
            for r in range(j):
                t -= A[i, r] * A[j, r]
            A[i, j] = t / ljj
    return True


@kernel
def cholesky_solve(L: Arr, b: Arr, x: Arr) -> None:
    """x = (L Lᵀ)⁻¹ b for the lower-triangular L of :func:`cholesky_factor` (x may be b)."""
    k = b.shape[0]
    for i in range(k):  # L y = b
        t = b[i]
        for r in range(i):
            t -= L[i, r] * x[r]
        x[i] = t / L[i, i]
    for i in range(k - 1, -1, -1):  # Lᵀ x = y
        t = x[i]
        for r in range(i + 1, k):
            t -= L[r, i] * x[r]
        x[i] = t / L[i, i]


@kernel
def smallest_eigenvalue(A: Arr) -> float:
    """The smallest eigenvalue of a small symmetric matrix A (k, k), by cyclic Jacobi rotations on a copy
    (to ~1e-15 relative): the few lines numba compiles in a blink, where LAPACK's eigvalsh costs it tens of
    seconds per caller."""
    k = A.shape[0]
    B = A.copy()
    scale = 0.0
    for i in range(k):
        for j in range(k):
            scale += B[i, j] * B[i, j]
    for _ in range(50):
        off = 0.0
        for i in range(k):
            for j in range(i + 1, k):
                off += B[i, j] * B[i, j]
        if off <= 1e-30 * scale:
            break
        for p in range(k):
            for r in range(p + 1, k):
                if B[p, r] == 0.0:
                    continue
                theta = (B[r, r] - B[p, p]) / (2.0 * B[p, r])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                sn = t * c
                for i in range(k):  # B ← Gᵀ B G, columns p and r, then rows p and r
                    bip, bir = B[i, p], B[i, r]
                    B[i, p], B[i, r] = c * bip - sn * bir, sn * bip + c * bir
                for i in range(k):
                    bpi, bri = B[p, i], B[r, i]
                    B[p, i], B[r, i] = c * bpi - sn * bri, sn * bpi + c * bri
    least = B[0, 0]
    for i in range(1, k):
        least = min(least, B[i, i])
    return least


@kernel
def _cholesky_solve(M: Arr, b: Arr, x: Arr) -> None:
    """x = M⁻¹ b for symmetric positive definite M (n, n), by M = L Lᵀ; M is overwritten with L."""
    cholesky_factor(M)
    cholesky_solve(M, b, x)


@kernel
def chain_forward_dynamics(c: ChainArrays, q: Arr, qd: Arr, tau: Arr, gravity: Arr, f_ee: Arr, qdd: Arr) -> None:
    """Fills q̈ = M⁻¹ (τ + J_linᵀ f_ee − h) (n,): torques τ (n,), a force f_ee (3,) [N] at the ee point."""
    n = c[0].shape[0]
    p, R, J, jdqd = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6)
    M, h, b = np.empty((n, n)), np.empty(n), np.empty(n)
    chain_terms(c, q, qd, gravity, p, R, J, jdqd, M, h)
    for i in range(n):
        b[i] = tau[i] + J[0, i] * f_ee[0] + J[1, i] * f_ee[1] + J[2, i] * f_ee[2] - h[i]
    _cholesky_solve(M, b, qdd)


# --- numpy wrappers ---------------------------------------------------------------------------------------


def _vector(x: object, n: int) -> Arr:
    return np.ascontiguousarray(x, dtype=np.float64).reshape(n)


def _terms(chain: Chain, q: object, qd: object, gravity: object) -> tuple[Arr, Arr, Arr, Arr, Arr, Arr]:
    n = chain.n
    p, R, J, jdqd, M, h = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6), np.empty((n, n)), np.empty(n)
    chain_terms(chain.arrays, _vector(q, n), _vector(qd, n), _vector(gravity, 3), p, R, J, jdqd, M, h)
    return p, R, J, jdqd, M, h


def forward_kinematics(chain: Chain, q: object) -> tuple[Arr, Arr]:
    """The ee position p (3,) [m] and orientation R (3, 3) in the base frame, at q (n,)."""
    p, R = np.empty(3), np.empty((3, 3))
    chain_fk(chain.arrays, _vector(q, chain.n), p, R)
    return p, R


def jacobian(chain: Chain, q: object) -> Arr:
    """J(q) (6, n): the ee point's linear (rows 0–2) and angular (3–5) velocity per unit q̇, base frame."""
    return _terms(chain, q, np.zeros(chain.n), np.zeros(3))[2]


def jacobian_dot_qd(chain: Chain, q: object, qd: object) -> Arr:
    """J̇(q, q̇) q̇ (6,): the ee point's classical linear and angular acceleration at q̈ = 0."""
    return _terms(chain, q, qd, np.zeros(3))[3]


def mass_matrix(chain: Chain, q: object) -> Arr:
    """M(q) (n, n), symmetric positive definite."""
    return _terms(chain, q, np.zeros(chain.n), np.zeros(3))[4]


def bias(chain: Chain, q: object, qd: object, gravity: object) -> Arr:
    """h = C(q, q̇) q̇ + G(q) (n,) for the gravity vector (3,) [m/s²] (zeros: none)."""
    return _terms(chain, q, qd, gravity)[5]


def forward_dynamics(chain: Chain, q: object, qd: object, tau: object, gravity: object,
                     f_ee: object | None = None) -> Arr:
    """q̈ = M⁻¹ (τ + J_linᵀ f_ee − h) (n,), f_ee (3,) [N] at the ee point (None: no force)."""
    n = chain.n
    qdd = np.empty(n)
    f = np.zeros(3) if f_ee is None else _vector(f_ee, 3)
    chain_forward_dynamics(chain.arrays, _vector(q, n), _vector(qd, n), _vector(tau, n), _vector(gravity, 3), f, qdd)
    return qdd
