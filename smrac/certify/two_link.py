"""The two-link arm's bounds for the end-effector certificate (docs/safety.md, section 8): the plant's one-step
residual over seeded samples of the envelope (eq. T5), the commanded torque by norms over a grid of q2 (eq. T6,
exact at each configuration: ``J(q) = R(q1) J(0, q2)``), and the wall that faces the base moved until every radius
the box spans is bounded (:class:`TwoLinkBounds`). :func:`certify_tracking` runs the shared fixed point
(:func:`smrac.certify.tracking.fixed_point`) on them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from smrac import plant
from smrac._jit import inline_kernel, kernel
from smrac.certify.tracking import (
    SAMPLES,
    TrackingCertificate,
    box_radii,
    fixed_point,
    interval_distance,
    shrink_far_sides,
)
from smrac.controller import control_torque
from smrac.model import Model
from smrac.robot.two_link import ArmGeometry
from smrac.step import arm_rk4
from smrac.workspace import box_reaches_singular, singular_band

if TYPE_CHECKING:
    from smrac.config import SimConfig

#: [m] The braking filter keeps x_r this far outside the two-link's singular band near the base (the runtime
#: stop's |det J| < MIN_DET_J), where its wall that faces the base moves in.
FILTER_SINGULAR_CLEARANCE = 0.05

__all__ = ["FILTER_SINGULAR_CLEARANCE", "GRID", "TwoLinkBounds", "TwoLinkTracking", "certify_tracking",
           "feasible_radii", "plant_vertices", "sample_residuals", "torque_bound", "torque_profile"]


#: Points of the q2 grid for the torque bound (eq. T6).
GRID = 4001


_SEED = 20261217


#: [m] A wall moved to keep the box's nearest radius at r_floor puts it there only to rounding (the torque is
#: still bounded over the box's own radii: this only stops a wall that is already there from moving again).
_FLOOR_ROUNDING = 1e-9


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


@dataclasses.dataclass
class TwoLinkBounds:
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
            others = math.hypot(*(interval_distance(x_d[k] + walls[k][0] - e, x_d[k] + walls[k][1] + e)
                                  for k in range(len(x_d)) if k != facing))
            need = math.sqrt(max(0.0, r_lo * r_lo - others * others))
            if base[facing] < 0.0:
                walls[facing][0] = max(walls[facing][0], base[facing] + need + e)
            else:
                walls[facing][1] = min(walls[facing][1], base[facing] - need - e)
        if box_radii(x_d, walls, e)[1] > r_hi:
            walls = shrink_far_sides(x_d, walls, e, r_hi)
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
    bounds = TwoLinkBounds(m, plant_vertices(m, max(float(config.payload_max), 0.0), float(config.mass_tolerance)),
                            (float(config.x_d[0]), float(config.x_d[1])), float(config.elbow), r_floor,
                            m.joint_limits)
    return fixed_point(config, bounds, SAMPLES)


@dataclasses.dataclass(frozen=True)
class TwoLinkTracking:
    """The two-link arm as the controller's plan asks of it (:class:`smrac.certify.tracking.TrackingArm`): its
    certificate in closed form, and its singular band near the base."""

    geometry: ArmGeometry

    sampled = False

    def certify(self, config: SimConfig) -> tuple[tuple[tuple[float, float], ...], TrackingCertificate]:
        """:func:`certify_tracking`, every radius below the band and its clearance left unbounded."""
        return certify_tracking(config, self.geometry, singular_band(self.geometry)[1] + FILTER_SINGULAR_CLEARANCE)

    def singular_radius(self, config: SimConfig) -> float | None:
        if not box_reaches_singular(config.x_d, config.limit, self.geometry):
            return None
        return singular_band(self.geometry)[1] + FILTER_SINGULAR_CLEARANCE
