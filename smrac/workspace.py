"""Where a chain's end-effector can go: its task axes, inverse kinematics, and the safety box's cover.

For the two-link arm these are closed forms (:mod:`smrac.arm`, :mod:`smrac.system`); for any other
arm (:mod:`smrac.robot`) they are numerical, and this module says so in what it reports: the box is
checked by sampling, not proven.

- :func:`task_axes`: 2 for a planar arm (every revolute axis along the base's z, every prismatic
  axis across it: the end-effector moves in the base's xy plane), else 3.
- :func:`inverse_kinematics`: damped Newton on the task (position, and for 3 axes the orientation),
  from a seed, within the joint limits.
- :func:`check_box`: the box's corners, edge midpoints, face centres and seeded interior points, each
  reached by continuation from the initial configuration; the smallest σ(J) met on the way.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from smrac.controller import orientation_error
from smrac.errors import ConfigError
from smrac.robot.chain import Chain
from smrac.robot.dynamics import forward_kinematics, jacobian

__all__ = ["BoxCover", "check_box", "inverse_kinematics", "task_axes"]

Arr = NDArray[np.float64]
_orientation_error = cast(Any, orientation_error).py_func  # plain numpy: IK runs once, no compile

#: [m] an IK solution is accepted within this distance of its target (and 1e-6 rad of its orientation).
IK_TOLERANCE = 1e-9
#: [m] the smallest singular value of J's position rows the box must keep, with margin over the step's stop.
BOX_SIGMA_MIN = 0.05
BOX_SAMPLES = 64  # seeded interior points, beside the corners, edges and faces


def task_axes(chain: Chain) -> int:
    """2 when the arm is planar in the base's xy plane, else 3."""
    R = np.eye(3)
    for j in range(chain.n):
        R = R @ chain.origin_R[j]
        axis = R @ chain.axis[j]
        along_z = abs(abs(axis[2]) - 1.0) < 1e-9
        across_z = abs(axis[2]) < 1e-9
        if not (along_z if chain.jtype[j] == 0 else across_z):
            return 3
    return 2


def _error(chain: Chain, q: Arr, target: Arr, R_target: Arr | None) -> tuple[Arr, Arr]:
    p, R = forward_kinematics(chain, q)
    J = jacobian(chain, q)
    na = target.shape[0]
    e = target - p[:na]
    rows = J[:na]
    if R_target is not None:
        e = np.concatenate([e, _orientation_error(R, tuple(R_target.reshape(-1)))])
        rows = np.vstack([rows, J[3:]])
    return e, rows


def inverse_kinematics(chain: Chain, target: Arr, seed: Arr, R_target: Arr | None = None,
                       iterations: int = 200) -> Arr | None:
    """Joint positions that put the end-effector at ``target`` (n_a,) [m] (and its orientation at
    ``R_target``), from ``seed``, within the joint limits; None when damped Newton does not get there."""
    q = np.clip(np.asarray(seed, dtype=np.float64).copy(), chain.lower, chain.upper)
    for _ in range(iterations):
        e, rows = _error(chain, q, target, R_target)
        na = target.shape[0]
        if np.linalg.norm(e[:na]) < IK_TOLERANCE and (R_target is None or np.linalg.norm(e[na:]) < 1e-6):
            return q
        damping = 1e-4 + 1e-2 * min(1.0, float(np.linalg.norm(e)))
        step = rows.T @ np.linalg.solve(rows @ rows.T + damping * np.eye(rows.shape[0]), e)
        q = np.clip(q + step, chain.lower, chain.upper)
    return None


def sigma_min(chain: Chain, q: Arr, n_axes: int) -> float:
    """The smallest singular value of J's position rows [m]."""
    return float(np.linalg.svd(jacobian(chain, q)[:n_axes], compute_uv=False)[-1])


@dataclasses.dataclass(frozen=True)
class BoxCover:
    """What sampling found of the box: every sample reached, and the smallest σ(J) met [m]."""

    samples: int
    sigma_min: float
    where: tuple[float, ...]  # the sample with that σ


def check_box(chain: Chain, q0: Arr, x_d: Arr, limit: float, R_target: Arr | None = None,
              seed: int = 0) -> BoxCover:
    """Reach the box |x − x_d| ≤ L by continuation from q0 (straight lines from x_d), sampled.

    Raises:
        ConfigError: (field ``limit``) a sample the arm cannot reach, or one where σ(J) < BOX_SIGMA_MIN.
    """
    na = x_d.shape[0]
    unit = [np.array(v, dtype=np.float64) for v in itertools.product((-1.0, 0.0, 1.0), repeat=na) if any(v)]
    rng = np.random.default_rng(seed)
    points = unit + list(rng.uniform(-1.0, 1.0, size=(BOX_SAMPLES, na)))
    worst, where = math.inf, tuple(float(v) for v in x_d)
    for u in points:
        q = q0
        for s in (0.25, 0.5, 0.75, 1.0):  # continuation along the ray from x_d, on q0's branch
            target = x_d + s * limit * u
            found = inverse_kinematics(chain, target, q, R_target)
            if found is None:
                shown = ", ".join(f"{v:.3g}" for v in target)
                raise ConfigError("limit", limit, f"puts ({shown}) m of the safety box out of the arm's reach "
                                                  "from its initial configuration (sampled)")
            q = found
            sigma = sigma_min(chain, q, na)
            if sigma < worst:
                worst, where = sigma, tuple(float(v) for v in target)
    if worst < BOX_SIGMA_MIN:
        shown = ", ".join(f"{v:.3g}" for v in where)
        raise ConfigError("limit", limit, f"lets the arm near a singular configuration at ({shown}) m "
                                          f"(σ_min(J) = {worst:.3g} m < {BOX_SIGMA_MIN} m, sampled)")
    return BoxCover(len(points), worst, where)
