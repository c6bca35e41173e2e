"""A switching surface that keeps the switched reference model inside ±L, and its certificate.

Per axis the reference model is the unit mass ``ẍ = −K_i x − D_i v + r`` (x = Δ_m1,
v = Δ_m2), compliant (model 1) on ``|σ| ≤ θ`` and stiff (model 2) outside, with
``σ = x + c v``. docs/safety.md derives, from the stiff model's fast pole λ_f, the
velocity gain ``c = 1/|λ_f|`` (eq. C3) under which ``|x| ≤ max(θ, x*) ≤ L`` in
continuous time (eq. C6, ``x* = F_max/K_2``), and then certifies the sampled loop the
code runs (region held over a step, RK4; eqs. D1–D7) by a polytope that the
one-step map provably leaves invariant (a finite vertex check, eq. D6).

Pure numpy; nothing here runs inside the compiled loop.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from smrac.errors import ConfigError

__all__ = ["PartitionCertificate", "derive_partition", "invariant_set_polygon", "rk4_map"]

#: RK4's stability polynomial R(μ) is increasing for μ > −1.5961 (R′ = 1 + μ + μ²/2 + μ³/6
#: has its only real root there); the stiff model's exact discrete invariance (eq. D4) needs
#: dt·|λ_f| below it.
RK4_MONOTONE_LIMIT = 1.5961
#: Relative slack of the vertex check (eq. D6): the images are computed in float64 from O(1)
#: numbers, so a bound is "not exceeded" if it is exceeded by less than this times its size.
_TOL_VERTEX = 1e-12
#: The outer iteration of eq. D6 grows the bounds until no vertex image leaves them; it
#: converges in 1–2 rounds for the paper's models, so 200 rounds mean no polytope of this shape.
_MAX_ROUNDS = 200
#: Bisection steps for the recommended threshold: 2⁻⁴⁰ L ≈ 1e-12 L.
_BISECT = 40


@dataclasses.dataclass(frozen=True)
class PartitionCertificate:
    """What :func:`derive_partition` found (docs/safety.md, "Certificate fields").

    Attributes:
        feasible: the sampled loop provably keeps ``|Δ_m1| ≤ L`` from the set of eq. D6.
        reason: one line; why not, or what the bound rests on.
        velocity_gain: c = 1/|λ_f| of the surface ``σ = Δ_m1 + c Δ_m2`` [s] (eq. C3); NaN if none.
        x_star: F_max / K_2, the stiff model's static deflection under F_max [m] (eq. C2).
        threshold: θ = (1 − φ) L [m].
        limit: L [m].
        f_max: F_max [N].
        dt: the step [s].
        stiff_poles: (λ_s, λ_f), λ_s > λ_f, of the stiff model [1/s]; NaN if complex.
        overshoot: δ(dt), the largest σ one compliant RK4 step reaches beyond θ from the
            certified set (eq. D5) [m].
        discrete_margin: x* − (θ + δ) [m]; ≥ 0 is the condition θ + δ(dt) ≤ x* (eq. D5).
        position_bound: x̄, the largest |Δ_m1| on the certified invariant set (eq. D6) [m].
        sigma_bound: s̄, the largest |σ| on it [m].
        fast_row: (β, γ) of its face ``|Δ_m2 + β Δ_m1| ≤ γ`` (the compliant model's fast
            mode, eq. D6); (0, inf) if the compliant model is underdamped.
        recommended_threshold: the largest θ whose certified x̄ is ≤ L [m]; NaN if none.
        recommended_phi: 1 − recommended_threshold / L.
        assumptions: the assumptions the bound rests on, one sentence each.
    """

    feasible: bool
    reason: str
    velocity_gain: float
    x_star: float
    threshold: float
    limit: float
    f_max: float
    dt: float
    stiff_poles: tuple[float, float]
    overshoot: float
    discrete_margin: float
    position_bound: float
    sigma_bound: float
    fast_row: tuple[float, float]
    recommended_threshold: float
    recommended_phi: float
    assumptions: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        """The fields as plain Python values (tuples as lists), e.g. for JSON."""
        out = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}


ASSUMPTIONS = (
    "unit virtual mass, B = [0, 1]ᵀ: each model is ẍ = −K_i x − D_i v + r",
    "the human force is bounded, |r| ≤ F_max, and held over each step",
    "the stiff model is overdamped or critically damped, D_2² ≥ 4 K_2 (real poles λ_s ≥ λ_f)",
    "its static deflection under F_max is inside the limit, x* = F_max / K_2 ≤ L",
    "the threshold is inside the limit, θ = (1 − φ) L ≤ L (θ ≤ x* makes the stiff cell's "
    "entry point lie in its invariant half-plane, eq. C4)",
    "the state starts in the certified set (eq. C5 in continuous time, eq. D6 sampled)",
    "sampled loop: the region is read from Δ_m at the start of a step and held; one classic "
    "RK4 step per dt, with dt·|λ_f| < 1.5961 (eq. D4)",
)


def rk4_map(A: NDArray[np.float64], dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One RK4 step of ``ż = A z + B r`` (r held) as the affine map ``z' = R z + g r`` (eq. D1).

    Returns ``R = I + M + M²/2 + M³/6 + M⁴/24`` and ``g = dt T B`` with
    ``T = I + M/2 + M²/6 + M³/24``, M = dt A, B = [0, 1]ᵀ.
    """
    M = dt * np.asarray(A, dtype=np.float64)
    eye = np.eye(2)
    M2 = M @ M
    M3 = M2 @ M
    R = eye + M + M2 / 2.0 + M3 / 6.0 + (M3 @ M) / 24.0
    T = eye + M / 2.0 + M2 / 6.0 + M3 / 24.0
    return R, dt * T @ np.array([0.0, 1.0])


def _real_poles(K: float, D: float) -> tuple[float, float] | None:
    """(λ_s, λ_f) of s² + D s + K, λ_s ≥ λ_f, or None if they are complex (eq. C1)."""
    disc = D * D - 4.0 * K
    if disc < 0.0:
        return None
    root = math.sqrt(disc)
    lam_f = -0.5 * (D + root)
    return K / lam_f, lam_f  # λ_s = K/λ_f: no cancellation when D² ≫ 4K


def _vertices(G: NDArray[np.float64], g: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vertices of the bounded 2-D polytope ``{z : G z ≤ g}`` (pairwise line intersections).

    All pairs at once: numpy's det and solve act on a stack matrix by matrix with the same LAPACK
    calls as on one, so the vertices are bit for bit those of the pair-by-pair loop it replaced
    (tests/test_certificate.py holds it to that loop), at a third of the cost."""
    I, J = np.triu_indices(G.shape[0], 1)
    M = np.stack([G[I], G[J]], axis=1)  # (pairs, 2, 2): the two faces of each pair
    regular = np.abs(np.linalg.det(M)) >= 1e-14 * np.abs(M).max(axis=(1, 2)) ** 2
    if not regular.any():
        return np.empty((0, 2))
    rhs = np.stack([g[I[regular]], g[J[regular]]], axis=1)
    z = np.linalg.solve(M[regular], rhs[..., None])[..., 0]
    points = z[np.all(z @ G.T <= g + _TOL_VERTEX * (1.0 + np.abs(g)), axis=1)]
    if not len(points):
        return np.empty((0, 2))
    P = np.unique(np.round(points, 15), axis=0)
    centre = P.mean(axis=0)
    order = np.argsort(np.arctan2(P[:, 1] - centre[1], P[:, 0] - centre[0]))
    return np.asarray(P[order], dtype=np.float64)


def _rows(c: float, beta: float) -> NDArray[np.float64]:
    """The faces of eq. D6 in the order (σ, σ, x, x, fast, fast)."""
    return np.array([[1.0, c], [-1.0, -c], [1.0, 0.0], [-1.0, 0.0], [beta, 1.0], [-beta, -1.0]])


def _certify(c: float, beta: float, gamma: float, theta: float, x_star: float, f_max: float,
             maps: list[tuple[NDArray[np.float64], NDArray[np.float64]]]
             ) -> tuple[float, float, float, float] | None:
    """Grow (s̄, x̄, γ) until the sampled map leaves the polytope of eq. D6 invariant.

    Returns (s̄, x̄, γ, δ) or None when the bounds keep growing. ``maps`` is
    [compliant, stiff], each (R, g) of eq. D1.
    """
    G = _rows(c, beta)
    s_bar = x_bar = max(theta, x_star)
    delta = 0.0
    cells = [  # (extra rows, their bounds, model): the compliant cell and the two stiff cells' closures
        (np.array([[1.0, c], [-1.0, -c]]), np.array([theta, theta]), 0),
        (np.array([[-1.0, -c]]), np.array([-theta]), 1),
        (np.array([[1.0, c]]), np.array([-theta]), 1),
    ]
    for _ in range(_MAX_ROUNDS):
        bounds = np.array([s_bar, s_bar, x_bar, x_bar, gamma, gamma])
        images = []
        for extra, ebound, model in cells:
            V = _vertices(np.vstack([G, extra]), np.concatenate([bounds, ebound]))
            R, gvec = maps[model]
            for r in (-f_max, f_max):
                img = V @ R.T + r * gvec
                images.append(img)
                if model == 0 and len(img):
                    delta = max(delta, float(np.max(np.abs(img @ G[0]))) - theta)
        Z = np.vstack(images)
        reach = np.abs(Z @ G[[0, 2, 4]].T).max(axis=0)
        grown = reach > np.array([s_bar, x_bar, gamma]) * (1.0 + _TOL_VERTEX)
        s_bar, x_bar, gamma = (max(a, float(b)) for a, b in zip((s_bar, x_bar, gamma), reach, strict=True))
        # the stiff map keeps x ≤ s̄ once σ ≤ s̄ and s̄ ≥ x* (eq. D4): x̄ need never be below s̄
        x_bar = max(x_bar, s_bar)
        if not grown.any():
            return s_bar, x_bar, gamma, delta
    return None


def _check(name: str, value: float, low: float = 0.0, *, allow_equal: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(name, value, "must be a finite number")
    if value < low or (value == low and not allow_equal):
        raise ConfigError(name, value, f"must be {'>=' if allow_equal else '>'} {low:g}")
    return float(value)


def derive_partition(K2: float, D2: float, L: float, phi: float, f_max: float, dt: float, *,
                     K1: float = 5.0, D1: float = 9.0) -> PartitionCertificate:
    """The velocity gain from F_max and the certificate of the sampled loop (docs/safety.md).

    Parameters
    ----------
    K2, D2 : float
        Stiffness [N/m] and damping [N s/m] of the stiff model (unit mass).
    L : float
        Safety limit [m].
    phi : float
        Switching margin, θ = (1 − φ) L, in [0, 1).
    f_max : float
        Bound of the human force |r| [N].
    dt : float
        Step [s] of the sampled loop (region held, one RK4 step).
    K1, D1 : float
        The compliant model (the paper's 5 N/m, 9 N s/m by default); only the sampled
        certificate (eqs. D5, D6) depends on it.

    Returns
    -------
    PartitionCertificate
        ``velocity_gain = 1/|λ_f|`` (eq. C3), ``x_star = F_max/K_2`` (eq. C2), the one-step
        overshoot δ(dt) (eq. D5), the certified position bound x̄ (eq. D6) and the largest
        threshold it allows. Infeasible configurations are returned with the reason, not raised.

    Raises
    ------
    ConfigError
        A parameter outside its domain (non-finite, non-positive, φ outside [0, 1)).
    """
    K2, D2, L, f_max, dt = (_check(n, v) for n, v in
                            (("K2", K2), ("D2", D2), ("L", L), ("f_max", f_max), ("dt", dt)))
    K1, D1 = _check("K1", K1), _check("D1", D1)
    phi = _check("phi", phi, allow_equal=True)
    if phi >= 1.0:
        raise ConfigError("phi", phi, "must be < 1 (θ = (1 − φ) L > 0)")
    theta, x_star = (1.0 - phi) * L, f_max / K2
    nan = float("nan")
    base: dict[str, Any] = dict(x_star=x_star, threshold=theta, limit=L, f_max=f_max, dt=dt,
                                assumptions=ASSUMPTIONS)
    empty: dict[str, Any] = dict(overshoot=nan, discrete_margin=nan, position_bound=nan, sigma_bound=nan,
                                 fast_row=(nan, nan), recommended_threshold=nan, recommended_phi=nan)
    poles = _real_poles(K2, D2)
    if poles is None:
        return PartitionCertificate(
            feasible=False, velocity_gain=nan, stiff_poles=(nan, nan), **base, **empty,
            reason=f"the stiff model is underdamped (D2² = {D2 * D2:.4g} < 4 K2 = {4 * K2:.4g}): it has "
                   "no real left eigenvector, so no surface σ = x + c v is invariant for every "
                   "velocity (eq. C7)")
    lam_s, lam_f = poles
    c = -1.0 / lam_f
    head: dict[str, Any] = dict(velocity_gain=c, stiff_poles=(lam_s, lam_f), **base)
    if x_star > L:
        return PartitionCertificate(
            feasible=False, **head, **empty,
            reason=f"F_max/K2 = {x_star:.6g} m > L = {L:.6g} m: under a constant F_max the stiff "
                   "model itself settles beyond the limit; no partition of these two models "
                   f"can help (need K2 >= F_max/L = {f_max / L:.6g} N/m)")
    if dt * -lam_f >= RK4_MONOTONE_LIMIT:
        return PartitionCertificate(
            feasible=False, **head, **empty,
            reason=f"dt·|λ_f| = {dt * -lam_f:.4g} >= {RK4_MONOTONE_LIMIT}: RK4's R(μ) is not "
                   "monotone there, so eq. D4 does not hold; use a smaller dt")
    comp = _real_poles(K1, D1)
    # the compliant model's fast mode: ℓ = v + |λ_1s| x obeys ℓ̇ = λ_1f ℓ + r (eq. D6)
    beta, gamma = (0.0, math.inf) if comp is None else (-comp[0], -f_max / comp[1])
    A1 = np.array([[0.0, 1.0], [-K1, -D1]])
    A2 = np.array([[0.0, 1.0], [-K2, -D2]])
    maps = [rk4_map(A1, dt), rk4_map(A2, dt)]
    if not math.isfinite(gamma):  # keep the polytope bounded by σ and x only
        gamma = 4.0 * max(L, x_star) / c + f_max * dt
        beta = 0.0

    found = _certify(c, beta, gamma, theta, x_star, f_max, maps)
    if found is None:
        return PartitionCertificate(
            feasible=False, **head, **empty,
            reason="no invariant polytope of the form of eq. D6 was found for the sampled loop")
    s_bar, x_bar, gamma_c, delta = found
    tol = _TOL_VERTEX * L
    best = _largest_threshold(K2, D2, L, f_max, dt, K1, D1)
    feasible = x_bar <= L + tol
    margin = x_star - (theta + delta)
    if feasible:
        why = (f"certified: |Δ_m1| ≤ {x_bar:.9g} m ≤ L for dt = {dt:g} s (one-step overshoot "
               f"δ = {delta * 1e3:.4g} mm, θ + δ − x* = {-margin * 1e3:.4g} mm)")
        if theta > x_star:
            why += "; θ > x*: the bound is θ + δ, not x* (eq. C6)"
    else:
        why = (f"sampled loop: the certified bound |Δ_m1| ≤ {x_bar:.9g} m exceeds L = {L:g} m; the "
               f"one-step overshoot δ = {delta * 1e3:.4g} mm is more than x* − θ = "
               f"{(x_star - theta) * 1e3:.4g} mm (eq. D5); use φ >= {1.0 - best / L:.4g}")
    return PartitionCertificate(
        feasible=feasible, reason=why, **head, overshoot=delta, discrete_margin=margin,
        position_bound=x_bar, sigma_bound=s_bar, fast_row=(beta, gamma_c),
        recommended_threshold=best, recommended_phi=1.0 - best / L if math.isfinite(best) else nan)


@functools.lru_cache(maxsize=1024)
def _largest_threshold(K2: float, D2: float, L: float, f_max: float, dt: float, K1: float, D1: float) -> float:
    """The largest θ in [0, L] (bisection to 2⁻⁴⁰ L) whose certified x̄ is ≤ L; NaN if not even θ = 0.

    It does not depend on φ, and it is 41 of the 42 vertex checks of :func:`derive_partition`: kept once
    per set of its inputs, so that a sweep of φ pays one check per value (the caller has already returned
    for the models, limits and steps this is not defined for)."""
    lam_f = _real_poles(K2, D2)[1]  # type: ignore[index]
    c = -1.0 / lam_f
    x_star = f_max / K2
    comp = _real_poles(K1, D1)
    beta, gamma = (0.0, math.inf) if comp is None else (-comp[0], -f_max / comp[1])
    A1 = np.array([[0.0, 1.0], [-K1, -D1]])
    A2 = np.array([[0.0, 1.0], [-K2, -D2]])
    maps = [rk4_map(A1, dt), rk4_map(A2, dt)]
    if not math.isfinite(gamma):
        gamma = 4.0 * max(L, x_star) / c + f_max * dt
        beta = 0.0

    def certify(th: float) -> tuple[float, float, float, float] | None:
        return _certify(c, beta, gamma, th, x_star, f_max, maps)

    tol = _TOL_VERTEX * L
    lo, hi = 0.0, L
    best = math.nan
    if (first := certify(lo)) is not None and first[1] <= L + tol:
        best = lo
        for _ in range(_BISECT):
            mid = 0.5 * (lo + hi)
            got = certify(mid)
            if got is not None and got[1] <= L + tol:
                lo = best = mid
            else:
                hi = mid
    return best


def invariant_set_polygon(cert: PartitionCertificate, v_span: float) -> NDArray[np.float64]:
    """Vertices (Δ_m1, Δ_m2), counter-clockwise, of the certified set clipped to |Δ_m2| ≤ v_span.

    The set is the polytope of eq. D6, ``{|σ| ≤ s̄, |Δ_m1| ≤ x̄, |Δ_m2 + β Δ_m1| ≤ γ}``; for an
    infeasible certificate without a polytope (NaN bounds) it is the continuous-time set of
    eq. C5, ``{|σ| ≤ x*, |Δ_m1| ≤ x*}``, or empty if there is no surface at all.

    Raises
    ------
    ConfigError
        ``v_span`` not finite and positive.
    """
    v_span = _check("v_span", v_span)
    c = cert.velocity_gain
    if not math.isfinite(c):
        return np.empty((0, 2))
    if math.isfinite(cert.position_bound):
        beta, gamma = cert.fast_row
        G = _rows(c, beta)
        g = np.array([cert.sigma_bound, cert.sigma_bound, cert.position_bound, cert.position_bound,
                      gamma, gamma])
    else:
        G = _rows(c, 0.0)[:4]
        g = np.full(4, cert.x_star)
    G = np.vstack([G, [[0.0, 1.0], [0.0, -1.0]]])
    return _vertices(G, np.concatenate([g, [v_span, v_span]]))
