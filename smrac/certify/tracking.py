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

The gap and the envelope depend on each other; :func:`fixed_point` iterates them to a fixed point and checks
that the bounds it ends with hold for the envelope they imply. It asks the arm for its bounds through one
interface (:class:`ArmBounds`): the two-link's closed forms (:mod:`smrac.certify.two_link`) or a chain's sampled
configurations (:mod:`smrac.certify.chain`), so both share every line but those.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel

if TYPE_CHECKING:
    from smrac.config import SimConfig

__all__ = ["SAMPLES", "SAMPLE_FACTOR", "ArmBounds", "TrackingArm", "TrackingCertificate", "box_radii", "fits",
           "fixed_point", "interval_distance", "loop_gains", "shrink_far_sides"]

#: Seeded samples of the envelope for the plant's one-step residual (eq. T5).
SAMPLES = 24_000
#: The sampled residual is inflated by this before it enters the bound: sampling finds a lower bound.
SAMPLE_FACTOR = 1.25
#: The secant guess of the residual's fixed point (eq. T7) is raised by this, so that a guess a little
#: short of it still ends the iteration.
SECANT_SLACK = 0.02
#: No secant guess where the residual's map grows faster than this with ρ̄ (a jump of 10 rounds or more).
SECANT_MAX_SLOPE = 0.9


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


# --- the commanded torque, bounded by norms (eq. T6) --------------------------------------------


# --- the fixed point: walls, gap, envelope (eqs. T2–T7) -----------------------------------------


def interval_distance(lo: float, hi: float) -> float:
    """Distance from 0 to the interval [lo, hi]."""
    return 0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi))


def box_radii(x_d: tuple[float, float], walls: list[list[float]], e: float) -> tuple[float, float]:
    """(nearest, farthest) distance from the base of the box x_d + [lo − e, hi + e] per axis."""
    spans = [(x_d[a] + lo - e, x_d[a] + hi + e) for a, (lo, hi) in enumerate(walls)]
    near = math.hypot(*(interval_distance(lo, hi) for lo, hi in spans))
    far = math.hypot(*(max(abs(lo), abs(hi)) for lo, hi in spans))
    return near, far


def shrink_far_sides(x_d: tuple[float, float], walls: list[list[float]], e: float, r_hi: float) -> list[list[float]]:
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


def fits(bound: NDArray[np.float64], limits: tuple[float, ...]) -> bool:
    return bool(np.all(bound <= np.asarray(limits)))


class TrackingArm(Protocol):
    """What the controller's plan asks of an arm for the end-effector certificate: the two-link's closed forms
    (:class:`smrac.certify.two_link.TwoLinkTracking`) or a chain's samples (:class:`smrac.certify.chain.ChainProbe`,
    :class:`smrac.chain_setup.ChainTracking`). ``sampled``: its bounds hold on samples of the box, not
    everywhere (docs/safety.md, section 9)."""

    sampled: bool

    def certify(self, config: SimConfig) -> tuple[tuple[tuple[float, float], ...], TrackingCertificate]:
        """The certified controller's filter walls and the end-effector certificate at ``config``."""
        ...

    def singular_radius(self, config: SimConfig) -> float | None:
        """The distance from the base [m] that a braking filter's wall must keep x_r beyond when the box
        reaches the arm's singular band (the band and its clearance), None when no wall needs to move."""
        ...


class ArmBounds(Protocol):
    """What the fixed point (eq. T7) asks of an arm: the two-link's closed forms
    (:class:`smrac.certify.two_link.TwoLinkBounds`) or a chain's sampled configurations (:mod:`smrac.certify.chain`).
    ``region`` is the (nearest, farthest) distance from the base that the box x_d + walls ± e spans."""

    limits: tuple[float, ...]

    def region(self, walls: list[list[float]], e: float) -> tuple[float, float]: ...

    def hold_torque(self) -> NDArray[np.float64]: ...

    def torque(self, region: tuple[float, float], speed: float, accel: float,
               f_meas: float) -> tuple[NDArray[np.float64], float]: ...

    def refit(self, walls: list[list[float]], e: float, region: tuple[float, float], speed: float, accel: float,
              f_meas: float) -> tuple[list[list[float]] | None, str]: ...

    def residuals(self, region: tuple[float, float], speed: float, accel: float,
                  sensor_error: float) -> tuple[float, float, tuple[float, ...]]: ...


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
            if not fits(tau_b, limits):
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
