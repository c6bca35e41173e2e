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

The plant needs q̈ alone: :func:`chain_aba` computes it by the articulated-body algorithm (ABA, ch. 7)
in O(n), without M or a solve, on the same ChainArrays (a plant's payload and mass scale included).

The kernels that a step calls take their per-joint scratch as one optional (n, k) array (``work``, k
columns: POSE_COLUMNS, TERMS_COLUMNS, ABA_COLUMNS), which a caller that steps many times allocates once
(:func:`smrac.step.chain_workspace`); without it each allocates its own. The wrappers at the end allocate
numpy results for everyone else.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel
from smrac.robot.chain import Chain, ChainArrays

__all__ = [
    "ABA_COLUMNS",
    "TERMS_COLUMNS",
    "bias",
    "chain_aba",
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
    "smallest_eigenvalue_pd",
]

Arr = NDArray[np.float64]

POSE_COLUMNS = 15  #: columns of the per-joint work array of the poses (:func:`_poses`)
TERMS_COLUMNS = 33  #: of :func:`chain_terms`: the poses and each body's forces and world inertia
ABA_COLUMNS = 77  #: of :func:`chain_aba`: the poses and each joint's spatial quantities


@kernel
def _poses(c: ChainArrays, q: Arr, P: Arr) -> None:
    """Each moving joint's frame in the base frame, into row i of P (n, ≥ 15): its rotation Rw_i row-major
    in columns 0–8 (``P[i, 3 k + m] = Rw_i[k, m]``), its origin o_i in 9–11 and its axis z_i in 12–14.

    ``T_i = T_{i−1} · T_origin,i · T_motion,i(q_i)``; the axis is fixed in the frame before the motion,
    and the motion is a rotation by Rodrigues' formula ``c 1 + s [a]× + (1 − c) a aᵀ`` or a translation.
    (Elements are indexed in place throughout: a view such as ``P[i]`` costs a reference count each, and
    one 2-D array for every per-joint quantity spares numba the reshapes, whose error paths it compiles.)
    """
    jtype, axis, origin_R, origin_p = c[0], c[1], c[2], c[3]
    n = jtype.shape[0]
    for i in range(n):
        if i == 0:  # T_{−1} is the base frame
            for k in range(3):
                P[0, 3 * k], P[0, 3 * k + 1], P[0, 3 * k + 2] = origin_R[0, k, 0], origin_R[0, k, 1], origin_R[0, k, 2]
                P[0, 9 + k] = origin_p[0, k]
        else:
            for k in range(3):
                p0, p1, p2 = P[i - 1, 3 * k], P[i - 1, 3 * k + 1], P[i - 1, 3 * k + 2]
                P[i, 3 * k] = p0 * origin_R[i, 0, 0] + p1 * origin_R[i, 1, 0] + p2 * origin_R[i, 2, 0]
                P[i, 3 * k + 1] = p0 * origin_R[i, 0, 1] + p1 * origin_R[i, 1, 1] + p2 * origin_R[i, 2, 1]
                P[i, 3 * k + 2] = p0 * origin_R[i, 0, 2] + p1 * origin_R[i, 1, 2] + p2 * origin_R[i, 2, 2]
                P[i, 9 + k] = P[i - 1, 9 + k] + p0 * origin_p[i, 0] + p1 * origin_p[i, 1] + p2 * origin_p[i, 2]
        x, y, w = axis[i, 0], axis[i, 1], axis[i, 2]
        for k in range(3):
            P[i, 12 + k] = P[i, 3 * k] * x + P[i, 3 * k + 1] * y + P[i, 3 * k + 2] * w
        if jtype[i] == 0:  # revolute: Rw_i ← Rw_i · Rot(a, q_i)
            cq, sq = math.cos(q[i]), math.sin(q[i])
            t = 1.0 - cq
            r00, r01, r02 = cq + t * x * x, t * x * y - sq * w, t * x * w + sq * y
            r10, r11, r12 = t * x * y + sq * w, cq + t * y * y, t * y * w - sq * x
            r20, r21, r22 = t * x * w - sq * y, t * y * w + sq * x, cq + t * w * w
            for k in range(3):
                a0, a1, a2 = P[i, 3 * k], P[i, 3 * k + 1], P[i, 3 * k + 2]
                P[i, 3 * k] = a0 * r00 + a1 * r10 + a2 * r20
                P[i, 3 * k + 1] = a0 * r01 + a1 * r11 + a2 * r21
                P[i, 3 * k + 2] = a0 * r02 + a1 * r12 + a2 * r22
        else:  # prismatic: translate along the axis
            for k in range(3):
                P[i, 9 + k] += P[i, 12 + k] * q[i]


@kernel
def _ee_pose(c: ChainArrays, P: Arr, p: Arr, R: Arr) -> None:
    """p, R of the ee frame from the last joint's pose in P (:func:`_poses`): ``T_ee = T_{n−1} · (ee_R, ee_p)``."""
    ee_R, ee_p = c[7], c[8]
    i = c[0].shape[0] - 1
    for k in range(3):
        p[k] = P[i, 9 + k] + P[i, 3 * k] * ee_p[0] + P[i, 3 * k + 1] * ee_p[1] + P[i, 3 * k + 2] * ee_p[2]
        for m in range(3):
            R[k, m] = P[i, 3 * k] * ee_R[0, m] + P[i, 3 * k + 1] * ee_R[1, m] + P[i, 3 * k + 2] * ee_R[2, m]


@kernel
def _cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """a × b."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@kernel
def _world_inertia(inertia: Arr, P: Arr, i: int, col: int, stride: int) -> None:
    """Body i's inertia about its centre of mass in base axes, ``Rw_i I_i Rw_iᵀ``, into
    ``P[i, col + stride r + s]`` (rows r, columns s), Rw_i from P's pose columns (:func:`_poses`)."""
    for r in range(3):
        R0, R1, R2 = P[i, 3 * r], P[i, 3 * r + 1], P[i, 3 * r + 2]
        t0 = R0 * inertia[i, 0, 0] + R1 * inertia[i, 1, 0] + R2 * inertia[i, 2, 0]
        t1 = R0 * inertia[i, 0, 1] + R1 * inertia[i, 1, 1] + R2 * inertia[i, 2, 1]
        t2 = R0 * inertia[i, 0, 2] + R1 * inertia[i, 1, 2] + R2 * inertia[i, 2, 2]
        for s in range(3):
            P[i, col + stride * r + s] = t0 * P[i, 3 * s] + t1 * P[i, 3 * s + 1] + t2 * P[i, 3 * s + 2]


@kernel
def chain_fk(c: ChainArrays, q: Arr, p: Arr, R: Arr) -> None:
    """Forward kinematics: fills the ee position p (3,) [m] and orientation R (3, 3) in the base frame."""
    P = np.empty((c[0].shape[0], POSE_COLUMNS))
    _poses(c, q, P)
    _ee_pose(c, P, p, R)


@kernel
def chain_terms(c: ChainArrays, q: Arr, qd: Arr, gravity: Arr, p: Arr, R: Arr, J: Arr, jdqd: Arr, M: Arr,
                h: Arr, work: Arr | None = None) -> None:
    """One pass filling p (3,), R (3, 3), J (6, n), jdqd = J̇q̇ (6,), M (n, n) and h = C q̇ + G (n,), M with the
    chain's rotor inertias on its diagonal (``c[9]``; zeros for a URDF's own arm).
    ``work``: (n, ≥ TERMS_COLUMNS) scratch, overwritten (None: allocated here).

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
    jtype, mass, com, inertia, rotor = c[0], c[4], c[5], c[6], c[9]
    n = jtype.shape[0]
    P = np.empty((n, TERMS_COLUMNS)) if work is None else work
    _poses(c, q, P)
    _ee_pose(c, P, p, R)
    # per body, after its pose: its f (15:18), n about its com (18:21), d = c_i − o_i (21:24), world inertia
    # (24:33, row-major)
    w0 = w1 = w2 = 0.0  # ω_{i−1}
    al0 = al1 = al2 = 0.0  # α_{i−1}
    a0 = a1 = a2 = 0.0  # a_{i−1}
    op0 = op1 = op2 = 0.0  # o_{i−1}
    g0, g1, g2 = gravity[0], gravity[1], gravity[2]
    for i in range(n):
        z0, z1, z2 = P[i, 12], P[i, 13], P[i, 14]
        r0, r1, r2 = P[i, 9] - op0, P[i, 10] - op1, P[i, 11] - op2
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
        op0, op1, op2 = P[i, 9], P[i, 10], P[i, 11]
        # the body: d = Rw c, I = Rw I Rwᵀ, f and n
        d0 = P[i, 0] * com[i, 0] + P[i, 1] * com[i, 1] + P[i, 2] * com[i, 2]
        d1 = P[i, 3] * com[i, 0] + P[i, 4] * com[i, 1] + P[i, 5] * com[i, 2]
        d2 = P[i, 6] * com[i, 0] + P[i, 7] * com[i, 1] + P[i, 8] * com[i, 2]
        _world_inertia(inertia, P, i, 24, 3)
        x0, x1, x2 = _cross(al0, al1, al2, d0, d1, d2)
        y0, y1, y2 = _cross(w0, w1, w2, d0, d1, d2)
        y0, y1, y2 = _cross(w0, w1, w2, y0, y1, y2)
        m = mass[i]
        P[i, 15] = m * (a0 + x0 + y0 - g0)
        P[i, 16] = m * (a1 + x1 + y1 - g1)
        P[i, 17] = m * (a2 + x2 + y2 - g2)
        Iw0 = P[i, 24] * w0 + P[i, 25] * w1 + P[i, 26] * w2
        Iw1 = P[i, 27] * w0 + P[i, 28] * w1 + P[i, 29] * w2
        Iw2 = P[i, 30] * w0 + P[i, 31] * w1 + P[i, 32] * w2
        y0, y1, y2 = _cross(w0, w1, w2, Iw0, Iw1, Iw2)
        P[i, 18] = P[i, 24] * al0 + P[i, 25] * al1 + P[i, 26] * al2 + y0
        P[i, 19] = P[i, 27] * al0 + P[i, 28] * al1 + P[i, 29] * al2 + y1
        P[i, 20] = P[i, 30] * al0 + P[i, 31] * al1 + P[i, 32] * al2 + y2
        P[i, 21], P[i, 22], P[i, 23] = d0, d1, d2

    # The ee point: J's columns and J̇q̇ = (a_ee, α_{n−1}), r = p − o_{n−1}.
    r0, r1, r2 = p[0] - op0, p[1] - op1, p[2] - op2
    x0, x1, x2 = _cross(al0, al1, al2, r0, r1, r2)
    y0, y1, y2 = _cross(w0, w1, w2, r0, r1, r2)
    y0, y1, y2 = _cross(w0, w1, w2, y0, y1, y2)
    jdqd[0], jdqd[1], jdqd[2] = a0 + x0 + y0, a1 + x1 + y1, a2 + x2 + y2
    jdqd[3], jdqd[4], jdqd[5] = al0, al1, al2
    for j in range(n):
        z0, z1, z2 = P[j, 12], P[j, 13], P[j, 14]
        if jtype[j] == 0:
            x0, x1, x2 = _cross(z0, z1, z2, p[0] - P[j, 9], p[1] - P[j, 10], p[2] - P[j, 11])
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
        f0, f1, f2 = P[i, 15], P[i, 16], P[i, 17]
        d0, d1, d2 = P[i, 21], P[i, 22], P[i, 23]
        # N_i = n_i + d × f_i + N_{i+1} + (o_{i+1} − o_i) × F_{i+1}
        x0, x1, x2 = _cross(d0, d1, d2, f0, f1, f2)
        N0, N1, N2 = P[i, 18] + x0 + N0, P[i, 19] + x1 + N1, P[i, 20] + x2 + N2
        if i + 1 < n:
            y0, y1, y2 = _cross(P[i + 1, 9] - P[i, 9], P[i + 1, 10] - P[i, 10], P[i + 1, 11] - P[i, 11], F0, F1, F2)
            N0, N1, N2 = N0 + y0, N1 + y1, N2 + y2
        F0, F1, F2 = F0 + f0, F1 + f1, F2 + f2
        z0, z1, z2 = P[i, 12], P[i, 13], P[i, 14]
        h[i] = z0 * N0 + z1 * N1 + z2 * N2 if jtype[i] == 0 else z0 * F0 + z1 * F1 + z2 * F2

        # add body i to the composite: I_O += I_c + m (|c|² 1 − c cᵀ), c = o_i + d
        m = mass[i]
        c0, c1, c2 = P[i, 9] + d0, P[i, 10] + d1, P[i, 11] + d2
        mcc = m * (c0 * c0 + c1 * c1 + c2 * c2)
        I00 += P[i, 24] + mcc - m * c0 * c0
        I11 += P[i, 28] + mcc - m * c1 * c1
        I22 += P[i, 32] + mcc - m * c2 * c2
        I01 += P[i, 25] - m * c0 * c1
        I02 += P[i, 26] - m * c0 * c2
        I12 += P[i, 29] - m * c1 * c2
        mc += m
        e0, e1, e2 = e0 + m * c0, e1 + m * c1, e2 + m * c2
        # the composite's force under a unit q̈_i
        if jtype[i] == 0:
            s0, s1, s2 = z0, z1, z2
            v0, v1, v2 = _cross(P[i, 9], P[i, 10], P[i, 11], z0, z1, z2)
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
            zk0, zk1, zk2 = P[k, 12], P[k, 13], P[k, 14]
            if jtype[k] == 0:
                y0, y1, y2 = _cross(P[k, 9], P[k, 10], P[k, 11], zk0, zk1, zk2)
                Mki = zk0 * n0 + zk1 * n1 + zk2 * n2 + y0 * Fx0 + y1 * Fx1 + y2 * Fx2
            else:
                Mki = zk0 * Fx0 + zk1 * Fx1 + zk2 * Fx2
            M[k, i] = Mki
            M[i, k] = Mki
        M[i, i] += rotor[i]


@kernel
def chain_aba(c: ChainArrays, q: Arr, qd: Arr, tau: Arr, gravity: Arr, f_ee: Arr, armature: float, qdd: Arr,
              work: Arr | None = None) -> None:
    """Forward dynamics by the articulated-body algorithm: fills q̈ (n,) of ``(M + I_a) q̈ = τ + J_linᵀ f_ee − h``
    in O(n), without forming M (Featherstone 2008, table 7.1), for torques τ (n,), a force f_ee (3,) [N] at
    the ee point and a rotor inertia I_a = ``armature`` + the chain's own (``c[9]``) [kg m²] on each joint.
    ``work``: (n, ≥ ABA_COLUMNS) scratch, overwritten (None: allocated here).

    Spatial vectors in the base frame about its origin, motion (ω, v_O) and force (n_O, F), so that no
    transform is needed between bodies; joint i's motion S_i = (z_i, o_i × z_i) (revolute) or (0, z_i)
    (prismatic), body i's inertia ``I_i (ω, v) = (Ī_O ω + η × v, m v − η × ω)`` with η = m c_i and
    Ī_O = I_c + m (|c_i|² 1 − c_i c_iᵀ) (the composites of :func:`chain_terms`). Gravity enters as the base's
    acceleration a_0 = (0, −g).
        v_i = v_{i−1} + S_i q̇_i,   c_i = v_{i−1} × S_i q̇_i,   p_i = v_i ×* I_i v_i − f_ext,i
        backward: U_i = I_iᴬ S_i, D_i = S_iᵀ U_i + I_a, u_i = τ_i − S_iᵀ p_iᴬ,
                  I_{i−1}ᴬ += I_iᴬ − U_i U_iᵀ / D_i,   p_{i−1}ᴬ += p_iᴬ + I_iᴬ c_i + U_i (u_i − U_iᵀ c_i) / D_i
        forward:  a' = a_{i−1} + c_i,   q̈_i = (u_i − U_iᵀ a') / D_i,   a_i = a' + S_i q̈_i
    with f_ext = (p × f_ee, f_ee) on the last body. Per joint i, ``work[i]`` holds its pose (0:15,
    :func:`_poses`), S_i (15:21), c_i (21:27), I_iᴬ (27:63, row-major), p_iᴬ (63:69), U_i (69:75), D_i and u_i.
    """
    jtype, mass, com, inertia, ee_p, rotor = c[0], c[4], c[5], c[6], c[8], c[9]
    n = jtype.shape[0]
    W = np.empty((n, ABA_COLUMNS)) if work is None else work
    _poses(c, q, W)
    w0 = w1 = w2 = v0 = v1 = v2 = 0.0  # v_{i−1} = (ω, v_O)
    for i in range(n):
        z0, z1, z2, o0, o1, o2 = W[i, 12], W[i, 13], W[i, 14], W[i, 9], W[i, 10], W[i, 11]
        if jtype[i] == 0:
            s0, s1, s2 = z0, z1, z2
            s3, s4, s5 = _cross(o0, o1, o2, z0, z1, z2)
        else:
            s0 = s1 = s2 = 0.0
            s3, s4, s5 = z0, z1, z2
        W[i, 15], W[i, 16], W[i, 17], W[i, 18], W[i, 19], W[i, 20] = s0, s1, s2, s3, s4, s5
        u = qd[i]
        s0, s1, s2, s3, s4, s5 = s0 * u, s1 * u, s2 * u, s3 * u, s4 * u, s5 * u
        # c_i = v_{i−1} × S q̇ = (ω × s_ω, ω × s_v + v_O × s_ω)
        x0, x1, x2 = _cross(w0, w1, w2, s0, s1, s2)
        y0, y1, y2 = _cross(w0, w1, w2, s3, s4, s5)
        t0, t1, t2 = _cross(v0, v1, v2, s0, s1, s2)
        W[i, 21], W[i, 22], W[i, 23], W[i, 24], W[i, 25], W[i, 26] = x0, x1, x2, y0 + t0, y1 + t1, y2 + t2
        w0, w1, w2, v0, v1, v2 = w0 + s0, w1 + s1, w2 + s2, v0 + s3, v1 + s4, v2 + s5
        # body i about the base origin: c = o + Rw com, I_c = Rw I Rwᵀ, Ī_O and η
        m = mass[i]
        d0 = W[i, 0] * com[i, 0] + W[i, 1] * com[i, 1] + W[i, 2] * com[i, 2]
        d1 = W[i, 3] * com[i, 0] + W[i, 4] * com[i, 1] + W[i, 5] * com[i, 2]
        d2 = W[i, 6] * com[i, 0] + W[i, 7] * com[i, 1] + W[i, 8] * com[i, 2]
        c0, c1, c2 = o0 + d0, o1 + d1, o2 + d2
        mcc = m * (c0 * c0 + c1 * c1 + c2 * c2)
        _world_inertia(inertia, W, i, 27, 6)
        cc = (c0, c1, c2)
        for r in range(3):
            W[i, 27 + 7 * r] += mcc
            for s in range(3):
                W[i, 27 + 6 * r + s] -= m * cc[r] * cc[s]
        e0, e1, e2 = m * c0, m * c1, m * c2
        # the blocks [η]× (top right), −[η]× (bottom left), m 1 (bottom right)
        W[i, 30], W[i, 31], W[i, 32] = 0.0, -e2, e1
        W[i, 36], W[i, 37], W[i, 38] = e2, 0.0, -e0
        W[i, 42], W[i, 43], W[i, 44] = -e1, e0, 0.0
        W[i, 45], W[i, 46], W[i, 47] = 0.0, e2, -e1
        W[i, 51], W[i, 52], W[i, 53] = -e2, 0.0, e0
        W[i, 57], W[i, 58], W[i, 59] = e1, -e0, 0.0
        W[i, 48], W[i, 49], W[i, 50] = m, 0.0, 0.0
        W[i, 54], W[i, 55], W[i, 56] = 0.0, m, 0.0
        W[i, 60], W[i, 61], W[i, 62] = 0.0, 0.0, m
        # p = v ×* I v, I v = (Ī_O ω + η × v_O, m v_O − η × ω)
        x0, x1, x2 = _cross(e0, e1, e2, v0, v1, v2)
        n0 = W[i, 27] * w0 + W[i, 28] * w1 + W[i, 29] * w2 + x0
        n1 = W[i, 33] * w0 + W[i, 34] * w1 + W[i, 35] * w2 + x1
        n2 = W[i, 39] * w0 + W[i, 40] * w1 + W[i, 41] * w2 + x2
        x0, x1, x2 = _cross(e0, e1, e2, w0, w1, w2)
        F0, F1, F2 = m * v0 - x0, m * v1 - x1, m * v2 - x2
        x0, x1, x2 = _cross(w0, w1, w2, n0, n1, n2)
        y0, y1, y2 = _cross(v0, v1, v2, F0, F1, F2)
        t0, t1, t2 = _cross(w0, w1, w2, F0, F1, F2)
        W[i, 63], W[i, 64], W[i, 65], W[i, 66], W[i, 67], W[i, 68] = x0 + y0, x1 + y1, x2 + y2, t0, t1, t2
    # the ee force, on the last body: f_ext = (p × f, f) at the base origin
    k = n - 1
    p0 = W[k, 9] + W[k, 0] * ee_p[0] + W[k, 1] * ee_p[1] + W[k, 2] * ee_p[2]
    p1 = W[k, 10] + W[k, 3] * ee_p[0] + W[k, 4] * ee_p[1] + W[k, 5] * ee_p[2]
    p2 = W[k, 11] + W[k, 6] * ee_p[0] + W[k, 7] * ee_p[1] + W[k, 8] * ee_p[2]
    x0, x1, x2 = _cross(p0, p1, p2, f_ee[0], f_ee[1], f_ee[2])
    W[k, 63] -= x0
    W[k, 64] -= x1
    W[k, 65] -= x2
    W[k, 66] -= f_ee[0]
    W[k, 67] -= f_ee[1]
    W[k, 68] -= f_ee[2]
    # backward: the articulated inertias and bias forces, folded into the parent
    for i in range(n - 1, -1, -1):
        D, u = armature + rotor[i], tau[i]
        for r in range(6):
            t = 0.0
            for s in range(6):
                t += W[i, 27 + 6 * r + s] * W[i, 15 + s]
            W[i, 69 + r] = t
            D += W[i, 15 + r] * t
            u -= W[i, 15 + r] * W[i, 63 + r]
        if D == 0.0:  # nothing resists joint i (a massless plant): q̈ is NaN, which the step reports as such
            D = math.nan
        W[i, 75], W[i, 76] = D, u
        if i > 0:
            Uc = 0.0
            for r in range(6):
                Uc += W[i, 69 + r] * W[i, 21 + r]
            k1 = (u - Uc) / D
            for r in range(6):
                t = W[i, 63 + r] + W[i, 69 + r] * k1
                Ur = W[i, 69 + r] / D
                for s in range(6):
                    t += W[i, 27 + 6 * r + s] * W[i, 21 + s]
                    W[i - 1, 27 + 6 * r + s] += W[i, 27 + 6 * r + s] - Ur * W[i, 69 + s]
                W[i - 1, 63 + r] += t
    # forward: the accelerations, from the base's a_0 = (0, −g)
    a0 = a1 = a2 = 0.0
    a3, a4, a5 = -gravity[0], -gravity[1], -gravity[2]
    for i in range(n):
        a0, a1, a2, a3, a4, a5 = (a0 + W[i, 21], a1 + W[i, 22], a2 + W[i, 23], a3 + W[i, 24], a4 + W[i, 25],
                                  a5 + W[i, 26])
        t = W[i, 76] - (W[i, 69] * a0 + W[i, 70] * a1 + W[i, 71] * a2 + W[i, 72] * a3 + W[i, 73] * a4
                        + W[i, 74] * a5)
        x = t / W[i, 75]
        qdd[i] = x
        a0, a1, a2 = a0 + W[i, 15] * x, a1 + W[i, 16] * x, a2 + W[i, 17] * x
        a3, a4, a5 = a3 + W[i, 18] * x, a4 + W[i, 19] * x, a5 + W[i, 20] * x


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


#: the inverse iteration's stop: successive Rayleigh quotients within this, relative (a few ulps of rounding
#: apart: the quotient's own error is then ~1e-14 relative for eigenvalue ratios λ_1/λ_2 up to 0.9)
_INVERSE_ITERATION_RTOL = 1e-14
_INVERSE_ITERATIONS = 200  #: then Jacobi (λ_1/λ_2 above ~0.99 converges slower than Jacobi's sweeps)


@kernel
def smallest_eigenvalue_pd(A: Arr, L: Arr, x: Arr, y: Arr) -> float:
    """:func:`smallest_eigenvalue` of a symmetric positive (semi)definite A (k, k), fast: inverse iteration
    on A = L Lᵀ from the ones vector, the Rayleigh quotient ``yᵀx / yᵀy`` of y = A⁻¹ x, until it settles.
    ``L`` (k, k), ``x``, ``y`` (k,): work, overwritten.

    The quotient is never below λ_min; it is certified to be λ_min, not a higher eigenvalue that a start
    nearly orthogonal to the smallest's eigenvector settled on, by A − (ρ − δ) 1 being positive definite
    (δ = 64 k ε ‖A‖_F, above the factorisation's rounding): every eigenvalue then exceeds ρ − δ. When A
    is singular to working precision, the iteration does not settle or the certificate fails, it falls
    back to the Jacobi sweeps. Five to ten times cheaper than those where λ_min is well below the rest
    (a damped operational-space inertia), and as accurate: ~ε ‖A‖."""
    k = A.shape[0]
    norm = 0.0
    for i in range(k):
        x[i] = 1.0
        for j in range(k):
            L[i, j] = A[i, j]
            norm += A[i, j] * A[i, j]
    if not cholesky_factor(L):
        return smallest_eigenvalue(A)
    rho = math.inf
    settled = False
    for _ in range(_INVERSE_ITERATIONS):
        cholesky_solve(L, x, y)
        yx = yy = 0.0
        for i in range(k):
            yx += y[i] * x[i]
            yy += y[i] * y[i]
        quotient = yx / yy
        scale = 1.0 / math.sqrt(yy)
        for i in range(k):
            x[i] = y[i] * scale
        settled = abs(quotient - rho) <= _INVERSE_ITERATION_RTOL * quotient
        rho = quotient
        if settled:
            break
    shift = rho - 64.0 * k * 2.220446049250313e-16 * math.sqrt(norm)
    if settled and shift > 0.0:
        for i in range(k):
            for j in range(k):
                L[i, j] = A[i, j]
            L[i, i] -= shift
        if cholesky_factor(L):
            return rho
    return smallest_eigenvalue(A)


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
    chain_terms(c, q, qd, gravity, p, R, J, jdqd, M, h, np.empty((n, TERMS_COLUMNS)))
    for i in range(n):
        b[i] = tau[i] + J[0, i] * f_ee[0] + J[1, i] * f_ee[1] + J[2, i] * f_ee[2] - h[i]
    _cholesky_solve(M, b, qdd)


# --- numpy wrappers ---------------------------------------------------------------------------------------


def _vector(x: object, n: int) -> Arr:
    return np.ascontiguousarray(x, dtype=np.float64).reshape(n)


def _terms(chain: Chain, q: object, qd: object, gravity: object) -> tuple[Arr, Arr, Arr, Arr, Arr, Arr]:
    n = chain.n
    p, R, J, jdqd, M, h = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6), np.empty((n, n)), np.empty(n)
    chain_terms(chain.arrays, _vector(q, n), _vector(qd, n), _vector(gravity, 3), p, R, J, jdqd, M, h,
                np.empty((n, TERMS_COLUMNS)))  # with a work array, as the step calls it: one compile for both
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
