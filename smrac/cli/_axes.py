"""The text of ``smrac sweep``'s axes: ``--grid FIELD=START:STOP:COUNT`` or ``FIELD=V1,V2,...``, and
``--random FIELD=LOW:HIGH``, read into :class:`smrac.sweep.Axis` and :class:`smrac.sweep.RandomAxis`.

A bad axis is a ConfigError naming the flag (``grid`` or ``random``), the text and what is wrong with it.
"""

from __future__ import annotations

import math

import numpy as np

from smrac.errors import ConfigError
from smrac.sweep import SWEEP_FIELDS, Axis, RandomAxis

__all__ = ["MAX_AXIS_VALUES", "parse_grid", "parse_random"]

#: Values of one grid axis at most (each is checked alone against the base, ~0.3 ms).
MAX_AXIS_VALUES = 10_000


def _field(name: str, text: str, kind: str = "grid") -> str:
    """The swept field ``name`` of the axis ``text``; ``kind`` ("grid" or "random") names the flag in errors."""
    field = name.strip().replace("-", "_")
    if field not in SWEEP_FIELDS:
        raise ConfigError(kind, text, f"{field!r} is not a field a sweep can vary (one of {', '.join(SWEEP_FIELDS)})")
    return field


def _float(text: str, spec: str, what: str, kind: str = "grid") -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(kind, spec, f"{what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(kind, spec, f"{what} {text!r} is not finite")
    return value


def parse_grid(text: str) -> Axis:
    """``FIELD=START:STOP:COUNT`` (COUNT values from START to STOP inclusive) or ``FIELD=V1,V2,...``."""
    name, sep, values = text.partition("=")
    if not sep or not values.strip():
        raise ConfigError("grid", text, "must be FIELD=START:STOP:COUNT or FIELD=V1,V2,...")
    field = _field(name, text)
    if ":" in values:
        parts = values.split(":")
        if len(parts) != 3:
            raise ConfigError("grid", text, "a range is START:STOP:COUNT")
        start, stop = _float(parts[0], text, "start"), _float(parts[1], text, "stop")
        try:
            count = int(parts[2])
        except ValueError:
            raise ConfigError("grid", text, f"count {parts[2]!r} is not a whole number") from None
        if count < 1:
            raise ConfigError("grid", text, f"count {count} must be at least 1")
        if count > MAX_AXIS_VALUES:
            raise ConfigError("grid", text, f"count {count} is more than {MAX_AXIS_VALUES} values on one axis "
                                            "(each is checked alone; sample finer with --random)")
        if count == 1 and start != stop:
            raise ConfigError("grid", text, "one value needs START = STOP")
        grid = tuple(float(v) for v in np.linspace(start, stop, count))
    else:
        if values.count(",") >= MAX_AXIS_VALUES:
            raise ConfigError("grid", text[:60] + "...", f"lists more than {MAX_AXIS_VALUES} values on one axis")
        grid = tuple(_float(v, text, "value") for v in values.split(","))
    if len(set(grid)) != len(grid):
        raise ConfigError("grid", text, "repeats a value")
    return Axis(field, grid)


def parse_random(text: str) -> RandomAxis:
    """``FIELD=LOW:HIGH``: a field drawn from [LOW, HIGH] by the sampler."""
    name, sep, values = text.partition("=")
    parts = values.split(":")
    if not sep or len(parts) != 2:
        raise ConfigError("random", text, "must be FIELD=LOW:HIGH")
    field = _field(name, text, "random")
    low, high = _float(parts[0], text, "low", "random"), _float(parts[1], text, "high", "random")
    if not low < high:
        raise ConfigError("random", text, f"needs LOW < HIGH (got {low:g} and {high:g})")
    return RandomAxis(field, low, high)
