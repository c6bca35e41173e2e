"""Common quadratic Lyapunov functions for the switched reference model (eq. `lyapa`, Definition 1).

A CQLF is one symmetric ``P ≻ 0`` with ``A_miᵀ P + P A_mi ⪯ −Q_mi`` for every
model i. :func:`verify` checks a given P; :func:`solve` finds the best
conditioned one with cvxpy, or says by how much none exists.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["CqlfReport", "lmi_max_eigs", "solve", "verify"]

Arr = NDArray[np.float64]

# Eigenvalues of the LMI are accepted up to this: the paper prints P to 3 digits,
# and solver output is accurate to about 1e-8.
LMI_TOL = 1e-7
# The solver is asked for this much slack beyond −Q, so that the P it returns satisfies
# the LMI strictly rather than on its boundary (where rounding decides).
_SOLVE_MARGIN = 1e-6


@dataclasses.dataclass(frozen=True)
class CqlfReport:
    """The answer to "is there a common P?".

    Attributes:
        feasible: True when ``P`` satisfies every LMI.
        P: (2, 2) the matrix found or checked (for an infeasible problem, the
            best attempt, normalised to trace 1).
        max_eig: per model, the largest eigenvalue of ``A_miᵀP + PA_mi + Q_mi``
            (≤ 0 is required).
        margin: for an infeasible problem, the smallest achievable value of
            ``max_i λ_max(A_miᵀP + PA_mi)`` over ``tr P = 1``; > 0 means no CQLF.
        condition: cond(P).
        message: one line a person can read.
    """

    feasible: bool
    P: Arr
    max_eig: tuple[float, ...]
    margin: float | None
    condition: float
    message: str

    def as_dict(self) -> dict[str, object]:
        return {
            "feasible": self.feasible,
            "P": self.P.tolist(),
            "max_eig": list(self.max_eig),
            "margin": self.margin,
            "condition": self.condition,
            "message": self.message,
        }


def lmi_max_eigs(models: Sequence[Arr], Q: Sequence[Arr], P: Arr) -> tuple[float, ...]:
    """λ_max(A_miᵀP + PA_mi + Q_mi) for each model."""
    return tuple(
        float(np.linalg.eigvalsh(A.T @ P + P @ A + Qi).max()) for A, Qi in zip(models, Q, strict=False)
    )


def verify(models: Sequence[Arr], Q: Sequence[Arr], P: Arr) -> CqlfReport:
    """Check that P is symmetric positive definite and satisfies every LMI of eq. `lyapa`."""
    P = np.asarray(P, dtype=float)
    eigs = lmi_max_eigs(models, Q, P)
    spd = bool(np.allclose(P, P.T) and np.linalg.eigvalsh(P).min() > 0.0)
    bad = [i for i, e in enumerate(eigs) if e > LMI_TOL]
    if not spd:
        message = "P is not symmetric positive definite"
    elif bad:
        message = "P fails the LMI for " + ", ".join(
            f"model {i + 1} (λ_max = {eigs[i]:+.4g} > 0)" for i in bad
        )
    else:
        message = "P is a CQLF: " + ", ".join(
            f"λ_max(model {i + 1}) = {e:+.4g}" for i, e in enumerate(eigs)
        )
    return CqlfReport(spd and not bad, P, eigs, None, float(np.linalg.cond(P)), message)


def solve(models: Sequence[Arr], Q: Sequence[Arr]) -> CqlfReport:
    """Find a CQLF with cvxpy, minimising cond(P); report the margin when there is none.

    Feasibility problem: minimise t subject to ``I ⪯ P ⪯ t I`` and
    ``A_miᵀP + PA_mi ⪯ −Q_mi``. The constraint set is a cone shifted away from 0,
    so with P ⪰ I fixing the scale, t is the condition number of P.
    When that problem is infeasible, a second one measures how far it is:
    minimise s subject to ``tr P = 1``, ``P ⪰ 0``, ``A_miᵀP + PA_mi ⪯ s I``.
    """
    import cvxpy as cp  # deferred: slow to import, needed only here

    n = 2
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    eye = np.eye(n)
    constraints = [P >> eye, P << t * eye]
    constraints += [A.T @ P + P @ A << -Qi - _SOLVE_MARGIN * eye for A, Qi in zip(models, Q, strict=True)]
    problem = cp.Problem(cp.Minimize(t), constraints)
    _solve(problem)
    if problem.status in ("optimal", "optimal_inaccurate") and P.value is not None:
        P_val = _sym(P.value)
        report = verify(models, Q, P_val)
        if report.feasible:
            return dataclasses.replace(
                report, message=f"cvxpy found a CQLF with cond(P) = {report.condition:.3g}"
            )
    # Infeasible (or inaccurate): how close does the best P come?
    s = cp.Variable()
    P2 = cp.Variable((n, n), symmetric=True)
    cons = [cp.trace(P2) == 1, P2 >> 0]
    cons += [A.T @ P2 + P2 @ A << s * eye for A in models]
    margin_problem = cp.Problem(cp.Minimize(s), cons)
    _solve(margin_problem)
    P_best = _sym(P2.value) if P2.value is not None else np.full((n, n), np.nan)
    margin = float(s.value) if s.value is not None else float("nan")
    eigs = lmi_max_eigs(models, Q, P_best)
    worst = int(np.argmax([float(np.linalg.eigvalsh(A.T @ P_best + P_best @ A).max())
                           for A in models]))
    message = (
        f"no CQLF exists for models {', '.join(str(i + 1) for i in range(len(models)))}: "
        f"the best P (tr P = 1) leaves max λ(A_mᵀP + PA_m) = {margin:+.4g} > 0 "
        f"(worst: model {worst + 1})"
    )
    return CqlfReport(False, P_best, eigs, margin, float(np.linalg.cond(P_best)), message)


def _solve(problem: object) -> None:
    import cvxpy as cp

    try:
        problem.solve(solver=cp.CLARABEL)  # type: ignore[attr-defined]
    except cp.error.SolverError:
        problem.solve(solver=cp.SCS, eps=1e-9)  # type: ignore[attr-defined]


def _sym(M: Arr) -> Arr:
    M = np.asarray(M, dtype=float)
    return 0.5 * (M + M.T)
