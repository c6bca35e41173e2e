"""The arm of a built System, behind one interface: what the loops, the controller object and the faces ask of
an arm, whichever kind it is.

Two kinds implement it:

- :class:`TwoLinkArm`, the paper's planar point-mass arm, which keeps its closed forms (:mod:`smrac.arm`): the
  compiled step reads its lengths and masses from the Model, and no arrays;
- :class:`ChainArm`, any serial arm read from its URDF (:mod:`smrac.robot.chain`): the step reads the
  controller's and the plant's arrays and the gravity vector.

Both answer the same questions: the URDF and the frame the force acts at, the joints, the initial
configuration, the reach, each joint's unit of effort, the task-space kinematics at q, the arrays the
compiled step takes (None for the closed forms) and a key that identifies them. Code outside
:mod:`smrac.robot` asks the arm; it does not test which kind it has.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
from typing import Any

import numpy as np
from numpy.typing import NDArray

from smrac.arm import fk_terms, jacobian_terms
from smrac.hand import chain_reach
from smrac.model import Arm as StepArrays
from smrac.model import ChainArrays
from smrac.robot.chain import PRISMATIC, Chain, load_chain
from smrac.robot.dynamics import forward_kinematics, jacobian
from smrac.robot.two_link import ArmGeometry

__all__ = ["ChainArm", "RobotArm", "TwoLinkArm", "chain_outer_reach", "effort_units"]

Arr = NDArray[np.float64]


def chain_outer_reach(chain: Chain) -> float:
    """An upper bound [m] on how far the chain's end-effector gets from its base: its joint offsets' lengths
    plus its prismatic joints' largest travel."""
    travel = np.where(chain.jtype == PRISMATIC, np.maximum(np.abs(chain.lower), np.abs(chain.upper)), 0.0)
    return chain_reach(chain.origin_p, chain.ee_p, travel)


def effort_units(chain: Chain | None) -> tuple[str, ...]:
    """The unit of each joint's effort (torque or force): N·m for a revolute joint, N for a prismatic one; the
    two-link's closed forms (``chain`` None) have two revolute joints."""
    if chain is None:
        return ("N·m", "N·m")
    return tuple("N" if kind == PRISMATIC else "N·m" for kind in chain.jtype)


@dataclasses.dataclass(frozen=True, eq=False)
class TwoLinkArm:
    """The paper's two-link arm, run by its closed forms.

    Attributes:
        geometry: its lengths, point masses, joint names and efforts (from the URDF).
        urdf: the URDF it was read from.
        gravity: the gravity vector in the base frame [m/s²] (along −y in the paper's vertical plane, else 0).
        q0: the initial configuration, IK of x_d on the configured elbow branch.
    """

    geometry: ArmGeometry
    urdf: pathlib.Path
    gravity: Arr
    q0: Arr

    name = "two_link (closed forms)"

    @property
    def ee_frame(self) -> str:
        return self.geometry.ee_link

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.geometry.joint_names)

    @property
    def n_joints(self) -> int:
        return 2

    @property
    def reach(self) -> float:
        return float(self.geometry.reach)

    @property
    def effort_units(self) -> tuple[str, ...]:
        return effort_units(None)

    @property
    def arrays(self) -> StepArrays:
        """The compiled step's arm argument: None, the closed forms (the Model holds l1, l2, m1, m2)."""
        return None

    @functools.cached_property
    def chain(self) -> Chain:
        """The same URDF as a chain (its tree and names; the closed forms run the loop)."""
        return load_chain(self.urdf)

    def key(self) -> bytes:
        """What identifies the arrays the step reads of this arm: none (the Model holds the closed forms')."""
        return b""

    def kinematics(self, q: Arr, n_axes: int, compiled: bool = True) -> tuple[Arr, Arr]:
        """(x, J) at q: the end-effector's position (2,) and Jacobian (2, 2). ``compiled=False`` runs the
        kernels as plain Python, with no numba."""
        fk, jac = (fk_terms, jacobian_terms) if compiled else (_py(fk_terms), _py(jacobian_terms))
        g = self.geometry
        return (np.array(fk(g.l1, g.l2, q[0], q[1])), np.array(jac(g.l1, g.l2, q[0], q[1])).reshape(2, 2))


@dataclasses.dataclass(frozen=True, eq=False)
class ChainArm:
    """Any serial arm, run as a chain.

    Attributes:
        chain: the controller's model of it (the URDF with what is known beyond it: a tool, the rotor inertia).
        plant: the plant's arrays (the chain's masses × the plant's scale, its payload).
        gravity: the gravity vector in the base frame [m/s²].
        q0: the initial configuration, IK of x_d from the arm's home posture.
    """

    chain: Chain
    plant: ChainArrays
    gravity: Arr
    q0: Arr

    @property
    def name(self) -> str:
        return self.chain.name

    @property
    def urdf(self) -> pathlib.Path:
        return self.chain.path

    @property
    def ee_frame(self) -> str:
        return self.chain.ee_frame

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.chain.joint_names

    @property
    def n_joints(self) -> int:
        return self.chain.n

    @property
    def reach(self) -> float:
        return chain_outer_reach(self.chain)

    @property
    def effort_units(self) -> tuple[str, ...]:
        return effort_units(self.chain)

    @property
    def arrays(self) -> StepArrays:
        """The compiled step's arm argument: (the controller's arrays, the plant's, gravity)."""
        return self.chain.arrays, self.plant, self.gravity

    def key(self) -> bytes:
        """What identifies the arrays the step reads of this arm (the model's and plant's masses, gravity)."""
        return b"".join(np.ascontiguousarray(a).tobytes() for a in (*self.chain.arrays, *self.plant, self.gravity))

    def kinematics(self, q: Arr, n_axes: int, compiled: bool = True) -> tuple[Arr, Arr]:
        """(x, J) at q: the task rows of the end-effector's position and Jacobian (a chain's build has loaded
        numba already, for its IK, so ``compiled`` changes nothing here)."""
        return forward_kinematics(self.chain, q)[0][:n_axes], jacobian(self.chain, q)[:n_axes]


#: A built System's arm.
RobotArm = TwoLinkArm | ChainArm


def _py(kernel: Any) -> Any:
    return kernel.py_func
