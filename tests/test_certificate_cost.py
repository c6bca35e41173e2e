"""The partition certificate made cheap for sweeps of φ (issue 15, item 11) gives the same answers.

Two things changed, each held here to what it replaced:

- ``derive_partition``'s bisection for the largest threshold does not depend on φ; it is kept once per
  set of the other inputs (``_largest_threshold``), so a new φ costs one vertex check instead of 42;
- ``_vertices`` intersects all pairs of faces at once; numpy's det and solve work on a stack matrix by
  matrix with the same LAPACK calls, so it must give the pair-by-pair loop's vertices bit for bit.

And the sweep's ``certified`` column, warm with every cache, equals a certificate computed from scratch
for each row, on seeded random samples.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from smrac import controllers
from smrac.certify import partition
from smrac.certify.partition import _TOL_VERTEX, derive_partition
from smrac.certify.verdict import certified_here
from smrac.config import SimConfig

RNG_SEED = 20261217
SAMPLES = 40  # random rows; each uncached certificate costs ~0.1 s (the bisection), so a few dozen


def _vertices_pair_by_pair(G: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The loop ``_vertices`` was before it took all pairs at once (the oracle)."""
    points = []
    n = G.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            M = G[[i, j]]
            if abs(np.linalg.det(M)) < 1e-14 * np.abs(M).max() ** 2:
                continue
            z = np.linalg.solve(M, g[[i, j]])
            if np.all(G @ z <= g + _TOL_VERTEX * (1.0 + np.abs(g))):
                points.append(z)
    if not points:
        return np.empty((0, 2))
    P = np.unique(np.round(np.array(points, dtype=np.float64), 15), axis=0)
    centre = P.mean(axis=0)
    order = np.argsort(np.arctan2(P[:, 1] - centre[1], P[:, 0] - centre[0]))
    return np.asarray(P[order], dtype=np.float64)


def _largest_threshold_inline(K2: float, D2: float, L: float, f_max: float, dt: float) -> float:
    """The bisection as derive_partition ran it inline before (K1 = 5, D1 = 9, the paper's)."""
    _, lam_f = partition._real_poles(K2, D2)  # type: ignore[misc]
    c, x_star = -1.0 / lam_f, f_max / K2
    comp = partition._real_poles(5.0, 9.0)
    assert comp is not None
    beta, gamma = -comp[0], -f_max / comp[1]
    maps = [partition.rk4_map(np.array([[0.0, 1.0], [-5.0, -9.0]]), dt),
            partition.rk4_map(np.array([[0.0, 1.0], [-K2, -D2]]), dt)]
    tol = _TOL_VERTEX * L
    lo, hi, best = 0.0, L, math.nan
    first = partition._certify(c, beta, gamma, lo, x_star, f_max, maps)
    if first is not None and first[1] <= L + tol:
        best = lo
        for _ in range(partition._BISECT):
            mid = 0.5 * (lo + hi)
            got = partition._certify(c, beta, gamma, mid, x_star, f_max, maps)
            if got is not None and got[1] <= L + tol:
                lo = best = mid
            else:
                hi = mid
    return best


def _random_inputs(rng: np.random.Generator) -> dict[str, float]:
    return {"K2": float(rng.uniform(20.0, 80.0)), "D2": float(rng.uniform(18.0, 40.0)),
            "L": float(rng.uniform(0.3, 1.5)), "phi": float(rng.uniform(0.0, 0.49)),
            "f_max": float(rng.uniform(2.0, 20.0)), "dt": float(rng.choice([0.0005, 0.001, 0.002, 0.005]))}


def test_the_batched_vertices_are_the_loops_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    batched = partition._vertices

    def spy(G: np.ndarray, g: np.ndarray) -> np.ndarray:
        seen.append((G.copy(), g.copy()))
        return batched(G, g)

    monkeypatch.setattr(partition, "_vertices", spy)
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(3):  # ~2000 polytopes each
        partition._largest_threshold.cache_clear()
        derive_partition(**_random_inputs(rng))
    assert len(seen) > 500
    for G, g in seen:
        expected = _vertices_pair_by_pair(G, g)
        got = batched(G, g)
        assert not np.isnan(got).any()
        assert got.shape == expected.shape and np.array_equal(got, expected)
    # and degenerate inputs: parallel faces only, an empty polytope
    parallel = np.array([[1.0, 0.0], [-1.0, 0.0], [2.0, 0.0]])
    assert batched(parallel, np.ones(3)).shape == (0, 2) == _vertices_pair_by_pair(parallel, np.ones(3)).shape
    square = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    assert batched(square, -np.ones(4)).shape == (0, 2)


def test_the_kept_bisection_is_the_inline_one_for_every_phi() -> None:
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(8):
        inputs = _random_inputs(rng)
        expected = _largest_threshold_inline(inputs["K2"], inputs["D2"], inputs["L"], inputs["f_max"], inputs["dt"])
        for phi in rng.uniform(0.0, 0.49, 3):
            cert = derive_partition(**{**inputs, "phi": float(phi)})
            if math.isnan(cert.position_bound):
                continue  # returned before the bisection (no polytope at θ): NaN as before
            assert cert.recommended_threshold == expected or (math.isnan(expected)
                                                              and math.isnan(cert.recommended_threshold))


def test_the_column_is_the_per_row_certificate_on_random_samples() -> None:
    """Warm caches against a from-scratch certificate of each row (every cache cleared first)."""
    rng = np.random.default_rng(RNG_SEED + 2)
    # φ at random; L and dt from sets on both sides of the verdict (each (L, dt) is one end-effector
    # certificate of ~1 s, cached as before: it does not read φ)
    rows = [SimConfig(phi=float(rng.uniform(0.0, 0.49)), limit=float(rng.choice([0.5, 1.0])),
                      dt=float(rng.choice([0.001, 0.002, 0.01]))) for _ in range(SAMPLES)]
    warm = [certified_here(row) for row in rows]
    fresh = []
    for row in rows:
        controllers._derive.cache_clear()
        partition._largest_threshold.cache_clear()
        cert = derive_partition(*_k2d2(row), row.limit, row.phi, row.f_max, row.dt)
        if not cert.feasible and math.isfinite(cert.recommended_phi) and cert.recommended_phi > row.phi:
            raised = dataclasses.replace(row, phi=cert.recommended_phi * (1.0 + controllers.PHI_SLACK))
            cert = derive_partition(*_k2d2(raised), raised.limit, raised.phi, raised.f_max, raised.dt)
        holds = cert.feasible and controllers.certified_walls(row, controllers_arm())[1].holds
        fresh.append(bool(holds))
    assert warm == fresh
    assert 0 < sum(warm) < len(warm), "the sample should hold in some rows and not in others"


def _k2d2(config: SimConfig) -> tuple[float, float]:
    return controllers._stiffness(config.models[1])


def controllers_arm():  # type: ignore[no-untyped-def]
    from smrac.arm_models import arm_geometry
    from smrac.certify.two_link import TwoLinkTracking

    return TwoLinkTracking(arm_geometry(None))
