"""A redundant arm's self-motion under the certified controller (docs/safety.md, section 9): where the posture
task comes to rest over the box and whether that rest is one branch (:func:`posture_branch`), the certified
joint range around it (:func:`joint_range`) and the seeded samples of the self-motion over that range that the
chain certificate takes (:func:`self_motion`). Sampled, not proven, and said to be.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from smrac.robot.chain import Chain
from smrac.robot.dynamics import mass_matrix
from smrac.workspace import (
    BOX_SIGMA_MIN,
    CONTINUATION,
    IK_TOLERANCE,
    MAX_IK_STEP,
    BoxCover,
    inverse_kinematics,
    sigma_min,
    task_error,
)

__all__ = ["BRANCH_TOLERANCE", "PostureBranch", "joint_range", "posture_branch", "posture_rest", "self_motion"]

Arr = NDArray[np.float64]


#: Seeded groups of configurations on the self-motion of points of the box (:func:`self_motion`), each of
#: CONTINUATION + 1 neighbours, beside the box's rays: the certificate's configurations of a chain.
SELF_MOTION_GROUPS = 48
#: [rad] the spread of a group's neighbours around its first configuration, before IK puts them back on the
#: point's self-motion: the step along which the torque bound's Lipschitz margin is taken.
SELF_MOTION_SPREAD = 0.15


def _null_projector(chain: Chain, q: Arr, rows: Arr) -> Arr:
    """The law's dynamically consistent null-space projector N = I − M⁻¹J_tᵀ(J_t M⁻¹ J_tᵀ)⁻¹J_t (n, n)."""
    Minv_Jt = np.linalg.solve(mass_matrix(chain, q), rows.T)
    return np.eye(chain.n) - Minv_Jt @ np.linalg.solve(rows @ Minv_Jt, rows)


def posture_rest(chain: Chain, target: Arr, seed: Arr, posture: Arr, R_target: Arr | None,
                 iterations: int = 60) -> Arr | None:
    """The configuration at ``target`` (and ``R_target``) where a posture task toward ``posture`` comes to
    rest in the law's dynamically consistent null space (:func:`_null_projector`, as
    smrac.controller.chain_torque), from ``seed``; None when neither way below gets there.

    At rest the task holds and N(q) (posture − q) = 0. Both are solved together by Gauss-Newton on
    r(q) = (task error, N(q)(posture − q)) (:func:`_newton`) from IK's configuration. Where that stalls (on
    the four-link of benchmarks/data its Jacobian has a near-zero singular value and the residual creeps),
    the posture task's own flow, a step N(q)(posture − q) then IK back onto the target, repeated
    (:func:`_flow`), brings it close, and Gauss-Newton finishes from there: the seed's own branch either way."""
    q = inverse_kinematics(chain, target, seed, R_target, iterations=100)
    if q is None:
        return None
    found = _newton(chain, target, q, posture, R_target, iterations)
    if found is None:
        near = _flow(chain, target, q, posture, R_target)
        found = None if near is None else _newton(chain, target, near, posture, R_target, iterations)
    return found


def _flow(chain: Chain, target: Arr, q: Arr, posture: Arr, R_target: Arr | None, rounds: int = 60) -> Arr | None:
    """The posture task's flow in the null space from q: a step N(q)(posture − q), at most MAX_IK_STEP, then IK
    back onto the target, until the step is below 1e-6 rad or ``rounds`` have passed; None if IK fails."""
    for _ in range(rounds):
        _, rows = task_error(chain, q, target, R_target)
        step = _null_projector(chain, q, rows) @ (posture - q)
        step *= min(1.0, MAX_IK_STEP / max(float(np.abs(step).max()), 1e-300))
        if float(np.abs(step).max()) < 1e-6:
            break
        found = inverse_kinematics(chain, target, q + step, R_target, iterations=100)
        if found is None:
            return None
        q = found
    return q


def _newton(chain: Chain, target: Arr, q: Arr, posture: Arr, R_target: Arr | None, iterations: int) -> Arr | None:
    """Gauss-Newton on r(q) = (task error, N(q)(posture − q)) from q, with r's Jacobian by forward differences,
    each step at most MAX_IK_STEP and halved until |r| falls; the rest, or None where it stalls."""
    na, n = target.shape[0], chain.n

    def residual(q: Arr) -> Arr:
        e, rows = task_error(chain, q, target, R_target)
        return np.concatenate([e, _null_projector(chain, q, rows) @ (posture - q)])

    r = residual(q)
    for _ in range(iterations):
        if np.linalg.norm(r[:na]) < IK_TOLERANCE and float(np.abs(r[na:]).max()) < 1e-9:
            return q
        h = 1e-7
        D = np.column_stack([(residual(q + h * np.eye(n)[j]) - r) / h for j in range(n)])
        step = np.linalg.lstsq(D, -r, rcond=None)[0]
        step *= min(1.0, MAX_IK_STEP / max(float(np.abs(step).max()), 1e-300))
        size = float(np.linalg.norm(r))
        for _ in range(30):
            trial = np.clip(q + step, chain.lower, chain.upper)
            r_trial = residual(trial)
            if np.linalg.norm(r_trial) < size:
                break
            step *= 0.5
        else:
            return None  # no step lowers the residual: a rest at a joint limit, or none on this branch
        q, r = trial, r_trial
    return None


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


#: [rad] the farthest apart two rests of the posture task at one point of the box may settle, reached along
#: different paths, for the rest to count as one branch (:func:`posture_branch`).
BRANCH_TOLERANCE = 0.05
#: Points per edge of the box on the loops :func:`posture_branch` walks.
LOOP_POINTS = 8


@dataclasses.dataclass(frozen=True)
class PostureBranch:
    """Where a redundant arm's posture task comes to rest over the box (:func:`posture_branch`), sampled.

    ``rests`` (k, n): every rest found, on every path. ``spread`` [rad]: the largest distance (max-norm) between
    two rests at one point reached along different paths, at ``where``; ``sigma_min`` [m]: the smallest σ(J)
    of the position rows at a rest, at ``sigma_where``. ``missing``: a point where the rest was not found."""

    rests: Arr
    spread: float
    where: tuple[float, ...]
    sigma_min: float
    sigma_where: tuple[float, ...]
    missing: tuple[float, ...] | None = None

    def failure(self) -> str | None:
        """Why the rest is not one branch the certificate can cover, or None."""
        def at(x: tuple[float, ...]) -> str:
            return "(" + ", ".join(f"{v:.3g}" for v in x) + ") m"
        if self.missing is not None:
            return f"has no rest of the posture task at {at(self.missing)} (sampled)"
        if self.spread > BRANCH_TOLERANCE:
            return (f"lets the posture task settle {self.spread:.2g} rad apart at {at(self.where)}, by the path "
                    "taken there: its rest is not one branch over the box, so a long run's self-motion can wind "
                    "off it (sampled; a smaller box or another posture may fit)")
        if self.sigma_min < BOX_SIGMA_MIN:
            return (f"puts the posture task's rest near a singular configuration at {at(self.sigma_where)} "
                    f"(σ_min(J) = {self.sigma_min:.3g} m < {BOX_SIGMA_MIN} m, sampled)")
        return None


def _loops(x_d: Arr, limit: float) -> list[Arr]:
    """Closed walks over the box's surface, LOOP_POINTS points an edge: the square's perimeter in 2-D, each
    face's perimeter in 3-D; each starts and ends at a corner."""
    na = x_d.shape[0]
    square = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
    out = []
    faces: list[tuple[int, float] | None] = [None] if na == 2 else [(axis, side) for axis in range(3)
                                                                    for side in (-1.0, 1.0)]
    for face in faces:
        walk = []
        for c in range(4):
            a, b = np.array(square[c]), np.array(square[(c + 1) % 4])
            for s in np.linspace(0.0, 1.0, LOOP_POINTS, endpoint=False):
                u = a + s * (b - a)
                walk.append(u if face is None else np.insert(u, face[0], face[1]))
        walk.append(walk[0])
        out.append(x_d + limit * np.array(walk))
    return out


def posture_branch(chain: Chain, x_d: Arr, limit: float, posture: Arr, R_target: Arr | None, q0: Arr,
                   cover: BoxCover) -> PostureBranch:
    """The posture task's rests over the box, and whether they are one branch (sampled).

    The rest at each of the cover's points is reached by continuation from q0 along its ray (the cover's own
    points, in order). Then each loop of :func:`_loops` is walked once in each direction, by continuation
    from the rest at its first corner: a rest that depends on the path (a fold of the rest's branch, where the
    self-motion jumps to another one) shows as a spread between the walks, or between a walk and the ray's
    rest at the same corner or edge midpoint. A long run's end-effector can take any of these paths.

    Returns:
        the rests and their figures; :meth:`PostureBranch.failure` says why they are not one branch."""
    na, n = x_d.shape[0], chain.n
    rests: list[Arr] = []
    at_point: dict[tuple[float, ...], list[Arr]] = {}
    sigma, sigma_where = math.inf, tuple(float(v) for v in x_d)

    def settle(x: Arr, seed: Arr) -> Arr | None:
        nonlocal sigma, sigma_where
        q = posture_rest(chain, x, seed, posture, R_target)
        if q is None:
            return None
        rests.append(q)
        at_point.setdefault(tuple(np.round(x, 9)), []).append(q)
        s = sigma_min(chain, q, na)
        if s < sigma:
            sigma, sigma_where = s, tuple(float(v) for v in x)
        return q

    for ray in cover.positions:
        q = q0
        for x in ray:
            found = settle(x, q)
            if found is None:
                return PostureBranch(np.empty((0, n)), 0.0, (), sigma, sigma_where, tuple(float(v) for v in x))
            q = found
    for walk in _loops(x_d, limit):
        start = at_point.get(tuple(np.round(walk[0], 9)))
        q = start[0] if start else q0
        for path in (walk, walk[::-1]):  # once each way round: a fold shows as the two walks parting
            for x in path[1:]:
                found = settle(x, q)
                if found is None:
                    return PostureBranch(np.asarray(rests), 0.0, (), sigma, sigma_where, tuple(float(v) for v in x))
                q = found
    spread, where = 0.0, tuple(float(v) for v in x_d)
    for x, seen in at_point.items():
        if len(seen) > 1:
            qs = np.asarray(seen)
            s = float((qs.max(axis=0) - qs.min(axis=0)).max())
            if s > spread:
                spread, where = s, x
    return PostureBranch(np.asarray(rests), spread, where, sigma, sigma_where)
