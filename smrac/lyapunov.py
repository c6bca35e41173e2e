"""The admittance's checks that every arm shares: the partition, and the common Lyapunov matrix P (eq. `lyapa`),
given, the paper's, or solved with cvxpy, cached in this process and on disk (smrac._result_cache), where a stored
report is checked again against the models' LMIs before it is believed.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from smrac import cqlf
from smrac.config import PAPER_P, SimConfig
from smrac.errors import ConfigError, CqlfError
from smrac.reference import Partition, as_matrix

__all__ = [
    "check_partition",
    "checked_lyapunov_matrix",
    "cqlf_report_from_dict",
    "cqlf_report_mismatch",
    "lyapunov_matrix",
    "solve_lmi",
]


def check_partition(config: SimConfig) -> None:
    """ConfigError unless the partition in force covers the plane, its cells are disjoint and name real models."""
    _check_partition(config.resolved_partition(), len(config.models), max(config.limit, 1.0))


@functools.lru_cache(maxsize=64)
def _check_partition(partition: Partition, n_models: int, scale: float) -> None:
    """Partition.check, once per partition: a live Γ or K_p change skips the LPs (~10 ms)."""
    partition.check(n_models, scale=scale)


def solve_lmi(models: list[NDArray[np.float64]], Q: list[NDArray[np.float64]]) -> cqlf.CqlfReport:
    """cvxpy's CQLF for ``models`` and ``Q`` (:func:`smrac.cqlf.solve`), once per (models, Q): in this process,
    and on disk across commands (smrac._result_cache), so that a command whose models it has solved before
    does not import cvxpy (about 1 s of ``smrac certify``)."""
    return _solve_cached(tuple(np.array(models).ravel().tolist()), tuple(np.array(Q).ravel().tolist()), len(models))


@functools.lru_cache(maxsize=32)
def _solve_cached(models_key: tuple[float, ...], q_key: tuple[float, ...], n: int) -> cqlf.CqlfReport:
    from smrac import _result_cache

    models = list(np.array(models_key).reshape(n, 2, 2))
    Q = list(np.array(q_key).reshape(n, 2, 2))
    return _result_cache.cached("cqlf", lambda: cqlf.solve(models, Q), (models_key, q_key, n),
                                encode=cqlf.CqlfReport.as_dict, decode=cqlf_report_from_dict,
                                check=lambda report: cqlf_report_mismatch(report, models, Q))


def _number(value: object, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{field}: {value!r} is not a number")
    return float(value)


def cqlf_report_from_dict(data: object) -> cqlf.CqlfReport:
    """The :class:`~smrac.cqlf.CqlfReport` that ``report.as_dict()`` gave (ValueError on any other shape)."""
    if not isinstance(data, dict) or set(data) != {"feasible", "P", "max_eig", "margin", "condition", "message"}:
        raise ValueError("not a CQLF report")
    P = np.array([[_number(x, "P") for x in row] for row in data["P"]], dtype=float)
    if P.shape != (2, 2) or not isinstance(data["feasible"], bool) or not isinstance(data["message"], str):
        raise ValueError("not a CQLF report")
    margin = None if data["margin"] is None else _number(data["margin"], "margin")
    return cqlf.CqlfReport(data["feasible"], P, tuple(_number(e, "max_eig") for e in data["max_eig"]), margin,
                           _number(data["condition"], "condition"), data["message"])


# A stored report's λ_max of each LMI is accepted within this of the one computed again: the same P through
# the same eigvalsh gives the same bits; the slack only allows another LAPACK build's rounding.
_STORED_EIG_TOL = 1e-9


def cqlf_report_mismatch(report: cqlf.CqlfReport, models: Sequence[NDArray[np.float64]],
                         Q: Sequence[NDArray[np.float64]]) -> str | None:
    """Why a stored ``report`` is not the answer for ``models`` and ``Q``, or None: its P is checked again
    against every LMI (:func:`smrac.cqlf.verify`), which must give the same verdict and the same λ_max."""
    try:
        again = cqlf.verify(models, Q, report.P)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return f"holds a P that cannot be checked ({exc})"
    if report.feasible and not again.feasible:
        return f"holds a P that fails the models' LMIs ({again.message})"
    if report.feasible != again.feasible or len(report.max_eig) != len(again.max_eig) or not np.allclose(
            report.max_eig, again.max_eig, rtol=_STORED_EIG_TOL, atol=_STORED_EIG_TOL, equal_nan=True):
        return "holds a report that its own P does not give"
    return None


def lyapunov_matrix(config: SimConfig) -> tuple[cqlf.CqlfReport, str]:
    """The P a run of ``config`` uses, with its report and source ("given", "paper", "cvxpy").

    A given P is verified; the paper's P is used for the paper's models and Q;
    otherwise cvxpy solves for one. The report's ``feasible`` says whether it is a
    CQLF; :func:`build` refuses to run when it is not. Once per (models, Q, P): a
    sweep builds thousands of systems over the same models (the check was half of a build).
    """
    key = (config.models, config.Q, config.P)  # all that the answer depends on
    try:
        found = _LYAPUNOV.get(key)
    except TypeError:  # given as numpy arrays through the library: not cached
        return _lyapunov_matrix(config)
    if found is None:
        if len(_LYAPUNOV) >= 64:
            _LYAPUNOV.clear()
        found = _LYAPUNOV[key] = _lyapunov_matrix(config)
    return found


_LYAPUNOV: dict[object, tuple[cqlf.CqlfReport, str]] = {}


def _lyapunov_matrix(config: SimConfig) -> tuple[cqlf.CqlfReport, str]:
    models = [as_matrix(A_m, f"models[{i}]") for i, A_m in enumerate(config.models)]
    Q = config.Q_matrices()
    if config.P is not None:
        return cqlf.verify(models, Q, as_matrix(config.P, "P")), "given"
    if config.uses_paper_models():
        return cqlf.verify(models, Q, np.array(PAPER_P)), "paper"
    return solve_lmi(models, Q), "cvxpy"


def checked_lyapunov_matrix(config: SimConfig) -> tuple[cqlf.CqlfReport, str]:
    report, source = lyapunov_matrix(config)
    if report.feasible:
        return report, source
    if source == "given":
        raise ConfigError("P", as_matrix(config.P, "P").tolist(), report.message)  # type: ignore[arg-type]
    if source == "paper":  # cannot happen: the paper's P certifies the paper's models
        raise ConfigError("P", PAPER_P, report.message)
    raise CqlfError("models", [list(map(list, A)) for A in config.models], report.message)
