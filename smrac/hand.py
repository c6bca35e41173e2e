"""Where a hand point may be: the annulus around the arm's base that the dashboard and a replay clamp it to
(for a spatial arm's 3-D point, the spherical shell of the same radii).

One implementation, :func:`clamp_hands`, serves both: the dashboard's drag
(``app._drag``, one point at a time) and :func:`smrac.csv_log.read_hand_csv` (a
whole recording at once), so a replay sees the hand the live loop would have.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["HAND_MIN_RADIUS", "HAND_REACH_MARGIN", "HandWorkspace", "chain_reach", "clamp_hands"]

Point = tuple[float, ...]

HAND_MIN_RADIUS = 0.05  # [m] keeps the hand off the base, where the two-link Jacobian is singular for l1 = l2
HAND_REACH_MARGIN = 0.05  # [m] the hand point stays this far inside the arm's reach
#: A point within this relative distance of the annulus counts as inside, so that clamping is
#: idempotent: a clamped point, recorded and read back, is not moved again by rounding (a replay
#: of a recorded drag stays bit for bit the same).
_ROUNDING = 1e-12


def clamp_hands(points: ArrayLike, r_min: float, r_max: float) -> NDArray[np.float64]:
    """Points (..., 2) [m] moved radially into ``r_min ≤ |p| ≤ r_max``; others returned unchanged, bit for bit.

    A row with a NaN (no hand) is left as it is; the base itself goes to
    ``(r_min, 0)``. Huge coordinates (up to the float64 maximum) keep their
    direction: the radius is computed on the point scaled by its largest
    coordinate, so it cannot overflow.

    Raises:
        ValueError: a coordinate is infinite (not a point at all).
    """
    p = np.array(points, dtype=np.float64)
    if np.isinf(p).any():
        raise ValueError(f"hand points must be finite or NaN (no hand), got {points!r}")
    x, y = p[..., 0].copy(), p[..., 1].copy()
    scale = np.maximum(np.abs(x), np.abs(y))  # NaN for a row without a hand
    live = scale > 0.0
    safe = np.where(live, scale, 1.0)
    ux, uy = x / safe, y / safe  # |(ux, uy)| in [1, √2] where live: no overflow, no underflow
    unit = np.where(live, np.hypot(ux, uy), 1.0)
    with np.errstate(over="ignore"):
        r = unit * safe  # may round to inf for |p| near 1.8e308: then it is simply "too far"
    too_far = live & (r > r_max * (1.0 + _ROUNDING))
    too_near = live & (r < r_min * (1.0 - _ROUNDING))
    target = np.where(too_far, r_max, r_min)
    move = too_far | too_near
    p[..., 0] = np.where(move, ux / unit * target, x)
    p[..., 1] = np.where(move, uy / unit * target, y)
    base = scale == 0.0
    p[..., 0] = np.where(base, r_min, p[..., 0])
    p[..., 1] = np.where(base, 0.0, p[..., 1])
    return p


@dataclasses.dataclass(frozen=True)
class HandWorkspace:
    """The annulus ``r_min ≤ |p| ≤ r_max`` [m] around the arm's base that the hand point is clamped to.

    The defaults are those of the default arm (reach 1.7 m).
    """

    r_min: float = HAND_MIN_RADIUS
    r_max: float = 1.65

    @classmethod
    def for_reach(cls, reach: float) -> HandWorkspace:
        """The annulus for an arm of outer reach ``reach`` [m]: up to ``reach − HAND_REACH_MARGIN``."""
        return cls(r_max=reach - HAND_REACH_MARGIN)

    def clamp(self, point: Point) -> Point:
        """Return ``point`` (x, y), or (x, y, z) [m], moved radially into ``[r_min, r_max]`` (unchanged when inside).

        Raises:
            ValueError: a coordinate is not finite.
        """
        if len(point) == 3:
            return self._clamp_3d(point)
        x, y = float(point[0]), float(point[1])
        if not (np.isfinite(x) and np.isfinite(y)):
            raise ValueError(f"hand point must be finite, got {point!r}")
        cx, cy = clamp_hands((x, y), self.r_min, self.r_max)
        return (float(cx), float(cy))

    def _clamp_3d(self, point: Point) -> Point:
        """:meth:`clamp` of a 3-D point: into the spherical shell ``r_min ≤ |p| ≤ r_max`` about the base."""
        p = np.array([float(v) for v in point])
        if not np.isfinite(p).all():
            raise ValueError(f"hand point must be finite, got {point!r}")
        r = float(np.linalg.norm(p))
        if r == 0.0:
            return (self.r_min, 0.0, 0.0)
        if r > self.r_max * (1.0 + _ROUNDING):
            p *= self.r_max / r
        elif r < self.r_min * (1.0 - _ROUNDING):
            p *= self.r_min / r
        return (float(p[0]), float(p[1]), float(p[2]))

    def clamp_many(self, points: ArrayLike) -> NDArray[np.float64]:
        """:func:`clamp_hands` with this annulus (NaN rows: no hand, left alone)."""
        return clamp_hands(points, self.r_min, self.r_max)


def chain_reach(origin_p: ArrayLike, ee_p: ArrayLike, prismatic_travel: ArrayLike = ()) -> float:
    """An upper bound [m] on how far a serial arm's end-effector gets from its base: the lengths of its
    joint offsets (``Chain.origin_p`` (n, 3), ``Chain.ee_p`` (3,)) plus its prismatic joints' largest travel."""
    offsets = float(np.linalg.norm(np.asarray(origin_p, dtype=np.float64), axis=-1).sum())
    travel = np.abs(np.asarray(prismatic_travel, dtype=np.float64))
    return offsets + float(np.linalg.norm(np.asarray(ee_p, dtype=np.float64))) + float(
        travel[np.isfinite(travel)].sum())
