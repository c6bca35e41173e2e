"""What the charts and the phase plane are drawn from: the loop's recent history and the limits of the moment.

Both :mod:`app._plots` and :mod:`app._phase` read these, so they live apart from either: the plot panel
builds on the phase plane, and the imports point one way.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

__all__ = ["History", "PlotLimits"]

#: ``RealtimeLoop.history``: log column name -> its recent values (n,), sim time ``t`` among them.
History = Mapping[str, npt.NDArray[np.float64]]


@dataclasses.dataclass(frozen=True)
class PlotLimits:
    """The current safety limit L [m], threshold (1 − φ)L [m], switching gain c [s] and filter walls.

    ``switching_gain`` is c of the partition's switching variable σ = Δ_m1 + c Δ_m2,
    the quantity that is compared with the threshold; None for a custom partition.
    ``walls`` is per axis (lo, hi) [m], the band the braking filter keeps Δ_1 in;
    None when the controller has no filter.
    """

    limit: float
    threshold: float
    switching_gain: float | None = 0.0
    walls: tuple[tuple[float, float], ...] | None = None
