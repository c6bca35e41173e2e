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
from smrac.robot.dynamics import forward_kinematics, jacobian, mass_matrix

__all__ = ["BoxCover", "check_box", "inverse_kinematics", "joint_range", "posture_rest", "self_motion", "task_axes"]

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
                       iterations: int = 300) -> Arr | None:
    """Joint positions that put the end-effector at ``target`` (n_a,) [m] (and its orientation at
    ``R_target``), from ``seed``, within the joint limits; None when damped Newton does not get there.

    Each step is damped least squares, at most MAX_IK_STEP [rad] long and halved until the error falls,
    so that a seed far from the target (a stretched arm) walks there on its own branch."""
    na = target.shape[0]
    q = np.clip(np.asarray(seed, dtype=np.float64).copy(), chain.lower, chain.upper)
    e, rows = _error(chain, q, target, R_target)
    for _ in range(iterations):
        if np.linalg.norm(e[:na]) < IK_TOLERANCE and (R_target is None or np.linalg.norm(e[na:]) < 1e-9):
            return q
        damping = 1e-6 + 1e-2 * min(1.0, float(np.linalg.norm(e)))
        step = rows.T @ np.linalg.solve(rows @ rows.T + damping * np.eye(rows.shape[0]), e)
        step *= min(1.0, MAX_IK_STEP / max(float(np.abs(step).max()), 1e-300))
        for _ in range(30):
            trial = np.clip(q + step, chain.lower, chain.upper)
            e_trial, rows_trial = _error(chain, trial, target, R_target)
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
    configurations: smrac.chain_tracking)."""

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
                raise ConfigError("limit", limit, f"puts ({shown}) m of the safety box out of the arm's reach "
                                                  "from its initial configuration (sampled)")
            q = configurations[i, k] = found
            positions[i, k] = target
            sigma = sigma_min(chain, q, na)
            if sigma < worst:
                worst, where = sigma, tuple(float(v) for v in target)
    return BoxCover(len(points), worst, where, configurations, positions)


#: Seeded groups of configurations on the self-motion of points of the box (:func:`self_motion`), each of
#: CONTINUATION + 1 neighbours, beside the box's rays: the certificate's configurations of a chain.
SELF_MOTION_GROUPS = 48
#: [rad] the spread of a group's neighbours around its first configuration, before IK puts them back on the
#: point's self-motion: the step along which the torque bound's Lipschitz margin is taken.
SELF_MOTION_SPREAD = 0.15


def posture_rest(chain: Chain, target: Arr, seed: Arr, posture: Arr, R_target: Arr | None,
                 rounds: int = 40) -> Arr | None:
    """The configuration at ``target`` (and ``R_target``) where a posture task toward ``posture`` comes to
    rest: from ``seed``, alternately a step of ``posture − q`` projected on the law's dynamically consistent
    null space (N = I − M⁻¹J_tᵀ(J_t M⁻¹ J_tᵀ)⁻¹J_t, smrac.controller.chain_torque) and IK back onto the target,
    until the projected step is below 1e-6 rad: where N (posture − q) = 0, the posture task's rest."""
    q = inverse_kinematics(chain, target, seed, R_target, iterations=100)
    na = target.shape[0]
    for _ in range(rounds):
        if q is None:
            return None
        J = jacobian(chain, q)
        rows = np.vstack([J[:na], J[3:]]) if R_target is not None else J[:na]
        Minv_Jt = np.linalg.solve(mass_matrix(chain, q), rows.T)  # the law's dynamically consistent null space
        N = np.eye(chain.n) - Minv_Jt @ np.linalg.solve(rows @ Minv_Jt, rows)
        step = N @ (posture - q)
        step *= min(1.0, MAX_IK_STEP / max(float(np.abs(step).max()), 1e-300))
        if float(np.abs(step).max()) < 1e-6:
            return q
        q = inverse_kinematics(chain, target, q + step, R_target, iterations=100)
    return q


def joint_range(chain: Chain, cover: BoxCover, allowance: float, rests: Arr | None = None) -> tuple[Arr, Arr]:
    """The certified joint range (lo, hi) (n,) [rad or m]: the range that the box's sampled configurations
    and the posture's rest configurations at the same points (``rests``, (k, n)) span, widened by
    ``allowance`` on each side, within the URDF's joint limits. The certified controller's step stops the
    arm at its faces (smrac.step, LEFT_RANGE), so every configuration a certified run commands a torque at
    lies in it; the certificate samples the self-motion over it (:func:`self_motion`)."""
    q = cover.configurations.reshape(-1, chain.n)
    if rests is not None and rests.size:
        q = np.concatenate([q, rests.reshape(-1, chain.n)])
    lo = np.maximum(q.min(axis=0) - allowance, chain.lower)
    hi = np.minimum(q.max(axis=0) + allowance, chain.upper)
    return lo, hi


def self_motion(chain: Chain, x_d: Arr, limit: float, lo: Arr, hi: Arr, R_target: Arr | None,
                groups: int = SELF_MOTION_GROUPS, seed: int = 1) -> tuple[Arr, Arr]:
    """(configurations (groups, CONTINUATION + 1, n), positions (groups, CONTINUATION + 1, n_a)): seeded points
    of the box, each reached by IK from a seed drawn uniformly in the joint range [lo, hi], then the group's
    other members by IK from that configuration moved by SELF_MOTION_SPREAD at random: configurations on the
    point's self-motion anywhere in the range, not only on the initial configuration's branch. A draw whose
    IK fails or leaves the range is drawn again (at most 20 times a group; a group short of members repeats
    its last). Sampled, not proven: a part of the self-motion no seed led to is not in the set."""
    na, n = x_d.shape[0], chain.n
    rng = np.random.default_rng(seed)
    points = CONTINUATION + 1
    configurations = np.empty((groups, points, n))
    positions = np.empty((groups, points, na))

    def inside(q: Arr | None) -> bool:
        return q is not None and bool(np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9))

    filled = 0
    for _ in range(20 * groups):
        if filled == groups:
            break
        target = x_d + limit * rng.uniform(-1.0, 1.0, na)
        first = inverse_kinematics(chain, target, rng.uniform(lo, hi), R_target, iterations=100)
        if not inside(first):
            continue
        assert first is not None
        members = [first]
        for _ in range(4 * (points - 1)):
            if len(members) == points:
                break
            q = inverse_kinematics(chain, target, members[-1] + rng.normal(0.0, SELF_MOTION_SPREAD, n), R_target,
                                   iterations=100)
            if inside(q):
                assert q is not None
                members.append(q)
        members += [members[-1]] * (points - len(members))
        configurations[filled] = members
        positions[filled] = target
        filled += 1
    return configurations[:filled], positions[:filled]
