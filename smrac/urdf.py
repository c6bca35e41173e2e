"""Read the arm's geometry and masses from its URDF (the single source of truth).

The paper's two-link model (Sec. 5.1) has point masses at the far end of each
link. :func:`load_arm` checks that the URDF describes exactly that — a chain
of two revolute joints about z with an end-effector frame at the tip, each
link's inertial at its far end — and returns l1, l2, m1, m2.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from xml.etree import ElementTree

import numpy as np

from smrac.errors import UrdfError

__all__ = ["DEFAULT_URDF", "ArmGeometry", "load_arm"]

DEFAULT_URDF = pathlib.Path(__file__).resolve().parent.parent / "urdf" / "two_link.urdf"

# A point-mass inertial must sit at the link's tip; URDF numbers are decimal text.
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
    """Parse ``path`` with yourdfpy and return the arm's geometry.

    Raises:
        UrdfError: the file is missing or malformed, or is not a planar chain
            base -> revolute(z) -> revolute(z) -> fixed tip with point-mass
            inertials at the link ends.
    """
    import yourdfpy  # deferred: it pulls in trimesh

    path = pathlib.Path(path)
    if path.is_dir():
        raise UrdfError("urdf", str(path), "is a directory, not a URDF file")
    if not path.is_file():
        raise UrdfError("urdf", str(path), "no such file" if not path.exists() else "is not a regular file")
    try:
        # yourdfpy falls back to a recovering parser that accepts broken XML; refuse it first.
        ElementTree.parse(path)
    except ElementTree.ParseError as exc:
        raise UrdfError("urdf", str(path), f"cannot be parsed (not well-formed XML: {exc})") from exc
    try:
        urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)
    except Exception as exc:  # yourdfpy raises many kinds on bad XML
        raise UrdfError("urdf", str(path), f"cannot be parsed ({type(exc).__name__})") from exc
    if urdf is None or urdf.robot is None:
        raise UrdfError("urdf", str(path), "cannot be parsed")
    return _geometry_of(urdf.robot, str(path))


def _geometry_of(robot: object, where: str) -> ArmGeometry:
    joints = list(robot.joints)  # type: ignore[attr-defined]
    links = {link.name: link for link in robot.links}  # type: ignore[attr-defined]
    revolute = [j for j in joints if j.type in ("revolute", "continuous")]
    if len(revolute) != 2:
        raise UrdfError("urdf", where, f"has {len(revolute)} revolute joints, needs exactly 2")
    children = {j.parent: j for j in joints}
    base = {j.parent for j in joints} - {j.child for j in joints}
    if len(base) != 1:
        raise UrdfError("urdf", where, "is not a single chain (several roots)")
    chain = []
    link = base.pop()
    while link in children:
        joint = children[link]
        chain.append(joint)
        link = joint.child
    if len(chain) != len(joints):
        raise UrdfError("urdf", where, "is not a single serial chain")
    if [j.type for j in chain[:2]] != [revolute[0].type, revolute[1].type] or chain[:2] != [
        revolute[0],
        revolute[1],
    ]:
        raise UrdfError("urdf", where, "must start with its two revolute joints")
    if len(chain) != 3 or chain[2].type != "fixed":
        raise UrdfError("urdf", where, "needs one fixed joint to an end-effector frame after joint 2")
    j1, j2, tip = chain
    for joint in (j1, j2):
        axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        if not np.allclose(np.abs(axis), (0.0, 0.0, 1.0)):
            raise UrdfError(f"urdf joint {joint.name} axis", axis.tolist(), "must be z (planar arm)")
    for joint in chain:
        rot = _origin(joint.origin)[:3, :3]
        if not np.allclose(rot, np.eye(3)):
            raise UrdfError(f"urdf joint {joint.name} origin", "rpy", "must be unrotated")
    if np.linalg.norm(_origin(j1.origin)[:3, 3]) > _POSITION_TOL:
        raise UrdfError(f"urdf joint {j1.name} origin", _origin(j1.origin)[:3, 3].tolist(),
                        "the base joint must sit at the base origin")
    lengths = []
    for joint in (j2, tip):
        offset = _origin(joint.origin)[:3, 3]
        if abs(offset[1]) > _POSITION_TOL or abs(offset[2]) > _POSITION_TOL or offset[0] <= 0:
            raise UrdfError(f"urdf joint {joint.name} origin", offset.tolist(),
                            "must lie on the parent link's +x axis")
        lengths.append(float(offset[0]))
    masses = []
    for joint, length in ((j1, lengths[0]), (j2, lengths[1])):
        link_ = links[joint.child]
        inertial = link_.inertial
        if inertial is None or inertial.mass is None or not inertial.mass > 0:
            raise UrdfError(f"urdf link {link_.name} mass", getattr(inertial, "mass", None),
                            "must be a positive point mass")
        com = _origin(inertial.origin)[:3, 3]
        if np.linalg.norm(com - (length, 0.0, 0.0)) > _POSITION_TOL:
            raise UrdfError(f"urdf link {link_.name} inertial origin", com.tolist(),
                            f"must sit at the link end ({length}, 0, 0) for the point-mass model")
        masses.append(float(inertial.mass))
    return ArmGeometry(
        l1=lengths[0], l2=lengths[1], m1=masses[0], m2=masses[1],
        ee_link=tip.child, joint_names=(j1.name, j2.name), effort=(_effort(j1), _effort(j2)),
    )


def _effort(joint: object) -> float:
    """A joint's ``<limit effort>`` [N·m]; inf when absent, zero or not a positive finite number."""
    limit = getattr(joint, "limit", None)
    effort = getattr(limit, "effort", None)
    try:
        value = float(effort)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.inf
    return value if math.isfinite(value) and value > 0.0 else math.inf


def _origin(origin: object) -> np.ndarray:
    return np.eye(4) if origin is None else np.asarray(origin, dtype=float)
