"""The switched PWA reference model (eqs. `delm`, `partition`, `indi`): partitions, region choice, Δ_m.

Oracles: the closed-form partition |Δ_m1 + c Δ_m2| ≤ (1−φ)L, the RK4 update of a
linear system written as a matrix polynomial, the exact zero-order-hold
discretisation (expm), and an event-located solve_ivp of the continuous-time
switched system.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from smrac.config import PAPER_MODELS, SimConfig
from smrac.errors import ConfigError
from smrac.reference import Cell, Partition, region_of
from smrac.sim import RunResult, run
from smrac.system import build

_TOL_STEP = 1e-13  # one RK4 step of a linear system, two float64 evaluations of the same polynomial
_TOL_ZOH = 1e-9  # RK4's local error against the exact step, ≈ (h|λ|)⁵/5! = 7e-11 for |λ| = 24.2
_TOL_IVP = 1e-11  # solve_ivp rtol = atol
_SEED = 5
_A_M = [np.array(A) for A in PAPER_MODELS]
_B = np.array([0.0, 1.0])


def _region_closed_form(dm1: np.ndarray, dm2: np.ndarray, threshold: float, c: float) -> np.ndarray:
    """κ of eq. `indi` for the symmetric partition, as the model number 1 (compliant) or 2 (stiff)."""
    return np.where(np.abs(dm1 + c * dm2) <= threshold, 1, 2)


@pytest.mark.parametrize("c", [0.0, 0.3])
def test_region_of_matches_the_closed_form_partition(c: float) -> None:
    b = 0.998
    H, strict, start, model = Partition.symmetric(b, c).arrays()
    rng = np.random.default_rng(_SEED)
    points = list(rng.uniform(-2.0, 2.0, size=(400, 2)))
    # exact boundary points (|s| = b belongs to the compliant region) and just outside them
    for s in (b, -b, np.nextafter(b, 2.0), -np.nextafter(b, 2.0)):
        points.append(np.array([s, 0.0]))
    for p in points:
        expected = _region_closed_form(np.array(p[0]), np.array(p[1]), b, c) - 1
        assert region_of(H, strict, start, model, float(p[0]), float(p[1])) == expected


def _cell(rows: tuple[tuple[float, float, float], ...], strict: tuple[bool, ...], model: int) -> Cell:
    return Cell(rows=rows, strict=strict, model=model)


def test_overlapping_cells_are_rejected() -> None:
    """Δ_m1 ≤ 1 (model 0) and Δ_m1 ≥ 0 (model 1) share the strip 0 ≤ Δ_m1 ≤ 1."""
    first = _cell(((1.0, 0.0, -1.0),), (False,), 0)
    second = _cell(((-1.0, 0.0, 0.0),), (False,), 1)
    partition = Partition(cells=(first, second))
    pattern = r"^partition = 'cells 0 and 1': overlap, e\.g\. at Δ_m = \((\S+), (\S+)\)$"
    with pytest.raises(ConfigError, match=pattern) as info:
        build(SimConfig(partition=partition))
    match = re.match(pattern, str(info.value))
    assert match is not None
    p = np.array([float(match.group(1)), float(match.group(2))])
    assert np.all(np.isfinite(p))
    for cell in (first, second):  # the witness really lies in both cells
        assert all(h[0] * p[0] + h[1] * p[1] + h[2] <= 1e-9 for h in cell.rows)


def test_a_boundary_shared_by_two_non_strict_cells_is_an_overlap() -> None:
    """Δ_m1 ≤ 0 and Δ_m1 ≥ 0: the line Δ_m1 = 0 would belong to both models."""
    partition = Partition(cells=(_cell(((1.0, 0.0, 0.0),), (False,), 0),
                                 _cell(((-1.0, 0.0, 0.0),), (False,), 1)))
    with pytest.raises(ConfigError, match=r"^partition = 'cells 0 and 1': overlap"):
        partition.check(2, scale=1.0)


def test_cells_that_only_touch_are_accepted() -> None:
    """Δ_m1 ≤ 0 and Δ_m1 > 0 partition the plane; so does the paper's symmetric partition."""
    halves = Partition(cells=(_cell(((1.0, 0.0, 0.0),), (False,), 0),
                              _cell(((-1.0, 0.0, 0.0),), (True,), 1)))
    halves.check(2, scale=1.0)  # raises ConfigError on an overlap or a gap
    Partition.symmetric(0.998, 0.3).check(2, scale=1.0)
    # The shared boundary belongs to the non-strict side only.
    assert region_of(*halves.arrays(), 0.0, 5.0) == 0
    assert region_of(*halves.arrays(), 1e-12, 5.0) == 1


def test_a_gap_between_cells_is_rejected() -> None:
    """Δ_m1 < 0 and Δ_m1 > 0 leave the line Δ_m1 = 0 uncovered; the first grid point on it is (0, −4)."""
    partition = Partition(cells=(_cell(((1.0, 0.0, 0.0),), (True,), 0),
                                 _cell(((-1.0, 0.0, 0.0),), (True,), 1)))
    message = "partition = 'Δ_m = (0, -4)': lies in no cell: the cells must cover the plane"
    with pytest.raises(ConfigError, match=f"^{re.escape(message)}$"):
        build(SimConfig(partition=partition))


def test_a_cell_naming_a_missing_model_is_rejected() -> None:
    partition = Partition(cells=(_cell(((1.0, 0.0, 0.0),), (False,), 0),
                                 _cell(((-1.0, 0.0, 0.0),), (True,), 2)))
    message = "partition cell 1 model = 2: there are only 2 reference models"
    with pytest.raises(ConfigError, match=f"^{re.escape(message)}$"):
        build(SimConfig(partition=partition))


def test_malformed_cells_are_rejected() -> None:
    with pytest.raises(ConfigError, match=r"^partition cell rows = \(\): a cell needs at least one row$"):
        Cell(rows=(), strict=(), model=0)
    with pytest.raises(ConfigError, match=r"^partition cell strict = \(True, False\): needs one flag "
                                          r"per row \(1\)$"):
        Cell(rows=((1.0, 0.0, 0.0),), strict=(True, False), model=0)


# --- the reference model along the paper run ----------------------------------


def _axis(result: RunResult, ax: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Δ_m (n, 2), region (n,) as 1/2, force r (n,) and time (n,) of one axis from the log."""
    dm = np.column_stack([result.column(f"dm1_{ax}"), result.column(f"dm2_{ax}")])
    region = result.column(f"region_{ax}").astype(int)
    force = result.column(f"f_{ax}")
    return dm, region, force, result.column("t")


@pytest.mark.parametrize("ax", ["x", "y"])
def test_the_region_is_the_partition_of_the_logged_reference_state(
    paper_run: RunResult, ax: str
) -> None:
    dm, region, _, _ = _axis(paper_run, ax)
    threshold = paper_run.system.config.threshold
    assert np.all(np.isfinite(dm))
    np.testing.assert_array_equal(region, _region_closed_form(dm[:, 0], dm[:, 1], threshold, 0.0))
    assert set(np.unique(region)) == {1, 2}  # the run does switch


@pytest.mark.parametrize("ax", ["x", "y"])
def test_each_logged_step_of_the_reference_model_is_rk4_of_the_active_model(
    paper_run: RunResult, ax: str
) -> None:
    """Δ_m(k+1) from Δ_m(k) with A_mi of the logged region and r held (eq. `delm`, B_m = B).

    RK4 of ż = Az + b is z + h (I + hA/2 + h²A²/6 + h³A³/24)(Az + b); the exact
    zero-order-hold step is e^{Ah} z + A⁻¹(e^{Ah} − I) b.
    """
    h = paper_run.system.config.dt
    dm, region, r, _ = _axis(paper_run, ax)
    z, z_next, i, b = dm[:-1], dm[1:], region[:-1] - 1, np.outer(r[:-1], _B)
    S = np.stack([np.eye(2) + h * A / 2 + h**2 * A @ A / 6 + h**3 * A @ A @ A / 24 for A in _A_M])
    E = np.stack([expm(h * A) for A in _A_M])
    F = np.stack([np.linalg.solve(A, expm(h * A) - np.eye(2)) for A in _A_M])
    A_i = np.stack(_A_M)[i]
    rk4 = z + h * np.einsum("kij,kj->ki", S[i], np.einsum("kij,kj->ki", A_i, z) + b)
    exact = np.einsum("kij,kj->ki", E[i], z) + np.einsum("kij,kj->ki", F[i], b)
    assert np.all(np.isfinite(rk4)) and np.all(np.isfinite(exact))
    np.testing.assert_allclose(z_next, rk4, rtol=0, atol=_TOL_STEP)
    np.testing.assert_allclose(z_next, exact, rtol=0, atol=_TOL_ZOH)


def test_the_first_excursion_matches_the_continuous_time_switched_model(
    paper_run: RunResult,
) -> None:
    """Along x, Δ_m leaves Ω1 at |Δ_m1| = (1−φ)L and the stiff model stops it a little beyond.

    Oracle: solve_ivp of the compliant model up to the event Δ_m1 = (1−φ)L, then of the
    stiff model up to Δ_m2 = 0, with the paper force r = 7.5 sin 0.5t. The digital
    loop decides the region at the start of each step, so its crossing may come one
    step late: the peaks agree to within one step's motion at the crossing speed.
    """
    threshold = paper_run.system.config.threshold
    h = paper_run.system.config.dt

    def rhs(A: np.ndarray):  # type: ignore[no-untyped-def]
        return lambda t, z: A @ z + _B * 7.5 * np.sin(0.5 * t)

    def crossing(t: float, z: np.ndarray) -> float:
        return z[0] - threshold

    def stop(t: float, z: np.ndarray) -> float:
        return z[1]

    crossing.terminal, crossing.direction = True, 1  # type: ignore[attr-defined]
    stop.terminal, stop.direction = True, -1  # type: ignore[attr-defined]
    first = solve_ivp(rhs(_A_M[0]), (0.0, 10.0), [0.0, 0.0], events=crossing,
                      rtol=_TOL_IVP, atol=_TOL_IVP)
    t_cross, z_cross = first.t_events[0][0], first.y_events[0][0]
    second = solve_ivp(rhs(_A_M[1]), (t_cross, t_cross + 1.0), z_cross, events=stop,
                       rtol=_TOL_IVP, atol=_TOL_IVP)
    t_peak, peak = second.t_events[0][0], second.y_events[0][0][0]
    assert peak > threshold + 1e-3  # the overshoot is real, not a step artefact

    dm, _, _, t = _axis(paper_run, "x")
    window = (t > t_cross - 0.1) & (t < t_peak + 0.1)
    k = np.argmax(np.where(window, dm[:, 0], -np.inf))
    assert abs(t[k] - t_peak) <= 2 * h + 1e-12
    assert abs(dm[k, 0] - peak) <= z_cross[1] * h
    assert abs(t_cross - t[np.argmax(dm[:, 0] > threshold)]) <= h + 1e-12


# --- a partition with a velocity term -------------------------------------------


@pytest.fixture(scope="module")
def velocity_run() -> RunResult:
    return run(build(SimConfig(velocity_gain=0.3)))


@pytest.mark.parametrize("ax", ["x", "y"])
def test_a_velocity_aware_surface_keeps_the_reference_inside(velocity_run: RunResult, ax: str) -> None:
    """|Δ_m1 + c Δ_m2| ≤ (1−φ)L + one step's motion of s = Δ_m1 + c Δ_m2, with c = 0.3 s."""
    config = velocity_run.system.config
    dm, region, _, _ = _axis(velocity_run, ax)
    s = dm[:, 0] + config.velocity_gain * dm[:, 1]
    assert np.all(np.isfinite(s))
    np.testing.assert_array_equal(
        region, _region_closed_form(dm[:, 0], dm[:, 1], config.threshold, config.velocity_gain)
    )
    one_step = float(np.abs(np.diff(s)).max())
    assert np.abs(s).max() <= config.threshold + one_step
    assert np.abs(s).max() > config.threshold - one_step  # the surface is reached and used
    assert velocity_run.summary.switches[0 if ax == "x" else 1] > 100
