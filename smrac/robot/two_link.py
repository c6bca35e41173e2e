"""The paper's two-link arm as a chain that its closed forms can run.

The paper's model (Sec. 5.1) is a planar arm of two revolute joints with a point mass at the far end of each
link. There is one URDF reader, :func:`smrac.robot.chain.load_chain`; :func:`two_link_geometry` checks that
the chain it read is exactly that arm and returns its l1, l2, m1, m2:

- two moving joints, both revolute about +z (the closed forms' sense of rotation);
- every frame unrotated, joint 1 at the base's origin, joint 2 and the end-effector frame on the previous
  link's +x axis (the link lengths);
- each body's centre of mass at its link's far end.

A body's rotational inertia is not read: the closed forms have none. :func:`smrac.arm_models.arm_chain` runs a
two-joint chain with more than a negligible one as a chain.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np

from smrac.errors import UrdfError
from smrac.robot.chain import REVOLUTE, Chain, load_chain
from smrac.urdf import DEFAULT_URDF, quoted

__all__ = ["ArmGeometry", "load_arm", "two_link_geometry"]

#: [m] how far a frame may sit off the closed forms' arm: URDF numbers are decimal text.
_POSITION_TOL = 1e-9


@dataclasses.dataclass(frozen=True)
class ArmGeometry:
    """Lengths [m] and tip masses [kg] of the planar two-link arm.

    Attributes:
        l1, l2: link lengths [m].
        m1, m2: point masses at the link ends [kg].
        ee_link: name of the end-effector frame in the URDF.
        joint_names: the two revolute joints, base first.
        effort: each joint's ``<limit effort>`` [N·m], the default torque limit; inf where the URDF
            gives none (or 0, which URDF uses for "not given").
    """

    l1: float
    l2: float
    m1: float
    m2: float
    ee_link: str = "ee_link"
    joint_names: tuple[str, str] = ("joint1", "joint2")
    effort: tuple[float, ...] = (math.inf, math.inf)

    @property
    def reach(self) -> float:
        """Outer reach l1 + l2 [m]."""
        return self.l1 + self.l2


def load_arm(path: str | pathlib.Path = DEFAULT_URDF) -> ArmGeometry:
    """The two-link geometry of the URDF at ``path`` (its chain, :func:`two_link_geometry`).

    Raises:
        UrdfError: the file is not a chain :func:`~smrac.robot.chain.load_chain` reads, or not the paper's
            two-link arm (:func:`two_link_geometry` says where).
    """
    return two_link_geometry(load_chain(path))


def two_link_geometry(chain: Chain) -> ArmGeometry:
    """``chain`` as the closed forms' two-link arm, or a one-line UrdfError naming the frame or value that is not
    (the module docstring lists what is checked)."""
    where = str(chain.path)
    revolute = int(np.count_nonzero(chain.jtype == REVOLUTE))
    if chain.n != 2:
        raise UrdfError("urdf", where, f"has {chain.n} moving joints ({revolute} revolute), needs exactly 2 "
                                       "revolute ones")
    if revolute != 2:
        raise UrdfError("urdf", where, f"has {revolute} revolute joints, needs exactly 2")
    for name, axis in zip(chain.joint_names, chain.axis, strict=True):
        if not np.allclose(axis, (0.0, 0.0, 1.0)):
            raise UrdfError(f"urdf joint {_cut(name)} axis", axis.tolist(), "must be +z (planar arm)")
    frames = (*chain.joint_names, chain.ee_frame)
    for name, R in zip(frames, (*chain.origin_R, chain.ee_R), strict=True):
        if not np.allclose(R, np.eye(3)):
            raise UrdfError(f"urdf frame {_cut(name)} origin", "rpy", "must be unrotated")
    if np.linalg.norm(chain.origin_p[0]) > _POSITION_TOL:
        raise UrdfError(f"urdf joint {_cut(frames[0])} origin", _shown(chain.origin_p[0]),
                        "the base joint must sit at the base origin")
    if not np.any(chain.ee_p):
        raise UrdfError("urdf", where, f"needs an end-effector frame beyond joint {quoted(frames[1])}, at the tip "
                                       "of link 2 (a fixed joint)")
    lengths = []
    for name, offset in ((frames[1], chain.origin_p[1]), (frames[2], chain.ee_p)):
        if abs(offset[1]) > _POSITION_TOL or abs(offset[2]) > _POSITION_TOL or offset[0] <= 0:
            raise UrdfError(f"urdf frame {_cut(name)} origin", _shown(offset), "must lie on the parent link's +x axis")
        lengths.append(float(offset[0]))
    for i, length in enumerate(lengths):
        if np.linalg.norm(chain.com[i] - (length, 0.0, 0.0)) > _POSITION_TOL:
            raise UrdfError(f"urdf joint {_cut(frames[i])} body centre of mass", _shown(chain.com[i]),
                            f"must sit at the link end ({length}, 0, 0) for the point-mass model")
    return ArmGeometry(l1=lengths[0], l2=lengths[1], m1=float(chain.mass[0]), m2=float(chain.mass[1]),
                       ee_link=chain.ee_frame, joint_names=(frames[0], frames[1]),
                       effort=(float(chain.effort[0]), float(chain.effort[1])))


def _shown(v: np.ndarray) -> list[float]:
    """A vector for a message, to 9 significant digits (a lumped centre of mass reads 0.87, not 0.8699999999999999)."""
    return [float(f"{x:.9g}") for x in v]


def _cut(name: object) -> str:
    """A name from the file, cut as :func:`smrac.urdf.quoted` cuts it, for a field."""
    return quoted(name)[1:-1]
