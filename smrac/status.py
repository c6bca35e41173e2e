"""A run's status as a value: it reached its horizon, it stopped (what stopped it, and when), it was not
run (a configuration error), or its controller refused the configuration.

The library hands this value along (:class:`smrac.sim.RunResult`, :class:`smrac.batch.BatchResult`, the
worst-force search, the comparison's rows, the live loop's :attr:`smrac.realtime.RealtimeLoop.status`);
only the faces make text of it, with ``str()``: a summary, a command's line or JSON, a sweep's ``status``
column, the live snapshot's ``error``. That text is what saved tables hold, so it stays exactly what it has
always been:

================  =================================================
kind              text
================  =================================================
``ok``            ``ok``
``stopped``       ``<what stopped it> at t = <time, 4 decimals> s``
``config error``  ``config error: <the ConfigError's message>``
``refused``       ``refused: <why>``
================  =================================================

A table read back from disk holds only the text: :meth:`RunStatus.parse` is the one way back.
"""

from __future__ import annotations

import dataclasses
from typing import Literal, get_args

from smrac.step import OK, STATUS

__all__ = ["Kind", "RunStatus", "from_step"]

Kind = Literal["ok", "stopped", "config error", "refused"]
_KINDS: tuple[str, ...] = get_args(Kind)
_AT, _SECONDS = " at t = ", " s"  # a stopped run's time, between the two


@dataclasses.dataclass(frozen=True)
class RunStatus:
    """How a run ended.

    Attributes:
        kind: see the module's table.
        detail: what stopped the run (one of :data:`smrac.step.STATUS`; in the live loop also an exception's
            words), the configuration error or the refusal; empty for ``ok``.
        time: [s] the sim time a ``stopped`` run stopped at; None for the other kinds.
    """

    kind: Kind = "ok"
    detail: str = ""
    time: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"kind {self.kind!r} is not one of {', '.join(_KINDS)}")
        if (self.kind == "ok") != (not self.detail):
            raise ValueError(f"a status of kind {self.kind!r} {'has no' if self.kind == 'ok' else 'needs a'} detail")
        if (self.kind == "stopped") != (self.time is not None):
            raise ValueError(f"a status of kind {self.kind!r} {'needs a' if self.kind == 'stopped' else 'has no'} "
                             "time")

    @classmethod
    def stopped(cls, detail: str, time: float) -> RunStatus:
        return cls("stopped", detail, time)

    @classmethod
    def not_run(cls, error: Exception) -> RunStatus:
        """A scenario that could not be built: its ConfigError, as it prints."""
        return cls("config error", str(error))

    @classmethod
    def refused(cls, reason: str) -> RunStatus:
        return cls("refused", reason)

    @property
    def ok(self) -> bool:
        """Whether the run reached its horizon."""
        return self.kind == "ok"

    @property
    def cause(self) -> str:
        """The text without the time: what stopped the run, whenever it did (runs are counted by it)."""
        return self.detail if self.kind == "stopped" else str(self)

    def __str__(self) -> str:
        if self.kind == "ok":
            return "ok"
        if self.kind == "stopped":
            return f"{self.detail}{_AT}{self.time:.4f}{_SECONDS}"
        return f"{self.kind}: {self.detail}"

    @classmethod
    def parse(cls, text: str) -> RunStatus:
        """The status whose text is ``text`` (a saved table's ``status`` cell): ``str(parse(t)) == t``."""
        if text == "ok":
            return cls()
        for kind in ("config error", "refused"):
            if text.startswith(f"{kind}: "):
                return cls(kind, text[len(kind) + 2:])
        detail, at, when = text.rpartition(_AT)
        if at and when.endswith(_SECONDS):
            try:
                return cls.stopped(detail, float(when.removesuffix(_SECONDS)))
            except ValueError:
                pass
        raise ValueError(f"not a run's status: {text!r}")


def from_step(code: int, steps: int, dt: float) -> RunStatus:
    """The status of a run whose compiled step returned ``code`` (:data:`smrac.step.STATUS`) after ``steps``
    steps of ``dt`` [s]."""
    return RunStatus() if code == OK else RunStatus.stopped(STATUS[code], steps * dt)
