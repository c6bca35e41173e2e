"""An arm as :func:`smrac.system.build` sets it up before the controller, behind one interface
(:func:`arm_setup`): the two-link's (:class:`TwoLinkSetup`: its reach and singular band checked in closed form)
or a chain's (:class:`smrac.chain_setup.ChainSetup`: by IK and sampling). Each gives the warnings a build
attaches, what the controller's plan needs of the arm, the arm's part of the Model, and the built arm
(:mod:`smrac.robot.arms`).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Any

import numpy as np

from smrac import plant
from smrac.arm import GRAVITY
from smrac.arm import inverse_kinematics as arm_inverse_kinematics
from smrac.arm_models import arm_chain, arm_geometry, urdf_path
from smrac.certify.two_link import TwoLinkTracking
from smrac.chain_setup import ChainSetup, chain_setup
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.model import Model
from smrac.robot.arms import TwoLinkArm
from smrac.robot.two_link import ArmGeometry
from smrac.step import MIN_DET_J
from smrac.workspace import box_reaches_singular, singular_band

__all__ = ["XD_SINGULAR_CLEARANCE", "TwoLinkSetup", "arm_setup"]


#: x_d must keep this distance [m] from the singular set (|x| = |l1 − l2| or l1 + l2).
XD_SINGULAR_CLEARANCE = 0.1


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


@dataclasses.dataclass(frozen=True)
class TwoLinkSetup:
    """The paper's two-link arm as :func:`smrac.system.build` sets it up: x_d and the box checked against its
    reach and its singular set in closed form, and its lengths and masses in the Model."""

    geometry: ArmGeometry
    urdf: pathlib.Path
    warnings: tuple[str, ...]

    n_axes = 2

    def plan_arm(self, config: SimConfig) -> TwoLinkTracking:
        """What the controller's plan reads of the arm (smrac.controllers.plan): its certificate in closed form."""
        return TwoLinkTracking(self.geometry)

    def model(self, config: SimConfig, fields: dict[str, Any]) -> Model:
        """The Model of ``config`` with the plan's ``fields``: the closed forms' lengths and masses."""
        arm = self.geometry
        return Model(
            l1=arm.l1, l2=arm.l2, m1=arm.m1, m2=arm.m2,
            g=GRAVITY if config.plane == "vertical" else 0.0,
            xd_x=float(config.x_d[0]), xd_y=float(config.x_d[1]),
            **fields, **plant.two_link_fields(config, arm), plant_external=config.plant == "mujoco",
        )

    def arm(self, config: SimConfig, model: Model) -> TwoLinkArm:
        """The built arm: q0 by the closed-form IK on the configured elbow branch."""
        q0 = arm_inverse_kinematics(self.geometry, np.asarray(config.x_d), config.elbow)
        gravity = np.array([0.0, -model.g, 0.0])
        for a in (q0, gravity):
            a.setflags(write=False)
        return TwoLinkArm(self.geometry, self.urdf, gravity, q0)


def two_link_setup(config: SimConfig) -> TwoLinkSetup:
    """The two-link arm of ``config`` checked: x_d and the box in reach, clear of the singular set (a box that
    reaches it is refused or warned about, ``singular_box``)."""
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
    return TwoLinkSetup(arm, urdf_path(config.urdf), _singular_box_warnings(config, arm))


def arm_setup(config: SimConfig) -> TwoLinkSetup | ChainSetup:
    """The arm of ``config`` set up and checked: the two-link's closed forms, or a chain (smrac.arm_models.arm_chain
    says which).

    Raises:
        ConfigError: x_d or the box out of reach or too near a singular configuration, the wrong number of
            values for the arm's axes.
        UrdfError: the URDF is missing or malformed.
    """
    chain = arm_chain(config)
    return two_link_setup(config) if chain is None else chain_setup(config, chain)
