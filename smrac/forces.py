"""Human forces as tables: a recorded ``t,f_x,f_y[,f_z]`` CSV, and the battery ``smrac compare`` runs.

A :class:`ForceTable` is a zero-order hold: sample k holds on [t_k, t_{k+1}), and the force is zero
after the last sample. So **the last row must be zero**, at the time the push ends: a table whose
last row pushes is refused (ConfigError naming the row and its force), because that row would never
be applied (a push written as the one row ``0, 5, 0`` did nothing), and holding it for ever instead is
not a safe default either (a hand that lets go stops pushing). A push of 5 N along x for 2 s is::

    t,f_x,f_y
    0,5,0
    2,0,0

Like every force source it is saturated in norm at F_max by the step.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from smrac.errors import ConfigError

__all__ = ["ForceTable", "band_limited_noise", "bang_bang", "chirp", "square_wave", "step_force"]

Arr = NDArray[np.float64]


@dataclasses.dataclass(frozen=True, eq=False)
class ForceTable:
    """Samples of a human force (compared by identity: a table is one recording).

    Attributes:
        t: (n,) sample times [s], from 0, strictly increasing.
        f: (n, 2) (f_x, f_y) or (n, 3) (f_x, f_y, f_z) [N] held from each time to the next (f_z acts on a
            spatial arm only); the last row is zero (the force after the table's end).
        source: where it came from (a path, or the battery's name), for messages.
    """

    t: Arr
    f: Arr
    source: str = "table"

    def __post_init__(self) -> None:
        t, f = np.asarray(self.t, dtype=np.float64), np.asarray(self.f, dtype=np.float64)
        if t.ndim != 1 or t.shape[0] < 1 or f.ndim != 2 or f.shape[0] != t.shape[0] or f.shape[1] not in (2, 3):
            raise ConfigError("force-from", self.source, "needs rows of t, f_x, f_y (and optionally f_z)")
        if not np.all(np.isfinite(t)) or t[0] != 0.0:
            raise ConfigError("force-from", self.source, "must start at t = 0 with finite times")
        bad = np.flatnonzero(np.diff(t) <= 0.0)
        if bad.size:
            raise ConfigError("force-from", self.source,
                              f"has times that do not increase (row {bad[0] + 2}, t = {t[bad[0] + 1]:g} s)")
        rows = np.flatnonzero(~np.isfinite(f).all(axis=1))
        if rows.size:
            k = int(rows[0])
            raise ConfigError("force-from", self.source,
                              f"row {k + 1} (t = {t[k]:g} s) has force ({', '.join(f'{v:g}' for v in f[k])}): "
                              "must be finite")
        if np.any(f[-1] != 0.0):
            k = f.shape[0]
            raise ConfigError("force-from", self.source,
                              f"row {k} (t = {t[-1]:g} s), the last, has force ({', '.join(f'{v:g}' for v in f[-1])}) "
                              "N, which is never applied (the force is zero after the last row): end the table "
                              "with a zero row at the time the push ends")
        object.__setattr__(self, "t", np.ascontiguousarray(t))
        object.__setattr__(self, "f", np.ascontiguousarray(f))

    def check_axes(self, n_axes: int) -> None:
        """ConfigError if the table pushes along an axis the arm's task does not have (a non-zero f_z on a
        planar arm, ``n_axes = 2``), rather than dropping that push without a word."""
        if self.f.shape[1] <= n_axes:
            return
        pushed = np.flatnonzero((self.f[:, n_axes:] != 0.0).any(axis=1))
        if pushed.size:
            k = int(pushed[0])
            raise ConfigError("force-from", self.source,
                              f"row {k + 1} (t = {self.t[k]:g} s) has f_z = {self.f[k, n_axes]:g} N, and this arm's "
                              f"task has no z axis ({n_axes} task axes): drop the column or make it 0")

    @property
    def end(self) -> float:
        """The time [s] of the last (zero) row: the force is zero from then on."""
        return float(self.t[-1])

    @classmethod
    def sampled(cls, t: Arr, fx: Arr, fy: Arr, source: str) -> ForceTable:
        """A table from samples at times ``t``, with a closing zero row one step after the last."""
        t = np.asarray(t, dtype=np.float64)
        step = float(t[1] - t[0]) if t.shape[0] > 1 else 1.0
        return cls(np.append(t, t[-1] + step), np.column_stack([np.append(fx, 0.0), np.append(fy, 0.0)]), source)


# --- the battery's forces, all |F| ≤ F_max (the step saturates them too) -------------


def step_force(duration: float, dt: float, f_max: float, direction: tuple[float, float] = (1.0, 0.0)) -> ForceTable:
    """F_max along ``direction`` from t = 0 for ``duration`` s."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    return ForceTable(np.array([0.0, duration]), np.array([f_max * d, [0.0, 0.0]]), f"step {tuple(d.round(3))}")


def square_wave(duration: float, dt: float, f_max: float, hz: float = 0.25) -> ForceTable:
    """±F_max on x at ``hz`` (a half period each way)."""
    half = 0.5 / hz
    t = np.arange(0.0, duration, half)
    sign = np.where(np.arange(t.shape[0]) % 2 == 0, 1.0, -1.0)
    return ForceTable.sampled(t, f_max * sign, 0.0 * t, f"square {hz:g} Hz")


def chirp(duration: float, dt: float, f_max: float, f0: float = 0.05, f1: float = 3.0) -> ForceTable:
    """F_max sin(2π ∫ f(t) dt) on x, f from ``f0`` to ``f1`` Hz linearly over ``duration``."""
    t = np.arange(0.0, duration, dt)
    phase = 2.0 * np.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t * t)
    return ForceTable.sampled(t, f_max * np.sin(phase), 0.0 * t, f"chirp {f0:g}-{f1:g} Hz")


def bang_bang(duration: float, dt: float, f_max: float, seed: int, mean_hold: float = 0.4) -> ForceTable:
    """F_max in a random direction, switched at random (exponential) times: seeded."""
    rng = np.random.default_rng(seed)
    times = [0.0]
    while times[-1] < duration:
        times.append(times[-1] + float(rng.exponential(mean_hold)))
    t = np.array(times[:-1])
    angle = rng.uniform(0.0, 2.0 * np.pi, t.shape[0])
    return ForceTable.sampled(t, f_max * np.cos(angle), f_max * np.sin(angle), f"bang-bang seed {seed}")


def band_limited_noise(duration: float, dt: float, f_max: float, seed: int, hz: float = 2.0) -> ForceTable:
    """White noise low-passed at ``hz`` (FFT brick wall) on both axes, scaled so that max |F| = F_max: seeded."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, dt)
    freq = np.fft.rfftfreq(t.shape[0], dt)
    channels = []
    for _ in range(2):
        spectrum = np.fft.rfft(rng.normal(size=t.shape[0]))
        spectrum[freq > hz] = 0.0
        channels.append(np.fft.irfft(spectrum, n=t.shape[0]))
    fx, fy = channels
    scale = f_max / float(np.hypot(fx, fy).max())
    return ForceTable.sampled(t, scale * fx, scale * fy, f"noise {hz:g} Hz seed {seed}")
