"""The arm's models as :func:`smrac.system.build` reads them: which kind a configuration names (the two-link's
closed forms or a chain, :func:`arm_chain`), what is known beyond its URDF (a tool, the rotor inertia:
:func:`with_known`), and the plant's arrays (:func:`plant_chain`: masses scaled, a payload lumped in).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
from collections.abc import Sequence
from typing import cast

import numpy as np
from numpy.typing import NDArray

from smrac.config import SimConfig
from smrac.errors import UrdfError
from smrac.model import ChainArrays
from smrac.robot.arms import chain_outer_reach
from smrac.robot.catalog import resolve_arm
from smrac.robot.chain import Chain, load_chain
from smrac.robot.two_link import ArmGeometry, two_link_geometry
from smrac.urdf import DEFAULT_URDF

__all__ = [
    "arm_chain",
    "arm_geometry",
    "lump_point_mass",
    "outer_reach",
    "payload_ball",
    "plant_chain",
    "urdf_path",
    "with_known",
]


def arm_chain(config: SimConfig) -> Chain | None:
    """The chain of ``config``'s arm, or None for the paper's two-link arm, which runs its closed forms.

    The closed forms serve a URDF whose chain :func:`smrac.robot.two_link.two_link_geometry` accepts as the
    paper's point-mass arm, with negligible rotational inertia (≤ 1e-9 kg m²): anything else, a two-joint arm with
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
            arm = _arm_cached(path)
        except UrdfError:  # not the closed forms' arm: a chain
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


@functools.lru_cache(maxsize=8)
def _arm_cached(path: str) -> ArmGeometry:
    return two_link_geometry(_chain_cached(path, None))


def arm_geometry(urdf: str | None) -> ArmGeometry:
    """The two-link arm of a URDF path (None: the project's), read once (a chain: :func:`arm_chain`)."""
    return _arm_cached(str(urdf_path(urdf)))


def urdf_path(urdf: str | None) -> pathlib.Path:
    return pathlib.Path(urdf) if urdf else DEFAULT_URDF


def outer_reach(config: SimConfig) -> float:
    """How far [m] the end-effector of ``config``'s arm gets from its base at most (no IK, no box check)."""
    chain = arm_chain(config)
    return float(arm_geometry(config.urdf).reach) if chain is None else chain_outer_reach(chain)
