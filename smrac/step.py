"""The closed-loop step: one function of (model, state, hand) shared by every loop.

Each step of length dt (the step order is explained in docs/decisions.md, "Step order"):

1. the external force F_ext from the source and the hand's spring, saturated at F_max;
2. per axis, (Δ_m, Δ, active K_x,i) advanced by RK4, the region i fixed from Δ_m
   at the start of the step (a digital controller);
3. ``x_r = x_d + Δ_1``, ``ẋ_r = Δ_2``, ``ẍ_r = Δ̇_2`` from the plant's own dynamics;
4. τ computed once (eq. `controleff`) and held;
5. the arm advanced by RK4 under τ and ``τ_ext = Jᵀ F_ext``.

A log row records the state at the start of the step together with what was
applied over it (F_ext, region, τ). Its columns are :data:`LOG_COLUMNS`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from smrac._jit import inline_kernel, kernel
from smrac.arm import FRICTION_SPEED, fk_terms, jacobian_terms, plant_forward_dynamics_terms
from smrac.brake import filter_acceleration, stopping_point
from smrac.controller import chain_control_work, chain_gains, chain_null_speed, chain_torque, control_torque
from smrac.layout import (
    COL,
    CSV_COLUMNS,
    D1,
    D2,
    DM1,
    DM2,
    K_D1,
    K_D2,
    K_DM1,
    K_DM2,
    K_KX1,
    K_KX2,
    K_REGION,
    LOG_COLUMNS,
    Q0,
    T,
    axis_col_of,
    axis_slot_of,
    gain_slot_of,
    log_offsets,
    state_offsets,
)
from smrac.model import FORCE_CONSTANT, FORCE_PAPER, FORCE_TABLE, Arm, Model, Table
from smrac.mrac import admittance_rk4, admittance_rk4_held, lyapunov
from smrac.reference import region_of
from smrac.robot.dynamics import ABA_COLUMNS, TERMS_COLUMNS, chain_aba, chain_terms, cholesky_factor

__all__ = ["COL", "CSV_COLUMNS", "LOG_COLUMNS", "STATUS", "external_force", "simulate", "step"]

#: |det J| [m²] below which the arm counts as singular and the loop stops: J⁻¹ in the
#: controller would demand unbounded torque. For l1 = l2 = 0.85 m it is |x| ≈ 12 mm from the base.
MIN_DET_J = 1e-2
#: [m] a chain's counterpart: the smallest singular value of its task Jacobian (position rows) below
#: which the loop stops. Before it, the controller's damped least squares have taken over (smrac.controller).
MIN_SIGMA_J = 1e-2

OK, NO_REGION, NOT_FINITE, SINGULAR, LEFT_RANGE, OVER_LIMIT, NULL_SPEED = 0, 1, 2, 3, 4, 5, 6
STATUS = {OK: "ok", NO_REGION: "the reference state lies in no region of the partition",
          NOT_FINITE: "the state became non-finite",
          SINGULAR: f"the arm reached a singular configuration (|det J| < {MIN_DET_J} m², "
                    f"or a chain's σ_min(J) < {MIN_SIGMA_J} m)",
          LEFT_RANGE: "the safety stop: a joint left the range the certificate covers (the self-motion drifted "
                      "past --joint-allowance); stopped before commanding a torque there",
          OVER_LIMIT: "the safety stop: the command would pass a joint's torque limit, which the certificate's "
                      "samples did not foresee; stopped before applying it",
          NULL_SPEED: "the safety stop: the self-motion's speed passed the null_speed_limit the certificate "
                      "covers; stopped before commanding a torque there"}


@inline_kernel
def external_force(m: Model, table: Table, t: float, x: float, y: float, z: float, vx: float, vy: float,
                   vz: float, hand_x: float, hand_y: float, hand_z: float) -> tuple[float, float, float]:
    """F_ext [N] per axis: the source plus, when a hand is coupled (finite hand point), the spring
    ``k_s (p_hand − x) − d_s ẋ``; the sum saturated in norm at F_max (Assumption 2). The paper's and the
    constant force act on x and y, a table's f_z on a spatial arm's z; with 2 axes z is 0 and ``hand_z``
    unused.
    ``table``: the recorded force that FORCE_TABLE reads (:data:`smrac.model.Table`)."""
    fx, fy, fz = 0.0, 0.0, 0.0
    if m.force_kind == FORCE_PAPER:
        fx = m.force_a * math.sin(m.force_b * t)
        fy = m.force_a * math.cos(m.force_b * t)
    elif m.force_kind == FORCE_CONSTANT and t >= m.force_t0:
        fx, fy = m.force_a, m.force_b
    elif m.force_kind == FORCE_TABLE:  # zero-order hold of a recorded force; zero after the last sample
        force_t, force_f = table
        k = np.searchsorted(force_t, t + 1e-9 * m.dt, side="right") - 1
        if 0 <= k < force_t.shape[0] - 1:
            fx, fy = force_f[k, 0], force_f[k, 1]
            if m.n_axes == 3 and force_f.shape[1] > 2:
                fz = force_f[k, 2]
    spatial = m.n_axes == 3
    if math.isfinite(hand_x) and math.isfinite(hand_y) and (not spatial or math.isfinite(hand_z)):
        fx += m.spring_k * (hand_x - x) - m.spring_d * vx
        fy += m.spring_k * (hand_y - y) - m.spring_d * vy
        if spatial:
            fz += m.spring_k * (hand_z - z) - m.spring_d * vz
    norm = math.hypot(math.hypot(fx, fy), fz) if spatial else math.hypot(fx, fy)
    if norm > m.f_max:
        scale = m.f_max / norm
        fx, fy, fz = fx * scale, fy * scale, fz * scale
    return fx, fy, fz


@inline_kernel
def _arm_rhs(m: Model, tau1: float, tau2: float, fx: float, fy: float,
             q1: float, q2: float, qd1: float, qd2: float) -> tuple[float, float, float, float]:
    """The plant (not the controller's model): its own masses, rotor inertia and joint friction."""
    qdd1, qdd2 = plant_forward_dynamics_terms(m.l1, m.l2, m.pm1, m.pm2, m.g, m.armature, m.damping, m.friction,
                                         q1, q2, qd1, qd2, tau1, tau2, fx, fy)
    return qd1, qd2, qdd1, qdd2


@inline_kernel
def _mix(z: np.uint64) -> np.uint64:
    """splitmix64's finaliser: a well-mixed 64-bit hash of z."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@inline_kernel
def sensor_noise(seed: int, k: int, a: int) -> float:
    """A standard normal draw for step k, axis a of a run seeded ``seed``: a counter-based generator
    (a hash of (seed, k, a), Box–Muller), so that a run, a replay and a batch row draw the same noise
    whatever order they are stepped in."""
    base = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(k) * np.uint64(4) + np.uint64(2 * a)
    u1 = (float(_mix(base) >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)  # (0, 1)
    u2 = float(_mix(base + np.uint64(1)) >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@inline_kernel
def sense(m: Model, s: NDArray[np.float64], out: NDArray[np.float64], sense0: int,
          fx: float, fy: float, fz: float) -> tuple[float, float, float]:
    """What the force sensor reports of the true F_ext: bias and seeded noise, the first-order low-pass
    (its state at ``sense0``, one slot per axis), the deadband on |F|, and the controller's own
    saturation at F_max."""
    spatial = m.n_axes == 3
    if not m.sensor_on:
        out[sense0], out[sense0 + 1] = fx, fy
        if spatial:
            out[sense0 + 2] = fz
        return fx, fy, fz
    k = round(s[T] / m.dt)
    gx = fx + m.sensor_bias_x + m.sensor_noise * sensor_noise(m.sensor_seed, k, 0)
    gy = fy + m.sensor_bias_y + m.sensor_noise * sensor_noise(m.sensor_seed, k, 1)
    gz = fz + m.sensor_bias_z + m.sensor_noise * sensor_noise(m.sensor_seed, k, 2) if spatial else 0.0
    if m.sensor_alpha < 1.0:
        gx = s[sense0] + m.sensor_alpha * (gx - s[sense0])
        gy = s[sense0 + 1] + m.sensor_alpha * (gy - s[sense0 + 1])
        if spatial:
            gz = s[sense0 + 2] + m.sensor_alpha * (gz - s[sense0 + 2])
    out[sense0], out[sense0 + 1] = gx, gy
    if spatial:
        out[sense0 + 2] = gz
    norm = math.hypot(math.hypot(gx, gy), gz) if spatial else math.hypot(gx, gy)
    if norm <= m.sensor_deadband:
        return 0.0, 0.0, 0.0
    scale = (norm - m.sensor_deadband) / norm
    if norm - m.sensor_deadband > m.f_max:
        scale = m.f_max / norm
    return gx * scale, gy * scale, gz * scale


@inline_kernel
def actuate(m: Model, last: float, j: int, tau: float) -> float:
    """The torque joint j's actuator applies for a command: within the rate limit of the last step's
    (``last``), then saturated at ±τ_max (each a no-op, bit for bit, at its default of inf)."""
    if m.tau_rate < math.inf:
        step = m.tau_rate * m.dt
        tau = min(max(tau, last - step), last + step)
    return min(max(tau, -m.tau_max[j]), m.tau_max[j])


@inline_kernel
def arm_rk4(m: Model, tau1: float, tau2: float, fx: float, fy: float,
             q1: float, q2: float, qd1: float, qd2: float) -> tuple[float, float, float, float]:
    """Classic RK4 over dt with τ and F_ext held; τ_ext = Jᵀ(q) F_ext at each stage."""
    h = m.dt
    a1, a2, a3, a4 = _arm_rhs(m, tau1, tau2, fx, fy, q1, q2, qd1, qd2)
    b1, b2, b3, b4 = _arm_rhs(m, tau1, tau2, fx, fy, q1 + 0.5 * h * a1, q2 + 0.5 * h * a2,
                              qd1 + 0.5 * h * a3, qd2 + 0.5 * h * a4)
    c1, c2, c3, c4 = _arm_rhs(m, tau1, tau2, fx, fy, q1 + 0.5 * h * b1, q2 + 0.5 * h * b2,
                              qd1 + 0.5 * h * b3, qd2 + 0.5 * h * b4)
    d1, d2, d3, d4 = _arm_rhs(m, tau1, tau2, fx, fy, q1 + h * c1, q2 + h * c2,
                              qd1 + h * c3, qd2 + h * c4)
    w = h / 6.0
    return (q1 + w * (a1 + 2.0 * b1 + 2.0 * c1 + d1), q2 + w * (a2 + 2.0 * b2 + 2.0 * c2 + d2),
            qd1 + w * (a3 + 2.0 * b3 + 2.0 * c3 + d3), qd2 + w * (a4 + 2.0 * b4 + 2.0 * c4 + d4))


@inline_kernel
def chain_accel(joints: tuple[float, float, float], plant: tuple, gravity: NDArray[np.float64],
                q: NDArray[np.float64], qd: NDArray[np.float64], tau: NDArray[np.float64], f: NDArray[np.float64],
                qdd: NDArray[np.float64], tau_net: NDArray[np.float64], W: NDArray[np.float64]) -> None:
    """q̈ of a chain plant into ``qdd``: ``(M + I_a) q̈ = τ + J_vᵀ F_ext − h − b q̇ − f_c tanh(q̇ / FRICTION_SPEED)``
    (the two-link's :func:`smrac.arm.plant_forward_dynamics_terms`, for any chain), by the articulated-body
    algorithm (:func:`smrac.robot.dynamics.chain_aba`). ``tau_net`` (n,), ``W`` (n, ≥ ABA_COLUMNS): work
    arrays, overwritten. ``joints``: the plant's (damping b, friction f_c, armature I_a), :func:`plant_joints`."""
    damping, friction, armature = joints
    n = q.shape[0]
    for j in range(n):
        tau_net[j] = tau[j]
        if damping != 0.0 or friction != 0.0:
            tau_net[j] -= damping * qd[j] + friction * math.tanh(qd[j] / FRICTION_SPEED)
    chain_aba(plant, q, qd, tau_net, gravity, f, armature, qdd, W)


@inline_kernel
def plant_joints(m: Model) -> tuple[float, float, float]:
    """What a chain plant's joints add to its rigid bodies: (damping b, friction f_c, armature I_a)."""
    return m.damping, m.friction, m.armature


@kernel
def chain_rk4(dt: float, joints: tuple[float, float, float], plant: tuple, gravity: NDArray[np.float64],
               tau: NDArray[np.float64], f: NDArray[np.float64], q: NDArray[np.float64], qd: NDArray[np.float64],
               q_out: NDArray[np.float64], qd_out: NDArray[np.float64], work: NDArray[np.float64] | None = None,
               stages: NDArray[np.float64] | None = None) -> None:
    """Classic RK4 over dt of a chain plant with τ and F_ext held (:func:`arm_rk4` for any chain). A kernel
    of its own, compiled once for every caller, every model family and every chain: it takes the step ``dt``
    and the joints' numbers (:func:`plant_joints`), not the Model, whose type differs between them. ``work``
    (n, ≥ ABA_COLUMNS) and ``stages`` (≥ 9, n): scratch, overwritten (None: allocated here; the step passes
    its own, so that it allocates nothing)."""
    h = dt
    n = q.shape[0]
    W = np.empty((n, ABA_COLUMNS)) if work is None else work
    V = np.empty((9, n)) if stages is None else stages
    k1, k2, k3, k4 = V[0], V[1], V[2], V[3]  # q̈ at the four stages
    r2, r3, r4 = V[4], V[5], V[6]  # q̇ at stages 2-4 (stage 1's is qd)
    qs, tn = V[7], V[8]  # a stage's q (its q̇ is r2, r3 or r4), and its net torque
    for j in range(n):  # stage 1 on copies in V too: chain_aba sees one array type, and compiles once
        qs[j], r4[j] = q[j], qd[j]
    chain_accel(joints, plant, gravity, qs, r4, tau, f, k1, tn, W)
    for j in range(n):
        qs[j], r2[j] = q[j] + 0.5 * h * qd[j], qd[j] + 0.5 * h * k1[j]
    chain_accel(joints, plant, gravity, qs, r2, tau, f, k2, tn, W)
    for j in range(n):
        qs[j], r3[j] = q[j] + 0.5 * h * r2[j], qd[j] + 0.5 * h * k2[j]
    chain_accel(joints, plant, gravity, qs, r3, tau, f, k3, tn, W)
    for j in range(n):
        qs[j], r4[j] = q[j] + h * r3[j], qd[j] + h * k3[j]
    chain_accel(joints, plant, gravity, qs, r4, tau, f, k4, tn, W)
    w = h / 6.0
    for j in range(n):
        q_out[j] = q[j] + w * (qd[j] + 2.0 * r2[j] + 2.0 * r3[j] + r4[j])
        qd_out[j] = qd[j] + w * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@inline_kernel
def chain_workspace(m: Model) -> tuple:
    """Every work array of a chain's step, for :func:`step`'s ``ws``: allocated once per run, so that a step
    allocates nothing. In order: p (3,), R (3, 3), J (6, n), J̇q̇ (6,), M (n, n), h (n,) of the controller's
    terms; the per-joint scratch of chain_terms and chain_aba (n, ABA_COLUMNS); the plant's RK4 stages
    (9, n); the controller's scratch (:func:`smrac.controller.chain_control_work`); τ and the applied τ
    (2, n); the measured and the true force (2, 3); the Gram matrix of :func:`_singular` (n_a, n_a); x_r, ẋ_r, ẍ_r
    after the step per axis (3, 3), for every arm."""
    n = m.n_joints
    return (np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6), np.empty((n, n)), np.empty(n),
            np.empty((n, max(ABA_COLUMNS, TERMS_COLUMNS))), np.empty((9, n)), chain_control_work(m, n),
            np.empty((2, n)), np.empty((2, 3)), np.empty((m.n_axes, m.n_axes)), np.empty((3, 3)))


@inline_kernel
def _singular(J: NDArray[np.float64], na: int, G: NDArray[np.float64]) -> bool:
    """σ_min of J's position rows below MIN_SIGMA_J: J_v J_vᵀ − MIN_SIGMA_J² I is not positive definite.
    ``G`` (na, na): work, overwritten."""
    n = J.shape[1]
    for r in range(na):
        for c in range(na):
            s = 0.0
            for j in range(n):
                s += J[r, j] * J[c, j]
            G[r, c] = s
        G[r, r] -= MIN_SIGMA_J * MIN_SIGMA_J
    return not cholesky_factor(G)


@kernel
def step(m: Model, table: Table, arm: Arm, s: NDArray[np.float64], hand_x: float, hand_y: float,
         hand_z: float, out: NDArray[np.float64], row: NDArray[np.float64], ws: tuple | None = None) -> int:
    """Advance state ``s`` by one dt into ``out`` and fill the log ``row``; return a status.

    ``arm``: None for the two-link closed form (numba compiles that case as its own step), else the
    chain's arrays (:data:`smrac.model.Arm`). ``hand_x, hand_y, hand_z`` [m]: the hand point coupled by
    the spring, NaN for none (``hand_z`` is read with 3 axes only). ``s`` and ``out`` may not alias.
    ``ws``: the step's work arrays (:func:`chain_workspace`), overwritten; None: allocated in the step.
    Status: OK, NO_REGION, NOT_FINITE, SINGULAR, LEFT_RANGE, OVER_LIMIT or NULL_SPEED.
    """
    n = len(m.A_m)
    nj, na = m.n_joints, m.n_axes
    qd0, act0, sense0, _, n_fixed = state_offsets(nj, na)
    (c_f, _, c_xr, c_ee, c_q, c_tau, c_hand, c_tau_applied, c_lyap, c_filter,
     c_fm) = log_offsets(nj, na)
    t = s[T]
    z, vz = 0.0, 0.0
    if arm is None:  # the two-link arm's closed forms
        q1, q2, qd1, qd2 = s[Q0], s[Q0 + 1], s[qd0], s[qd0 + 1]
        x, y = fk_terms(m.l1, m.l2, q1, q2)
        J11, J12, J21, J22 = jacobian_terms(m.l1, m.l2, q1, q2)
        if abs(J11 * J22 - J12 * J21) < MIN_DET_J:
            return SINGULAR
        vx, vy = J11 * qd1 + J12 * qd2, J21 * qd1 + J22 * qd2
    else:  # a chain: every term from one pass of its recursive dynamics (the controller's model)
        ctrl, plant, gravity = arm
        q, qd = s[Q0:Q0 + nj], s[qd0:qd0 + nj]
        w = chain_workspace(m) if ws is None else ws
        p, R, J, jdqd, M, h, W, V, cw, taus, forces, G, xr_next = w
        chain_terms(ctrl, q, qd, gravity, p, R, J, jdqd, M, h, W)
        if _singular(J, na, G):
            return SINGULAR
        for j in range(nj):  # the certified controller's monitor (±inf for the others): docs/safety.md, section 9
            if not m.joint_lo[j] <= q[j] <= m.joint_hi[j]:
                return LEFT_RANGE
        x, y, z = p[0], p[1], p[2]
        vx, vy, vz = 0.0, 0.0, 0.0
        for j in range(nj):
            vx += J[0, j] * qd[j]
            vy += J[1, j] * qd[j]
            vz += J[2, j] * qd[j]
    # 1. F_ext, as the plant feels it and (fmx, fmy, fmz) as the controller measures it
    fx, fy, fz = external_force(m, table, t, x, y, z, vx, vy, vz, hand_x, hand_y, hand_z)
    fmx, fmy, fmz = sense(m, s, out, sense0, fx, fy, fz)
    for k in range(n_fixed, out.shape[0]):
        out[k] = s[k]  # gains of inactive models stay as they are
    # 2. the admittance, per axis, region held over the step
    xr0 = xr1 = xr2 = (0.0, 0.0, 0.0)  # per axis: x_r, ẋ_r, ẍ_r after the step (in registers, no array)
    for a in range(na):
        r = fmx if a == 0 else (fmy if a == 1 else fmz)
        x_d = m.xd_x if a == 0 else (m.xd_y if a == 1 else m.xd_z)
        base, c = axis_slot_of(nj, na, a), axis_col_of(na, a)
        dm1, dm2, d1, d2 = s[base + DM1], s[base + DM2], s[base + D1], s[base + D2]
        i = region_of(m.H, m.strict, m.cell_start, m.cell_model, dm1, dm2)
        if i < 0:
            return NO_REGION
        g = gain_slot_of(nj, na, a, i, n)
        row[c + K_DM1], row[c + K_DM2], row[c + K_D1], row[c + K_D2] = dm1, dm2, d1, d2
        row[c + K_KX1], row[c + K_KX2], row[c + K_REGION] = s[g], s[g + 1], i + 1.0
        row[c_lyap + a] = lyapunov(m, s, a, dm1, dm2, d1, d2)
        row[c_filter + a] = 0.0
        U0 = s[g] * d1 + s[g + 1] * d2 + r
        u_f, held = U0, False
        if m.filter_on:
            # The braking-curve filter on the plant's acceleration (docs/safety.md, section 5).
            u_f, held = filter_acceleration(U0, d1, d2, m.filter_lo[a], m.filter_hi[a], m.brake, m.dt)
        if m.accel_cap < math.inf:
            # certified: |ẍ_r| ≤ the cap and |ẋ_r| ≤ its own cap after the step, the acceleration held
            # over every step, so that x_r is the piecewise-quadratic path the tracking bound is derived
            # for; the two intervals always meet the filter's (docs/safety.md, eq. T1)
            lo_u = max(-m.accel_cap, (-m.speed_cap - d2) / m.dt)
            hi_u = min(m.accel_cap, (m.speed_cap - d2) / m.dt)
            u_f, held = min(max(u_f, lo_u), hi_u), True
        if not held:  # the unfiltered step, bit for bit ...
            ndm1, ndm2, nd1, nd2, nk1, nk2 = admittance_rk4(m, i, r, dm1, dm2, d1, d2, s[g], s[g + 1])
            # ... kept unless it ends outside the filter's set (U varies within the step; the held
            # command it was checked as does not): then the held step, exact, takes its place.
            held = m.filter_on and not (stopping_point(nd1, max(nd2, 0.0), m.brake) <= m.filter_hi[a]
                                        and stopping_point(nd1, min(nd2, 0.0), m.brake) >= m.filter_lo[a])
        if held:  # with m.hedge the reference model sees the filter's deviation too
            row[c_filter + a] = u_f - U0
            ndm1, ndm2, nd1, nd2, nk1, nk2 = admittance_rk4_held(m, i, r, r, u_f, True,
                                                                 dm1, dm2, d1, d2, s[g], s[g + 1])
        out[base + DM1], out[base + DM2], out[base + D1], out[base + D2] = ndm1, ndm2, nd1, nd2
        out[g], out[g + 1] = nk1, nk2
        # 3. x_r = x_d + Δ_1, ẋ_r = Δ_2, ẍ_r = Δ̇_2 = (A Δ + B U)_2 with U = K_x,i Δ + r
        # (held: the plant's acceleration is the filter's, not K_x Δ + r)
        U = u_f if held else nk1 * nd1 + nk2 * nd2 + r
        xr = (x_d + nd1, nd2, m.A[1][0] * nd1 + m.A[1][1] * nd2 + m.B[1] * U)
        if m.clamp_on and abs(nd1) > m.clamp_bound:  # the industrial clamp: x_r stops at the box
            xr = (x_d + math.copysign(m.clamp_bound, nd1), 0.0, 0.0)
        xr0, xr1, xr2 = (xr, xr1, xr2) if a == 0 else ((xr0, xr, xr2) if a == 1 else (xr0, xr1, xr))
    # 4. τ, held over the step: commanded from the controller's model and the measured force, then
    # what the actuators can apply of it; 5. the arm, under the true force (or left for another
    # plant: smrac.mujoco_plant)
    if arm is None:
        tau1, tau2 = control_torque(m, q1, q2, qd1, qd2, xr0[0], xr1[0], xr0[1], xr1[1], xr0[2], xr1[2], fmx, fmy)
        if not (math.isfinite(tau1) and math.isfinite(tau2)):
            return NOT_FINITE  # before the clip, which would hide it
        ta1, ta2 = actuate(m, s[act0], 0, tau1), actuate(m, s[act0 + 1], 1, tau2)
        out[act0], out[act0 + 1] = ta1, ta2
        if m.plant_external:
            out[Q0], out[Q0 + 1], out[qd0], out[qd0 + 1] = q1, q2, qd1, qd2
        else:
            out[Q0], out[Q0 + 1], out[qd0], out[qd0 + 1] = arm_rk4(m, ta1, ta2, fx, fy, q1, q2, qd1, qd2)
        row[c_q], row[c_q + 1] = q1, q2
        row[c_tau], row[c_tau + 1] = tau1, tau2
        row[c_tau_applied], row[c_tau_applied + 1] = ta1, ta2
    else:
        fm, f = forces[0], forces[1]
        fm[0], fm[1], fm[2] = fmx, fmy, fmz
        gains = chain_gains(m)
        for k in range(3):
            xr_next[0, k], xr_next[1, k], xr_next[2, k] = xr0[k], xr1[k], xr2[k]
        tau = chain_torque(gains, q, qd, p, R, J, jdqd, M, h, xr_next, fm, cw, taus[0])
        if m.null_speed_max < math.inf and chain_null_speed(gains, qd, J, cw) > m.null_speed_max:
            return NULL_SPEED  # the certified controller's monitor on a redundant arm: docs/safety.md, section 9
        applied = taus[1]
        for j in range(nj):
            if not math.isfinite(tau[j]):
                return NOT_FINITE
            if m.joint_lo[0] > -math.inf and abs(tau[j]) > m.tau_max[j]:  # certified: its run-time check
                return OVER_LIMIT
            applied[j] = actuate(m, s[act0 + j], j, tau[j])
            out[act0 + j] = applied[j]
            row[c_q + j], row[c_tau + j], row[c_tau_applied + j] = q[j], tau[j], applied[j]
        if m.plant_external:
            for j in range(nj):  # a loop, not a slice assignment: its shape check's message compiles for seconds
                out[Q0 + j], out[qd0 + j] = q[j], qd[j]
        else:
            f[0], f[1], f[2] = fx, fy, fz
            chain_rk4(m.dt, plant_joints(m), plant, gravity, applied, f, q, qd, out[Q0:Q0 + nj],
                       out[qd0:qd0 + nj], W, V)
    out[T] = (round(t / m.dt) + 1.0) * m.dt  # k dt exactly, no drift from summing dt
    row[T], row[c_f], row[c_f + 1] = t, fx, fy
    row[c_ee], row[c_ee + 1] = x, y
    row[c_fm], row[c_fm + 1] = fmx, fmy
    row[c_hand], row[c_hand + 1] = hand_x, hand_y
    if na == 3:
        row[c_f + 2], row[c_ee + 2], row[c_fm + 2], row[c_hand + 2] = fz, z, fmz, hand_z
    for a in range(na):  # x_r(t) = x_d + Δ_1(t), clipped to the box by the clamp controller
        d1 = s[axis_slot_of(nj, na, a) + D1]
        if m.clamp_on and abs(d1) > m.clamp_bound:
            d1 = math.copysign(m.clamp_bound, d1)
        row[c_xr + a] = (m.xd_x if a == 0 else (m.xd_y if a == 1 else m.xd_z)) + d1
    for k in range(out.shape[0]):
        if not math.isfinite(out[k]):
            return NOT_FINITE
    return OK


@kernel
def simulate(m: Model, table: Table, state: NDArray[np.float64], hands: NDArray[np.float64],
             log: NDArray[np.float64], arm: Arm = None) -> tuple[int, int]:
    """Run ``len(log)`` steps from ``state`` (updated in place), the hand of step k in ``hands[k]``.

    ``hands``: (n, n_axes) hand points [m] (NaN: no hand) or (1, n_axes) for one point held
    throughout (2 columns are enough for 2 axes); ``log``: (n, len(LOG_COLUMNS)); ``arm``: a chain's
    arrays, None for the two-link arm. Returns (steps done, status); on a failure ``state`` is left at
    the last good state. The step's work arrays are allocated once here, not per step (a chain's too for the
    two-link, unused: a branch on ``arm`` here had numba compile two)."""
    n = log.shape[0]
    buf = np.empty_like(state)
    ws = chain_workspace(m)
    held = hands.shape[0] == 1
    spatial = hands.shape[1] > 2
    for k in range(n):
        h = 0 if held else k
        status = step(m, table, arm, state, hands[h, 0], hands[h, 1], hands[h, 2] if spatial else math.nan,
                      buf, log[k], ws)
        if status != OK:
            return k, status
        for i in range(buf.shape[0]):  # not state[:] = buf: its shape check's message compiled for seconds
            state[i] = buf[i]
    return n, OK
