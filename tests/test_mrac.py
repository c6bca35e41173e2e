"""MRAC of one admittance axis (eqs. `sys`, `ctrl`, `delm`, `upd`) and its Lyapunov function (eq. `lyap`).

Oracles: the equations written out in numpy (tests.support.oracles.admittance_rhs), solve_ivp of them at
rtol = atol = 1e-11, V recomputed from the logged columns, and the identity
V̇ = ½ eᵀ(A_miᵀP + PA_mi) e that the proof of Theorem 1 rests on.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from smrac import mrac
from smrac.config import PAPER_MODELS, PAPER_P, SimConfig
from smrac.layout import gain_vector
from smrac.model import Model
from smrac.mrac import admittance_rk4
from smrac.reference import Cell, Partition
from smrac.sim import RunResult, run
from smrac.system import build
from tests.support.oracles import admittance_rhs

_TOL_EXACT = 1e-13  # relative: the same formula evaluated twice in float64
_TOL_IVP = 1e-11  # solve_ivp rtol = atol: far below RK4's error at dt = 1 ms
_TOL_RK4 = 1e-8  # RK4's global error over 2 s at dt = 1 ms (observed 3e-9 for the stiff model)
_TOL_V_STEP = 1e-10  # V may rise by RK4's local error per step only (observed < 1e-11)
_TOL_V_LOG = 1e-12  # V from the log columns against the kernel's V, both O(1)
_TOL_ENERGY = 1e-3  # trapezoid rule of V̇ over 60 000 steps, relative
_SEED = 3

_P = np.array(PAPER_P)
_A_M = [np.array(A) for A in PAPER_MODELS]
#: Matching gains of eq. `matching`, A_mi = A + B K*_i: K* = [−K_i, −D_i] of each model.
_K_STAR = np.array([[-5.0, -9.0], [-20.0, -25.0]])
_GAMMA = [200.0 * np.eye(2), 1000.0 * np.eye(2)]
_WHOLE_PLANE = Partition(cells=(Cell(rows=((0.0, 0.0, -1.0),), strict=(False,), model=0),))


@pytest.fixture(scope="module")
def full_gamma_model() -> Model:
    """The paper's models with full (non-diagonal) symmetric positive definite Γ_i."""
    gammas = (((200.0, 30.0), (30.0, 150.0)), ((1000.0, -200.0), (-200.0, 600.0)))
    return build(SimConfig(gammas=gammas)).model


def test_the_right_hand_side_is_the_papers_equations(full_gamma_model: Model) -> None:
    m = full_gamma_model
    rng = np.random.default_rng(_SEED)
    for _ in range(50):
        z = rng.normal(size=6) * np.array([1, 1, 1, 1, 10, 10])
        r = float(rng.normal(scale=5.0))
        for i in range(2):
            # the derivative each RK4 stage evaluates (the plant's input U = K_x,i Δ + r, no filter)
            ours = np.array(mrac._stage(mrac.coefficients(m, i), r, r, 0.0, False, *z))
            expected = admittance_rhs(m, i, r, z)
            assert np.all(np.isfinite(ours))
            np.testing.assert_allclose(ours, expected, rtol=_TOL_EXACT, atol=_TOL_EXACT)


def _rk4_run(m: Model, i: int, z0: np.ndarray, force: list[tuple[float, float]]) -> np.ndarray:
    """Step admittance_rk4 through piecewise-constant forces [(duration, r), ...]."""
    z = z0.copy()
    for duration, r in force:
        for _ in range(round(duration / m.dt)):
            z = np.array(admittance_rk4(m, i, r, *z))
    return z


def _ivp_run(m: Model, i: int, z0: np.ndarray, force: list[tuple[float, float]]) -> np.ndarray:
    z, t = z0.copy(), 0.0
    for duration, r in force:
        sol = solve_ivp(lambda _t, y, r=r: admittance_rhs(m, i, r, y),
                        (t, t + duration), z, method="DOP853", rtol=_TOL_IVP, atol=_TOL_IVP)
        assert sol.success
        z, t = sol.y[:, -1], t + duration
    return z


_FORCE = [(1.0, 3.0), (1.0, -2.0)]  # [(s, N)]: a step up, then a step down


@pytest.mark.parametrize("i", [0, 1])
def test_rk4_stepping_matches_solve_ivp_with_one_region(i: int) -> None:
    m = build(SimConfig()).model
    z0 = np.array([0.05, -0.1, 0.0, 0.0, 0.0, 0.0])
    oracle = _ivp_run(m, i, z0, _FORCE)
    ours = _rk4_run(m, i, z0, _FORCE)
    assert np.all(np.isfinite(ours)) and np.all(np.isfinite(oracle))
    assert np.abs(oracle[4:]).max() > 1.0  # the gains did adapt
    np.testing.assert_allclose(ours, oracle, rtol=0, atol=_TOL_RK4)


def test_rk4_is_fourth_order() -> None:
    """Halving dt divides the global error by about 2⁴ = 16."""
    m = build(SimConfig()).model
    z0 = np.array([0.05, -0.1, 0.0, 0.0, 0.0, 0.0])
    oracle = _ivp_run(m, 1, z0, _FORCE)
    errors = [np.abs(_rk4_run(m._replace(dt=h), 1, z0, _FORCE) - oracle).max()
              for h in (0.005, 0.0025)]
    assert 12.0 < errors[0] / errors[1] < 20.0


# --- V along the paper run ---------------------------------------------------


def _logged_gains(result: RunResult, ax: str, n_models: int) -> np.ndarray:
    """K_x,i (n, s, 2) at every row, rebuilt from the active-gain columns.

    A model's gains change only while it is active, so at row k they equal the
    active gains logged at its next active row, or the final state after its last one.
    """
    region = result.column(f"region_{ax}").astype(int) - 1
    kx = np.column_stack([result.column(f"kx1_{ax}"), result.column(f"kx2_{ax}")])
    n = len(region)
    a = 0 if ax == "x" else 1
    gains = np.empty((n, n_models, 2))
    for i in range(n_models):
        rows = np.flatnonzero(region == i)
        pos = np.searchsorted(rows, np.arange(n))
        later = pos < len(rows)
        gains[later, i] = kx[rows[pos[later]]]
        gains[~later, i] = result.state[gain_vector(a, i, n_models)]
    return gains


def _lyapunov_numpy(result: RunResult, ax: str) -> np.ndarray:
    """V = ½ eᵀPe + ½ Σ_i K̃_i Γ_i⁻¹ K̃_iᵀ, K̃_i = K_x,i − K*_i (eq. `lyap`)."""
    e = np.column_stack([result.column(f"d1_{ax}") - result.column(f"dm1_{ax}"),
                         result.column(f"d2_{ax}") - result.column(f"dm2_{ax}")])
    K_tilde = _logged_gains(result, ax, 2) - _K_STAR
    V = 0.5 * np.einsum("ki,ij,kj->k", e, _P, e)
    for i, Gamma in enumerate(_GAMMA):
        V += 0.5 * np.einsum("ki,ij,kj->k", K_tilde[:, i], np.linalg.inv(Gamma), K_tilde[:, i])
    return V


def test_v_starts_at_its_closed_form_value(paper_run: RunResult) -> None:
    """e(0) = 0 and K_x,i(0) = 0: V(0) = ½ (5² + 9²)/200 + ½ (20² + 25²)/1000 = 0.7775."""
    for ax in "xy":
        assert paper_run.column(f"lyap_{ax}")[0] == pytest.approx(0.7775, abs=1e-15)


@pytest.mark.parametrize("ax", ["x", "y"])
def test_logged_v_is_the_lyapunov_function_of_the_logged_state(paper_run: RunResult, ax: str) -> None:
    V = _lyapunov_numpy(paper_run, ax)
    logged = paper_run.column(f"lyap_{ax}")
    assert np.all(np.isfinite(V)) and np.all(np.isfinite(logged))
    np.testing.assert_allclose(logged, V, rtol=0, atol=_TOL_V_LOG)


@pytest.mark.parametrize("ax", ["x", "y"])
def test_v_never_increases_along_the_paper_run(paper_run: RunResult, ax: str) -> None:
    V = _lyapunov_numpy(paper_run, ax)
    assert np.diff(V).max() <= _TOL_V_STEP
    assert V[-1] < 0.1 * V[0]  # and it does decrease


@pytest.mark.parametrize("ax", ["x", "y"])
def test_v_decreases_at_the_rate_of_the_proof(paper_run: RunResult, ax: str) -> None:
    """V(T) − V(0) = ∫ ½ eᵀ(A_miᵀP + PA_mi) e dt with the region of each step (trapezoid rule).

    This pins the update law's scale and sign: a wrong Γ or a missing factor breaks it.
    """
    h = paper_run.system.config.dt
    V = _lyapunov_numpy(paper_run, ax)
    e = np.column_stack([paper_run.column(f"d1_{ax}") - paper_run.column(f"dm1_{ax}"),
                         paper_run.column(f"d2_{ax}") - paper_run.column(f"dm2_{ax}")])
    i = paper_run.column(f"region_{ax}").astype(int)[:-1] - 1
    W = np.stack([0.5 * (A.T @ _P + _P @ A) for A in _A_M])[i]
    rate_start = np.einsum("ki,kij,kj->k", e[:-1], W, e[:-1])
    rate_end = np.einsum("ki,kij,kj->k", e[1:], W, e[1:])
    integral = float(np.sum(0.5 * h * (rate_start + rate_end)))
    assert integral < -0.5
    assert V[-1] - V[0] == pytest.approx(integral, rel=_TOL_ENERGY)


# --- one region: e → 0 ---------------------------------------------------------


@pytest.fixture(scope="module")
def single_region_run() -> RunResult:
    return run(build(SimConfig(models=(PAPER_MODELS[0],), partition=_WHOLE_PLANE)))


@pytest.mark.parametrize("ax", ["x", "y"])
def test_with_a_single_region_the_tracking_error_vanishes(
    single_region_run: RunResult, ax: str
) -> None:
    """Barbalat: V̇ ≤ −½ eᵀQe with V bounded gives e → 0; the 10 s window maxima shrink."""
    r = single_region_run
    assert set(np.unique(r.column(f"region_{ax}"))) == {1}
    e = np.hypot(r.column(f"d1_{ax}") - r.column(f"dm1_{ax}"),
                 r.column(f"d2_{ax}") - r.column(f"dm2_{ax}"))
    assert np.all(np.isfinite(e))
    window = np.array([e[k:k + 10_000].max() for k in range(0, len(e), 10_000)])
    assert np.all(np.diff(window) < 0)
    assert window[-1] < 0.05 * window[0]
    V = r.column(f"lyap_{ax}")
    assert np.diff(V).max() <= _TOL_V_STEP
