"""The generalized-momentum observer (De Luca and Mattone, ICRA 2003; De Luca et al., IROS 2006): the external
joint torque from q, q̇, the applied torque and the model, with no force sensor; and the task force from it.

========  ==========================================  ==========
code      symbol                                      unit
========  ==========================================  ==========
gain      K_O, the observer's gain (its bandwidth)    1/s
r         r ≈ τ_ext, the residual (n,)                N m
M, h      M(q) (n, n), h = C(q, q̇) q̇ + g(q) (n,)     kg m², N m
tau       τ̄, the applied torque's mean over a step    N m
J         the geometric Jacobian (6, n), rows 0–2     m/rad
f         F̂ = J_v^{+T} r (n_axes,)                    N
========  ==========================================  ==========

**The observer.** With p = M q̇ and Ṁ = C + Cᵀ, the arm's ``M q̈ + C q̇ + g = τ + τ_ext`` reads
``ṗ = τ + Cᵀq̇ − g + τ_ext``, and the residual

    r(t) = K_O (p(t) − p(0) − ∫₀ᵗ (τ + Cᵀq̇ − g + r) ds)

obeys ``ṙ = K_O (τ_ext − r)`` on the exact model: a first-order low-pass of τ_ext, time constant 1/K_O.

**Its discretisation** (:func:`observer_update`), per interval [t_{k−1}, t_k] of length dt. Since
Cᵀq̇ − g = Ṁq̇ − h, the impulse the model does not explain is

    Δ_k = ∫ (ṗ − τ − Ṁq̇ + h) ds ≈ M̄ (q̇_k − q̇_{k−1}) − dt τ̄ + dt h̄,   M̄ = (M_k + M_{k−1})/2, h̄ likewise

(the trapezoid on ∫Ṁq̇ = ΔM · q̇̄ and on h: exact to O(dt³) per interval, where the momentum's own change
M_k q̇_k − M_{k−1} q̇_{k−1} is exact), which is ∫ τ_ext ds on the exact model. The filter is then advanced
exactly for a τ_ext constant over the interval:

    r_k = a r_{k−1} + (1 − a) Δ_k / dt,   a = exp(−K_O dt).

It is stable for every K_O > 0 (0 < a < 1); a step of τ_ext at a sample time gives r_k = τ_ext (1 − e^{−K_O t_k})
exactly. K_O dt ≤ 1 is required (:func:`check_gain`): above the sampling rate the estimate would be one
interval's Δ_k / dt, unfiltered, where the quadrature's O(dt²) error and the measurement's noise divided by
dt are all there is. The error after the transient, for |τ̇_ext| ≤ R and zero error at the start, is
|τ_ext − r| ≤ (R / K_O) · (x/2) coth(x/2), x = K_O dt (docs/franka.md, "The momentum observer"), per joint,
on the exact model: the model's own error (a payload, heavier links) appears in r in full.

**The task force** (:func:`task_force`): ``F̂ = (J_v J_vᵀ + λ² I)⁻¹ J_v r`` on the task rows J_v, which is
J_v^{+T} r (exact: J_v^{+T} J_vᵀ = I for a full-rank J_v) above σ_min(J_v) = :data:`OBSERVER_SIGMA`, damped
below it (λ² rising smoothly to OBSERVER_SIGMA², Nakamura's schedule, as the controller's damped inverse).

The kernels allocate nothing: the observer's state is one (3 + n, n) array (:func:`observer_state`), its
scratch another.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel
from smrac.errors import ConfigError
from smrac.robot.dynamics import cholesky_factor, cholesky_solve, smallest_eigenvalue_pd

__all__ = ["MAX_GAIN_STEP", "OBSERVER_GAIN", "OBSERVER_SIGMA", "ROW_H", "ROW_M", "ROW_QD", "ROW_R", "check_gain",
           "discrete_factor", "force_work", "observer_start", "observer_state", "observer_update", "task_force"]

Arr = NDArray[np.float64]

#: [1/s] the default gain K_O: a time constant of 20 ms (docs/franka.md, "The momentum observer").
OBSERVER_GAIN = 50.0
#: The largest K_O dt: the observer's bandwidth at most the sampling rate (module docstring).
MAX_GAIN_STEP = 1.0
#: [m] σ_min of the task rows of J below which the force's solve is damped (the step stops at 1e-2 m).
OBSERVER_SIGMA = 0.02
# The state's rows: r (the estimate of τ_ext), q̇ and h at the last sample, then M at the last sample (n rows).
ROW_R, ROW_QD, ROW_H, ROW_M = 0, 1, 2, 3


def check_gain(gain: object, dt: float) -> float:
    """K_O as a float, or ConfigError (field ``observer_gain``): it must be > 0 with K_O dt ≤ MAX_GAIN_STEP."""
    if isinstance(gain, bool) or not isinstance(gain, (int, float)) or not math.isfinite(gain) or not gain > 0.0:
        raise ConfigError("observer_gain", gain, "must be a number > 0 1/s")
    if gain * dt > MAX_GAIN_STEP:
        raise ConfigError("observer_gain", gain, f"K_O dt = {gain * dt:.4g} at dt = {dt:g} s: must be <= "
                                                 f"{MAX_GAIN_STEP:g} (the observer's bandwidth at most the sampling "
                                                 f"rate, K_O <= {MAX_GAIN_STEP / dt:g} 1/s)")
    return float(gain)


def discrete_factor(gain: float, dt: float) -> float:
    """(x/2) coth(x/2), x = K_O dt: the sampled observer's steady lag behind a ramp of τ_ext, relative to the
    continuous R / K_O (1 + x²/12 + …; 1.0002 at K_O = 50 1/s, dt = 1 ms)."""
    x = 0.5 * gain * dt
    return x / math.tanh(x)


def observer_state(n: int) -> Arr:
    """The observer's state (3 + n, n): r, q̇ and h at the last sample, M at the last sample."""
    return np.zeros((ROW_M + n, n))


def force_work(n_axes: int) -> Arr:
    """The scratch of :func:`task_force` (2 n_axes + 3, n_axes)."""
    return np.zeros((2 * n_axes + 3, n_axes))


@kernel
def observer_start(qd: Arr, M: Arr, h: Arr, O: Arr) -> None:
    """The first sample: r = 0 (the arm at rest with no push, or the transient is the error), q̇, h, M kept."""
    n = qd.shape[0]
    for i in range(n):
        O[ROW_R, i] = 0.0
        O[ROW_QD, i], O[ROW_H, i] = qd[i], h[i]
        for j in range(n):
            O[ROW_M + i, j] = M[i, j]


@kernel
def observer_update(gain: float, dt: float, qd: Arr, tau: Arr, M: Arr, h: Arr, O: Arr) -> None:
    """One interval of length ``dt`` [s] ending at the sample (q̇ (n,), M (n, n), h (n,) of the model at it), under
    the applied torque's mean over it ``tau`` (n,) [N m]: r_k = a r_{k−1} + (1 − a) Δ_k / dt (module docstring),
    into ``O[ROW_R]``; the sample kept for the next. dt ≤ 0 keeps r and the last sample as they are."""
    if not dt > 0.0:
        return
    n = qd.shape[0]
    a = math.exp(-gain * dt)
    w = (1.0 - a) / dt
    for i in range(n):
        # Δ_i = Σ_j M̄_ij (q̇_j − q̇_prev,j) − dt τ̄_i + dt h̄_i
        impulse = dt * (0.5 * (h[i] + O[ROW_H, i]) - tau[i])
        for j in range(n):
            impulse += 0.5 * (M[i, j] + O[ROW_M + i, j]) * (qd[j] - O[ROW_QD, j])
        O[ROW_R, i] = a * O[ROW_R, i] + w * impulse
    for i in range(n):
        O[ROW_QD, i], O[ROW_H, i] = qd[i], h[i]
        for j in range(n):
            O[ROW_M + i, j] = M[i, j]


@kernel
def task_force(J: Arr, n_axes: int, r: Arr, W: Arr, f: Arr) -> float:
    """F̂ = (J_v J_vᵀ + λ² I)⁻¹ J_v r into ``f[:n_axes]`` [N], J_v = J[:n_axes] (the task rows), λ² = 0 above
    σ_min(J_v) = OBSERVER_SIGMA, rising to OBSERVER_SIGMA² at a singular J_v. ``W`` (2 n_axes + 3, n_axes):
    scratch (:func:`force_work`). Returns λ² [m²]."""
    na, n = n_axes, J.shape[1]
    G, L = W[0:na], W[na:2 * na]
    x, y, b = W[2 * na], W[2 * na + 1], W[2 * na + 2]
    for a in range(na):
        s = 0.0
        for j in range(n):
            s += J[a, j] * r[j]
        b[a] = s
        for c in range(na):
            s = 0.0
            for j in range(n):
                s += J[a, j] * J[c, j]
            G[a, c] = s
    threshold = OBSERVER_SIGMA * OBSERVER_SIGMA
    for a in range(na):
        for c in range(na):
            L[a, c] = G[a, c]
        L[a, a] -= threshold
    damping = 0.0
    if not cholesky_factor(L):  # σ_min² < threshold: the smallest eigenvalue of G decides the damping
        ratio = max(smallest_eigenvalue_pd(G, L, x, y), 0.0) / threshold
        damping = threshold * (1.0 - ratio * ratio)
    for a in range(na):
        for c in range(na):
            L[a, c] = G[a, c]
        L[a, a] += damping
    cholesky_factor(L)
    cholesky_solve(L, b, f)
    return damping
