"""Whether the certified controller's whole certificate holds at a configuration: a sweep's ``certified``
column, the region its safety maps outline (docs/safety.md).

The two certificates behind it are derived once per distinct set of the fields they read and then cached
where they are derived (:func:`smrac.controllers.certified_partition`, :func:`smrac.controllers.certified_walls`),
so asking it of every scenario of a sweep costs little more than asking it once.
"""

from __future__ import annotations

from smrac.arm_setup import arm_setup
from smrac.config import SimConfig
from smrac.controllers import certified_partition, certified_walls
from smrac.errors import SmracError

__all__ = ["certified_here"]


def _partition_holds(config: SimConfig) -> bool:
    """Whether the partition's certificate holds (as the certified controller would run it) at ``config``."""
    try:
        cert, _ = certified_partition(config)
    except SmracError:
        return False
    return bool(cert.feasible)


def certified_here(config: SimConfig) -> bool:
    """Whether the certified controller's whole certificate holds at ``config``: the partition's (L, φ, F_max,
    dt; ~2 ms per new φ, docs/sweeps.md) and the end-effector's (docs/safety.md, sections 8 and 9: the tracking
    margin and the torque, ~1 s once per distinct set of the fields it reads, then cached; on a chain, its
    sampled certificate, a few seconds more per new box)."""
    if not _partition_holds(config):
        return False
    try:
        _, tracking = certified_walls(config, arm_setup(config).plan_arm(config))
    except SmracError:
        return False
    return tracking.holds
