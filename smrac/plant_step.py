"""One step of the plant alone: the arm under a held torque and force, for a loop that steps a plant beside a
controller it does not own (the controller object's benchmark, and its tests against ``smrac run``).

:func:`plant_rk4` takes the arm's arrays as the step takes them (:data:`smrac.model.Arm`: None for the
two-link's closed forms, else a chain's), and numba compiles each kind as a function of its own: the caller
does not ask which arm it has. Both are the step's own RK4 (:func:`smrac.step.arm_rk4`,
:func:`smrac.step.chain_rk4`), so a loop through it reproduces ``smrac run``'s plant bit for bit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel
from smrac.model import Arm, Model
from smrac.step import arm_rk4, chain_rk4, plant_joints

__all__ = ["plant_rk4"]

Arr = NDArray[np.float64]


@kernel
def plant_rk4(m: Model, arm: Arm, tau: Arr, f: Arr, q: Arr, qd: Arr, q_out: Arr, qd_out: Arr,
              work: Arr | None = None, stages: Arr | None = None) -> None:
    """One classic RK4 step of ``m.dt`` of ``m``'s plant from (q, q̇) into (``q_out``, ``qd_out``) under the
    joint torque ``tau`` (n,) [N m] and the force ``f`` (≥ n_axes,) [N] at the end-effector, both held over the
    step. ``work``, ``stages``: a chain's scratch (:func:`smrac.step.chain_rk4`; None: allocated)."""
    if arm is None:
        q_out[0], q_out[1], qd_out[0], qd_out[1] = arm_rk4(m, tau[0], tau[1], f[0], f[1], q[0], q[1], qd[0], qd[1])
    else:
        chain_rk4(m.dt, plant_joints(m), arm[1], arm[2], tau, f, q, qd, q_out, qd_out, work, stages)
