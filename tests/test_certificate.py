"""The velocity-aware partition and its certificate (smrac.certify.partition, docs/safety.md eqs. C1–C7, D1–D7).

Oracles: a vectorised stage-by-stage RK4 of the switched reference model, checked
against smrac.mrac.admittance_rk4 itself; brute force from the boundary and the
inside of the certified set under held, square-wave, random bang-bang and
band-limited forces at dt = 1 ms and 2 ms; the closed-form poles of the stiff model.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from smrac.certify.partition import PartitionCertificate, derive_partition, invariant_set_polygon, rk4_map
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.mrac import admittance_rk4
from smrac.system import build

#: Rounding: a few thousand RK4 steps of O(1) states in float64 (each ~1e-16, and the
#: models contract), far below any overshoot this file measures (≥ 0.1 mm).
_TOL_FLOAT = 1e-12
#: One RK4 step written two ways (stages against the matrix polynomial of eq. D1).
_TOL_STEP = 1e-13
_SEED = 11
_K1, _D1, _K2, _D2 = 5.0, 9.0, 20.0, 25.0  # the paper's compliant and stiff models
_L, _F_MAX, _PHI = 1.0, 20.0, 0.002
_MODELS = np.array([[[0.0, 1.0], [-_K1, -_D1]], [[0.0, 1.0], [-_K2, -_D2]]])


def _rhs(A: np.ndarray, x: np.ndarray, v: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Δ̇_m = A_mi Δ_m + B r with A_mi chosen per element: A is (n, 2, 2)."""
    return A[:, 0, 0] * x + A[:, 0, 1] * v, A[:, 1, 0] * x + A[:, 1, 1] * v + r


def _rk4(x: np.ndarray, v: np.ndarray, r: np.ndarray, theta: float, c: float,
         h: float) -> tuple[np.ndarray, np.ndarray]:
    """One step of the switched reference model as smrac.mrac runs it (region held, RK4 stages)."""
    A = _MODELS[np.where(np.abs(x + c * v) <= theta, 0, 1)]
    a1, a2 = _rhs(A, x, v, r)
    b1, b2 = _rhs(A, x + 0.5 * h * a1, v + 0.5 * h * a2, r)
    c1, c2 = _rhs(A, x + 0.5 * h * b1, v + 0.5 * h * b2, r)
    e1, e2 = _rhs(A, x + h * c1, v + h * c2, r)
    w = h / 6.0
    return x + w * (a1 + 2.0 * b1 + 2.0 * c1 + e1), v + w * (a2 + 2.0 * b2 + 2.0 * c2 + e2)


def _run(x0: np.ndarray, v0: np.ndarray, forces: np.ndarray, theta: float, c: float,
         h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step every (x0, v0) under its force row of ``forces`` (n, steps).

    Returns max |x|, max |σ| and max |v + β x| per trajectory after the start (steps 1, 2, …),
    β = the paper's compliant slow pole.
    """
    beta = derive_partition(_K2, _D2, _L, _PHI, _F_MAX, h).fast_row[0]
    x, v = x0.copy(), v0.copy()
    mx, ms, ml = np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)
    for k in range(forces.shape[1]):
        x, v = _rk4(x, v, forces[:, k], theta, c, h)
        np.maximum(mx, np.abs(x), out=mx)
        np.maximum(ms, np.abs(x + c * v), out=ms)
        np.maximum(ml, np.abs(v + beta * x), out=ml)
    return mx, ms, ml


def _force_family(n_steps: int, h: float, rng: np.random.Generator) -> np.ndarray:
    """The inputs of the brute force, |r| ≤ F_max: held, square waves, bang-bang, band-limited noise."""
    t = np.arange(n_steps) * h
    rows = [np.full(n_steps, _F_MAX), np.full(n_steps, -_F_MAX)]
    for period in (0.05, 0.21, 0.8, 2.0):
        rows.append(_F_MAX * np.where(np.sin(2.0 * np.pi * t / period) >= 0.0, 1.0, -1.0))
    for p_switch in (0.002, 0.02, 0.3):  # seeded random bang-bang: flips with this chance per step
        flips = rng.random(n_steps) < p_switch
        rows.append(_F_MAX * np.where(np.cumsum(flips) % 2 == 0, 1.0, -1.0) * rng.choice([-1.0, 1.0]))
    for cutoff in (0.5, 3.0, 20.0):  # white noise through a first-order low-pass [Hz], then clipped
        a = math.exp(-2.0 * math.pi * cutoff * h)
        white, y, out = rng.normal(size=n_steps), 0.0, np.empty(n_steps)
        for k in range(n_steps):
            y = a * y + (1.0 - a) * white[k]
            out[k] = y
        rows.append(np.clip(3.0 * _F_MAX * out / np.abs(out).max(), -_F_MAX, _F_MAX))
    return np.array(rows)


def _starts(cert: PartitionCertificate, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """States on the boundary of the certified set (vertices and edge points) and inside it."""
    poly = invariant_set_polygon(cert, v_span=1e3)
    edges = [poly[k] + s * (poly[(k + 1) % len(poly)] - poly[k])
             for k in range(len(poly)) for s in np.linspace(0.0, 1.0, 15, endpoint=False)]
    lam = rng.dirichlet(np.ones(len(poly)), size=60)  # random convex combinations: inside
    inside = lam @ poly
    # the worst phase found by hand: at rest at the lower wall, then pushed up (docs/safety.md, D5)
    rest = np.column_stack([np.linspace(-cert.x_star, -0.98 * cert.x_star, 40), np.zeros(40)])
    pts = np.vstack([np.array(edges), inside, rest, [[0.0, 0.0]]])
    return pts[:, 0], pts[:, 1]


def _brute_force(cert: PartitionCertificate, h: float, duration: float,
                 starts: PartitionCertificate | None = None) -> tuple[float, float, float]:
    """Largest |x|, |σ|, |v + β x| after the start, from the set of ``starts`` (default: ``cert``)."""
    rng = np.random.default_rng(_SEED)
    x0, v0 = _starts(cert if starts is None else starts, rng)
    forces = _force_family(round(duration / h), h, rng)
    n_s, n_f = len(x0), len(forces)
    mx, ms, ml = _run(np.repeat(x0, n_f), np.repeat(v0, n_f), np.tile(forces, (n_s, 1)),
                      cert.threshold, cert.velocity_gain, h)
    return float(mx.max()), float(ms.max()), float(ml.max())


# --- the step the tests simulate is the code's step -----------------------------------------


def test_the_vectorised_step_is_admittance_rk4() -> None:
    m = build(SimConfig()).model
    rng = np.random.default_rng(_SEED)
    states = rng.uniform(-2.0, 2.0, size=(100, 2))
    forces = rng.uniform(-_F_MAX, _F_MAX, size=100)
    for i, theta in ((0, 1e9), (1, -1.0)):  # a threshold that forces model i everywhere
        x, v = _rk4(states[:, 0], states[:, 1], forces, theta, 0.0, m.dt)
        for k in range(100):
            ref = admittance_rk4(m, i, float(forces[k]), states[k, 0], states[k, 1], 0.0, 0.0, 0.0, 0.0)
            assert x[k] == pytest.approx(ref[0], rel=_TOL_STEP, abs=_TOL_STEP)
            assert v[k] == pytest.approx(ref[1], rel=_TOL_STEP, abs=_TOL_STEP)


@pytest.mark.parametrize("i", [0, 1])
def test_rk4_map_is_the_rk4_step(i: int) -> None:
    """Eq. D1: RK4 of ż = Az + Br with r held is z' = R(hA) z + h T(hA) B r."""
    h = 0.002
    R, g = rk4_map(_MODELS[i], h)
    rng = np.random.default_rng(_SEED)
    z, r = rng.normal(size=(50, 2)), rng.uniform(-_F_MAX, _F_MAX, size=50)
    x, v = _rk4(z[:, 0], z[:, 1], r, 1e9 if i == 0 else -1.0, 0.0, h)
    np.testing.assert_allclose(np.column_stack([x, v]), z @ R.T + r[:, None] * g, rtol=0, atol=_TOL_STEP)


# --- the paper's numbers ----------------------------------------------------------------------


def test_the_velocity_gain_is_one_over_the_fast_pole() -> None:
    cert = derive_partition(_K2, _D2, _L, _PHI, _F_MAX, 0.001)
    lam_s, lam_f = cert.stiff_poles
    assert lam_f == pytest.approx((-25.0 - math.sqrt(545.0)) / 2.0, rel=1e-15)
    assert lam_s == pytest.approx((-25.0 + math.sqrt(545.0)) / 2.0, rel=1e-13)
    assert cert.velocity_gain == pytest.approx(1.0 / 24.17261752992875, rel=1e-14)
    assert cert.velocity_gain == pytest.approx(0.0414, abs=1e-4)
    assert (cert.x_star, cert.threshold) == (1.0, pytest.approx(0.998))
    # eq. C3: the surface is the stiff model's slow eigen-coordinate, 1 − c D2 + c² K2 = 0
    c = cert.velocity_gain
    assert 1.0 - c * _D2 + c * c * _K2 == pytest.approx(0.0, abs=1e-14)


def test_the_papers_margin_suffices_at_1_ms_but_not_at_2_ms() -> None:
    one = derive_partition(_K2, _D2, _L, _PHI, _F_MAX, 0.001)
    two = derive_partition(_K2, _D2, _L, _PHI, _F_MAX, 0.002)
    assert one.feasible and one.position_bound <= _L
    assert one.overshoot == pytest.approx(1.785e-3, abs=2e-6)  # eq. D5
    assert one.discrete_margin == pytest.approx(0.215e-3, abs=2e-6)
    assert not two.feasible and two.discrete_margin < 0.0
    assert two.overshoot == pytest.approx(3.570e-3, abs=4e-6)
    assert "use φ >=" in two.reason
    assert two.recommended_phi == pytest.approx(3.571e-3, abs=2e-6)
    assert one.recommended_phi == pytest.approx(1.785e-3, abs=2e-6)
    assert derive_partition(_K2, _D2, _L, two.recommended_phi + 1e-6, _F_MAX, 0.002).feasible


def test_the_overshoot_is_first_order_in_dt() -> None:
    """δ(dt) ≈ dt · max σ̇ on the compliant cell's edge (eq. D5): it halves with dt."""
    d = [derive_partition(_K2, _D2, _L, 0.01, _F_MAX, h).overshoot for h in (0.002, 0.001, 0.0005)]
    assert d[0] / d[1] == pytest.approx(2.0, rel=5e-3)
    assert d[1] / d[2] == pytest.approx(2.0, rel=5e-3)


# --- brute force against the claim ---------------------------------------------------------


@pytest.mark.parametrize("h", [0.001, 0.002])
def test_brute_force_stays_inside_the_certified_set(h: float) -> None:
    phi = _PHI if h == 0.001 else 0.004  # the paper's margin at 1 ms; the recommended one at 2 ms
    cert = derive_partition(_K2, _D2, _L, phi, _F_MAX, h)
    assert cert.feasible, cert.reason
    mx, ms, ml = _brute_force(cert, h, duration=3.0)
    assert mx <= _L + _TOL_FLOAT, f"max |Δ_m1| = {mx!r}"
    assert ms <= cert.sigma_bound + _TOL_FLOAT
    assert ml <= cert.fast_row[1] + _TOL_FLOAT
    assert mx >= _L - 1e-3  # the walls are really reached: the test is not vacuous


def test_brute_force_at_2_ms_breaks_the_papers_margin_within_the_certified_bound() -> None:
    """From states of the continuous-time set (inside ±L, eq. C5), 2 ms steps pass L: eq. D5 is real."""
    cert = derive_partition(_K2, _D2, _L, _PHI, _F_MAX, 0.002)
    inside_l = derive_partition(_K2, _D2, _L, _PHI, _F_MAX, 0.001)  # its set lies in |x|, |σ| ≤ L
    mx, ms, _ = _brute_force(cert, 0.002, duration=3.0, starts=inside_l)
    assert _L + 1e-3 < mx <= cert.position_bound + _TOL_FLOAT  # 1.2 mm past L, certified ≤ 1.57 mm
    assert _L + 1e-3 < ms <= cert.sigma_bound + _TOL_FLOAT


def test_the_stiff_rk4_step_keeps_its_invariant_half_planes() -> None:
    """Eq. D4: {σ ≤ x*, x ≤ x*} is invariant for the stiff RK4 map under any r ≤ F_max."""
    cert = derive_partition(_K2, _D2, _L, _PHI, _F_MAX, 0.002)
    c, xs = cert.velocity_gain, cert.x_star
    R, g = rk4_map(_MODELS[1], 0.002)
    rng = np.random.default_rng(_SEED)
    x = xs - rng.exponential(0.3, size=20000) * rng.integers(0, 2, size=20000)  # half on x = x*
    s = xs - rng.exponential(0.3, size=20000) * rng.integers(0, 2, size=20000)  # half on σ = x*
    v = (s - x) / c
    r = rng.uniform(-5 * _F_MAX, _F_MAX, size=20000)
    z = np.column_stack([x, v]) @ R.T + r[:, None] * g
    assert (z[:, 0] + c * z[:, 1]).max() <= xs + _TOL_FLOAT
    assert z[:, 0].max() <= xs + _TOL_FLOAT


def test_without_the_velocity_term_a_constant_20_n_passes_the_limit() -> None:
    """c = 0 (the paper's surface): the reference model reaches 1.0635 m under 20 N held."""
    h = 0.001
    one = np.zeros(1)
    mx, _, _ = _run(one, one, np.full((1, 4000), _F_MAX), (1.0 - _PHI) * _L, 0.0, h)
    assert mx[0] == pytest.approx(1.0635, abs=1e-4)  # `smrac run --scenario constant --force 20 0`: 1.0635
    assert mx[0] > _L


# --- when there is no such surface ----------------------------------------------------------


@pytest.mark.parametrize(("K2", "D2", "dt", "words"), [
    (20.0, 5.0, 0.001, "underdamped"),
    (10.0, 25.0, 0.001, "F_max/K2 = 2 m > L"),
    (20.0, 25.0, 0.07, "dt·|λ_f|"),
])
def test_infeasible_cases_say_why(K2: float, D2: float, dt: float, words: str) -> None:
    cert = derive_partition(K2, D2, _L, _PHI, _F_MAX, dt)
    assert not cert.feasible
    assert words in cert.reason
    assert cert.assumptions and all(isinstance(a, str) for a in cert.assumptions)


def test_a_threshold_beyond_x_star_is_bounded_by_the_threshold() -> None:
    """θ > x* (K2 = 40): not the brief's entry argument, but eq. C6 still bounds |x| by θ + δ ≤ L."""
    cert = derive_partition(40.0, 25.0, _L, 0.01, _F_MAX, 0.001)
    assert cert.threshold > cert.x_star
    assert cert.feasible and "θ > x*" in cert.reason
    assert cert.threshold < cert.position_bound <= _L


@pytest.mark.parametrize(("field", "kwargs"), [
    ("K2", {"K2": -1.0}), ("D2", {"D2": math.nan}), ("L", {"L": 0.0}), ("phi", {"phi": 1.0}),
    ("phi", {"phi": -0.1}), ("f_max", {"f_max": math.inf}), ("dt", {"dt": 0.0}), ("K1", {"K1": True}),
])
def test_bad_input_raises_config_error(field: str, kwargs: dict[str, float]) -> None:
    args: dict[str, float] = dict(K2=_K2, D2=_D2, L=_L, phi=_PHI, f_max=_F_MAX, dt=0.001)
    args.update(kwargs)
    with pytest.raises(ConfigError) as err:
        derive_partition(**args)
    assert err.value.field == field


def test_as_dict_is_plain_data_and_the_polygon_is_the_set() -> None:
    cert = derive_partition(_K2, _D2, _L, _PHI, _F_MAX, 0.001)
    data = json.loads(json.dumps(cert.as_dict()))
    assert data["velocity_gain"] == cert.velocity_gain and data["feasible"] is True
    poly = invariant_set_polygon(cert, v_span=1.0)
    c, (beta, gamma) = cert.velocity_gain, cert.fast_row
    assert len(poly) >= 4
    assert np.all(np.abs(poly[:, 0] + c * poly[:, 1]) <= cert.sigma_bound + _TOL_FLOAT)
    assert np.all(np.abs(poly[:, 0]) <= cert.position_bound + _TOL_FLOAT)
    assert np.all(np.abs(poly[:, 1] + beta * poly[:, 0]) <= gamma + _TOL_FLOAT)
    assert np.abs(poly[:, 1]).max() == pytest.approx(1.0)
    with pytest.raises(ConfigError):
        invariant_set_polygon(cert, v_span=-1.0)
    assert invariant_set_polygon(derive_partition(20.0, 5.0, _L, _PHI, _F_MAX, 0.001), 1.0).shape == (0, 2)
