"""Any serial arm from its URDF: the chain (:mod:`.chain`), its compiled dynamics (:mod:`.dynamics`) and
the arms known by name (:mod:`.catalog`).

Importing this package imports numpy and the standard library only; numba is imported when a kernel is
first called (:mod:`smrac._jit`).
"""

from smrac.robot.catalog import ARMS, ArmSource, resolve_arm
from smrac.robot.chain import Chain, ChainArrays, load_chain
from smrac.robot.dynamics import (
    bias,
    chain_fk,
    chain_forward_dynamics,
    chain_terms,
    forward_dynamics,
    forward_kinematics,
    jacobian,
    jacobian_dot_qd,
    mass_matrix,
)

__all__ = [
    "ARMS",
    "ArmSource",
    "Chain",
    "ChainArrays",
    "bias",
    "chain_fk",
    "chain_forward_dynamics",
    "chain_terms",
    "forward_dynamics",
    "forward_kinematics",
    "jacobian",
    "jacobian_dot_qd",
    "load_chain",
    "mass_matrix",
    "resolve_arm",
]
