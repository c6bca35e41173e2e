"""The phase plane's data: the trail, the current state, the switching surface and the walls."""

from __future__ import annotations

import numpy as np
import pytest

from app._phase import PHASE_SERIES, phase_data
from app._plot_inputs import PlotLimits
from app._plots import switching_variable

_TOL = 1e-12  # float rounding of the line's end points


def _history(n: int = 200, seed: int = 5) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"t": np.arange(n) * 0.01, "dm1_x": rng.uniform(-1.1, 1.1, n), "dm2_x": rng.normal(0.0, 0.4, n)}


def _series(data: tuple[np.ndarray, ...], name: str) -> tuple[np.ndarray, np.ndarray]:
    x, y = data[0], data[1 + PHASE_SERIES.index(name)]
    keep = np.isfinite(y)
    return x[keep], y[keep]


@pytest.mark.parametrize("c", [0.0, 0.0414, 0.3])
def test_surface_is_the_partitions_switching_line(c: float) -> None:
    limits = PlotLimits(limit=1.0, threshold=0.998, switching_gain=c)
    h = _history()
    data = phase_data(h, "x", limits, (0.2, -0.1))
    x = data[0]
    assert np.all(np.diff(x) >= 0) and not np.isnan(x).any()  # one sorted x for every series
    for sign, name in ((+1.0, "σ = +(1−φ)L"), (-1.0, "σ = −(1−φ)L")):
        xs, ys = _series(data, name)
        assert len(xs) == 2
        np.testing.assert_allclose(xs + c * ys, sign * 0.998, rtol=0, atol=1e-8 if c == 0 else _TOL)
    # The trail is every recent state, once; the current state is one point.
    xs, ys = _series(data, "trail")
    assert sorted(zip(xs, ys, strict=True)) == sorted(zip(h["dm1_x"], h["dm2_x"], strict=True))
    xs, ys = _series(data, "now")
    assert (xs.tolist(), ys.tolist()) == ([0.2], [-0.1])
    for name, wall in (("+L", 1.0), ("−L", -1.0)):
        xs, _ = _series(data, name)
        np.testing.assert_allclose(xs, wall, atol=1e-8)


def test_a_custom_partition_draws_no_single_surface() -> None:
    limits = PlotLimits(limit=1.0, threshold=0.998, switching_gain=None)
    data = phase_data(_history(), "x", limits, (0.0, 0.0))
    for name in ("σ = +(1−φ)L", "σ = −(1−φ)L"):
        assert _series(data, name)[0].size == 0
    assert np.isnan(switching_variable(_history(), "x", limits)).all()


def test_sigma_series_is_dm1_plus_c_dm2() -> None:
    h = _history()
    sigma = switching_variable(h, "x", PlotLimits(1.0, 0.998, switching_gain=0.1))
    np.testing.assert_array_equal(sigma, h["dm1_x"] + 0.1 * h["dm2_x"])


def _edges(vertices: np.ndarray) -> set[tuple[tuple[float, float], tuple[float, float]]]:
    """The polygon's edges, each as a sorted pair of its end points."""
    pts = [tuple(map(float, v)) for v in vertices]
    return {tuple(sorted((pts[k], pts[(k + 1) % len(pts)]))) for k in range(len(pts))}


def _chain_edges(xs: np.ndarray, ys: np.ndarray) -> set[tuple[tuple[float, float], tuple[float, float]]]:
    pts = list(zip(xs.tolist(), ys.tolist(), strict=True))
    return {tuple(sorted((pts[k], pts[k + 1]))) for k in range(len(pts) - 1)}


def _certified_polygon() -> np.ndarray:
    from app._phase import certified_polygon
    from smrac.config import SimConfig
    from smrac.system import build

    plan = build(SimConfig(controller="certified")).plan
    assert plan is not None and plan.certificate is not None
    polygon = certified_polygon(plan.certificate.as_dict())
    assert polygon is not None
    return polygon


def test_certified_set_is_drawn_as_its_polygons_upper_and_lower_chains() -> None:
    polygon = _certified_polygon()
    limits = PlotLimits(limit=1.0, threshold=0.998, switching_gain=0.04137)
    data = phase_data(_history(), "x", limits, (0.2, -0.1), polygon)
    x = data[0]
    assert np.all(np.diff(x) >= 0) and not np.isnan(x).any()
    upper, lower = _series(data, "certified set, upper"), _series(data, "certified set, lower")
    # Every segment either chain draws is an edge of the polygon, and together they close it.
    drawn = _chain_edges(*upper) | _chain_edges(*lower)
    assert drawn == _edges(polygon)
    assert len(_chain_edges(*upper) & _chain_edges(*lower)) == 0
    # The chains run from the leftmost to the rightmost vertex, the upper one above the lower one.
    for xs, _ in (upper, lower):
        assert xs[0] == polygon[:, 0].min() and xs[-1] == polygon[:, 0].max()
    grid = np.linspace(polygon[:, 0].min() + 1e-6, polygon[:, 0].max() - 1e-6, 101)
    assert np.all(np.interp(grid, *upper) >= np.interp(grid, *lower))
    # The set is the certificate's: |Δ_m1| ≤ x̄ = 1 m = L here, |Δ_m2| up to the chart's edge.
    np.testing.assert_allclose([polygon[:, 0].min(), polygon[:, 0].max()], [-1.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(np.abs(polygon[:, 1]).max(), 1.5)


@pytest.mark.parametrize("clockwise", [False, True])
def test_chains_of_any_convex_polygon_cover_its_edges(clockwise: bool) -> None:
    from app._phase import polygon_chains

    angles = np.linspace(0.0, 2 * np.pi, 7)[:-1] + 0.3  # a hexagon without vertical edges
    hexagon = np.column_stack([np.cos(angles), 0.5 * np.sin(angles)])
    if clockwise:
        hexagon = hexagon[::-1]
    upper, lower = polygon_chains(hexagon)
    assert np.all(np.diff(upper[:, 0]) >= 0) and np.all(np.diff(lower[:, 0]) >= 0)
    edges = _chain_edges(upper[:, 0], upper[:, 1]) | _chain_edges(lower[:, 0], lower[:, 1])
    assert edges == _edges(hexagon)
    assert np.interp(0.0, upper[:, 0], upper[:, 1]) > np.interp(0.0, lower[:, 0], lower[:, 1])


def test_no_certified_set_without_a_feasible_certificate() -> None:
    from app._phase import certified_polygon
    from smrac.certify.partition import derive_partition

    assert certified_polygon(None) is None
    infeasible = derive_partition(20.0, 25.0, 1.0, 0.002, 30.0, 0.001)  # x* = 1.5 m > L
    assert not infeasible.feasible and certified_polygon(infeasible.as_dict()) is None
    data = phase_data(_history(), "x", PlotLimits(1.0, 0.998), (0.0, 0.0))
    for name in ("certified set, upper", "certified set, lower"):
        assert _series(data, name)[0].size == 0
