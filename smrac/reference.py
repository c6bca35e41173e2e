"""The switched piecewise-affine reference model (paper eqs. `delm`, `partition`, `indi`).

``Δ̇_m = A_m Δ_m + B_m r`` with ``A_m = Σ κ_i A_mi``: the active model i is the
one whose region contains ``Δ_m``. A region is a union of *cells*; each cell is
a polyhedron ``{Δ_m : h [Δ_m; 1] ≤ 0 (or < 0)}`` with rows ``h ∈ R^{1×3}``.
The paper's stiff region ``|Δ_m1| > (1−φ)L`` is not convex, so it is two cells
that share one model.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel
from smrac.errors import ConfigError

__all__ = ["Cell", "Partition", "region_of"]

# Two cells overlap when an LP finds a common point with this much slack on the
# strict rows; below it they only touch (a shared boundary belongs to one side).
_OVERLAP_SLACK = 1e-9


@dataclasses.dataclass(frozen=True)
class Cell:
    """One polyhedral cell ``{Δ_m : rows · [Δ_m1, Δ_m2, 1] ≤ 0}`` of model ``model``.

    Attributes:
        rows: (μ, 3) rows h = (h1, h2, h0) [h1: 1, h2: s, h0: m].
        strict: (μ,) per row, True for ``<``, False for ``≤``.
        model: index of the reference model this cell activates (0-based).
    """

    rows: tuple[tuple[float, float, float], ...]
    strict: tuple[bool, ...]
    model: int

    def __post_init__(self) -> None:
        if len(self.rows) == 0:
            raise ConfigError("partition cell rows", self.rows, "a cell needs at least one row")
        if len(self.strict) != len(self.rows):
            raise ConfigError("partition cell strict", self.strict,
                              f"needs one flag per row ({len(self.rows)})")
        for row in self.rows:
            if len(row) != 3 or not all(np.isfinite(row)):
                raise ConfigError("partition cell row", row, "must be 3 finite numbers (h1, h2, h0)")
        if self.model < 0:
            raise ConfigError("partition cell model", self.model, "must be >= 0")


@dataclasses.dataclass(frozen=True)
class Partition:
    """A partition of the reference-model state space into cells (eq. `partition`)."""

    cells: tuple[Cell, ...]

    @staticmethod
    def symmetric(threshold: float, velocity_gain: float = 0.0) -> Partition:
        """The paper's partition, with an optional velocity term.

        Model 0 (compliant) on ``|Δ_m1 + c Δ_m2| ≤ threshold``, model 1 (stiff)
        elsewhere, as two strict cells. ``c = 0`` is the paper's partition with
        ``threshold = (1−φ)L``.
        """
        c, b = float(velocity_gain), float(threshold)
        inner = Cell(rows=((1.0, c, -b), (-1.0, -c, -b)), strict=(False, False), model=0)
        upper = Cell(rows=((-1.0, -c, b),), strict=(True,), model=1)
        lower = Cell(rows=((1.0, c, b),), strict=(True,), model=1)
        return Partition(cells=(inner, upper, lower))

    @property
    def n_models(self) -> int:
        return 1 + max(cell.model for cell in self.cells)

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.bool_],
                              NDArray[np.int64], NDArray[np.int64]]:
        """Flat arrays for the compiled loop: H (R, 3), strict (R,), cell_start (C+1,), cell_model (C,)."""
        H = np.array([row for cell in self.cells for row in cell.rows], dtype=np.float64)
        strict = np.array([s for cell in self.cells for s in cell.strict], dtype=np.bool_)
        start = np.cumsum([0] + [len(cell.rows) for cell in self.cells]).astype(np.int64)
        model = np.array([cell.model for cell in self.cells], dtype=np.int64)
        return H, strict, start, model

    def check(self, n_models: int, scale: float) -> None:
        """Raise ConfigError unless the cells are disjoint, cover the plane and name real models.

        Disjointness is decided exactly by one LP per pair of cells; coverage is
        checked on a grid over ``±4 scale`` in position and velocity.
        """
        for k, cell in enumerate(self.cells):
            if cell.model >= n_models:
                raise ConfigError(f"partition cell {k} model", cell.model,
                                  f"there are only {n_models} reference models")
        for i in range(len(self.cells)):
            for j in range(i + 1, len(self.cells)):
                point = _common_point(self.cells[i], self.cells[j])
                if point is not None:
                    raise ConfigError(
                        "partition", f"cells {i} and {j}",
                        f"overlap, e.g. at Δ_m = ({point[0]:.4g}, {point[1]:.4g})",
                    )
        H, strict, start, model = self.arrays()
        axis = np.linspace(-4.0 * scale, 4.0 * scale, 81)
        for p in axis:
            for v in axis:
                if region_of(H, strict, start, model, p, v) < 0:
                    raise ConfigError("partition", f"Δ_m = ({p:.4g}, {v:.4g})",
                                      "lies in no cell: the cells must cover the plane")


def _common_point(a: Cell, b: Cell) -> NDArray[np.float64] | None:
    """A point in both cells (with slack on strict rows), or None when they are disjoint."""
    from scipy.optimize import linprog

    rows = np.array(a.rows + b.rows, dtype=float)
    strict = np.array(a.strict + b.strict, dtype=bool)
    # Variables (Δ_m1, Δ_m2, t): maximise t subject to h·[Δ;1] + t·strict ≤ 0, t ≤ 1.
    A_ub = np.column_stack([rows[:, :2], strict.astype(float)])
    b_ub = -rows[:, 2]
    res = linprog(c=[0.0, 0.0, -1.0], A_ub=A_ub, b_ub=b_ub,
                  bounds=[(None, None), (None, None), (None, 1.0)], method="highs")
    if res.status == 2:  # infeasible even with t unbounded below: disjoint
        return None
    if res.status != 0:
        return None
    t = float(res.x[2])
    if strict.any() and t <= _OVERLAP_SLACK:
        return None
    if not strict.any() and t < -_OVERLAP_SLACK:
        return None
    return np.asarray(res.x[:2], dtype=float)


@kernel
def region_of(H: NDArray[np.float64], strict: NDArray[np.bool_], cell_start: NDArray[np.int64],
              cell_model: NDArray[np.int64], dm1: float, dm2: float) -> int:
    """κ of eq. `indi`: the model index whose cell contains Δ_m = (dm1, dm2), or −1 if none."""
    for c in range(cell_model.shape[0]):
        inside = True
        for k in range(cell_start[c], cell_start[c + 1]):
            v = H[k, 0] * dm1 + H[k, 1] * dm2 + H[k, 2]
            if (strict[k] and not v < 0.0) or (not strict[k] and not v <= 0.0):
                inside = False
                break
        if inside:
            return cell_model[c]
    return -1


def as_matrix(value: Sequence[Sequence[float]] | NDArray[np.float64], field: str) -> NDArray[np.float64]:
    """A finite (2, 2) float matrix, or ConfigError naming ``field``."""
    try:
        M = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(field, value, "must be a 2x2 matrix of numbers") from exc
    if M.shape != (2, 2) or not np.all(np.isfinite(M)):
        raise ConfigError(field, value, "must be a finite 2x2 matrix")
    return M
