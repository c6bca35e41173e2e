"""The error hierarchy of smrac.

Every error that a user can cause is a :class:`SmracError`. Its message is one
line that names the offending field and its value, so that the command line
and the dashboard can show it as it is.
"""

from __future__ import annotations

from smrac.text import one_line

__all__ = ["ClusterError", "ConfigError", "CqlfError", "SimulationError", "SmracError", "UrdfError"]


class SmracError(Exception):
    """Base class of every error smrac raises on purpose."""


class ConfigError(SmracError, ValueError):
    """A parameter is out of its domain.

    Args:
        field: the parameter's name, as the user spells it (``"phi"``).
        value: the offending value.
        reason: what is wrong with it, completing "field = value: ...".
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        # one line whatever a name from a file inside field or reason holds (smrac.text)
        super().__init__(f"{one_line(field)} = {_short(value)}: {one_line(reason)}")


class UrdfError(ConfigError):
    """The URDF is missing, malformed, or not the planar two-revolute chain."""


class CqlfError(ConfigError):
    """No common quadratic Lyapunov function exists for the chosen models."""


class SimulationError(SmracError, RuntimeError):
    """The simulation reached a state it cannot continue from (non-finite, no region)."""


class ClusterError(SmracError, RuntimeError):
    """The Dask cluster failed under a sweep (its scheduler lost, a chunk given up): not the input's fault.

    The chunks finished before it are on disk; the command line exits with status 3 and
    says to rerun with ``--resume``.
    """


def _short(value: object) -> str:
    text = repr(value) if isinstance(value, str) else str(value)
    text = " ".join(text.split())
    return text if len(text) <= 120 else text[:117] + "..."
