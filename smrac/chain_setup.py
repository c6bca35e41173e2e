"""A chain as :func:`smrac.system.build` sets it up before the controller (:class:`ChainSetup`): its task axes,
the initial configuration by IK, the box's cover by sampling, the certified joint range, the Model, and what the
certified controller's certificate needs (:meth:`ChainSetup.probe`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from smrac import controllers, plant
from smrac.admittance_model import admittance_fields
from smrac.arm import GRAVITY
from smrac.arm_models import arm_chain, payload_ball, plant_chain
from smrac.certify.chain import ChainProbe
from smrac.certify.tracking import TrackingCertificate
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.model import PAD_JOINTS, Model, padded
from smrac.posture import PostureBranch, joint_range, posture_branch, self_motion
from smrac.robot.arms import ChainArm
from smrac.robot.catalog import resolve_arm
from smrac.robot.chain import Chain
from smrac.robot.dynamics import forward_kinematics
from smrac.text import printable
from smrac.workspace import BoxCover, check_box, inverse_kinematics, task_axes

__all__ = ["DLS_MAX", "DLS_THRESHOLD", "ChainSetup", "ChainTracking", "chain_probe", "chain_setup", "home_posture"]


#: [m²/kg] the controller damps Λ below this eigenvalue of J M⁻¹ Jᵀ (smrac.controller.dls_damping), up to
#: DLS_MAX at the singular point: about 1/25 of its value at the two-link's x_d, where λ = 0.
DLS_THRESHOLD = 0.02


DLS_MAX = 0.01


@dataclasses.dataclass(frozen=True)
class ChainSetup:
    """A chain's arm as :func:`build` sets it up before the controller: the initial configuration, the box's
    cover and the Model built for a plan (the certified controller's needs this Model first: its certificate
    runs the controller's law, smrac.certify.chain)."""

    chain: Chain
    n_axes: int
    q0: NDArray[np.float64]
    cover: BoxCover
    orient: bool
    R_home: NDArray[np.float64]
    posture: NDArray[np.float64]
    limits: tuple[float, ...]
    gravity: NDArray[np.float64]
    limit: float  # the box's half-width L [m]

    @property
    def warnings(self) -> tuple[str, ...]:
        """What a build attaches about this arm: its joints and task, how its box is covered, and the chain's
        own notes."""
        chain, cover = self.chain, self.cover
        task = f"{self.n_axes} task axes" + (" and the orientation" if self.orient else "")
        return (f"{printable(chain.name)}: {chain.n} joints, {task}; the box is covered by sampling "
                f"({cover.samples} points reached, σ_min(J) = {cover.sigma_min:.3g} m), not proven",
                *([f"limit = {self.limit:g} {cover.singular_text()}: only the runtime stop guards it there "
                   "(--singular-box refuse rejects such a box)"] if cover.near_singular else []), *chain.notes)

    def plan_arm(self, config: SimConfig) -> ChainTracking:
        """What the controller's plan reads of the arm (smrac.controllers.plan): the certificate, whose probe
        is sampled only when a plan asks for it (the certified controller's)."""
        return ChainTracking(self)

    def arm(self, config: SimConfig, model: Model) -> ChainArm:
        """The built arm: the controller's chain, the plant's arrays, gravity and q0."""
        return ChainArm(self.chain, plant_chain(config, self.chain), self.gravity, self.q0)

    @property
    def redundant(self) -> bool:
        """More joints than task rows: a self-motion the task does not fix."""
        return self.chain.n > self.n_axes + (3 if self.orient else 0)

    def joint_range(self, config: SimConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The certified controller's joint range (smrac.posture.joint_range): around the box's rays and,
        on a redundant arm, the posture task's rests over the box (smrac.posture.posture_branch).

        Raises:
            ConfigError: (field ``limit``) on a redundant arm, a box over which the posture's rest is not one
                branch (sampled), or comes near a singular configuration."""
        rests = None
        if self.redundant:
            branch = _posture_branch(self.chain, tuple(float(v) for v in config.x_d), float(config.limit),
                                     tuple(float(v) for v in self.posture),
                                     tuple(self.R_home.reshape(-1)) if self.orient else None,
                                     tuple(float(v) for v in self.q0), self.cover)
            failure = branch.failure()
            if failure is not None:
                raise ConfigError("limit", config.limit, failure)
            rests = branch.rests
        return joint_range(self.chain, self.cover, float(config.joint_allowance), rests)

    def range_fields(self, config: SimConfig, certified: bool) -> dict[str, Any]:
        """The certified controller's joint-range monitor (docs/safety.md, section 9); none for the others."""
        if not certified:
            return {}
        lo, hi = self.joint_range(config)
        n = max(PAD_JOINTS, self.chain.n)
        return dict(joint_lo=padded([float(v) for v in lo], n, -math.inf),
                    joint_hi=padded([float(v) for v in hi], n, math.inf),
                    null_speed_max=float(config.null_speed_limit) if self.redundant else math.inf)

    def model(self, config: SimConfig, fields: dict[str, Any], certified: bool | None = None) -> Model:
        """The Model of ``config`` with the plan's ``fields``; ``certified`` (default: the configured
        controller is): with the certified controller's joint range."""
        x_d = config.x_d
        if certified is None:
            certified = config.controller == "certified"
        return Model(
            l1=math.nan, l2=math.nan, m1=math.nan, m2=math.nan, g=0.0,
            xd_x=float(x_d[0]), xd_y=float(x_d[1]), xd_z=float(x_d[2]) if self.n_axes == 3 else 0.0,
            **fields, **plant.fields(config, self.limits), plant_external=config.plant == "mujoco",
            n_joints=self.chain.n, n_axes=self.n_axes,
            posture=padded(list(self.posture), max(PAD_JOINTS, self.chain.n), 0.0),
            posture_kp=float(config.posture_kp), posture_kd=float(config.posture_kd),
            orient_on=self.orient, orient_target=tuple(float(v) for v in self.R_home.reshape(-1)),
            orient_kp=float(config.orient_kp), orient_kd=float(config.orient_kd),
            dls_threshold=DLS_THRESHOLD, dls_max=DLS_MAX, **self.range_fields(config, certified),
        )

    def probe(self, config: SimConfig) -> ChainProbe:
        """What the certified controller's certificate needs (smrac.certify.chain): the Model of the
        ``velocity`` plan (the same law; the filter's fields do not enter the certificate's samples)."""
        runs = dataclasses.replace(config, controller="velocity")
        try:
            fields = admittance_fields(runs, controllers.plan(runs, None))[0]
        except ConfigError as exc:
            if exc.field != "controller":
                raise
            raise ConfigError("controller", "certified", exc.reason) from None  # the probe is the certified's
        if self.redundant and not (config.posture_kp > 0.0 and config.posture_kd > 0.0):
            field = "posture_kp" if not config.posture_kp > 0.0 else "posture_kd"
            raise ConfigError(field, getattr(config, field), f"leaves {printable(self.chain.name)}'s self-motion "
                                                             "free: the certified controller needs a posture task "
                                                             "(> 0) to keep it within the range its certificate covers")
        tolerance = max(float(config.mass_tolerance), 0.0)
        vertices = tuple((plant_chain(dataclasses.replace(config, payload=p, payload_com=r, plant_mass_scale=s),
                                      self.chain), s, p)
                         for s in sorted({1.0 - tolerance, 1.0 + tolerance})
                         for p in sorted({0.0, max(float(config.payload_max), 0.0)})
                         for r in (payload_ball(float(config.payload_com_max)) if p > 0.0 else ((0.0, 0.0, 0.0),)))
        configurations, positions = self.cover.configurations, self.cover.positions
        if self.redundant:  # the self-motion over the certified joint range, beside the box's rays
            lo, hi = self.joint_range(config)
            more, where = _self_motion(self.chain, tuple(float(v) for v in config.x_d), float(config.limit),
                                       tuple(lo), tuple(hi), tuple(self.R_home.reshape(-1)) if self.orient else None)
            configurations = np.concatenate([configurations, more])
            positions = np.concatenate([positions, where])
        return ChainProbe(chain=self.chain, model=self.model(config, fields, certified=True), ctrl=self.chain.arrays,
                          vertices=vertices, gravity=self.gravity, x_d=np.asarray(config.x_d, dtype=np.float64),
                          configurations=configurations, positions=positions, limits=self.limits)


@dataclasses.dataclass(frozen=True)
class ChainTracking:
    """A chain as the controller's plan asks of it (:class:`smrac.certify.tracking.TrackingArm`): its certificate
    from the probe of its setup, sampled when asked."""

    setup: ChainSetup

    sampled = True

    def certify(self, config: SimConfig) -> tuple[tuple[tuple[float, float], ...], TrackingCertificate]:
        return self.setup.probe(config).certify(config)

    def singular_radius(self, config: SimConfig) -> float | None:
        return None


def chain_setup(config: SimConfig, chain: Chain) -> ChainSetup:
    """The task axes, an initial configuration by IK, the box checked by sampling (ConfigError otherwise)."""
    n_axes = task_axes(chain)
    if len(config.x_d) != n_axes:
        kind = "a spatial" if n_axes == 3 else "a planar"
        raise ConfigError("x_d", tuple(config.x_d),
                          f"needs {n_axes} numbers for {kind} arm ({printable(chain.name)})")
    if len(config.sensor_bias) not in (2, n_axes):
        raise ConfigError("sensor_bias", tuple(config.sensor_bias),
                          f"needs {n_axes} numbers for {printable(chain.name)}")
    seed = home_posture(config, chain)
    orient = n_axes == 3 and chain.n >= 6  # the orientation is held where the arm has joints enough for it
    q0, R_home, cover = _reach(chain, tuple(float(v) for v in config.x_d), float(config.limit),
                               tuple(float(v) for v in seed), orient)
    q0, R_home = q0.copy(), R_home.copy()
    if cover.near_singular and config.singular_box == "refuse":
        raise ConfigError("limit", config.limit, cover.singular_text())
    posture = q0 if config.posture is None else np.asarray(config.posture, dtype=np.float64)
    if posture.shape != (chain.n,):
        raise ConfigError("posture", config.posture, f"needs one value per joint ({chain.n})")
    limits = plant.torque_limits(config, tuple(float(v) for v in chain.effort))
    gravity = np.array([0.0, -GRAVITY, 0.0] if config.plane == "vertical" else [0.0, 0.0, -GRAVITY])
    return ChainSetup(chain, n_axes, q0, cover, orient, R_home, posture, limits, gravity, float(config.limit))


@functools.lru_cache(maxsize=32)
def _posture_branch(chain: Chain, x_d: tuple[float, ...], limit: float, posture: tuple[float, ...],
                    R_target: tuple[float, ...] | None, q0: tuple[float, ...], cover: BoxCover) -> PostureBranch:
    """smrac.posture.posture_branch, once per arm, box and posture (its rests read-only; the cover is the
    box's, a function of the others)."""
    R = None if R_target is None else np.asarray(R_target).reshape(3, 3)
    branch = posture_branch(chain, np.asarray(x_d), limit, np.asarray(posture), R, np.asarray(q0), cover)
    branch.rests.setflags(write=False)
    return branch


@functools.lru_cache(maxsize=32)
def _self_motion(chain: Chain, x_d: tuple[float, ...], limit: float, lo: tuple[float, ...], hi: tuple[float, ...],
                 R_target: tuple[float, ...] | None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """smrac.posture.self_motion, once per arm, box and range (read-only arrays)."""
    out = self_motion(chain, np.asarray(x_d), limit, np.asarray(lo), np.asarray(hi),
                      None if R_target is None else np.asarray(R_target).reshape(3, 3))
    for a in out:
        a.setflags(write=False)
    return out


@functools.lru_cache(maxsize=32)
def _reach(chain: Chain, x_d: tuple[float, ...], limit: float, seed: tuple[float, ...], orient: bool
           ) -> tuple[NDArray[np.float64], NDArray[np.float64], BoxCover]:
    """(q0, the orientation held, the box's cover): x_d by IK from ``seed``, the box by continuation from q0.
    Once per arm and box (a Panda's takes seconds; a batch of runs on one box reaches it once)."""
    target = np.asarray(x_d, dtype=np.float64)
    _, R_home = forward_kinematics(chain, np.asarray(seed))
    R_target = R_home if orient else None
    q0 = inverse_kinematics(chain, target, np.asarray(seed), R_target)
    if q0 is None:
        home = ", ".join(f"{v:.3g}" for v in forward_kinematics(chain, np.asarray(seed))[0][:len(x_d)])
        hint = f"its end-effector is at ({home}) m there: try --x-d {home.replace(',', '')}"
        raise ConfigError("x_d", x_d, f"is out of {printable(chain.name)}'s reach from its home posture ({hint})")
    try:
        cover = check_box(chain, q0, target, limit, R_target)
    except ConfigError as exc:
        raise ConfigError("limit", limit, f"{str(exc).split(': ', 1)[1]}; a smaller --limit may fit") from None
    for a in (q0, R_home):
        a.setflags(write=False)  # shared by every run on this box
    return q0, R_home, cover


def chain_probe(config: SimConfig) -> ChainProbe | None:
    """The certified controller's probe of ``config``'s chain (smrac.certify.chain); None for the two-link arm.

    Raises:
        ConfigError: the chain cannot be set up as configured (x_d out of reach, the box not covered, ...).
    """
    chain = arm_chain(config)
    return None if chain is None else chain_setup(config, chain).probe(config)


def home_posture(config: SimConfig, chain: Chain) -> NDArray[np.float64]:
    """The seed of the initial configuration's IK: the arm's catalogued home, else the middle of each finite
    joint range with the elbows bent (``elbow``), so that a planar arm does not start stretched out."""
    if config.arm is not None:
        home = resolve_arm(config.arm).home
        if home is not None and len(home) == chain.n:
            return np.asarray(home, dtype=np.float64)
    finite = np.isfinite(chain.lower) & np.isfinite(chain.upper)
    mid = np.where(finite, 0.5 * (np.where(finite, chain.lower, 0.0) + np.where(finite, chain.upper, 0.0)), 0.0)
    bend = np.where(np.arange(chain.n) > 0, 0.6 * float(config.elbow), 0.0)
    return np.clip(mid + bend, chain.lower, chain.upper)
