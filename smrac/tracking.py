"""How far the arm can be from x_r, and whether its actuators can follow: the end-effector half of
the certified controller's certificate (docs/safety.md, section 8).

The braking filter keeps ``x_r = x_d + Δ_1`` inside its walls exactly (section 3). What reaches the
box is the end-effector, which the Cartesian PD drives toward x_r through torque held over a step,
computed from the controller's model and a measured force, on a plant the model does not know
exactly. This module bounds the gap and the torque:

- **The gap (eq. T4).** Per axis, the certified controller holds the reference acceleration
  ``u_k`` over each step with ``|u_k| ≤ ā`` (``accel_limit``), so x_r is piecewise quadratic. With
  ``ẽ_k = x_k − x_r,k+1`` (the arm is commanded toward the next reference sample) the sampled loop is
  exactly ``ẽ_{k+1} = Φ ẽ_k + b (u_k − u_{k+1}) + ρ_k``: Φ the sampled PD loop, ``b = (h²/2, h)``,
  ρ_k what the plant did over the step beyond ``x + hẋ + h²a/2`` (model error, the sensor, the
  torque held while the arm moves). Summation by parts turns the reference's part into the total
  variation of the loop's step response times ā, and the plant's part is an ℓ1 sum:
  ``|ẽ| ≤ ā·TV + Σ|Φʲ| ρ̄``: exact mathematics once ρ̄ bounds every step's residual.
- **The residual ρ̄ (eq. T5): sampled, not proven.** It is the largest residual of one plant step
  over seeded samples of the envelope the gap allows (configurations in the box, arm speeds, PD
  commands, forces, sensor errors, every vertex of the declared plant uncertainty), times
  ``SAMPLE_FACTOR``.
- **The torque (eq. T6).** A bound of the commanded |τ_j| by norms at each configuration (exact
  there), over a grid of q2 (the bound depends on q2 alone: ``J(q) = R(q1) J(0, q2)``), with the
  grid's largest step added between its points (sampled Lipschitz). It must lie within τ_max,j, over
  every radius the box allows: one that reaches inside ``r_floor`` (the singular band and its clearance)
  has no bound, and the wall that faces the base moves out until it does not.

The gap and the envelope depend on each other; :func:`certify_tracking` iterates them to a fixed
point and checks that the bounds it ends with hold for the envelope they imply.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from smrac import plant
from smrac._jit import inline_kernel, kernel
from smrac.controller import control_torque
from smrac.model import Model
from smrac.step import arm_rk4
from smrac.urdf import ArmGeometry

if TYPE_CHECKING:
    from smrac.config import SimConfig

__all__ = ["SAMPLES", "SAMPLE_FACTOR", "TrackingCertificate", "box_radii", "certify_tracking", "loop_gains",
           "plant_vertices", "sample_residuals", "torque_bound"]

#: Seeded samples of the envelope for the plant's one-step residual (eq. T5).
SAMPLES = 24_000
#: The sampled residual is inflated by this before it enters the bound: sampling finds a lower bound.
SAMPLE_FACTOR = 1.25
#: The secant guess of the residual's fixed point (eq. T7) is raised by this, so that a guess a little
#: short of it still ends the iteration.
SECANT_SLACK = 0.02
#: No secant guess where the residual's map grows faster than this with ρ̄ (a jump of 10 rounds or more).
SECANT_MAX_SLOPE = 0.9
#: Points of the q2 grid for the torque bound (eq. T6).
GRID = 4001
_SEED = 20261217
#: [m] A wall moved to keep the box's nearest radius at r_floor puts it there only to rounding (the torque is
#: still bounded over the box's own radii: this only stops a wall that is already there from moving again).
_FLOOR_ROUNDING = 1e-9


@dataclasses.dataclass(frozen=True)
class TrackingCertificate:
    """The end-effector half of the certificate (docs/safety.md, section 8). Lengths in m.

    Attributes:
        holds: the end-effector provably stays within the walls plus ``margin`` (ρ̄ sampled), and the
            commanded torque within the limits, for every force |F| ≤ F_max and every plant within
            the declared uncertainty.
        failures: which assumption fails and by how much, one line each (empty when it holds).
        margin: ē, the bound on |x_k − x_r,k+1| per axis (eq. T4).
        velocity_margin: ē' [m/s], the same for the velocity.
        accel_limit: ā [m/s²], the cap on |ẍ_r| per axis.
        speed_bound: v̄ [m/s], the largest |ẋ_r| per axis the braking set allows (eq. T2).
        command_accel: ā_cmd [m/s²], the largest |a| per axis the PD commands (eq. T3).
        residual: ρ̄ = (position [m], velocity [m/s]) per step, as used (sampled × SAMPLE_FACTOR).
        torque_bound: per joint, the bound on the commanded |τ| [N m] (eq. T6).
        torque_limit: per joint, τ_max [N m].
        torque_found: per joint, the largest commanded |τ| found in the samples [N m].
        rate_bound: the largest change of the commanded τ in one step, per second [N m/s].
        radii: (r_min, r_max) [m] of the configurations the envelope spans.
        tv_gain: (position [m], velocity [m/s]) per m/s² of ā: the total variation of the loop.
        l1_gain: Σ|Φʲ| (2×2), the loop's ℓ1 gain on the residual.
        samples: how many samples bounded ρ̄.
    """

    holds: bool
    failures: tuple[str, ...]
    margin: float
    velocity_margin: float
    accel_limit: float
    speed_bound: float
    command_accel: float
    residual: tuple[float, float]
    torque_bound: tuple[float, ...]
    torque_limit: tuple[float, ...]
    torque_found: tuple[float, ...]
    rate_bound: float
    radii: tuple[float, float]
    tv_gain: tuple[float, float]
    l1_gain: tuple[tuple[float, float], tuple[float, float]]
    samples: int

    @property
    def torque_ratio(self) -> float:
        """The largest bound |τ_j| / τ_max,j (≤ 1 when the actuators can follow)."""
        return max(b / t for b, t in zip(self.torque_bound, self.torque_limit, strict=True))


# --- the sampled PD loop (eqs. T1, T4) ----------------------------------------------------------


@kernel
def _loop_sums(kp: float, kd: float, h: float, max_terms: int) -> tuple[NDArray[np.float64], bool]:
    """TV and ℓ1 sums of the sampled PD loop Φ = [[1 − h²Kp/2, h − h²Kd/2], [−hKp, 1 − hKd]], for three rows:
    the position error (1, 0), the velocity error (0, 1) and the PD command's correction (Kp, Kd).

    Returns (sums (3, 3): per row [TV, ℓ1 on ρ_x, ℓ1 on ρ_v], converged): the sums to the term J where
    ‖Φᴶ‖∞ = η ≤ 1e-13, inflated by the geometric tail 1/(1 − η) (Σ_{j ≥ J} ‖Φʲ‖ ≤ η Σ_{j<J} … /(1 − η)).
    """
    p11, p12, p21, p22 = 1.0 - 0.5 * h * h * kp, h - 0.5 * h * h * kd, -h * kp, 1.0 - h * kd
    b1, b2 = 0.5 * h * h, h
    rows = np.array([[1.0, 0.0], [0.0, 1.0], [kp, kd]])
    sums = np.zeros((3, 3))
    for r in range(3):
        sums[r, 0] = abs(rows[r, 0] * b1 + rows[r, 1] * b2)
    a11, a12, a21, a22 = 1.0, 0.0, 0.0, 1.0  # Φʲ
    for _ in range(max_terms):
        n11, n12 = p11 * a11 + p12 * a21, p11 * a12 + p12 * a22
        n21, n22 = p21 * a11 + p22 * a21, p21 * a12 + p22 * a22
        for r in range(3):
            c1, c2 = rows[r, 0], rows[r, 1]
            sums[r, 1] += abs(c1 * a11 + c2 * a21)  # |c Φʲ| on ρ_x
            sums[r, 2] += abs(c1 * a12 + c2 * a22)  # on ρ_v
            # |c (Φʲ − Φʲ⁺¹) b|
            sums[r, 0] += abs(c1 * ((a11 - n11) * b1 + (a12 - n12) * b2) + c2 * ((a21 - n21) * b1 + (a22 - n22) * b2))
        a11, a12, a21, a22 = n11, n12, n21, n22
        eta = max(abs(a11) + abs(a12), abs(a21) + abs(a22))
        if eta <= 1e-13:
            return sums / (1.0 - eta), True
    return sums, False


def loop_gains(kp: float, kd: float, dt: float) -> NDArray[np.float64] | None:
    """The sampled PD loop's gains (3, 3): rows position error [m], velocity error [m/s] and PD command
    correction [m/s²]; columns TV per m/s² of ā, ℓ1 on the position residual, ℓ1 on the velocity residual.
    None if its impulse response has not died out within 10⁷ steps (a loop too slow to bound here)."""
    sums, ok = _loop_sums(float(kp), float(kd), float(dt), 10_000_000)
    return sums if ok else None


# --- the plant's one-step residual, sampled (eq. T5) --------------------------------------------


def plant_vertices(m: Model, payload_max: float, mass_tolerance: float) -> list[Model]:
    """The Models of the extreme plants the certificate covers: link masses × (1 ± tolerance), payload
    0 or its maximum, and rotor inertia, damping and friction each 0 or the configured value (taken as
    a bound on what is unknown). Every such plant's dynamics is affine in these, and each residual's
    extreme is sought at their corners."""
    scales = sorted({1.0 - mass_tolerance, 1.0 + mass_tolerance})
    payloads = sorted({0.0, payload_max})
    out = []
    for s in scales:
        for p in payloads:
            for arm_ in sorted({0.0, m.armature}):
                for damp in sorted({0.0, m.damping}):
                    for fric in sorted({0.0, m.friction}):
                        out.append(m._replace(pm1=m.m1 * s, pm2=m.m2 * s + p, armature=arm_, damping=damp,
                                              friction=fric))
    return out


@kernel
def _residuals(m: Model, samples: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """For each sample row (q1, q2, ẋ, ẏ, a_x, a_y, F_x, F_y, F_mx, F_my): the controller's torque for the
    Cartesian command a (from its model and the measured force), one plant step under it and the true
    force, and the residual against ``x + hẋ + h²a/2``, ``ẋ + ha``. ``out`` rows: |ρ_x|, |ρ_y| (position),
    |ρ_vx|, |ρ_vy| (velocity), |τ1|, |τ2|."""
    h = m.dt
    for k in range(samples.shape[0]):
        q1, q2, vx, vy, ax, ay, fx, fy, fmx, fmy = samples[k]
        l1, l2 = m.l1, m.l2
        s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q1 + q2), math.cos(q1 + q2)
        J11, J12, J21, J22 = -l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12
        det = J11 * J22 - J12 * J21
        qd1, qd2 = (J22 * vx - J12 * vy) / det, (J11 * vy - J21 * vx) / det
        x, y = l1 * c1 + l2 * c12, l1 * s1 + l2 * s12
        # x_r = x, ẋ_r = ẋ: the PD terms vanish and the command is a itself
        tau1, tau2 = control_torque(m, q1, q2, qd1, qd2, x, y, vx, vy, ax, ay, fmx, fmy)
        n1, n2, nd1, nd2 = arm_rk4(m, tau1, tau2, fx, fy, q1, q2, qd1, qd2)
        nx, ny = l1 * math.cos(n1) + l2 * math.cos(n1 + n2), l1 * math.sin(n1) + l2 * math.sin(n1 + n2)
        m1_, m12 = math.sin(n1), math.sin(n1 + n2)
        k1, k12 = math.cos(n1), math.cos(n1 + n2)
        nvx = (-l1 * m1_ - l2 * m12) * nd1 - l2 * m12 * nd2
        nvy = (l1 * k1 + l2 * k12) * nd1 + l2 * k12 * nd2
        out[k, 0] = abs(nx - (x + h * vx + 0.5 * h * h * ax))
        out[k, 1] = abs(ny - (y + h * vy + 0.5 * h * h * ay))
        out[k, 2] = abs(nvx - (vx + h * ax))
        out[k, 3] = abs(nvy - (vy + h * ay))
        out[k, 4] = abs(tau1)
        out[k, 5] = abs(tau2)


def _q2_of_radius(m: Model, r: NDArray[np.float64], elbow: float) -> NDArray[np.float64]:
    c2 = (r * r - m.l1 ** 2 - m.l2 ** 2) / (2.0 * m.l1 * m.l2)
    return elbow * np.arccos(np.clip(c2, -1.0, 1.0))


def _envelope_samples(m: Model, n: int, radii: tuple[float, float], elbow: float, speed: float, accel: float,
                      sensor_error: float, vertical: bool) -> NDArray[np.float64]:
    """Seeded samples (n, 10) of the envelope: half of each variable at its bound (where a residual of
    a smooth, mostly monotone dependence peaks), half uniform within it."""
    rng = np.random.default_rng(_SEED)

    def edge_or_inside(bound: float, size: int) -> NDArray[np.float64]:
        v = rng.uniform(-bound, bound, size)
        at_edge = rng.random(size) < 0.5
        return np.where(at_edge, np.sign(v) * bound, v)

    r = rng.uniform(radii[0], radii[1], n)
    ends = rng.random(n)
    r = np.where(ends < 0.2, radii[0], np.where(ends < 0.3, radii[1], r))
    q2 = _q2_of_radius(m, r, elbow)
    q1 = rng.uniform(-math.pi, math.pi, n) if vertical else np.zeros(n)  # horizontal: rotation invariant
    v = np.column_stack([edge_or_inside(speed, n), edge_or_inside(speed, n)])
    a = np.column_stack([edge_or_inside(accel, n), edge_or_inside(accel, n)])
    angle = rng.uniform(-math.pi, math.pi, n)
    mag = np.where(rng.random(n) < 0.7, m.f_max, rng.uniform(0.0, m.f_max, n))
    f = np.column_stack([mag * np.cos(angle), mag * np.sin(angle)])
    e_angle = rng.uniform(-math.pi, math.pi, n)
    fm = f + sensor_error * np.column_stack([np.cos(e_angle), np.sin(e_angle)])
    norm = np.hypot(fm[:, 0], fm[:, 1])
    fm *= np.minimum(1.0, m.f_max / np.maximum(norm, 1e-300))[:, None]  # the controller saturates it too
    return np.ascontiguousarray(np.column_stack([q1, q2, v, a, f, fm]))


def sample_residuals(vertices: list[Model], radii: tuple[float, float], elbow: float, speed: float, accel: float,
                     sensor_error: float, n: int = SAMPLES) -> tuple[float, float, tuple[float, float]]:
    """(largest |ρ_x| [m], largest |ρ_v| [m/s], largest |τ_j| [N m]) over ``n`` samples shared out among the
    plant vertices (every vertex sees the same envelope)."""
    m = vertices[0]
    samples = _envelope_samples(m, n, radii, elbow, speed, accel, sensor_error, m.g != 0.0)
    out = np.empty((n, 6))
    worst = np.zeros(6)
    per = max(1, n // len(vertices))
    for i, vertex in enumerate(vertices):
        chunk = samples[(i * per) % n:(i * per) % n + per] if len(vertices) > 1 else samples
        _residuals(vertex, np.ascontiguousarray(chunk), out[: chunk.shape[0]])
        worst = np.maximum(worst, out[: chunk.shape[0]].max(axis=0))
    return float(worst[:2].max()), float(worst[2:4].max()), (float(worst[4]), float(worst[5]))


# --- the commanded torque, bounded by norms (eq. T6) --------------------------------------------


def torque_profile(m: Model, radii: tuple[float, float], elbow: float, speed: float, accel: float,
                   f_meas: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per joint, a bound on the commanded |τ| over configurations with |x| in ``radii`` (any q1), Cartesian
    speeds ≤ ``speed`` and commands ≤ ``accel`` per axis, and |F_meas| ≤ ``f_meas``; and the rate bound
    (the largest change of the command in one step, a jump of ``2 accel`` and ``2 f_meas``, per second).

    In the frame of link 1 (J = R(q1) J₀(q2), J̇q̇ = R(q1)(q̇1 S J₀ q̇ + J̇₀ q̇), S the quarter turn) the
    command is ``τ = M̂J₀⁻¹ a' + q̇ᵀB_j q̇ + Ĝ − J₀ᵀF'`` with |a'| ≤ √2 a, |F'| ≤ F and the quadratic form
    ``q̇ᵀB_j q̇ = −row_j(M̂J₀⁻¹)(q̇1 S J₀ q̇ + J̇₀ q̇) + (Ĉq̇)_j``. Over the disk |ẋ'| ≤ √2 v (q̇ = J₀⁻¹ẋ')
    its largest |value| is 2v² · max|eig(J₀⁻ᵀB_jJ₀⁻¹)|, exactly; the other terms are norms. So the bound is
    exact at each q2 of a grid over the radii; between grid points the largest difference of
    neighbouring values is added (a sampled Lipschitz margin). Gravity (vertical plane) is bounded over q1.
    """
    l1, l2 = m.l1, m.l2
    r = np.linspace(radii[0], radii[1], GRID)
    q2 = _q2_of_radius(m, r, elbow)
    s2, c2 = np.sin(q2), np.cos(q2)
    n = r.shape[0]
    J = np.empty((n, 2, 2))
    J[:, 0, 0], J[:, 0, 1] = -l2 * s2, -l2 * s2
    J[:, 1, 0], J[:, 1, 1] = l1 + l2 * c2, l2 * c2
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        adj = np.empty_like(J)
        adj[:, 0, 0], adj[:, 0, 1], adj[:, 1, 0], adj[:, 1, 1] = J[:, 1, 1], -J[:, 0, 1], -J[:, 1, 0], J[:, 0, 0]
        J_inv = adj / det[:, None, None]  # inf or NaN at det = 0: the bound is then inf there
        p1, p2 = m.m2 * l2 * l2, m.m2 * l1 * l2 * c2
        M = np.empty((n, 2, 2))
        M[:, 0, 0], M[:, 0, 1] = p1 + 2.0 * p2 + (m.m1 + m.m2) * l1 * l1, p1 + p2
        M[:, 1, 0], M[:, 1, 1] = p1 + p2, p1
        MJ = M @ J_inv
        hq = m.m2 * l1 * l2 * s2

        def quad(u1: float, u2: float) -> NDArray[np.float64]:
            """q̇ᵀB_j q̇ at q̇ = (u1, u2), per grid point and joint (n, 2)."""
            w = u1 + u2
            # q̇1 S J₀ q̇ + J̇₀ q̇, with S J₀ = [[−(l1 + l2 c2), −l2 c2], [−l2 s2, −l2 s2]]
            cx = u1 * (-(l1 + l2 * c2) * u1 - l2 * c2 * u2) - l2 * c2 * w * u2
            cy = u1 * (-l2 * s2 * w) - l2 * s2 * w * u2
            centripetal = -(MJ[:, :, 0] * cx[:, None] + MJ[:, :, 1] * cy[:, None])
            coriolis = np.column_stack([-hq * u2 * u1 - hq * w * u2, hq * u1 * u1])
            return centripetal + coriolis

        b11, b22, both = quad(1.0, 0.0), quad(0.0, 1.0), quad(1.0, 1.0)
        b12 = 0.5 * (both - b11 - b22)
        quadratic = np.empty((n, 2))
        for j in range(2):
            B = np.empty((n, 2, 2))
            B[:, 0, 0], B[:, 0, 1], B[:, 1, 0], B[:, 1, 1] = b11[:, j], b12[:, j], b12[:, j], b22[:, j]
            Bx = np.transpose(J_inv, (0, 2, 1)) @ B @ J_inv
            tr, dt_ = Bx[:, 0, 0] + Bx[:, 1, 1], Bx[:, 0, 0] * Bx[:, 1, 1] - Bx[:, 0, 1] * Bx[:, 1, 0]
            disc = np.sqrt(np.maximum(0.0, 0.25 * tr * tr - dt_))
            quadratic[:, j] = np.maximum(np.abs(0.5 * tr + disc), np.abs(0.5 * tr - disc)) * 2.0 * speed * speed
        g = m.g if m.g else 0.0
        gravity = np.array([m.m2 * l2 * g + (m.m1 + m.m2) * l1 * g, m.m2 * l2 * g])
        rows = np.linalg.norm(MJ, axis=2)  # ‖row_j(M̂ J₀⁻¹)‖
        cols = np.linalg.norm(J, axis=1)  # ‖col_j J₀‖
        bound = rows * math.sqrt(2.0) * accel + quadratic + gravity[None, :] + cols * f_meas
        rate_per_step = rows * 2.0 * math.sqrt(2.0) * accel + cols * 2.0 * f_meas
    bound[~np.isfinite(bound)] = math.inf
    return r, bound, rate_per_step / m.dt


def torque_bound(m: Model, radii: tuple[float, float], elbow: float, speed: float, accel: float,
                 f_meas: float) -> tuple[NDArray[np.float64], float]:
    """(per joint the bound on the commanded |τ| [N m], the bound on its rate [N m/s]) over ``radii``:
    :func:`torque_profile`'s largest value plus its grid's largest step (the Lipschitz margin)."""
    _, bound, rate = torque_profile(m, radii, elbow, speed, accel, f_meas)
    if not np.all(np.isfinite(bound)):
        return np.full(bound.shape[1], math.inf), math.inf
    return bound.max(axis=0) + _grid_step(bound), float(rate.max())


def _grid_step(bound: NDArray[np.float64]) -> NDArray[np.float64]:
    """The largest difference of neighbouring grid values, per joint (the margin between grid points)."""
    return np.abs(np.diff(bound, axis=0)).max(axis=0) if bound.shape[0] > 1 else np.zeros(bound.shape[1])


def feasible_radii(m: Model, radii: tuple[float, float], center: float, elbow: float, speed: float, accel: float,
                   f_meas: float, limits: tuple[float, ...]) -> tuple[float, float] | None:
    """The widest [r_lo, r_hi] within ``radii`` around ``center`` (|x_d|) over which the bound of eq. T6 fits
    ``limits``; None if it does not fit even at the centre.

    The bound over an interval is the largest of its grid values plus the largest grid step within it, so
    the interval grows outward from the centre while both running maxima, added, stay within the limits."""
    r, bound, _ = torque_profile(m, radii, elbow, speed, accel, f_meas)
    with np.errstate(invalid="ignore"):
        steps = np.abs(np.diff(bound, axis=0))
    steps[np.isnan(steps)] = math.inf
    c = int(np.clip(np.searchsorted(r, center), 0, r.size - 1))
    lo, hi = _widest(bound, steps, np.asarray(limits, dtype=np.float64), c)
    return None if lo < 0 else (float(r[lo]), float(r[hi]))


@kernel
def _widest(bound: NDArray[np.float64], steps: NDArray[np.float64], lim: NDArray[np.float64],
            c: int) -> tuple[int, int]:
    """:func:`feasible_radii`'s walk: from row c, add the row below and then the row above, round after
    round, while the running maxima of the rows (``bound``) and of the steps between them (``steps``),
    added, stay within ``lim`` per joint. (lo, hi), or (−1, −1) if row c alone does not fit. NaN fits
    nothing (as numpy's maximum and <= treat it). Compiled: the walk takes thousands of steps of two
    joints, where numpy's per-call cost was 8 of `smrac certify --payload-max`'s 14 s."""
    n, joints = bound.shape
    top = bound[c].copy()
    step = np.zeros(joints)
    for j in range(joints):
        if not top[j] <= lim[j]:
            return -1, -1
    lo = hi = c
    grew = True
    while grew:
        grew = False
        for side in range(2):
            k = lo - 1 if side == 0 else hi + 1
            if k < 0 or k >= n:
                continue
            e = k if k < lo else hi  # the step between row k and its neighbour inside
            fits = True
            for j in range(joints):
                t, u = _nan_max(top[j], bound[k, j]), _nan_max(step[j], steps[e, j])
                if not t + u <= lim[j]:
                    fits = False
                    break
            if fits:
                for j in range(joints):
                    top[j], step[j] = _nan_max(top[j], bound[k, j]), _nan_max(step[j], steps[e, j])
                lo, hi = min(lo, k), max(hi, k)
                grew = True
    return lo, hi


@inline_kernel
def _nan_max(a: float, b: float) -> float:
    """numpy.maximum of two floats: NaN if either is."""
    return a if a != a or (not b > a and b == b) else b


# --- the fixed point: walls, gap, envelope (eqs. T2–T7) -----------------------------------------


def _interval_distance(lo: float, hi: float) -> float:
    """Distance from 0 to the interval [lo, hi]."""
    return 0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi))


def box_radii(x_d: tuple[float, float], walls: list[list[float]], e: float) -> tuple[float, float]:
    """(nearest, farthest) distance from the base of the box x_d + [lo − e, hi + e] per axis."""
    spans = [(x_d[a] + lo - e, x_d[a] + hi + e) for a, (lo, hi) in enumerate(walls)]
    near = math.hypot(*(_interval_distance(lo, hi) for lo, hi in spans))
    far = math.hypot(*(max(abs(lo), abs(hi)) for lo, hi in spans))
    return near, far


def _shrink_far_sides(x_d: tuple[float, float], walls: list[list[float]], e: float, r_hi: float) -> list[list[float]]:
    """The walls with every side that faces away from the base scaled by the largest s in [0, 1] (to 1e-9)
    that brings the box's farthest point within ``r_hi``; a side at x_d's own coordinate 0 counts as far."""
    def scaled(s: float) -> list[list[float]]:
        out = []
        for k, (lo, hi) in enumerate(walls):
            far_hi, far_lo = x_d[k] >= 0.0, x_d[k] <= 0.0
            out.append([lo * s if far_lo else lo, hi * s if far_hi else hi])
        return out

    lo_s, hi_s = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo_s + hi_s)
        lo_s, hi_s = (mid, hi_s) if box_radii(x_d, scaled(mid), e)[1] <= r_hi else (lo_s, mid)
    return scaled(lo_s)


def _fits(bound: NDArray[np.float64], limits: tuple[float, ...]) -> bool:
    return bool(np.all(bound <= np.asarray(limits)))


class ArmBounds(Protocol):
    """What the fixed point (eq. T7) asks of an arm: the two-link's closed forms (:class:`_TwoLinkBounds`)
    or a chain's sampled configurations (:mod:`smrac.chain_tracking`). ``region`` is the (nearest, farthest)
    distance from the base that the box x_d + walls ± e spans."""

    limits: tuple[float, ...]

    def region(self, walls: list[list[float]], e: float) -> tuple[float, float]: ...

    def hold_torque(self) -> NDArray[np.float64]: ...

    def torque(self, region: tuple[float, float], speed: float, accel: float,
               f_meas: float) -> tuple[NDArray[np.float64], float]: ...

    def refit(self, walls: list[list[float]], e: float, region: tuple[float, float], speed: float, accel: float,
              f_meas: float) -> tuple[list[list[float]] | None, str]: ...

    def residuals(self, region: tuple[float, float], speed: float, accel: float,
                  sensor_error: float) -> tuple[float, float, tuple[float, ...]]: ...


@dataclasses.dataclass
class _TwoLinkBounds:
    """The planar two-link arm's bounds: the torque by norms over a q2 grid (eq. T6), the wall that faces
    the base moved in where it does not fit, the residual over the radii (eq. T5).

    ``r_floor`` [m]: no radius below it is bounded (the runtime stop's singular band, plus the clearance the
    caller chooses). A box that reaches inside it has no torque bound (:meth:`torque` is inf), so the wall
    that faces the base moves until the box's nearest radius is at least r_floor (:meth:`refit`): what the
    walls allow is what is bounded (issue 24, item 2: the radii between the band and r_floor were allowed
    and never bounded)."""

    m: Model
    vertices: list[Model]
    x_d: tuple[float, float]
    elbow: float
    r_floor: float
    limits: tuple[float, ...]

    def region(self, walls: list[list[float]], e: float) -> tuple[float, float]:
        return box_radii(self.x_d, walls, e)  # the radii the box spans, the base's band included if it does

    def hold_torque(self) -> NDArray[np.float64]:
        """A bound on |τ_j| at rest: the gravity terms of eq. T6 (0 in the horizontal plane)."""
        m, g = self.m, self.m.g if self.m.g else 0.0
        return np.array([m.m2 * m.l2 * g + (m.m1 + m.m2) * m.l1 * g, m.m2 * m.l2 * g])

    def torque(self, region: tuple[float, float], speed: float, accel: float,
               f_meas: float) -> tuple[NDArray[np.float64], float]:
        """Eq. T6 over ``region``; unbounded (inf) if the region reaches inside r_floor: no radius there is
        bounded, so the wall that faces the base must move (:meth:`refit`) until the box excludes them."""
        if region[0] < self.r_floor - _FLOOR_ROUNDING:
            return np.full(len(self.limits), math.inf), math.inf
        return torque_bound(self.m, region, self.elbow, speed, accel, f_meas)

    def refit(self, walls: list[list[float]], e: float, region: tuple[float, float], speed: float, accel: float,
              f_meas: float) -> tuple[list[list[float]] | None, str]:
        """Move the walls until the torque fits (T6 over an interval of radii, never below r_floor): the wall
        that faces the base out to r_lo ≥ r_floor, and the walls on the far sides in to r_hi; (None, why) if
        no room is left."""
        x_d, limits = self.x_d, self.limits
        found_r = feasible_radii(self.m, (max(region[0], self.r_floor), region[1]), math.hypot(*x_d), self.elbow,
                                 speed, accel, f_meas, limits)
        if found_r is None:
            return None, (f"at x_d itself the arm may need more torque than its limits "
                          f"({', '.join(f'{t:g}' for t in limits)} N·m) to follow commands of {accel:.3g} m/s² "
                          f"at {speed:.3g} m/s")
        r_lo, r_hi = found_r
        base = [-c for c in x_d]  # the base in Δ coordinates
        facing = max(range(len(x_d)), key=lambda k: abs(base[k]))
        if r_lo > region[0]:
            others = math.hypot(*(_interval_distance(x_d[k] + walls[k][0] - e, x_d[k] + walls[k][1] + e)
                                  for k in range(len(x_d)) if k != facing))
            need = math.sqrt(max(0.0, r_lo * r_lo - others * others))
            if base[facing] < 0.0:
                walls[facing][0] = max(walls[facing][0], base[facing] + need + e)
            else:
                walls[facing][1] = min(walls[facing][1], base[facing] - need - e)
        if box_radii(x_d, walls, e)[1] > r_hi:
            walls = _shrink_far_sides(x_d, walls, e, r_hi)
        if not all(lo < 0.0 < hi for lo, hi in walls):
            return None, (f"the walls that keep the arm where its torque suffices ({r_lo:.3g} m ≤ |x| ≤ "
                          f"{r_hi:.3g} m) leave no room around x_d")
        return walls, ""

    def residuals(self, region: tuple[float, float], speed: float, accel: float,
                  sensor_error: float) -> tuple[float, float, tuple[float, ...]]:
        return sample_residuals(self.vertices, region, self.elbow, speed, accel, sensor_error)


def certify_tracking(config: SimConfig, arm: ArmGeometry, r_floor: float) -> tuple[
        tuple[tuple[float, float], ...], TrackingCertificate]:
    """The certified controller's filter walls and the end-effector certificate (docs/safety.md, section 8).

    The walls start at ±(L − inner_margin − ē) per axis; where the box reaches inside ``r_floor`` [m] (the
    runtime stop's band and its clearance) or the torque the arm needs near its singular point (the base)
    exceeds the limits, the wall that faces the base moves in until neither holds: the box's nearest radius
    is then at least r_floor, and every radius it spans is bounded. ē, the envelope and the residual are
    iterated to a fixed point (eq. T7). ConfigError only for inputs no certificate can be asked about.
    """
    m = plant.arm_model(config, arm)
    bounds = _TwoLinkBounds(m, plant_vertices(m, max(float(config.payload_max), 0.0), float(config.mass_tolerance)),
                            (float(config.x_d[0]), float(config.x_d[1])), float(config.elbow), r_floor,
                            m.joint_limits)
    return fixed_point(config, bounds, SAMPLES)


def _secant(last: tuple[float, float, float, float],
            now: tuple[float, float, float, float]) -> tuple[float, float] | None:
    """Where the residual's map crosses ρ̄, per component, on the line through two rounds' (assumed ρ̄,
    found), raised by SECANT_SLACK; None where no component moved or the map is not contracting there.
    A guess only: the fixed point accepts it only if the residual found there is within it (eq. T7)."""
    out = []
    for k in range(2):
        d_rho, d_found = now[k] - last[k], now[2 + k] - last[2 + k]
        slope = d_found / d_rho if d_rho > 0.0 else math.nan
        if not 0.0 <= slope <= SECANT_MAX_SLOPE:
            out.append(0.0)
            continue
        out.append((1.0 + SECANT_SLACK) * (now[2 + k] - slope * now[k]) / (1.0 - slope))
    return (out[0], out[1]) if any(out) else None


def fixed_point(config: SimConfig, bounds: ArmBounds, samples: int, accelerate: bool = True) -> tuple[
        tuple[tuple[float, float], ...], TrackingCertificate]:
    """Iterate the gap (eq. T4), the walls and the torque (T6) and the residual (T5) to the fixed point of
    eq. T7 on ``bounds``' arm; the walls and the certificate (``samples``: how many bounded ρ̄).
    ``accelerate``: from the third round on, guess the fixed point on the secant of the last two rounds
    (:func:`_secant`); the guess is checked as any round is."""
    limits = bounds.limits
    a_cap, a_b, v_cap = float(config.accel_limit), float(config.brake_decel), float(config.speed_limit)
    kp, kd, h = float(config.kp), float(config.kd), float(config.dt)
    L, inner = float(config.limit), float(config.inner_margin)
    n_axes = len(config.x_d)
    failures: list[str] = []
    gains = loop_gains(kp, kd, h)
    if gains is None:
        failed = TrackingCertificate(False, (f"the sampled PD loop (K_p = {kp:g}, K_d = {kd:g}, dt = {h:g} s) is too "
                                             "slow: its impulse response has not died out in 10^7 steps",),
                                     math.inf, math.inf, a_cap, math.nan, math.nan, (math.nan, math.nan),
                                     (math.inf,) * len(limits), limits, (math.nan,) * len(limits), math.inf,
                                     (math.nan, math.nan), (math.inf, math.inf),
                                     ((math.inf, math.inf), (math.inf, math.inf)), 0)
        b = L - inner
        return tuple((-b, b) for _ in range(n_axes)), failed
    G = gains
    if v_cap < a_b * float(config.dt):
        failures.append(f"speed_limit = {v_cap:g} m/s is below one step of braking (brake_decel × dt = "
                        f"{a_b * float(config.dt):g} m/s): the filter could have no admissible command")
    if a_b > a_cap:
        failures.append(f"brake_decel = {a_b:g} m/s² is beyond accel_limit = {a_cap:g} m/s², the acceleration the "
                        "certificate checks the arm can follow (braking must be within it)")
    eps_f = float(config.sensor_error)
    f_meas = min(float(config.f_max), float(config.f_max) + eps_f)  # the controller saturates F_meas at F_max
    rho_x = rho_v = 0.0
    margin = 0.0
    walls: list[list[float]] = []
    result: dict[str, object] = {}
    for _ in range(40):
        b = L - inner - margin
        if not b > 0.0:
            failures.append(f"the tracking margin {margin * 1e3:.4g} mm leaves no room inside L = {L:g} m")
            break
        walls = [[-b, b] for _ in range(n_axes)]
        # the gap for the current residual (eq. T4), and the envelope it implies (eqs. T2, T3)
        consistent = False
        last: tuple[float, float, float, float] | None = None  # this envelope's previous round: ρ̄ and found
        before_jump: tuple[float, float] | None = None  # the plain round a secant jump went past
        may_jump = accelerate
        for _ in range(40):
            e, ev, correction = (float(a_cap * G[r, 0] + G[r, 1] * rho_x + G[r, 2] * rho_v) for r in range(3))
            speed_r = min(v_cap, max(math.sqrt(2.0 * a_b * (hi - lo)) for lo, hi in walls))
            speed = speed_r + ev
            accel = a_cap + correction  # a_k = u_k − (K_p ẽ_k + K_d ẽ'_k), bounded as one row
            region = bounds.region(walls, e)
            tau_b, rate = bounds.torque(region, speed, accel, f_meas)
            rate = max(rate, float(np.max(bounds.hold_torque())) / h)  # the first step: from the actuators' 0
            if not _fits(tau_b, limits):
                if before_jump is not None:  # the jump may have gone past torque that the plain rounds fit
                    (rho_x, rho_v), before_jump, may_jump, last = before_jump, None, False, None
                    continue
                last = None  # the walls move: another map
                moved, why = bounds.refit(walls, e, region, speed, accel, f_meas)
                if moved is None:
                    failures.append(why)
                    result = {}
                    break
                walls = moved
                continue  # the envelope again, with the wall moved
            rx, rv, found = bounds.residuals(region, speed, accel, eps_f)
            new_x, new_v = SAMPLE_FACTOR * rx, SAMPLE_FACTOR * rv
            result = {"e": e, "ev": ev, "speed_r": speed_r, "accel": accel, "radii": region,
                      "tau": tau_b, "rate": rate, "found": found}
            if new_x <= rho_x and new_v <= rho_v:
                consistent = True  # the residual the gap assumed bounds the envelope that gap implies
                break
            # a little beyond what was found, so that the fixed point is reached from above in few rounds
            plain = (max(rho_x, 1.05 * new_x), max(rho_v, 1.05 * new_v))
            jump = _secant(last, (rho_x, rho_v, new_x, new_v)) if may_jump and last is not None else None
            last = (rho_x, rho_v, new_x, new_v)
            used = (max(plain[0], jump[0]), max(plain[1], jump[1])) if jump is not None else plain
            before_jump = plain if used != plain else None
            rho_x, rho_v = used
        if not consistent:
            if result:
                failures.append(f"the tracking bound has no fixed point here (eq. T7): the residual the gap "
                                f"allows grows the gap again (ē reached {float(result['e']) * 1e3:.3g} mm, "  # type: ignore[arg-type]
                                f"the PD command {float(result['accel']):.3g} m/s²; lower accel_limit or the "  # type: ignore[arg-type]
                                "plant's uncertainty)")
            break
        if float(result["e"]) <= margin:  # type: ignore[arg-type]
            break
        margin = float(result["e"]) * (1.0 + 1e-9)  # type: ignore[arg-type]
    if not result:
        near, far = bounds.region(walls or [[-(L - inner), L - inner] for _ in range(n_axes)], 0.0)
        failures = failures or [f"the arm cannot follow ā = {a_cap:g} m/s² within its torque limits "
                        f"({', '.join(f'{t:g}' for t in limits)} N·m) anywhere in the box (|x| up to {far:.3g} m)"]
        b = L - inner
        cert = TrackingCertificate(False, tuple(failures), math.inf, math.inf, a_cap, math.nan, math.nan,
                                   (rho_x, rho_v), (math.inf,) * len(limits), limits, (math.nan,) * len(limits),
                                   math.inf, (near, far), (float(G[0, 0]), float(G[1, 0])),
                                   ((float(G[0, 1]), float(G[0, 2])), (float(G[1, 1]), float(G[1, 2]))), samples)
        return tuple((-b, b) for _ in range(n_axes)), cert
    tau_b = np.asarray(result["tau"])
    for j, (bound, limit) in enumerate(zip(tau_b, limits, strict=True)):
        if not bound <= limit:
            failures.append(f"joint {j + 1} may need {bound:.4g} N·m, beyond its limit {limit:g} N·m "
                            f"(by {bound - limit:.4g} N·m), near |x| = {result['radii'][0]:.3g} m")  # type: ignore[index]
    if float(result["rate"]) > float(config.torque_rate_limit):  # type: ignore[arg-type]
        failures.append(f"the command may change by {float(result['rate']):.4g} N·m/s "  # type: ignore[arg-type]
                        f"(a force or reference step in one dt, or the first step's hold torque from the actuators' "
                        f"zero), beyond torque_rate_limit = "
                        f"{config.torque_rate_limit:g} N·m/s: the rate limit is not certified")
    if margin > 0.0 and float(result["e"]) > margin:  # type: ignore[arg-type]
        failures.append("the tracking margin did not settle to a fixed point (eq. T7)")
    if any(not lo < 0.0 < hi for lo, hi in walls):
        failures.append("the walls leave no room around x_d once the torque and the margin are accounted for")
    cert = TrackingCertificate(
        holds=not failures, failures=tuple(failures), margin=float(result["e"]),  # type: ignore[arg-type]
        velocity_margin=float(result["ev"]), accel_limit=a_cap,  # type: ignore[arg-type]
        speed_bound=float(result["speed_r"]), command_accel=float(result["accel"]),  # type: ignore[arg-type]
        residual=(rho_x, rho_v), torque_bound=tuple(float(v) for v in tau_b), torque_limit=limits,
        torque_found=tuple(float(v) for v in result["found"]),  # type: ignore[attr-defined]
        rate_bound=float(result["rate"]), radii=result["radii"],  # type: ignore[arg-type]
        tv_gain=(float(G[0, 0]), float(G[1, 0])),
        l1_gain=((float(G[0, 1]), float(G[0, 2])), (float(G[1, 1]), float(G[1, 2]))), samples=samples)
    return tuple((lo, hi) for lo, hi in walls), cert
