"""Whether the arm's sampled PD loop is stable at the chosen step.

The feedback-linearizing controller makes the arm a unit double integrator in
Cartesian space, ë = u, and the loop computes the PD acceleration once per step
and holds it (eq. `controleff`, τ held over the step). Per axis the error then
evolves exactly as the zero-order-hold map

    [e; ė]_{k+1} = Φ [e; ė]_k,   Φ = [[1 − ½K_p dt², dt − ½K_d dt²], [−K_p dt, 1 − K_d dt]],

whose characteristic polynomial z² − (2 − a/2 − b) z + (1 − b + a/2), a = K_p dt²,
b = K_d dt, has both roots inside the unit circle (Jury) iff a > 0, b < 2 and
b > a/2, i.e. K_d > ½ K_p dt. Outside that region the arm diverges whatever
the admittance does; a K_p or K_d from a slider or a file is checked here first.
"""

from __future__ import annotations

import math

import numpy as np

from smrac.errors import ConfigError

__all__ = ["MIN_RATE", "check_pd_step", "pd_step_matrix", "slowest_rate"]

#: [1/s] the slowest decay the tracking error may have: K_p → 0 leaves a pole near s = 0,
#: and an error that takes longer than ~17 min to shrink by e is no tracking at all.
MIN_RATE = 1e-3


def pd_step_matrix(kp: float, kd: float, dt: float) -> np.ndarray:
    """Φ (2, 2): the tracking error's one-step map under the held PD acceleration."""
    return np.array([[1.0 - 0.5 * kp * dt * dt, dt - 0.5 * kd * dt * dt], [-kp * dt, 1.0 - kd * dt]])


def slowest_rate(kp: float, kd: float) -> float:
    """[1/s] −Re of the slower root of s² + K_d s + K_p (computed without cancellation)."""
    disc = kd * kd - 4.0 * kp
    return kd / 2.0 if disc < 0.0 else 2.0 * kp / (kd + math.sqrt(disc))


def check_pd_step(kp: float, kd: float, dt: float) -> None:
    """ConfigError naming K_p unless the sampled PD loop is stable (Jury, in a form free of
    underflow: K_p > 0, K_d dt < 2, K_d > ½ K_p dt) and settles at a useful rate."""
    if not (kp > 0.0 and kd * dt < 2.0 and kd > 0.5 * kp * dt):
        raise ConfigError("kp", kp, f"with kd = {kd:g} makes the arm's sampled PD loop unstable at dt = {dt:g} s "
                                    f"(needs kd > kp·dt/2 = {0.5 * kp * dt:g} and kd·dt < 2)")
    rate = slowest_rate(kp, kd)
    if rate < MIN_RATE:
        raise ConfigError("kp", kp, f"with kd = {kd:g} makes the arm's loop too slow to settle "
                                    f"(its error decays at {rate:.3g} 1/s; needs >= {MIN_RATE:g})")
