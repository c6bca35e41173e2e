"""Where an arm's end-effector can go: its task axes, inverse kinematics, the safety box's cover, and
the two-link's singular band.

For the two-link arm these are closed forms (:mod:`smrac.arm`, :func:`singular_band`,
:func:`box_reaches_singular`); for any other arm (:mod:`smrac.robot`) they are numerical, and this
module says so in what it reports: the box is checked by sampling, not proven.

- :func:`task_axes`: 2 for a planar arm (every revolute axis along the base's z, every prismatic
  axis across it: the end-effector moves in the base's xy plane), else 3.
- :func:`inverse_kinematics`: damped Newton on the task (position, and for 3 axes the orientation),
  from a seed, within the joint limits.
- :func:`check_box`: the box's corners, edge midpoints, face centres and seeded interior points, each
  reached by continuation from the initial configuration; the smallest σ(J) met on the way.
- :func:`singular_band`, :func:`box_reaches_singular`: the two-link's radii where |det J| < MIN_DET_J,
  the step's stop, and whether the box meets them (the controllers and the build ask them).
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
from smrac.robot.two_link import ArmGeometry
from smrac.step import MIN_DET_J

__all__ = ["BoxCover", "box_reaches_singular", "check_box", "inverse_kinematics", "singular_band", "task_axes",
           "task_error"]

Arr = NDArray[np.float64]
_orientation_error = cast(Any, orientation_error).py_func  # plain numpy: IK runs once, no compile

#: [m] an IK solution is accepted within this distance of its target (and 1e-9 rad of its orientation).
IK_TOLERANCE = 1e-12
#: [m] the smallest singular value of J's position rows the box must keep, with margin over the step's stop.
BOX_SIGMA_MIN = 0.05
MAX_IK_STEP = 0.2  # [rad or m] per Newton step
BOX_SAMPLES = 64  # seeded interior points, beside the corners, edges and faces
CONTINUATION = 4  # IK steps along each ray from x_d to a sample of the box


def task_axes(chain: Chain) -> int:
    """2 when the arm is planar in the base's xy plane, else 3.

    Raises:
        ConfigError: (field ``urdf``) an arm planar in another plane (its revolute axes all parallel, not
            to z), whose task smrac would take as x, y, z where it has two directions only.
    """
    R = np.eye(3)
    axes = []
    for j in range(chain.n):
        R = R @ chain.origin_R[j]
        axes.append((int(chain.jtype[j]), R @ chain.axis[j]))
    revolute = [a for kind, a in axes if kind == 0]
    if all(abs(abs(a[2]) - 1.0) < 1e-9 for a in revolute) and all(abs(a[2]) < 1e-9 for kind, a in axes if kind):
        return 2
    if revolute and all(abs(abs(a @ revolute[0]) - 1.0) < 1e-9 for a in revolute) and all(
            abs(a @ revolute[0]) < 1e-9 for kind, a in axes if kind):
        normal = ", ".join(f"{v:.3g}" for v in revolute[0])
        raise ConfigError("urdf", str(chain.path), f"is a planar arm whose joints turn about ({normal}), not the "
                                                   "base's z: smrac's planar task is the base's xy plane "
                                                   "(rotate the base link's joint so that they turn about z)")
    return 3


def task_error(chain: Chain, q: Arr, target: Arr, R_target: Arr | None) -> tuple[Arr, Arr]:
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
                       iterations: int = 300) -> Arr | None:
    """Joint positions that put the end-effector at ``target`` (n_a,) [m] (and its orientation at
    ``R_target``), from ``seed``, within the joint limits; None when damped Newton does not get there.

    Each step is damped least squares, at most MAX_IK_STEP [rad] long and halved until the error falls,
    so that a seed far from the target (a stretched arm) walks there on its own branch."""
    na = target.shape[0]
    q = np.clip(np.asarray(seed, dtype=np.float64).copy(), chain.lower, chain.upper)
    e, rows = task_error(chain, q, target, R_target)
    for _ in range(iterations):
        if np.linalg.norm(e[:na]) < IK_TOLERANCE and (R_target is None or np.linalg.norm(e[na:]) < 1e-9):
            return q
        damping = 1e-6 + 1e-2 * min(1.0, float(np.linalg.norm(e)))
        step = rows.T @ np.linalg.solve(rows @ rows.T + damping * np.eye(rows.shape[0]), e)
        step *= min(1.0, MAX_IK_STEP / max(float(np.abs(step).max()), 1e-300))
        for _ in range(30):
            trial = np.clip(q + step, chain.lower, chain.upper)
            e_trial, rows_trial = task_error(chain, trial, target, R_target)
            if np.linalg.norm(e_trial) < np.linalg.norm(e):
                break
            step *= 0.5
        else:
            return None  # no step lowers the error: a local minimum (out of reach, or a joint limit)
        q, e, rows = trial, e_trial, rows_trial
    return None


def sigma_min(chain: Chain, q: Arr, n_axes: int) -> float:
    """The smallest singular value of J's position rows [m]."""
    return float(np.linalg.svd(jacobian(chain, q)[:n_axes], compute_uv=False)[-1])


@dataclasses.dataclass(frozen=True)
class BoxCover:
    """What sampling found of the box: every sample reached, and the smallest σ(J) met [m].

    ``configurations`` (rays, CONTINUATION + 1, n) and ``positions`` (rays, CONTINUATION + 1, n_axes): each ray's
    configurations from x_d (its first point, q0) out to the box's sample, in order (the certificate's
    configurations: smrac.certify.chain)."""

    samples: int
    sigma_min: float
    where: tuple[float, ...]  # the sample with that σ
    configurations: Arr = dataclasses.field(default_factory=lambda: np.empty((0, 0, 0)), repr=False, compare=False)
    positions: Arr = dataclasses.field(default_factory=lambda: np.empty((0, 0, 0)), repr=False, compare=False)

    @property
    def near_singular(self) -> bool:
        return self.sigma_min < BOX_SIGMA_MIN

    def singular_text(self) -> str:
        shown = ", ".join(f"{v:.3g}" for v in self.where)
        return (f"lets the arm near a singular configuration at ({shown}) m (σ_min(J) = {self.sigma_min:.3g} m "
                f"< {BOX_SIGMA_MIN} m, sampled)")


#: Random configurations tried before a point the continuation missed is called out of reach.
REACH_SEEDS = 32


def _reached_elsewhere(chain: Chain, target: Arr, R_target: Arr | None, rng: np.random.Generator) -> bool:
    """Whether IK reaches ``target`` from any of REACH_SEEDS random configurations in the joints' ranges."""
    lower = np.where(np.isfinite(chain.lower), chain.lower, -math.pi)
    upper = np.where(np.isfinite(chain.upper), chain.upper, math.pi)
    for _ in range(REACH_SEEDS):
        seed = rng.uniform(np.minimum(lower, upper), np.maximum(lower, upper))
        if inverse_kinematics(chain, target, seed, R_target) is not None:
            return True
    return False


def check_box(chain: Chain, q0: Arr, x_d: Arr, limit: float, R_target: Arr | None = None,
              seed: int = 0) -> BoxCover:
    """Reach the box |x − x_d| ≤ L by continuation from q0 (straight lines from x_d), sampled.

    Raises:
        ConfigError: (field ``limit``) a sample the arm cannot reach. One where σ(J) < BOX_SIGMA_MIN is
            reported (:attr:`BoxCover.near_singular`), for the caller's ``singular_box`` policy.
    """
    na = x_d.shape[0]
    unit = [np.array(v, dtype=np.float64) for v in itertools.product((-1.0, 0.0, 1.0), repeat=na) if any(v)]
    rng = np.random.default_rng(seed)
    points = unit + list(rng.uniform(-1.0, 1.0, size=(BOX_SAMPLES, na)))
    worst, where = math.inf, tuple(float(v) for v in x_d)
    steps = np.linspace(0.0, 1.0, CONTINUATION + 1)
    configurations = np.empty((len(points), steps.size, q0.shape[0]))
    positions = np.empty((len(points), steps.size, na))
    for i, u in enumerate(points):
        q = q0
        configurations[i, 0], positions[i, 0] = q0, x_d
        for k, s in enumerate(steps[1:], start=1):  # continuation along the ray from x_d, on q0's branch
            target = x_d + s * limit * u
            found = inverse_kinematics(chain, target, q, R_target)
            if found is None:
                shown = ", ".join(f"{v:.3g}" for v in target)
                if _reached_elsewhere(chain, target, R_target, rng):
                    raise ConfigError("limit", limit, f"puts ({shown}) m of the safety box off the initial "
                                                      "configuration's branch: the arm reaches it, but not by "
                                                      "continuation from x_d (sampled)")
                raise ConfigError("limit", limit, f"puts ({shown}) m of the safety box out of the arm's reach "
                                                  "(sampled)")
            q = configurations[i, k] = found
            positions[i, k] = target
            sigma = sigma_min(chain, q, na)
            if sigma < worst:
                worst, where = sigma, tuple(float(v) for v in target)
    return BoxCover(len(points), worst, where, configurations, positions)


def singular_band(arm: ArmGeometry) -> tuple[float, float]:
    """Radii [m] from the base between which |det J| < MIN_DET_J: around the inner singular set.

    det J = l1 l2 sin q2 and |x|² = l1² + l2² + 2 l1 l2 cos q2, so |det J| < d near
    q2 = π is |l1 − l2| ≤ |x| < √(l1² + l2² − 2 l1 l2 √(1 − (d / l1 l2)²)); near
    q2 = 0 (the outer set) it is |x| > √(l1² + l2² + 2 l1 l2 √(1 − (d / l1 l2)²)).
    """
    l1, l2 = arm.l1, arm.l2
    return abs(l1 - l2), math.sqrt(l1 * l1 + l2 * l2 - 2.0 * l1 * l2 * _cos_at_min_det(arm))


def _cos_at_min_det(arm: ArmGeometry) -> float:
    s = min(1.0, MIN_DET_J / (arm.l1 * arm.l2))
    return math.sqrt(1.0 - s * s)


def box_reaches_singular(x_d: tuple[float, ...], limit: float, arm: ArmGeometry) -> bool:
    """Whether the box |x − x_d| ≤ L (per axis) meets a band where |det J| < MIN_DET_J."""
    low, high = singular_band(arm)
    l1, l2 = arm.l1, arm.l2
    outer = math.sqrt(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * _cos_at_min_det(arm))
    near = math.hypot(*(min(max(0.0, c - limit), c + limit) for c in x_d))  # the box's point nearest the base
    far = max(math.hypot(x_d[0] + sx * limit, x_d[1] + sy * limit) for sx in (-1, 1) for sy in (-1, 1))
    return (near <= high and far >= low) or far >= outer
