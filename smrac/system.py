"""From a SimConfig to a checked, compiled :class:`~smrac.model.Model` and an initial state.

This is where the checks that need more than one field live: the arm's reach
around x_d and the safety box, the partition, and the common Lyapunov matrix P
(eq. `lyapa`): given, the paper's, or solved with cvxpy.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from smrac import controllers, cqlf, plant
from smrac.arm import GRAVITY
from smrac.arm import inverse_kinematics as arm_inverse_kinematics
from smrac.chain_tracking import ChainProbe
from smrac.config import PAPER_P, SimConfig
from smrac.errors import ConfigError, CqlfError, UrdfError
from smrac.hand import HandWorkspace, chain_reach
from smrac.layout import Layout, layout
from smrac.model import (
    FORCE_CONSTANT,
    FORCE_OFF,
    FORCE_PAPER,
    FORCE_TABLE,
    NO_TABLE,
    PAD_AXES,
    PAD_JOINTS,
    Arm,
    ChainArrays,
    Model,
    Table,
    matrix,
    pad_family,
    padded,
    table,
)
from smrac.posture import PostureBranch, joint_range, posture_branch, self_motion
from smrac.reference import Partition, as_matrix
from smrac.robot.catalog import resolve_arm
from smrac.robot.chain import Chain, load_chain
from smrac.robot.dynamics import forward_kinematics
from smrac.step import MIN_DET_J
from smrac.text import printable
from smrac.urdf import DEFAULT_URDF, ArmGeometry, load_arm
from smrac.workspace import BoxCover, box_reaches_singular, check_box, inverse_kinematics, singular_band, task_axes

__all__ = [
    "MAX_STEPS",
    "XD_SINGULAR_CLEARANCE",
    "System",
    "build",
    "check_partition",
    "hand_workspace",
    "lyapunov_matrix",
    "offline_steps",
    "workspace_warnings",
]

#: x_d must keep this distance [m] from the singular set (|x| = |l1 − l2| or l1 + l2).
XD_SINGULAR_CLEARANCE = 0.1
#: An offline run keeps its whole log in memory (~230 B a step): at most 83 min at dt = 1 ms.
MAX_STEPS = 5_000_000


@dataclasses.dataclass(frozen=True)
class System:
    """A validated configuration with everything derived from it.

    Attributes:
        config: the SimConfig it was built from.
        arm: geometry read from the URDF.
        model: the compiled loop's fixed parameters.
        cqlf: the report on P (verified or solved).
        P_source: "given", "paper" or "cvxpy".
        warnings: what is allowed but unsafe about this configuration, one line each
            (every face shows them).
        plan: what the controller runs (smrac.controllers).
        table: the recorded force the step reads with FORCE_TABLE (empty otherwise).
        chain: the arm as a chain (smrac.robot), None for the two-link closed forms (``arm``).
        robot: what the compiled step reads of the chain (smrac.model.Arm), None for the two-link.
        q0: a chain's initial configuration (IK of x_d from its home posture).
    """

    config: SimConfig
    arm: ArmGeometry | None
    model: Model
    cqlf: cqlf.CqlfReport
    P_source: str
    warnings: tuple[str, ...] = ()
    plan: controllers.ControllerPlan | None = None
    table: Table = NO_TABLE
    chain: Chain | None = None
    robot: Arm = None
    q0: NDArray[np.float64] | None = None

    @property
    def layout(self) -> Layout:
        """The state slots and log columns of this system's arm."""
        return layout(self.model.n_joints, self.model.n_axes)

    @property
    def notes(self) -> tuple[str, ...]:
        """What the controller's plan changed from the configuration (every face shows them)."""
        return () if self.plan is None else self.plan.notes

    @property
    def threshold(self) -> float:
        """The switching threshold in force [m]: (1 − φ) L, or the certified one (smrac.controllers)."""
        if self.plan is not None and self.plan.certificate is not None:
            return self.plan.certificate.threshold
        return self.config.threshold

    @property
    def switching_gain(self) -> float | None:
        """c of the switching variable σ = Δ_m1 + c Δ_m2 that is in force; None when there is none
        (a custom partition, or a fixed admittance that never switches)."""
        if self.plan is None or self.plan.name == "paper":
            return self.config.switching_gain
        if self.plan.certificate is not None:
            return self.plan.certificate.velocity_gain
        return None

    def initial_state(self) -> NDArray[np.float64]:
        """q(0) = IK(x_d), q̇(0) = 0, Δ(0) = Δ_m(0) = 0, K_x,i(0) = 0, t = 0."""
        lay = self.layout
        s = np.zeros(lay.n_state(self.model.n_models))
        if self.arm is not None:
            s[lay.Q] = arm_inverse_kinematics(self.arm, np.asarray(self.config.x_d), self.config.elbow)
        elif self.q0 is not None:
            s[lay.Q] = self.q0
        if not self.model.adaptive:  # a fixed admittance: K_x,i = K*_i from the start
            for a in range(lay.n_axes):
                for i in range(self.model.n_models):
                    s[lay.gain_vector(a, i, self.model.n_models)] = self.model.K_star[i]
        return s

    @property
    def n_steps(self) -> int:
        """Steps in ``config.duration`` (rounded to the nearest whole step); ConfigError beyond MAX_STEPS."""
        return offline_steps(self.config.duration, self.config.dt)


def offline_steps(duration: float, dt: float, field: str = "duration", value: object = None) -> int:
    """``round(duration / dt)``, the steps of an offline run, or ConfigError naming ``field`` (and ``value``,
    default ``duration``) when they would not fit in memory (MAX_STEPS).

    The ratio is checked before it is rounded: it overflows to inf for, e.g.,
    ``1e308 / 1e-3`` or ``60 / 1e-320``, which ``round`` cannot take.
    """
    steps = duration / dt
    if not steps <= MAX_STEPS + 0.5:  # also inf and NaN
        raise ConfigError(field, duration if value is None else value,
                          f"needs {steps:.3g} steps at dt = {float(dt)} s; an offline run holds at most "
                          f"{MAX_STEPS:.0e} (shorten it or raise dt)")
    return round(steps)


def build(config: SimConfig) -> System:
    """Check ``config`` against the arm and the LMIs, and compile its Model.

    The paper's two-link arm (a URDF of two point masses, :func:`smrac.urdf.load_arm`) runs its closed
    forms; any other serial arm (:mod:`smrac.robot`) runs as a chain.

    Raises:
        ConfigError: an unreachable or near-singular x_d, a safety box beyond the
            arm's reach, a bad partition, a given P that fails the LMI.
        CqlfError: no common P exists for the chosen models.
        UrdfError: the URDF is missing or malformed.
    """
    chain = arm_chain(config)
    if chain is not None:
        return _build_chain(config, chain)
    arm = _arm(config.urdf)
    if len(config.x_d) != 2:
        raise ConfigError("x_d", tuple(config.x_d), "needs 2 numbers for the planar two-link arm")
    if len(config.sensor_bias) != 2:
        raise ConfigError("sensor_bias", tuple(config.sensor_bias), "needs 2 numbers for the planar two-link arm")
    if config.posture is not None:  # refused, not ignored
        raise ConfigError("posture", tuple(config.posture), "is a redundant chain's null-space task, and the "
                                                            "two-link arm has none (its closed form fixes q by x): "
                                                            "drop --posture")
    _check_workspace(config, arm)
    warnings = _singular_box_warnings(config, arm)
    plan = controllers.plan(config, arm)
    fields, report, source, force_table = _admittance(config, plan)
    model = Model(
        l1=arm.l1, l2=arm.l2, m1=arm.m1, m2=arm.m2,
        g=GRAVITY if config.plane == "vertical" else 0.0,
        xd_x=float(config.x_d[0]), xd_y=float(config.x_d[1]),
        **fields, **plant.fields(config, arm), plant_external=config.plant == "mujoco",
    )
    return System(config=config, arm=arm, model=model, cqlf=report, P_source=source, warnings=warnings,
                  plan=plan, table=force_table)


def _admittance(config: SimConfig, plan: controllers.ControllerPlan
                ) -> tuple[dict[str, Any], cqlf.CqlfReport, str, Table]:
    """The Model's fields of the admittance, the controller and the force, which every arm shares; the
    report on P, its source, and the force table."""
    # The models, partition and Γ the controller runs (the fixed baselines run one model alone).
    runs = config if plan.name == "paper" else dataclasses.replace(
        config, models=plan.models, partition=plan.partition, velocity_gain=0.0,
        gammas=None if config.gammas is None else config.gammas[: len(plan.models)],
        Q=None if config.Q is None else config.Q[: len(plan.models)])
    partition = runs.resolved_partition()
    check_partition(runs)
    if plan.filter_walls is not None and not np.allclose(runs.plant_A, ((0.0, 1.0), (0.0, 0.0))):
        raise ConfigError("plant_A", runs.plant_A, f"controller {plan.name} filters the acceleration of "
                                                   "the bare unit-mass plant [[0, 1], [0, 0]] only")
    models = [as_matrix(A_m, f"models[{i}]") for i, A_m in enumerate(runs.models)]
    report, source = _checked_lyapunov_matrix(runs)
    A = as_matrix(runs.plant_A, "plant_A")
    gammas = np.array(runs.gamma_matrices())
    H, strict, cell_start, cell_model = partition.arrays()
    force_table = NO_TABLE
    if config.force == "paper":
        kind, fa, fb = FORCE_PAPER, config.force_amplitude, config.force_omega
    elif config.force == "constant" and len(config.constant_force) == 3 and config.constant_force[2] != 0.0:
        # F = (f_x, f_y, f_z) from t0 on, as a table the step holds: (0, t0, ∞) → (0, F, 0) [N] (the Model's
        # constant holds f_x and f_y only; config refuses an f_z on a planar arm)
        kind, fa, fb, t0 = FORCE_TABLE, 0.0, 0.0, float(config.step_time)
        rows = [(0.0, 0.0, 0.0), tuple(float(v) for v in config.constant_force), (0.0, 0.0, 0.0)]
        times = [0.0, t0, math.inf] if t0 > 0.0 else [0.0, math.inf]
        force_table = table(np.array(times), np.array(rows[-len(times):]))
    elif config.force == "constant":
        kind, fa, fb = FORCE_CONSTANT, config.constant_force[0], config.constant_force[1]
    elif config.force == "table" and config.force_table is not None:
        kind, fa, fb = FORCE_TABLE, 0.0, 0.0
        force_table = table(config.force_table.t, config.force_table.f)
    else:
        kind, fa, fb = FORCE_OFF, 0.0, 0.0
    walls = plan.filter_walls
    fields: dict[str, Any] = dict(
        kp=float(config.kp), kd=float(config.kd), dt=float(config.dt),
        A=matrix(A), B=(0.0, 1.0), P=matrix(report.P),
        A_m=tuple(matrix(A_m) for A_m in models), Gamma=tuple(matrix(g) for g in gammas),
        Gamma_inv=tuple(matrix(g) for g in np.linalg.inv(gammas)),
        # matching (eq. `matching`): B K*_i = A_mi − A, so K*_i is the second row's difference
        K_star=tuple((float(A_m[1, 0] - A[1, 0]), float(A_m[1, 1] - A[1, 1])) for A_m in models),
        H=tuple((float(h[0]), float(h[1]), float(h[2])) for h in H), strict=tuple(bool(v) for v in strict),
        cell_start=tuple(int(v) for v in cell_start), cell_model=tuple(int(v) for v in cell_model),
        force_kind=kind, force_a=float(fa), force_b=float(fb), force_t0=float(config.step_time),
        spring_k=float(config.spring_k), spring_d=float(config.spring_d), f_max=float(config.f_max),
        adaptive=plan.adaptive, filter_on=walls is not None,
        filter_lo=padded([w[0] for w in walls] if walls else [], PAD_AXES, -math.inf),
        filter_hi=padded([w[1] for w in walls] if walls else [], PAD_AXES, math.inf),
        brake=plan.brake,
        hedge=plan.hedge, clamp_on=plan.clamp_bound is not None,
        clamp_bound=math.inf if plan.clamp_bound is None else plan.clamp_bound,
        accel_cap=math.inf if plan.accel_cap is None else plan.accel_cap,
        speed_cap=math.inf if plan.speed_cap is None else plan.speed_cap,
    )
    return pad_family(fields), report, source, force_table


#: [m²/kg] the controller damps Λ below this eigenvalue of J M⁻¹ Jᵀ (smrac.controller.dls_damping), up to
#: DLS_MAX at the singular point: about 1/25 of its value at the two-link's x_d, where λ = 0.
DLS_THRESHOLD = 0.02
DLS_MAX = 0.01


def arm_chain(config: SimConfig) -> Chain | None:
    """The chain of ``config``'s arm, or None for the paper's two-link arm, which runs its closed forms.

    The closed forms serve a URDF that :func:`smrac.urdf.load_arm` accepts as the paper's point-mass
    arm, with negligible rotational inertia (≤ 1e-9 kg m²): anything else, a two-joint arm with
    distributed inertia too, is a chain.
    """
    if config.arm is None and config.urdf is None:
        return None
    ee_frame: str | None
    if config.arm is not None:
        source = resolve_arm(config.arm)
        path, ee_frame = str(source.urdf), config.ee_frame or source.ee_frame
        if config.arm == "two_link" and config.ee_frame in (None, source.ee_frame):
            return None
    else:
        path, ee_frame = str(config.urdf), config.ee_frame
    chain = with_known(_chain_cached(path, ee_frame), config)
    if chain.n == 2 and float(np.abs(chain.inertia).max()) <= 1e-9:
        try:
            arm = _arm(path)
        except UrdfError:
            return chain
        if ee_frame in (None, arm.ee_link):
            return None
    return chain


@functools.lru_cache(maxsize=8)
def _chain_cached(path: str, ee_frame: str | None) -> Chain:
    return load_chain(path, ee_frame)


def with_known(chain: Chain, config: SimConfig) -> Chain:
    """The chain with what is known beyond its URDF: the tool (``tool_mass`` at ``tool_com`` in the end-effector
    frame) lumped into its last body, and each joint's ``rotor_inertia``. The controller's model, the plant and
    the certificate all carry them."""
    if float(config.rotor_inertia) > 0.0:
        chain = dataclasses.replace(chain, rotor=np.full(chain.n, float(config.rotor_inertia)))
    if not float(config.tool_mass) > 0.0:
        return chain
    mass, com, inertia = lump_point_mass(chain, chain.mass, chain.com, chain.inertia, float(config.tool_mass),
                                         config.tool_com)
    return dataclasses.replace(chain, mass=mass, com=com, inertia=inertia)


def lump_point_mass(chain: Chain, mass: NDArray[np.float64], com: NDArray[np.float64], inertia: NDArray[np.float64],
                    point: float, offset: Sequence[float]) -> tuple[NDArray[np.float64], ...]:
    """(mass, com, inertia), new read-only arrays, with a point mass ``point`` [kg] at ``offset`` [m] (2 or 3
    values) in the end-effector frame lumped into the last body (parallel-axis theorem)."""
    mass, com, inertia = (np.array(a, dtype=np.float64) for a in (mass, com, inertia))
    k = chain.n - 1
    where = np.zeros(3)
    where[: len(offset)] = offset
    load = chain.ee_p + chain.ee_R @ where  # the point in the last joint's frame [m]
    total = mass[k] + point
    c = (mass[k] * com[k] + point * load) / total
    d_body, d_load = com[k] - c, load - c
    inertia[k] = (inertia[k] + mass[k] * (d_body @ d_body * np.eye(3) - np.outer(d_body, d_body))
                  + point * (d_load @ d_load * np.eye(3) - np.outer(d_load, d_load)))
    mass[k], com[k] = total, c
    for a in (mass, com, inertia):
        a.setflags(write=False)  # as the chain's own: one type for numba, one compiled step
    return mass, com, inertia


def plant_chain(config: SimConfig, chain: Chain) -> ChainArrays:
    """The plant's arrays: the chain's masses and inertias × ``plant_mass_scale``, and the payload as a point
    mass at ``payload_com`` in the end-effector frame, lumped into the last body (parallel-axis theorem)."""
    scale = float(config.plant_mass_scale)
    mass, com, inertia = chain.mass * scale, chain.com, chain.inertia * scale
    if float(config.payload) > 0.0:
        mass, com, inertia = lump_point_mass(chain, mass, com, inertia, float(config.payload), config.payload_com)
    else:
        mass, com, inertia = (np.array(a, dtype=np.float64) for a in (mass, com, inertia))
        for a in (mass, com, inertia):
            a.setflags(write=False)  # as the chain's own: one type for numba, one compiled step
    arrays = list(chain.arrays)
    arrays[4], arrays[5], arrays[6] = mass, com, inertia
    return cast(ChainArrays, tuple(arrays))


def payload_ball(radius: float) -> tuple[tuple[float, float, float], ...]:
    """The payload's centres of mass the chain certificate samples for ``payload_com_max`` = ``radius`` [m], in the
    end-effector frame: the end-effector itself, and for a radius > 0 the sphere's points ±radius along each axis
    and its 8 diagonal points at radius/√3. The plant is affine in the payload's mass m, first moment m r and
    second moment m r rᵀ, but r ↦ (r, r rᵀ) is curved: every r of the ball gives an extreme plant, so no finite
    set of points is the set's corners, and these 15 are sampled, not proven."""
    centre = ((0.0, 0.0, 0.0),)
    if not radius > 0.0:
        return centre
    d = radius / math.sqrt(3.0)
    axes = tuple(tuple(sign * radius * float(i == a) for i in range(3)) for a in range(3) for sign in (1.0, -1.0))
    diagonals = tuple((sx * d, sy * d, sz * d) for sx in (1.0, -1.0) for sy in (1.0, -1.0) for sz in (1.0, -1.0))
    return cast(tuple[tuple[float, float, float], ...], centre + axes + diagonals)


@dataclasses.dataclass(frozen=True)
class _ChainSetup:
    """A chain's arm as :func:`build` sets it up before the controller: the initial configuration, the box's
    cover and the Model built for a plan (the certified controller's needs this Model first: its certificate
    runs the controller's law, smrac.chain_tracking)."""

    chain: Chain
    n_axes: int
    q0: NDArray[np.float64]
    cover: BoxCover
    orient: bool
    R_home: NDArray[np.float64]
    posture: NDArray[np.float64]
    limits: tuple[float, ...]
    gravity: NDArray[np.float64]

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
            **fields, **plant.fields(config, None, self.limits), plant_external=config.plant == "mujoco",
            n_joints=self.chain.n, n_axes=self.n_axes,
            posture=padded(list(self.posture), max(PAD_JOINTS, self.chain.n), 0.0),
            posture_kp=float(config.posture_kp), posture_kd=float(config.posture_kd),
            orient_on=self.orient, orient_target=tuple(float(v) for v in self.R_home.reshape(-1)),
            orient_kp=float(config.orient_kp), orient_kd=float(config.orient_kd),
            dls_threshold=DLS_THRESHOLD, dls_max=DLS_MAX, **self.range_fields(config, certified),
        )

    def probe(self, config: SimConfig) -> ChainProbe:
        """What the certified controller's certificate needs (smrac.chain_tracking): the Model of the
        ``velocity`` plan (the same law; the filter's fields do not enter the certificate's samples)."""
        runs = dataclasses.replace(config, controller="velocity")
        try:
            fields = _admittance(runs, controllers.plan(runs, None))[0]
        except ConfigError as exc:
            if exc.field != "controller":
                raise
            raise ConfigError("controller", config.controller, exc.reason) from None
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


def _chain_setup(config: SimConfig, chain: Chain) -> _ChainSetup:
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
    return _ChainSetup(chain, n_axes, q0, cover, orient, R_home, posture, limits, gravity)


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
    """The certified controller's probe of ``config``'s chain (smrac.chain_tracking); None for the two-link arm.

    Raises:
        ConfigError: the chain cannot be set up as configured (x_d out of reach, the box not covered, ...).
    """
    chain = arm_chain(config)
    return None if chain is None else _chain_setup(config, chain).probe(config)


def _build_chain(config: SimConfig, chain: Chain) -> System:
    """:func:`build` for a chain: its task axes, an initial configuration by IK, the box checked by sampling."""
    setup = _chain_setup(config, chain)
    plan = controllers.plan(config, setup.probe(config) if config.controller == "certified" else None)
    fields, report, source, force_table = _admittance(config, plan)
    model = setup.model(config, fields)
    n_axes, cover = setup.n_axes, setup.cover
    task = f"{n_axes} task axes" + (" and the orientation" if setup.orient else "")
    notes = (f"{printable(chain.name)}: {chain.n} joints, {task}; the box is covered by sampling "
             f"({cover.samples} points reached, σ_min(J) = {cover.sigma_min:.3g} m), not proven",
             *([f"limit = {config.limit:g} {cover.singular_text()}: only the runtime stop guards it there "
                "(--singular-box refuse rejects such a box)"] if cover.near_singular else []), *chain.notes)
    return System(config=config, arm=None, model=model, cqlf=report, P_source=source, warnings=notes,
                  plan=plan, table=force_table, chain=chain,
                  robot=(chain.arrays, plant_chain(config, chain), setup.gravity), q0=setup.q0)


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


def check_partition(config: SimConfig) -> None:
    """ConfigError unless the partition in force covers the plane, its cells are disjoint and name real models."""
    _check_partition(config.resolved_partition(), len(config.models), max(config.limit, 1.0))


@functools.lru_cache(maxsize=64)
def _check_partition(partition: Partition, n_models: int, scale: float) -> None:
    """Partition.check, once per partition: a live Γ or K_p change skips the LPs (~10 ms)."""
    partition.check(n_models, scale=scale)


@functools.lru_cache(maxsize=8)
def _arm_cached(path: str) -> ArmGeometry:
    return load_arm(path)


def arm_geometry(urdf: str | None) -> ArmGeometry:
    """The two-link arm of a URDF path (None: the project's), read once (a chain: :func:`arm_chain`)."""
    return _arm(urdf)


def _arm(urdf: str | None) -> ArmGeometry:
    return _arm_cached(str(pathlib.Path(urdf) if urdf else DEFAULT_URDF))


def hand_workspace(config: SimConfig) -> HandWorkspace:
    """The annulus a hand point is clamped to for this configuration's arm (as the dashboard clamps a drag)."""
    chain = arm_chain(config)
    if chain is not None:
        travel = np.where(chain.jtype == 1, np.maximum(np.abs(chain.lower), np.abs(chain.upper)), 0.0)
        return HandWorkspace.for_reach(chain_reach(chain.origin_p, chain.ee_p, travel))
    return HandWorkspace.for_reach(_arm(config.urdf).reach)


def _check_workspace(config: SimConfig, arm: ArmGeometry) -> None:
    x_d = np.asarray(config.x_d, dtype=float)
    radius = math.hypot(float(x_d[0]), float(x_d[1]))  # math: inf for huge x_d, without numpy's overflow warning
    inner, outer = abs(arm.l1 - arm.l2), arm.l1 + arm.l2
    if not inner <= radius <= outer:
        raise ConfigError("x_d", tuple(config.x_d),
                          f"is out of reach (|x_d| = {radius:.4g} m, reach {inner:.4g}..{outer:.4g} m)")
    clearance = min(radius - inner, outer - radius)
    if clearance < XD_SINGULAR_CLEARANCE:
        raise ConfigError("x_d", tuple(config.x_d),
                          f"is {clearance:.3g} m from a singular configuration "
                          f"(needs >= {XD_SINGULAR_CLEARANCE} m)")
    L = config.limit
    corners = [(x_d[0] + sx * L, x_d[1] + sy * L) for sx in (-1, 1) for sy in (-1, 1)]
    far = max(corners, key=lambda c: math.hypot(*c))
    if math.hypot(*far) > outer:
        raise ConfigError("limit", L, f"puts the safety box corner ({far[0]:.3g}, {far[1]:.3g}) m "
                                      f"beyond the arm's reach {outer:.4g} m")


def workspace_warnings(config: SimConfig) -> tuple[str, ...]:
    """The warnings :func:`build` would attach about the safety box (ConfigError if it would refuse)."""
    chain = arm_chain(config)
    if chain is not None:  # a chain's build is its IK and sampled box check
        return build(dataclasses.replace(config, controller="paper", plant="smrac", duration=0.0)).warnings
    arm = _arm(config.urdf)
    _check_workspace(config, arm)
    return _singular_box_warnings(config, arm)


def _singular_box_warnings(config: SimConfig, arm: ArmGeometry) -> tuple[str, ...]:
    """Refuse (singular_box = "refuse") or warn about a safety box that reaches the singular set."""
    if not box_reaches_singular(config.x_d, config.limit, arm):
        return ()
    low, high = singular_band(arm)
    where = "the base" if low == 0.0 else f"|x| = {low:.3g} m"
    reason = (f"puts the arm's singular point ({where}; |det J| < {MIN_DET_J} m² within "
              f"{(high - low) * 1e3:.0f} mm of it) inside the safety box around x_d = "
              f"({config.x_d[0]:g}, {config.x_d[1]:g}) m: only the runtime stop guards it there")
    if config.singular_box == "refuse":
        raise ConfigError("limit", config.limit, reason)
    return (f"limit = {config.limit:g} m {reason} (--singular-box refuse rejects such a box)",)


def solve_lmi(models: list[NDArray[np.float64]], Q: list[NDArray[np.float64]]) -> cqlf.CqlfReport:
    """cvxpy's CQLF for ``models`` and ``Q`` (:func:`smrac.cqlf.solve`), once per (models, Q): in this process,
    and on disk across commands (smrac._result_cache), so that a command whose models it has solved before
    does not import cvxpy (about 1 s of ``smrac certify``)."""
    return _solve_cached(tuple(np.array(models).ravel().tolist()), tuple(np.array(Q).ravel().tolist()), len(models))


@functools.lru_cache(maxsize=32)
def _solve_cached(models_key: tuple[float, ...], q_key: tuple[float, ...], n: int) -> cqlf.CqlfReport:
    from smrac import _result_cache

    models = list(np.array(models_key).reshape(n, 2, 2))
    Q = list(np.array(q_key).reshape(n, 2, 2))
    return _result_cache.cached("cqlf", lambda: cqlf.solve(models, Q), (models_key, q_key, n),
                                encode=cqlf.CqlfReport.as_dict, decode=cqlf_report_from_dict,
                                check=lambda report: cqlf_report_mismatch(report, models, Q))


def _number(value: object, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{field}: {value!r} is not a number")
    return float(value)


def cqlf_report_from_dict(data: object) -> cqlf.CqlfReport:
    """The :class:`~smrac.cqlf.CqlfReport` that ``report.as_dict()`` gave (ValueError on any other shape)."""
    if not isinstance(data, dict) or set(data) != {"feasible", "P", "max_eig", "margin", "condition", "message"}:
        raise ValueError("not a CQLF report")
    P = np.array([[_number(x, "P") for x in row] for row in data["P"]], dtype=float)
    if P.shape != (2, 2) or not isinstance(data["feasible"], bool) or not isinstance(data["message"], str):
        raise ValueError("not a CQLF report")
    margin = None if data["margin"] is None else _number(data["margin"], "margin")
    return cqlf.CqlfReport(data["feasible"], P, tuple(_number(e, "max_eig") for e in data["max_eig"]), margin,
                           _number(data["condition"], "condition"), data["message"])


# A stored report's λ_max of each LMI is accepted within this of the one computed again: the same P through
# the same eigvalsh gives the same bits; the slack only allows another LAPACK build's rounding.
_STORED_EIG_TOL = 1e-9


def cqlf_report_mismatch(report: cqlf.CqlfReport, models: Sequence[NDArray[np.float64]],
                         Q: Sequence[NDArray[np.float64]]) -> str | None:
    """Why a stored ``report`` is not the answer for ``models`` and ``Q``, or None: its P is checked again
    against every LMI (:func:`smrac.cqlf.verify`), which must give the same verdict and the same λ_max."""
    try:
        again = cqlf.verify(models, Q, report.P)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return f"holds a P that cannot be checked ({exc})"
    if report.feasible and not again.feasible:
        return f"holds a P that fails the models' LMIs ({again.message})"
    if report.feasible != again.feasible or len(report.max_eig) != len(again.max_eig) or not np.allclose(
            report.max_eig, again.max_eig, rtol=_STORED_EIG_TOL, atol=_STORED_EIG_TOL, equal_nan=True):
        return "holds a report that its own P does not give"
    return None


def lyapunov_matrix(config: SimConfig) -> tuple[cqlf.CqlfReport, str]:
    """The P a run of ``config`` uses, with its report and source ("given", "paper", "cvxpy").

    A given P is verified; the paper's P is used for the paper's models and Q;
    otherwise cvxpy solves for one. The report's ``feasible`` says whether it is a
    CQLF; :func:`build` refuses to run when it is not. Once per (models, Q, P): a
    sweep builds thousands of systems over the same models (the check was half of a build).
    """
    key = (config.models, config.Q, config.P)  # all that the answer depends on
    try:
        found = _LYAPUNOV.get(key)
    except TypeError:  # given as numpy arrays through the library: not cached
        return _lyapunov_matrix(config)
    if found is None:
        if len(_LYAPUNOV) >= 64:
            _LYAPUNOV.clear()
        found = _LYAPUNOV[key] = _lyapunov_matrix(config)
    return found


_LYAPUNOV: dict[object, tuple[cqlf.CqlfReport, str]] = {}


def _lyapunov_matrix(config: SimConfig) -> tuple[cqlf.CqlfReport, str]:
    models = [as_matrix(A_m, f"models[{i}]") for i, A_m in enumerate(config.models)]
    Q = config.Q_matrices()
    if config.P is not None:
        return cqlf.verify(models, Q, as_matrix(config.P, "P")), "given"
    if config.uses_paper_models():
        return cqlf.verify(models, Q, np.array(PAPER_P)), "paper"
    return solve_lmi(models, Q), "cvxpy"


def _checked_lyapunov_matrix(config: SimConfig) -> tuple[cqlf.CqlfReport, str]:
    report, source = lyapunov_matrix(config)
    if report.feasible:
        return report, source
    if source == "given":
        raise ConfigError("P", as_matrix(config.P, "P").tolist(), report.message)  # type: ignore[arg-type]
    if source == "paper":  # cannot happen: the paper's P certifies the paper's models
        raise ConfigError("P", PAPER_P, report.message)
    raise CqlfError("models", [list(map(list, A)) for A in config.models], report.message)
