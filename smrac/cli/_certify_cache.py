"""What ``smrac certify`` keeps in the result cache (smrac/_result_cache.py): its figures as plain data, rebuilt
and checked again on a hit.

The figures are the tuple of :func:`smrac.cli._commands._certify_figures`: (warnings, safety report, partition
report, Hurwitz per model, the P a run would use, its source, cvxpy's P). :func:`encode` makes them JSON's
data, :func:`decode` rebuilds them (ValueError on any other shape), and :func:`mismatch` re-verifies what is
cheap: both P against the configuration's own models and Q (the LMIs of eq. `lyapa`), the models' Hurwitz
flags, that the P's source is the one the configuration gives, and that the safety report is for this
configuration's dt and F_max (its heading). The safety verdict itself (about 2 s of sampled plant steps) is
believed only because the entry's key and inputs match (smrac/_result_cache.py).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from smrac.certify.report import SafetyReport
from smrac.config import PAPER_P, SimConfig
from smrac.lyapunov import cqlf_report_from_dict, cqlf_report_mismatch
from smrac.reference import as_matrix

Figures = tuple[Any, ...]

_KEYS = ("warnings", "safety", "partition", "hurwitz", "used", "source", "solved")
_SOURCES = ("given", "paper", "cvxpy")


def encode(figures: Figures) -> dict[str, Any]:
    """The figures as plain data (numpy's arrays and scalars are left to the cache's encoder)."""
    warnings, safety, partition, hurwitz, used, source, solved = figures
    return {"warnings": list(warnings), "safety": safety.as_dict(), "partition": partition,
            "hurwitz": list(hurwitz), "used": used.as_dict(), "source": source, "solved": solved.as_dict()}


def _tuples(value: Any) -> Any:
    """Lists (JSON's arrays) as tuples, at every depth: what the report's tuple fields held."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def _safety_from_dict(data: Any) -> SafetyReport:
    names = {field.name for field in dataclasses.fields(SafetyReport)}
    if not isinstance(data, dict) or set(data) != names:
        raise ValueError("not a safety report")
    fields: dict[str, Any] = {name: value if isinstance(value, dict) else _tuples(value)
                              for name, value in data.items()}
    report = SafetyReport(**fields)
    if not (isinstance(report.feasible, bool) and isinstance(report.partition, dict)
            and isinstance(report.tracking, dict)):
        raise ValueError("not a safety report")
    for lines in (report.failures, report.assumptions, report.sampled):
        if not isinstance(lines, tuple) or not all(isinstance(line, str) for line in lines):
            raise ValueError("not a safety report")
    return report


def decode(data: Any) -> Figures:
    """The figures :func:`encode` gave (ValueError on any other shape)."""
    if not isinstance(data, dict) or set(data) != set(_KEYS):
        raise ValueError("not certify's figures")
    warnings, partition, hurwitz, source = data["warnings"], data["partition"], data["hurwitz"], data["source"]
    if not (isinstance(warnings, list) and all(isinstance(w, str) for w in warnings)
            and isinstance(partition, dict) and set(partition) == {"valid", "message"}
            and isinstance(partition["valid"], bool) and isinstance(partition["message"], str)
            and isinstance(hurwitz, list) and all(isinstance(h, bool) for h in hurwitz)
            and source in _SOURCES):
        raise ValueError("not certify's figures")
    return (tuple(warnings), _safety_from_dict(data["safety"]), partition, hurwitz,
            cqlf_report_from_dict(data["used"]), source, cqlf_report_from_dict(data["solved"]))


def mismatch(figures: Figures, config: SimConfig) -> str | None:
    """Why stored ``figures`` are not ``config``'s, among what is cheap to check again, or None."""
    _, safety, _, hurwitz, used, source, solved = figures
    models = [as_matrix(A, f"models[{i}]") for i, A in enumerate(config.models)]
    Q = config.Q_matrices()
    if hurwitz != [bool(np.all(np.linalg.eigvals(A).real < 0)) for A in models]:
        return "holds Hurwitz flags of other models"
    expected = "given" if config.P is not None else "paper" if config.uses_paper_models() else "cvxpy"
    if source != expected:
        return f"holds a P from {source!r} where this configuration's is from {expected!r}"
    if source == "given" and not np.array_equal(used.P, as_matrix(config.P, "P")):  # type: ignore[arg-type]
        return "holds another P than the one given"
    if source == "paper" and not np.array_equal(used.P, np.array(PAPER_P)):
        return "holds another P than the paper's"
    for report in (used, solved):
        failed = cqlf_report_mismatch(report, models, Q)
        if failed is not None:
            return failed
    partition = safety.partition
    if partition.get("dt") != float(config.dt) or partition.get("f_max") != float(config.f_max):
        return "holds a safety report for another dt or F_max"
    return None
