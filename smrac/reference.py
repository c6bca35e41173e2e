"""The switched piecewise-affine reference model (paper eqs. `delm`, `partition`, `indi`).

``Δ̇_m = A_m Δ_m + B_m r`` with ``A_m = Σ κ_i A_mi``: the active model i is the
one whose region contains ``Δ_m``. A region is a union of *cells*; each cell is
a polyhedron ``{Δ_m : h [Δ_m; 1] ≤ 0 (or < 0)}`` with rows ``h ∈ R^{1×3}``.
The paper's stiff region ``|Δ_m1| > (1−φ)L`` is not convex, so it is two cells
that share one model.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import NDArray

from smrac._arrangement import Point, face_points, line_of
from smrac._jit import kernel
from smrac.errors import ConfigError

__all__ = ["MAX_MATRIX_ENTRY", "Cell", "Partition", "as_matrix", "region_of"]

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
        if not all(isinstance(flag, (bool, np.bool_)) for flag in self.strict):
            raise ConfigError("partition cell strict", self.strict, "must be true or false per row")
        for row in self.rows:
            if len(row) != 3 or not all(_is_real(v) and np.isfinite(v) for v in row):
                raise ConfigError("partition cell row", row, "must be 3 finite numbers (h1, h2, h0)")
        if isinstance(self.model, (bool, np.bool_)) or not isinstance(self.model, (int, np.integer)):
            raise ConfigError("partition cell model", self.model, "must be an integer (a model index)")
        if self.model < 0:
            raise ConfigError("partition cell model", self.model, "must be >= 0")


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


@dataclasses.dataclass(frozen=True)
class Partition:
    """A partition of the reference-model state space into cells (eq. `partition`)."""

    cells: tuple[Cell, ...]

    def __post_init__(self) -> None:
        if len(self.cells) == 0:
            raise ConfigError("partition", self.cells, "needs at least one cell")
        for k, cell in enumerate(self.cells):
            if not isinstance(cell, Cell):
                raise ConfigError(f"partition cell {k}", cell, "is not a Cell")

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
        """Raise ConfigError unless the cells name real models and every point of the plane lies in exactly one cell.

        Exact, in rational arithmetic on the rows as given: a cell is the set where
        each of its rows' affine functions h·[Δ;1] is negative (or ≤ 0), so whether a
        point lies in a cell depends only on the signs of all the rows at that point.
        Those signs are constant on each face of the arrangement of the rows' lines
        (each vertex, each open piece of a line, each open region between them), so
        one point per face (:func:`smrac._arrangement.face_points`) that lies in
        exactly one cell proves it for the whole face, and the faces cover R². A gap
        or an overlap, however thin or far out, contains a whole face and is found.

        ``scale`` only chooses how a gap is reported: the first point of a grid over
        ``±4 scale`` that lies in no cell, when there is one, else a point of the gap.
        """
        for k, cell in enumerate(self.cells):
            if cell.model >= n_models:
                raise ConfigError(f"partition cell {k} model", cell.model,
                                  f"there are only {n_models} reference models")
        lines = {line for cell in self.cells for row in cell.rows for line in [line_of(*row)] if line is not None}
        overlaps: dict[tuple[int, int], Point] = {}
        gap: Point | None = None
        for point in face_points(lines):
            inside = [k for k, cell in enumerate(self.cells) if _contains(cell, point)]
            if len(inside) > 1:
                overlaps.setdefault((inside[0], inside[1]), point)
            elif not inside and gap is None:
                gap = point
        if overlaps:
            (i, j), point = min(overlaps.items())
            shown = _shown(point, lambda p: _contains(self.cells[i], p) and _contains(self.cells[j], p))
            raise ConfigError("partition", f"cells {i} and {j}", f"overlap, e.g. at Δ_m = {shown}")
        if gap is not None:
            shown = self._grid_gap(scale) or _shown(gap, lambda p: not any(_contains(c, p) for c in self.cells))
            raise ConfigError("partition", f"Δ_m = {shown}", "lies in no cell: the cells must cover the plane")

    def _grid_gap(self, scale: float) -> str | None:
        """The first point of an 81 × 81 grid over ±4 scale that the compiled loop finds in no cell, as text."""
        H, strict, start, model = self.arrays()
        axis = np.linspace(-4.0 * scale, 4.0 * scale, 81)
        for p in axis:
            for v in axis:
                if region_of(H, strict, start, model, p, v) < 0:
                    return f"({p:.4g}, {v:.4g})"
        return None


def _contains(cell: Cell, point: Point) -> bool:
    """Whether ``point`` lies in ``cell``, decided exactly."""
    x, y = point
    for (h1, h2, h0), strict in zip(cell.rows, cell.strict, strict=True):
        value = Fraction(h1) * x + Fraction(h2) * y + Fraction(h0)
        if value > 0 or (strict and value == 0):
            return False
    return True


def _shown(point: Point, holds: Callable[[Point], bool]) -> str:
    """``point`` as text, with as few digits (4 to 17) as keep the shown point where ``holds`` says."""
    for digits in (4, 6, 10, 17):
        x, y = (float(f"{float(c):.{digits}g}") for c in point)
        if holds((Fraction(x), Fraction(y))):
            break
    return f"({x:.{digits}g}, {y:.{digits}g})"


@kernel
def region_of(H: Any, strict: Any, cell_start: Any, cell_model: Any, dm1: float, dm2: float) -> int:
    """κ of eq. `indi`: the model index whose cell contains Δ_m = (dm1, dm2), or −1 if none.

    The partition as :meth:`Partition.arrays` gives it, or as the Model's tuples.
    """
    for c in range(len(cell_model)):
        inside = True
        for k in range(cell_start[c], cell_start[c + 1]):
            h = H[k]  # a row of the (R, 3) array, or the Model's tuple of rows
            v = h[0] * dm1 + h[1] * dm2 + h[2]
            if (strict[k] and not v < 0.0) or (not strict[k] and not v <= 0.0):
                inside = False
                break
        if inside:
            return cell_model[c]
    return -1


#: The largest entry of a model, Q, P or Γ matrix: below √(float64 max) ≈ 1.3e154, so that the
#: products of two entries (AᵀP, the RK4 stages) stay finite and numpy never warns of an overflow.
MAX_MATRIX_ENTRY = 1e150


def as_matrix(value: Sequence[Sequence[float]] | NDArray[np.float64], field: str) -> NDArray[np.float64]:
    """A finite (2, 2) float matrix of numbers (not text, not booleans), or ConfigError naming ``field``."""
    try:
        if not isinstance(value, np.ndarray) and not all(_is_real(v) for v in np.asarray(value, dtype=object).ravel()):
            raise TypeError("not numbers")
        M = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(field, value, "must be a 2x2 matrix of numbers") from exc
    if M.shape != (2, 2) or not np.all(np.isfinite(M)):
        raise ConfigError(field, value, "must be a finite 2x2 matrix")
    if np.abs(M).max() > MAX_MATRIX_ENTRY:
        raise ConfigError(field, value, f"has an entry beyond ±{MAX_MATRIX_ENTRY:g} (its products would overflow)")
    return M
