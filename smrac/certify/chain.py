"""The end-effector certificate for any chain: the two-link's argument (docs/safety.md, section 8) with
its closed forms replaced by the chain's configurations over the safety box (docs/safety.md, section 9).

What carries over exactly: the reference is piecewise quadratic (eq. T1), and the sampled PD loop's
error obeys eq. T3 on every task axis, because the operational-space law makes ``J_v q̈ = a`` on the
controller's model (:func:`smrac.controller.chain_torque`), so the gap bound (eq. T4) is the
same sum. What depends on the arm is sampled, and said to be:

- **The configurations.** The box's rays from x_d (its corners, edge midpoints, face centres and seeded
  interior points), each reached by continuation on the initial configuration's IK branch
  (:func:`smrac.workspace.check_box`), with the orientation at its target and the joint speed the law
  produces from rest (``q̇ = J̄ (ẋ, 0)``, the dynamically consistent inverse). A run whose null space
  drifts is off these configurations.
- **The torque (eq. T9).** At each configuration the command is affine in the task command a and the
  measured force, and quadratic plus linear in ẋ, so its largest |τ_j| over the envelope's box of a and
  ẋ and ball of F is bounded by norms, exactly there (the coefficients are read off the controller's
  own law by polarisation). Between configurations along a ray the largest step of the bound is added
  (a sampled Lipschitz margin, as the two-link's q2 grid); between rays nothing is.
- **The residual (eq. T5)** of one plant step, over seeded samples of the envelope at those
  configurations, on every corner of the declared plant set, times ``SAMPLE_FACTOR``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel
from smrac.certify.tracking import SAMPLES, TrackingCertificate, box_radii, fixed_point
from smrac.controller import chain_control_work, chain_gains, chain_torque
from smrac.model import Model
from smrac.robot.arms import effort_units
from smrac.robot.chain import Chain, ChainArrays
from smrac.robot.dynamics import ABA_COLUMNS, TERMS_COLUMNS, chain_terms
from smrac.step import chain_rk4
from smrac.text import printable

if TYPE_CHECKING:
    from smrac.config import SimConfig

__all__ = ["ChainProbe", "certify_chain_tracking", "torque_coefficients"]

Arr = NDArray[np.float64]
_SEED = 20261218


@dataclasses.dataclass(frozen=True)
class ChainProbe:
    """What a chain's certificate needs of the arm :func:`smrac.system.build` sets up.

    Attributes:
        chain: the arm.
        model: the controller's fields (gains, posture, orientation, damping of Λ, dt) and the plant's
            rotor inertia, damping and friction at their configured values.
        ctrl: the controller's arrays (the URDF's).
        vertices: the plant set's corners: (arrays, mass scale, payload) per corner (smrac.arm_models.plant_chain).
        gravity: (3,) [m/s²].
        x_d: (n_axes,) [m].
        configurations, positions: (rays, points, n) and (rays, points, n_axes): the box's rays from x_d.
        limits: τ_max per joint [N m].
    """

    chain: Chain
    model: Model
    ctrl: ChainArrays
    vertices: tuple[tuple[ChainArrays, float, float], ...]
    gravity: Arr
    x_d: Arr
    configurations: Arr
    positions: Arr
    limits: tuple[float, ...]

    sampled = True  # a TrackingArm (smrac.certify.tracking) whose bounds hold on the box's samples

    def certify(self, config: SimConfig) -> tuple[tuple[tuple[float, float], ...], TrackingCertificate]:
        """:func:`certify_chain_tracking` of this probe."""
        return certify_chain_tracking(config, self)

    def singular_radius(self, config: SimConfig) -> float | None:
        """None: a chain's box is checked clear of singular configurations by sampling (smrac.workspace)."""
        return None


def _task_inverse(J: Arr, M: Arr, na: int, orient: bool) -> Arr:
    """(n, na): q̇ = P ẋ with the task's linear rows at ẋ and its angular rows (with the orientation task) at
    rest, by the dynamically consistent inverse J̄ = M⁻¹ J_tᵀ (J_t M⁻¹ J_tᵀ)⁻¹: the joint speed the law
    itself produces from rest on its model (its null-space part is then zero in M's metric)."""
    rows = [*range(na), *((3, 4, 5) if orient and na == 3 else ())]
    Jt = J[rows]
    MJ = np.linalg.solve(M, Jt.T)
    P = MJ @ np.linalg.pinv(Jt @ MJ)
    return np.ascontiguousarray(P[:, :na])


def _null_basis(J: Arr, na: int, orient: bool) -> Arr:
    """(n, n − k): an orthonormal basis of null(J_t), the task's rows (as :func:`_task_inverse`): the
    directions of the self-motion's speed N q̇ (range(N) = null(J_t) for the dynamically consistent N)."""
    rows = [*range(na), *((3, 4, 5) if orient and na == 3 else ())]
    _, _, vt = np.linalg.svd(J[rows])
    return np.ascontiguousarray(vt[len(rows):].T)


def _command(m: Model, probe: ChainProbe, q: Arr, qd: Arr, a: Arr, fm: Arr) -> Arr:
    """The controller's τ at (q, q̇) for the task command ``a`` with x_r at the arm (the PD terms vanish)."""
    n, na = q.shape[0], m.n_axes
    p, R, J, jdqd, M, h = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6), np.empty((n, n)), np.empty(n)
    chain_terms(probe.ctrl, q, qd, probe.gravity, p, R, J, jdqd, M, h)
    xr = np.zeros((3, 3))
    xr[:, 0] = p
    xr[:na, 1] = J[:na] @ qd
    xr[:na, 2] = a
    return np.asarray(chain_torque(chain_gains(m), q, qd, p, R, J, jdqd, M, h, xr, fm))


def torque_coefficients(probe: ChainProbe) -> tuple[Arr, Arr, Arr]:
    """Per configuration and joint (rays, points, n, 6): ‖row of ∂τ/∂a‖₁, the spectral radius of τ's
    quadratic form in u = (ẋ, η), ‖row of its linear part in ẋ‖₁, |τ| at rest with a = 0 and F = 0,
    ‖col_j J_v‖₂ and ‖row of its linear part in η‖₂; the task pseudo-inverses P (rays, points, n, na) and the
    self-motion's bases B (rays, points, n, n), zero past n − k columns. The joint speed is q̇ = P ẋ + B η: the
    law's own from rest, plus a self-motion of speed |N q̇| = |η|. Read off the controller's own law: τ is
    affine in a and in F_meas, and quadratic plus linear in u at a fixed q (polarisation over u's axes)."""
    m, chain = probe.model, probe.chain
    n, na = chain.n, m.n_axes
    rays, points = probe.configurations.shape[:2]
    coef = np.empty((rays, points, n, 6))
    P_all = np.empty((rays, points, n, na))
    B_all = np.zeros((rays, points, n, n))
    zero_a, zero_f, zero_v = np.zeros(na), np.zeros(3), np.zeros(n)
    for i in range(rays):
        for k in range(points):
            q = np.ascontiguousarray(probe.configurations[i, k])
            p, R, J, jdqd, M = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6), np.empty((n, n))
            chain_terms(probe.ctrl, q, zero_v, probe.gravity, p, R, J, jdqd, M, np.empty(n))
            P = P_all[i, k] = _task_inverse(J, M, na, bool(m.orient_on))
            B = _null_basis(J, na, bool(m.orient_on))
            B_all[i, k, :, :B.shape[1]] = B
            speeds = np.hstack([P, B])  # q̇ = speeds @ u, u = (ẋ, η)
            d = speeds.shape[1]
            eye, eye_a = np.eye(d), np.eye(na)
            c = _command(m, probe, q, zero_v, zero_a, zero_f)
            A = np.column_stack([_command(m, probe, q, zero_v, eye_a[a], zero_f) - c for a in range(na)])

            def g(u: Arr, q: Arr = q, speeds: Arr = speeds, c: Arr = c) -> Arr:
                return _command(m, probe, q, np.ascontiguousarray(speeds @ u), zero_a, zero_f) - c

            plus = [g(eye[a]) for a in range(d)]
            minus = [g(-eye[a]) for a in range(d)]
            lin = np.column_stack([0.5 * (pl - mi) for pl, mi in zip(plus, minus, strict=True)])
            diag = [0.5 * (pl + mi) for pl, mi in zip(plus, minus, strict=True)]
            Q = np.empty((n, d, d))
            for a in range(d):
                Q[:, a, a] = diag[a]
                for b in range(a + 1, d):
                    both = 0.5 * (g(eye[a] + eye[b]) + g(-eye[a] - eye[b]))  # Q_aa + Q_bb + 2 Q_ab
                    Q[:, a, b] = Q[:, b, a] = 0.5 * (both - diag[a] - diag[b])
            coef[i, k, :, 0] = np.abs(A).sum(axis=1)
            coef[i, k, :, 1] = np.abs(np.linalg.eigvalsh(Q)).max(axis=1)
            coef[i, k, :, 2] = np.abs(lin[:, :na]).sum(axis=1)
            coef[i, k, :, 3] = np.abs(c)
            coef[i, k, :, 4] = np.linalg.norm(J[:na], axis=0)
            coef[i, k, :, 5] = np.linalg.norm(lin[:, na:], axis=1)
    return coef, P_all, B_all


@dataclasses.dataclass
class ChainBounds:
    """A chain's bounds for the fixed point (smrac.certify.tracking.ArmBounds), over the probe's configurations."""

    probe: ChainProbe
    samples: int = SAMPLES
    limits: tuple[float, ...] = ()
    _coef: Arr = dataclasses.field(init=False, repr=False)
    _P: Arr = dataclasses.field(init=False, repr=False)
    _B: Arr = dataclasses.field(init=False, repr=False)
    #: residuals by (speed, accel, sensor error): the fixed point's last round asks again what its previous
    #: one asked (the region is not an input here: the samples cover the whole box)
    _seen: dict[tuple[float, float, float], tuple[float, float, tuple[float, ...]]] = dataclasses.field(
        init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.limits = self.probe.limits
        self._coef, self._P, self._B = torque_coefficients(self.probe)

    @property
    def null_speed(self) -> float:
        """[rad/s] the self-motion's speed the samples cover: the model's null_speed_max on a redundant arm
        (the step stops the arm past it), 0 where the task takes every joint."""
        redundant = self.probe.chain.n > self.probe.model.n_axes + (3 if self.probe.model.orient_on else 0)
        return float(self.probe.model.null_speed_max) if redundant else 0.0

    def region(self, walls: list[list[float]], e: float) -> tuple[float, float]:
        return box_radii(tuple(float(v) for v in self.probe.x_d), walls, e)  # type: ignore[arg-type]

    def hold_torque(self) -> Arr:
        """|τ_j| at rest at x_d with no force: the first step's command (the actuators start at zero)."""
        return np.asarray(self._coef[0, 0, :, 3])

    def torque(self, region: tuple[float, float], speed: float, accel: float,
               f_meas: float) -> tuple[Arr, float]:
        """(per joint the bound on |τ| [N m] (eq. T9), on its rate [N m/s]) over every configuration."""
        na = self.probe.model.n_axes
        c = self._coef
        nu = self.null_speed
        bound = (c[..., 0] * accel + c[..., 1] * (na * speed * speed + nu * nu) + c[..., 2] * speed + c[..., 3]
                 + c[..., 4] * f_meas + c[..., 5] * nu)
        step = np.abs(np.diff(bound, axis=1)).max(axis=(0, 1)) if bound.shape[1] > 1 else 0.0
        rate = (2.0 * accel * c[..., 0] + 2.0 * f_meas * c[..., 4]).max() / self.probe.model.dt
        out = bound.max(axis=(0, 1)) + step
        out[~np.isfinite(out)] = math.inf
        return out, float(rate)

    def refit(self, walls: list[list[float]], e: float, region: tuple[float, float], speed: float, accel: float,
              f_meas: float) -> tuple[list[list[float]] | None, str]:
        """No wall is moved on a chain: the torque must fit over the whole box."""
        bound, _ = self.torque(region, speed, accel, f_meas)
        j = int(np.argmax(bound / np.asarray(self.limits)))
        unit = effort_units(self.probe.chain)[j]  # a prismatic joint's effort is a force
        return None, (f"joint {j + 1} of {printable(self.probe.chain.name)} may need {bound[j]:.4g} {unit}, beyond "
                      f"its limit {self.limits[j]:g} {unit}, to follow commands of {accel:.3g} m/s² at {speed:.3g} m/s "
                      "over the box (sampled configurations; a smaller accel_limit, F_max or box may fit)")

    def residuals(self, region: tuple[float, float], speed: float, accel: float,
                  sensor_error: float) -> tuple[float, float, tuple[float, ...]]:
        key = (float(speed), float(accel), float(sensor_error))
        if key not in self._seen:
            self._seen[key] = self._residuals(speed, accel, sensor_error)
        return self._seen[key]

    def _residuals(self, speed: float, accel: float, sensor_error: float) -> tuple[float, float, tuple[float, ...]]:
        probe, m = self.probe, self.probe.model
        na, n = m.n_axes, probe.chain.n
        qs = np.ascontiguousarray(probe.configurations.reshape(-1, n))
        P = np.ascontiguousarray(self._P.reshape(-1, n, na))
        B = np.ascontiguousarray(self._B.reshape(-1, n, n))
        rng = np.random.default_rng(_SEED)
        total = self.samples
        idx = rng.integers(0, qs.shape[0], total).astype(np.float64)
        cols = [idx[:, None], _edge_or_inside(rng, speed, (total, na)), _edge_or_inside(rng, accel, (total, na))]
        f = _unit(rng, total, na) * np.where(rng.random(total) < 0.7, m.f_max,
                                                 rng.uniform(0.0, m.f_max, total))[:, None]
        fm = f + sensor_error * _unit(rng, total, na)
        norm = np.linalg.norm(fm, axis=1)
        fm *= np.minimum(1.0, m.f_max / np.maximum(norm, 1e-300))[:, None]  # the controller saturates it too
        free = n - na - (3 if m.orient_on else 0)  # the self-motion's dimension
        eta = np.zeros((total, n))
        if free > 0:  # its speed: a uniform direction, half of them at |η| = null_speed, half inside
            v = rng.normal(size=(total, free))
            v /= np.maximum(np.linalg.norm(v, axis=1), 1e-300)[:, None]
            size = np.where(rng.random(total) < 0.5, self.null_speed, rng.uniform(0.0, self.null_speed, total))
            eta[:, :free] = v * size[:, None]
        samples = np.ascontiguousarray(np.column_stack([*cols, f, fm, eta]))
        worst = np.zeros(2 * na + n)
        per = max(1, total // len(probe.vertices))
        rotors = _rotor_vertices(m)
        for i, (arrays, scale, payload) in enumerate(probe.vertices):
            del scale, payload  # in the arrays already
            chunk = np.ascontiguousarray(samples[i * per:(i + 1) * per] if len(probe.vertices) > 1 else samples)
            out = np.empty((rotors.shape[0], chunk.shape[0], 2 * na + n))
            _chain_residuals(m, rotors, probe.ctrl, arrays, probe.gravity, qs, P, B, chunk, out)
            worst = np.maximum(worst, out.max(axis=(0, 1)))
        return float(worst[:na].max()), float(worst[na:2 * na].max()), tuple(float(v) for v in worst[2 * na:])


def _rotor_vertices(m: Model) -> Arr:
    """The corners of the rotor inertia, damping and friction, each 0 or its configured value, as rows of
    (damping, friction, armature) (:func:`smrac.step.plant_joints`' order)."""
    return np.array([(d, f, a) for a in sorted({0.0, m.armature}) for d in sorted({0.0, m.damping})
                     for f in sorted({0.0, m.friction})], dtype=np.float64)


def _edge_or_inside(rng: np.random.Generator, bound: float, shape: tuple[int, int]) -> Arr:
    """Half of the values at ±bound (where a smooth, mostly monotone residual peaks), half within it."""
    v = rng.uniform(-bound, bound, shape)
    return np.where(rng.random(shape) < 0.5, np.sign(v) * bound, v)


def _unit(rng: np.random.Generator, size: int, na: int) -> Arr:
    """``size`` unit vectors of ``na`` dimensions, uniform on the sphere, padded to 3 columns."""
    v = rng.normal(size=(size, na))
    v /= np.maximum(np.linalg.norm(v, axis=1), 1e-300)[:, None]
    return np.column_stack([v, np.zeros((size, 3 - na))])


@kernel
def _chain_residuals(m: Model, rotors: Arr, ctrl: tuple, plant: tuple, gravity: Arr, qs: Arr, P: Arr, B: Arr,
                     samples: Arr, out: Arr) -> None:
    """For each sample row (configuration index, ẋ (na), a (na), F (3), F_meas (3), η (n)), at q̇ = P ẋ + B η
    (the law's speed from rest, plus a self-motion: :func:`torque_coefficients`): the controller's τ for
    the command a at x_r = x (the PD terms vanish), then for each rotor corner r (``rotors`` rows of
    damping, friction, armature, which the controller does not see: the same τ for all) one plant step
    under it and the true force, and the residual against ``x + hẋ + h²a/2``, ``ẋ + ha``. ``out[r]`` rows:
    |ρ_x| per axis, |ρ_v| per axis, |τ_j|."""
    n, na, h = qs.shape[1], m.n_axes, m.dt
    p, R, J, jdqd = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6)
    M, hv = np.empty((n, n)), np.empty(n)
    qd, qn, qdn = np.empty(n), np.empty(n), np.empty(n)
    xr, f, fm, v0, p0 = np.zeros((3, 3)), np.zeros(3), np.zeros(3), np.zeros(3), np.empty(3)
    # every scratch array once, not per sample (as the step's chain_workspace): the same arithmetic
    gains = chain_gains(m)
    terms_work, rk4_work, stages = np.empty((n, TERMS_COLUMNS)), np.empty((n, ABA_COLUMNS)), np.empty((9, n))
    control_work, tau = chain_control_work(gains, n), np.empty(n)
    for k in range(samples.shape[0]):
        c = int(samples[k, 0])
        q = qs[c]
        for j in range(n):
            s = 0.0
            for a in range(na):
                s += P[c, j, a] * samples[k, 1 + a]
            for b in range(n):
                s += B[c, j, b] * samples[k, 7 + 2 * na + b]
            qd[j] = s
        chain_terms(ctrl, q, qd, gravity, p, R, J, jdqd, M, hv, terms_work)
        for a in range(3):
            f[a], fm[a] = samples[k, 1 + 2 * na + a], samples[k, 4 + 2 * na + a]
        for a in range(na):
            v = 0.0
            for j in range(n):
                v += J[a, j] * qd[j]
            v0[a] = v
            xr[a, 0], xr[a, 1], xr[a, 2] = p[a], v, samples[k, 1 + na + a]
        for a in range(3):
            p0[a] = p[a]
        chain_torque(gains, q, qd, p, R, J, jdqd, M, hv, xr, fm, control_work, tau)
        for r in range(rotors.shape[0]):
            joints = (rotors[r, 0], rotors[r, 1], rotors[r, 2])
            chain_rk4(h, joints, plant, gravity, tau, f, q, qd, qn, qdn, rk4_work, stages)
            chain_terms(ctrl, qn, qdn, gravity, p, R, J, jdqd, M, hv, terms_work)
            for a in range(na):
                v = 0.0
                for j in range(n):
                    v += J[a, j] * qdn[j]
                acc = samples[k, 1 + na + a]
                out[r, k, a] = abs(p[a] - (p0[a] + h * v0[a] + 0.5 * h * h * acc))
                out[r, k, na + a] = abs(v - (v0[a] + h * acc))
            for j in range(n):
                out[r, k, 2 * na + j] = abs(tau[j])


def certify_chain_tracking(config: SimConfig, probe: ChainProbe) -> tuple[
        tuple[tuple[float, float], ...], TrackingCertificate]:
    """The certified controller's filter walls and the end-effector certificate on a chain (docs/safety.md,
    section 9): smrac.certify.tracking's fixed point over the probe's configurations."""
    return fixed_point(config, ChainBounds(probe), SAMPLES)
