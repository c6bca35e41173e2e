"""From a SimConfig to a checked, compiled :class:`~smrac.model.Model` and an initial state.

This is where the checks that need more than one field meet: the arm's setup and its reach around x_d and the
safety box (smrac.arm_setup), the partition and the common Lyapunov matrix P (smrac.lyapunov), and the Model's
fields of the admittance (smrac.admittance_model).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from smrac import controllers, cqlf, plant
from smrac.admittance_model import admittance_fields
from smrac.arm import GRAVITY
from smrac.arm import inverse_kinematics as arm_inverse_kinematics
from smrac.arm_setup import arm_chain, arm_geometry, chain_setup, plant_chain, urdf_path
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.hand import HandWorkspace
from smrac.layout import Layout, layout
from smrac.model import NO_TABLE, Model, Table
from smrac.robot.arms import ChainArm, RobotArm, TwoLinkArm, chain_outer_reach
from smrac.robot.chain import Chain
from smrac.step import MIN_DET_J
from smrac.text import printable
from smrac.urdf import ArmGeometry
from smrac.workspace import box_reaches_singular, singular_band

__all__ = [
    "MAX_STEPS",
    "XD_SINGULAR_CLEARANCE",
    "System",
    "build",
    "hand_workspace",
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
        arm: the arm (smrac.robot.arms): the two-link's closed forms or a chain, behind one interface.
        model: the compiled loop's fixed parameters.
        cqlf: the report on P (verified or solved).
        P_source: "given", "paper" or "cvxpy".
        warnings: what is allowed but unsafe about this configuration, one line each
            (every face shows them).
        plan: what the controller runs (smrac.controllers).
        table: the recorded force the step reads with FORCE_TABLE (empty otherwise).
    """

    config: SimConfig
    arm: RobotArm
    model: Model
    cqlf: cqlf.CqlfReport
    P_source: str
    warnings: tuple[str, ...] = ()
    plan: controllers.ControllerPlan | None = None
    table: Table = NO_TABLE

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
        s[lay.Q] = self.arm.q0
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
    arm = arm_geometry(config.urdf)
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
    fields, report, source, force_table = admittance_fields(config, plan)
    model = Model(
        l1=arm.l1, l2=arm.l2, m1=arm.m1, m2=arm.m2,
        g=GRAVITY if config.plane == "vertical" else 0.0,
        xd_x=float(config.x_d[0]), xd_y=float(config.x_d[1]),
        **fields, **plant.fields(config, arm), plant_external=config.plant == "mujoco",
    )
    q0 = arm_inverse_kinematics(arm, np.asarray(config.x_d), config.elbow)
    q0.setflags(write=False)
    gravity = np.array([0.0, -model.g, 0.0])
    gravity.setflags(write=False)
    return System(config=config, arm=TwoLinkArm(arm, urdf_path(config.urdf), gravity, q0), model=model,
                  cqlf=report, P_source=source, warnings=warnings, plan=plan, table=force_table)


def _build_chain(config: SimConfig, chain: Chain) -> System:
    """:func:`build` for a chain: its task axes, an initial configuration by IK, the box checked by sampling."""
    setup = chain_setup(config, chain)
    plan = controllers.plan(config, setup.probe(config) if config.controller == "certified" else None)
    fields, report, source, force_table = admittance_fields(config, plan)
    model = setup.model(config, fields)
    n_axes, cover = setup.n_axes, setup.cover
    task = f"{n_axes} task axes" + (" and the orientation" if setup.orient else "")
    notes = (f"{printable(chain.name)}: {chain.n} joints, {task}; the box is covered by sampling "
             f"({cover.samples} points reached, σ_min(J) = {cover.sigma_min:.3g} m), not proven",
             *([f"limit = {config.limit:g} {cover.singular_text()}: only the runtime stop guards it there "
                "(--singular-box refuse rejects such a box)"] if cover.near_singular else []), *chain.notes)
    return System(config=config, arm=ChainArm(chain, plant_chain(config, chain), setup.gravity, setup.q0),
                  model=model, cqlf=report, P_source=source, warnings=notes, plan=plan, table=force_table)


def hand_workspace(config: SimConfig) -> HandWorkspace:
    """The annulus a hand point is clamped to for this configuration's arm (as the dashboard clamps a drag)."""
    chain = arm_chain(config)
    return HandWorkspace.for_reach(arm_geometry(config.urdf).reach if chain is None else chain_outer_reach(chain))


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
    arm = arm_geometry(config.urdf)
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


