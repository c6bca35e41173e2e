"""The plant, actuator and sensor side of a configuration: what the controller's model does not know.

:func:`fields` gives the :class:`~smrac.model.Model` fields that :func:`smrac.system.build` and the
certificate (:mod:`smrac.certify.tracking`) both read, so that the two see the same plant.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from smrac.errors import ConfigError
from smrac.model import PAD_JOINTS, Model, padded
from smrac.robot.two_link import ArmGeometry

if TYPE_CHECKING:
    from smrac.config import SimConfig

__all__ = ["arm_model", "fields", "torque_limits", "two_link_fields"]


def torque_limits(config: SimConfig, effort: tuple[float, ...]) -> tuple[float, ...]:
    """τ_max per joint [N m]: ``torque_limit`` (one value for every joint, or one each), else the URDF's
    ``effort`` (one per joint)."""
    if config.torque_limit is None:
        return tuple(float(v) for v in effort)
    limits = tuple(float(v) for v in np.asarray(config.torque_limit, dtype=np.float64).reshape(-1))
    if len(limits) == 1:
        return limits * len(effort)
    if len(limits) != len(effort):
        raise ConfigError("torque_limit", config.torque_limit, f"needs one value or one per joint ({len(effort)})")
    return limits


def fields(config: SimConfig, limits: tuple[float, ...]) -> dict[str, Any]:
    """The Model's actuator and sensor fields for ``config`` and the joints' torque ``limits`` (the defaults: the
    exact model's plant), which every arm shares; a chain's plant masses are its arrays (smrac.arm_models.plant_chain),
    the two-link's are :func:`two_link_fields`."""
    cutoff = float(config.sensor_cutoff)
    bias = tuple(float(v) for v in config.sensor_bias) + (0.0,) * (3 - len(config.sensor_bias))
    sensor_on = (config.sensor_noise > 0.0 or bias != (0.0, 0.0, 0.0) or cutoff > 0.0
                 or config.sensor_deadband > 0.0)
    return {
        "armature": float(config.armature), "damping": float(config.joint_damping),
        "friction": float(config.joint_friction),
        "tau_max": padded(limits, max(PAD_JOINTS, len(limits)), math.inf), "tau_rate": float(config.torque_rate_limit),
        "sensor_on": bool(sensor_on), "sensor_noise": float(config.sensor_noise),
        "sensor_bias_x": bias[0], "sensor_bias_y": bias[1], "sensor_bias_z": bias[2],
        "sensor_alpha": -math.expm1(-2.0 * math.pi * cutoff * float(config.dt)) if cutoff > 0.0 else 1.0,
        "sensor_deadband": float(config.sensor_deadband), "sensor_seed": int(config.sensor_seed),
    }


def two_link_fields(config: SimConfig, arm: ArmGeometry) -> dict[str, Any]:
    """The Model's fields of the two-link's plant (its tip masses × the plant's scale, the payload lumped into
    m2) and the shared ones (:func:`fields`) at its URDF's torque limits; ConfigError for what its closed forms
    cannot carry (a tool, a rotor inertia, a payload off the tip)."""
    _point_payload_only(config)
    for name in ("tool_mass", "rotor_inertia"):
        if getattr(config, name) > 0.0:
            raise ConfigError(name, getattr(config, name), "the built-in two-link's closed forms carry no "
                                                           f"{name.split('_')[0]}: give it on a chain {_CHAINS}")
    scale = float(config.plant_mass_scale)
    return {**fields(config, torque_limits(config, arm.effort)), "pm1": arm.m1 * scale,
            "pm2": arm.m2 * scale + float(config.payload)}


#: What takes an offset payload where the built-in two-link's closed forms (m2 a point at the tip) cannot.
_CHAINS = "(--arm three_link, or a two-joint URDF with rotational inertia, which runs as one)"


def _point_payload_only(config: SimConfig) -> None:
    """ConfigError unless the payload sits at the built-in two-link's tip: its closed forms lump it into m2, and
    its certificate (smrac.certify.tracking) covers no other; MuJoCo (``--plant mujoco``) carries an offset as it is."""
    if config.payload_com_max > 0.0:
        raise ConfigError("payload_com_max", config.payload_com_max, "the built-in two-link's certificate covers a "
                                                                     "payload at its tip only: certify a chain "
                                                                     f"{_CHAINS}")
    if any(float(v) != 0.0 for v in config.payload_com) and config.plant != "mujoco":
        raise ConfigError("payload_com", tuple(config.payload_com), "the built-in two-link's closed forms hold a "
                                                                    "payload at its tip only: run it with --plant "
                                                                    f"mujoco, or on a chain {_CHAINS}")


def arm_model(config: SimConfig, arm: ArmGeometry) -> Model:
    """A Model that holds the arm, its PD gains, dt, F_max and the plant (no admittance: placeholders), for
    the kernels that step the arm alone (the certificate's samples, :mod:`smrac.certify.tracking`)."""
    from smrac.arm import GRAVITY

    eye = ((1.0, 0.0), (0.0, 1.0))
    return Model(
        l1=arm.l1, l2=arm.l2, m1=arm.m1, m2=arm.m2, g=GRAVITY if config.plane == "vertical" else 0.0,
        kp=float(config.kp), kd=float(config.kd), dt=float(config.dt),
        xd_x=float(config.x_d[0]), xd_y=float(config.x_d[1]),
        A=((0.0, 1.0), (0.0, 0.0)), B=(0.0, 1.0), P=eye, A_m=(eye,), Gamma=(eye,), Gamma_inv=(eye,),
        K_star=((0.0, 0.0),), H=((0.0, 0.0, -1.0),), strict=(False,), cell_start=(0, 1), cell_model=(0,),
        force_kind=0, force_a=0.0, force_b=0.0, force_t0=0.0, spring_k=0.0, spring_d=0.0,
        f_max=float(config.f_max), **two_link_fields(config, arm),
    )
