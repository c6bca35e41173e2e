"""Common quadratic Lyapunov functions (eq. `lyapa`, Definition 1): smrac.cqlf.verify and solve.

Oracles: numpy eigenvalues of the LMIs, and for infeasibility the
Shorten–Narendra criterion for pairs of 2×2 Hurwitz matrices: a CQLF exists
iff A1·A2 and A1·A2⁻¹ have no negative real eigenvalue.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.optimize import minimize

from smrac import cqlf
from smrac.config import PAPER_MODELS, PAPER_P, SimConfig
from smrac.errors import CqlfError
from smrac.system import build

_TOL_SOLVER = 1e-7  # interior-point LMI output is accurate to ~1e-8; smrac accepts LMI_TOL = 1e-7
_TOL_MARGIN = 1e-5  # an SDP optimum against a 2-D grid search refined by Nelder–Mead
_ROBUST = 0.1  # skip random pairs near the criterion's boundary (|tr² − 4 det| < 0.1 tr², or tr ≈ 0)
_SEED = 11
_I2 = np.eye(2)

_PAPER = [np.array(A) for A in PAPER_MODELS]
#: Two lightly damped oscillators 5x apart in frequency: each Hurwitz, no common P.
_INFEASIBLE = [np.array([[0.0, 1.0], [-1.0, -0.2]]), np.array([[0.0, 1.0], [-25.0, -0.2]])]


def _lmi_max_eig(A: np.ndarray, P: np.ndarray, Q: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(A.T @ P + P @ A + Q).max())


def _shorten_narendra(A1: np.ndarray, A2: np.ndarray) -> tuple[bool, float]:
    """(a CQLF exists, how robust that verdict is).

    For X = A1A2 or A1A2⁻¹, det X = det A1 · det A2^(±1) > 0, so X's real
    eigenvalues share one sign, that of tr X: a negative real eigenvalue
    exists iff tr X < 0 and tr² − 4 det ≥ 0. The robustness is |tr² − 4det|/tr²
    when tr < 0, else tr/√det.
    """
    exists, robustness = True, np.inf
    for X in (A1 @ A2, A1 @ np.linalg.inv(A2)):
        tr, det = float(np.trace(X)), float(np.linalg.det(X))
        assert det > 0
        disc = tr * tr - 4.0 * det
        if tr < 0 and disc >= 0:
            exists = False
        robustness = min(robustness, abs(disc) / tr**2 if tr < 0 else tr / np.sqrt(det))
    return exists, robustness


def _companion(rng: np.random.Generator) -> np.ndarray:
    """A random Hurwitz companion matrix [[0, 1], [−a0, −a1]], a0 ∈ [0.1, 100], a1 ∈ [0.03, 10]."""
    a0, a1 = 10 ** rng.uniform(-1.0, 2.0), 10 ** rng.uniform(-1.5, 1.0)
    return np.array([[0.0, 1.0], [-a0, -a1]])


def _random_pairs(n_each: int) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """The first ``n_each`` robust pairs of each verdict drawn from a seeded generator."""
    rng = np.random.default_rng(_SEED)
    found: dict[bool, list[tuple[np.ndarray, np.ndarray, bool]]] = {True: [], False: []}
    while min(len(v) for v in found.values()) < n_each:
        A1, A2 = _companion(rng), _companion(rng)
        exists, robustness = _shorten_narendra(A1, A2)
        if robustness > _ROBUST and len(found[exists]) < n_each:
            found[exists].append((A1, A2, exists))
    return found[True] + found[False]


_PAIRS = _random_pairs(5)


def _best_margin(models: list[np.ndarray]) -> float:
    """min over P ⪰ 0 with tr P = 1 of max_i λ_max(A_iᵀP + PA_i), independently of cvxpy.

    Such P are [[½ + a, b], [b, ½ − a]] with a² + b² ≤ ¼, a disc; the objective is
    convex, so a polar grid plus a local refinement finds the global minimum.
    """

    def objective(ab: np.ndarray) -> float:
        a, b = ab
        rho = np.hypot(a, b)
        if rho > 0.5:  # project onto the disc
            a, b = 0.5 * a / rho, 0.5 * b / rho
        P = np.array([[0.5 + a, b], [b, 0.5 - a]])
        return max(float(np.linalg.eigvalsh(A.T @ P + P @ A).max()) for A in models)

    grid = [(r * np.cos(t), r * np.sin(t)) for r in np.linspace(0.0, 0.5, 60)
            for t in np.linspace(0.0, 2 * np.pi, 120, endpoint=False)]
    start = min(grid, key=lambda ab: objective(np.array(ab)))
    res = minimize(objective, np.array(start), method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000})
    return float(res.fun)


# --- the paper's models -----------------------------------------------------


def test_the_papers_p_is_a_cqlf() -> None:
    P = np.array(PAPER_P)
    expected = [_lmi_max_eig(A, P, _I2) for A in _PAPER]
    assert all(e < 0 for e in expected)
    report = cqlf.verify(_PAPER, [_I2, _I2], P)
    assert report.feasible
    assert np.all(np.isfinite(report.max_eig))
    np.testing.assert_allclose(report.max_eig, expected, rtol=0, atol=1e-12)
    assert report.message == (
        f"P is a CQLF: λ_max(model 1) = {expected[0]:+.4g}, λ_max(model 2) = {expected[1]:+.4g}"
    )
    assert report.message == "P is a CQLF: λ_max(model 1) = -4.831, λ_max(model 2) = -3.407"


def test_verify_rejects_a_p_that_fails_one_lmi() -> None:
    # P = diag(1, 0.1): I + A1ᵀP + PA1 = [[1, 0.5], [0.5, −0.8]], λ_max = (0.2 + √4.24)/2 = 1.1296.
    P = np.diag([1.0, 0.1])
    report = cqlf.verify(_PAPER, [_I2, _I2], P)
    assert not report.feasible
    assert report.max_eig[0] == pytest.approx(_lmi_max_eig(_PAPER[0], P, _I2), abs=1e-12)
    assert report.max_eig[0] == pytest.approx((0.2 + np.sqrt(4.24)) / 2, abs=1e-12)
    assert report.message.startswith("P fails the LMI for model 1 (λ_max = +1.13 > 0)")


def test_verify_rejects_a_p_that_is_not_positive_definite() -> None:
    report = cqlf.verify(_PAPER, [_I2, _I2], -np.array(PAPER_P))
    assert not report.feasible
    assert report.message == "P is not symmetric positive definite"


def test_cvxpy_finds_a_well_conditioned_cqlf_for_the_papers_models() -> None:
    report = cqlf.solve(_PAPER, [_I2, _I2])
    P = report.P
    assert report.feasible
    assert np.all(np.isfinite(P))
    np.testing.assert_array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0
    for A in _PAPER:
        assert _lmi_max_eig(A, P, _I2) <= _TOL_SOLVER
    # The paper's P (λ_min = 2.96 ≥ 1) is feasible for the solver's program, so the optimum
    # is at least as well conditioned.
    assert report.condition <= np.linalg.cond(np.array(PAPER_P)) + 1e-6
    assert report.condition == pytest.approx(np.linalg.cond(P), rel=1e-12)
    assert report.message == f"cvxpy found a CQLF with cond(P) = {report.condition:.3g}"


# --- Shorten–Narendra -------------------------------------------------------


def test_the_random_pairs_cover_both_verdicts() -> None:
    verdicts = {exists for _, _, exists in _PAIRS}
    assert verdicts == {True, False}


@pytest.mark.parametrize("k", range(len(_PAIRS)))
def test_solve_agrees_with_shorten_narendra(k: int) -> None:
    A1, A2, exists = _PAIRS[k]
    report = cqlf.solve([A1, A2], [_I2, _I2])
    assert report.feasible is exists
    assert np.all(np.isfinite(report.P))
    if exists:
        for A in (A1, A2):
            assert _lmi_max_eig(A, report.P, _I2) <= _TOL_SOLVER
    else:
        assert report.margin is not None and report.margin > 0
        assert report.message.startswith("no CQLF exists for models 1, 2: ")


def test_the_hand_picked_pair_has_no_cqlf() -> None:
    A1, A2 = _INFEASIBLE
    assert all(np.linalg.eigvals(A).real.max() < 0 for A in _INFEASIBLE)  # both Hurwitz
    exists, robustness = _shorten_narendra(A1, A2)
    assert not exists and robustness > _ROBUST
    report = cqlf.solve(_INFEASIBLE, [_I2, _I2])
    assert not report.feasible
    assert report.margin is not None
    assert report.margin > 0
    # The margin is the optimum of its SDP: compare with an independent search.
    assert report.margin == pytest.approx(_best_margin(_INFEASIBLE), abs=_TOL_MARGIN)
    # and the reported best P attains it.
    P = report.P
    assert np.all(np.isfinite(P))
    assert np.trace(P) == pytest.approx(1.0, abs=1e-9)
    assert np.linalg.eigvalsh(P).min() >= -1e-9
    attained = max(float(np.linalg.eigvalsh(A.T @ P + P @ A).max()) for A in _INFEASIBLE)
    assert attained == pytest.approx(report.margin, abs=_TOL_SOLVER * 10)
    assert re.fullmatch(
        r"no CQLF exists for models 1, 2: the best P \(tr P = 1\) leaves "
        r"max λ\(A_mᵀP \+ PA_m\) = \+\d\.\d+(e-\d+)? > 0 \(worst: model [12]\)",
        report.message,
    ), report.message
    assert f"{report.margin:+.4g}" in report.message


def test_build_refuses_models_without_a_cqlf() -> None:
    models = tuple(tuple(tuple(float(v) for v in row) for row in A) for A in _INFEASIBLE)
    with pytest.raises(CqlfError) as info:
        build(SimConfig(models=models))
    message = str(info.value)
    assert message.startswith(
        "models = [[[0.0, 1.0], [-1.0, -0.2]], [[0.0, 1.0], [-25.0, -0.2]]]: "
        "no CQLF exists for models 1, 2: "
    )
    assert "\n" not in message
    assert info.value.field == "models"


def test_build_solves_for_p_when_the_models_change() -> None:
    """Models other than the paper's, with a CQLF, get a cvxpy P that satisfies every LMI."""
    models = (((0.0, 1.0), (-2.0, -3.0)), ((0.0, 1.0), (-40.0, -30.0)))
    system = build(SimConfig(models=models))
    assert system.P_source == "cvxpy"
    for A in models:
        assert _lmi_max_eig(np.array(A), np.asarray(system.model.P), _I2) <= _TOL_SOLVER
