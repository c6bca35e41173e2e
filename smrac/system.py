"""From a SimConfig to a checked, compiled :class:`~smrac.model.Model` and an initial state.

This is where the checks that need more than one field meet: the arm's setup and its reach around x_d and the
safety box (smrac.arm_setup), the partition and the common Lyapunov matrix P (smrac.lyapunov), and the Model's
fields of the admittance (smrac.admittance_model).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from smrac import controllers, cqlf
from smrac.admittance_model import admittance_fields
from smrac.arm_models import outer_reach
from smrac.arm_setup import TwoLinkSetup, arm_setup
from smrac.chain_setup import ChainSetup
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.hand import HandWorkspace
from smrac.layout import Layout, layout
from smrac.model import NO_TABLE, Model, Table
from smrac.robot.arms import RobotArm

__all__ = [
    "MAX_STEPS",
    "System",
    "build",
    "hand_workspace",
    "offline_steps",
    "workspace_warnings",
]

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


def build(config: SimConfig, setup: TwoLinkSetup | ChainSetup | None = None) -> System:
    """Check ``config`` against the arm and the LMIs, and compile its Model.

    The paper's two-link arm (a URDF of two point masses, :func:`smrac.robot.two_link.load_arm`) runs its closed
    forms; any other serial arm (:mod:`smrac.robot`) runs as a chain. ``setup``: the arm set up otherwise
    than ``config`` names it (the two-link's URDF as a chain, :func:`smrac.chain_setup.chain_setup`, to compare
    it with its closed forms); default :func:`smrac.arm_setup.arm_setup`.

    Raises:
        ConfigError: an unreachable or near-singular x_d, a safety box beyond the
            arm's reach, a bad partition, a given P that fails the LMI.
        CqlfError: no common P exists for the chosen models.
        UrdfError: the URDF is missing or malformed.
    """
    if setup is None:
        setup = arm_setup(config)
    plan = controllers.plan(config, setup.plan_arm(config))
    fields, report, source, force_table = admittance_fields(config, plan)
    model = setup.model(config, fields)
    return System(config=config, arm=setup.arm(config, model), model=model, cqlf=report, P_source=source,
                  warnings=setup.warnings, plan=plan, table=force_table)


def hand_workspace(config: SimConfig) -> HandWorkspace:
    """The annulus a hand point is clamped to for this configuration's arm (as the dashboard clamps a drag)."""
    return HandWorkspace.for_reach(outer_reach(config))


def workspace_warnings(config: SimConfig) -> tuple[str, ...]:
    """The warnings :func:`build` would attach about the arm and its safety box (ConfigError if it would
    refuse)."""
    return arm_setup(config).warnings
