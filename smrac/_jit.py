"""One place that says how smrac compiles its hot math.

Every kernel is compiled by numba in nopython mode and cached on disk next to
the source, so that only the very first run pays the compile cost.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])


def kernel(fn: F) -> F:
    """Compile ``fn`` as a cached, nopython numba kernel (no fastmath: results stay IEEE)."""
    compiled: Any = numba.njit(cache=True, nogil=True)(fn)
    return compiled
