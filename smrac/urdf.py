"""Read the arm's geometry and masses from its URDF (the single source of truth).

The paper's two-link model (Sec. 5.1) has point masses at the far end of each
link. :func:`load_arm` checks that the URDF describes exactly that — a chain
of two revolute joints about z with an end-effector frame at the tip, each
link's inertial at its far end — and returns l1, l2, m1, m2.

It reads the file with the standard library's XML parser, not yourdfpy: yourdfpy
imports trimesh, networkx and scipy.spatial (over a second) for meshes and scene
graphs the kinematics do not need. :func:`_read_robot` reads the elements and
attributes exactly as ``yourdfpy.URDF.load(..., load_meshes=False,
build_scene_graph=False)`` does, in the same order and refusing what it refuses
with the same kind of error, so that a file is accepted, or refused with the same
message, whichever reads it (tests/test_urdf.py holds the two readers to that;
:func:`_load_arm_yourdfpy` is the other one). The dashboard's scene (``app``) still
loads the URDF with yourdfpy, meshes and all.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Any
from xml.etree import ElementTree

import numpy as np

from smrac.errors import UrdfError

__all__ = ["DEFAULT_URDF", "ArmGeometry", "load_arm", "parse_xml"]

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
    """Parse ``path`` (xml.etree) and return the arm's geometry.

    Raises:
        UrdfError: the file is missing or malformed, or is not a planar chain
            base -> revolute(z) -> revolute(z) -> fixed tip with point-mass
            inertials at the link ends.
    """
    path = _checked_file(path)
    root = parse_xml(path)
    try:
        robot = _read_robot(root)
    except Exception as exc:  # what yourdfpy would raise on the same element: the same words
        raise UrdfError("urdf", str(path), f"cannot be parsed ({type(exc).__name__})") from exc
    return _geometry_of(robot, str(path))


def _load_arm_yourdfpy(path: str | pathlib.Path = DEFAULT_URDF) -> ArmGeometry:
    """:func:`load_arm` through yourdfpy (the reader of the dashboard's scene): the reference the tests hold
    :func:`_read_robot` to. Slow to import (trimesh); not used by any command."""
    import yourdfpy  # deferred: it pulls in trimesh

    path = _checked_file(path)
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


def parse_xml(path: pathlib.Path) -> ElementTree.Element:
    """The root element of the XML file ``path`` (checked to be a regular file), or a one-line UrdfError
    (field ``urdf``) saying why it cannot be read; shared by this reader and :mod:`smrac.robot.chain`."""
    path = _checked_file(path)
    try:
        return ElementTree.parse(path).getroot()
    except ElementTree.ParseError as exc:
        raise UrdfError("urdf", str(path), f"cannot be parsed (not well-formed XML: {exc})") from exc
    except OSError as exc:
        raise UrdfError("urdf", str(path), f"cannot be read ({exc.strerror or exc})") from exc


def _checked_file(path: str | pathlib.Path) -> pathlib.Path:
    path = pathlib.Path(path)
    if path.is_dir():
        raise UrdfError("urdf", str(path), "is a directory, not a URDF file")
    if not path.is_file():
        raise UrdfError("urdf", str(path), "no such file" if not path.exists() else "is not a regular file")
    return path


# --- the elements, read as yourdfpy reads them ---------------------------------------------------------
# Each function below is the stdlib twin of yourdfpy.URDF._parse_<name> (yourdfpy 0.0.60): the same
# defaults, the same conversions (float() of the attribute's text), and so the same exception on a bad
# value (ValueError), a missing name (KeyError), a missing <parent>/<child> (AttributeError), an empty
# <geometry> (IndexError) or a missing one (TypeError). Only what the arm needs is kept; the rest
# (visuals, collisions, materials, mimic, calibration, safety controller) is read only to refuse what
# yourdfpy refuses, so that the dashboard can show every arm a run accepts.


@dataclasses.dataclass
class _Inertial:
    origin: np.ndarray | None
    mass: float | None


@dataclasses.dataclass
class _Link:
    name: str
    inertial: _Inertial | None


@dataclasses.dataclass
class _Limit:
    effort: float | None


@dataclasses.dataclass
class _Joint:
    name: str
    type: str | None
    parent: str | None
    child: str | None
    origin: np.ndarray | None
    axis: np.ndarray
    limit: _Limit | None


@dataclasses.dataclass
class _Robot:
    links: list[_Link]
    joints: list[_Joint]


def _read_robot(root: ElementTree.Element) -> _Robot:
    root.attrib["name"]  # yourdfpy requires the robot's name (KeyError)
    links = [_read_link(e) for e in root.findall("link")]
    joints = [_read_joint(e) for e in root.findall("joint")]
    for material in root.findall("material"):
        _read_material(material)
    return _Robot(links, joints)


def _float(text: Any) -> float | None:
    return float(text) if text is not None else None


def _floats(text: str) -> np.ndarray:
    return np.array(list(map(float, text.split())))


def _read_origin(e: ElementTree.Element | None) -> np.ndarray | None:
    """The 4x4 transform of an <origin>, computed as trimesh.transformations.compose_matrix(translate, angles)."""
    if e is None:
        return None
    translate = _floats(e.get("xyz", default="0 0 0"))
    angles = _floats(e.get("rpy", default="0 0 0"))
    T = np.identity(4)
    T[:3, 3] = translate[:3]
    M = np.dot(np.identity(4), T)
    M = np.dot(M, _euler_sxyz(angles[0], angles[1], angles[2]))
    M /= M[3, 3]
    return M


def _euler_sxyz(ai: float, aj: float, ak: float) -> np.ndarray:
    """trimesh.transformations.euler_matrix(ai, aj, ak, "sxyz")."""
    si, sj, sk = np.sin(ai), np.sin(aj), np.sin(ak)
    ci, cj, ck = np.cos(ai), np.cos(aj), np.cos(ak)
    cc, cs = ci * ck, ci * sk
    sc, ss = si * ck, si * sk
    M = np.eye(4)
    M[0, 0] = cj * ck
    M[0, 1] = sj * sc - cs
    M[0, 2] = sj * cc + ss
    M[1, 0] = cj * sk
    M[1, 1] = sj * ss + cc
    M[1, 2] = sj * cs - sc
    M[2, 0] = -sj
    M[2, 1] = cj * si
    M[2, 2] = cj * ci
    return M


def _read_link(e: ElementTree.Element) -> _Link:
    name = e.attrib["name"]
    inertial = _read_inertial(e.find("inertial"))
    for visual in e.findall("visual"):
        _read_geometry(visual.find("geometry"))
        _read_origin(visual.find("origin"))
        _read_material(visual.find("material"))
    for collision in e.findall("collision"):
        _read_geometry(collision.find("geometry"))
        _read_origin(collision.find("origin"))
    return _Link(name, inertial)


def _read_inertial(e: ElementTree.Element | None) -> _Inertial | None:
    if e is None:
        return None
    origin = _read_origin(e.find("origin"))
    inertia = e.find("inertia")
    if inertia is not None:
        x = inertia
        np.array([[x.get("ixx", default=1.0), x.get("ixy", default=0.0), x.get("ixz", default=0.0)],
                  [x.get("ixy", default=0.0), x.get("iyy", default=1.0), x.get("iyz", default=0.0)],
                  [x.get("ixz", default=0.0), x.get("iyz", default=0.0), x.get("izz", default=1.0)]],
                 dtype=np.float64)
    mass = e.find("mass")
    return _Inertial(origin, None if mass is None else _float(mass.get("value", default=0.0)))


def _read_geometry(e: ElementTree.Element | None) -> None:
    shape = e[0]  # type: ignore[index]  # TypeError without <geometry>, IndexError when it is empty
    if shape.tag == "box":
        np.array(shape.attrib["size"].replace(",", " ").split(), dtype=np.float64)
    elif shape.tag == "cylinder":
        float(shape.attrib["radius"])
        float(shape.attrib["length"])
    elif shape.tag == "sphere":
        float(shape.attrib["radius"])
    elif shape.tag == "mesh":
        if "scale" in shape.attrib:
            scale = shape.attrib["scale"].replace(",", " ").split()
            if len(scale) == 1:
                float(scale[0])
            elif scale:
                list(map(float, scale))
    else:
        raise ValueError(f"Unknown tag: {shape.tag}")


def _read_material(e: ElementTree.Element | None) -> None:
    if e is None:
        return
    color = e.find("color")
    if color is not None:
        _floats(color.get("rgba", default="1 1 1 1"))


def _read_joint(e: ElementTree.Element) -> _Joint:
    name = e.attrib["name"]
    kind = e.get("type", default=None)
    parent = e.find("parent").get("link")  # type: ignore[union-attr]  # AttributeError without <parent>
    child = e.find("child").get("link")  # type: ignore[union-attr]
    origin = _read_origin(e.find("origin"))
    axis_e = e.find("axis")
    axis = np.array([1.0, 0, 0]) if axis_e is None else _floats(axis_e.get("xyz", "1 0 0"))
    limit_e = e.find("limit")
    limit = None
    if limit_e is not None:
        limit = _Limit(_float(limit_e.get("effort", default=None)))
        for bound in ("velocity", "lower", "upper"):
            _float(limit_e.get(bound, default=None))
    mimic = e.find("mimic")
    if mimic is not None:
        _float(mimic.get("multiplier", 1.0))
        _float(mimic.get("offset", 0.0))
    calibration = e.find("calibration")
    if calibration is not None:
        for key in ("rising", "falling"):
            _float(calibration.get(key))
    safety = e.find("safety_controller")
    if safety is not None:
        for key in ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"):
            _float(safety.get(key))
    return _Joint(name, kind, parent, child, origin, axis, limit)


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
        if axis.shape != (3,) or not np.allclose(np.abs(axis), (0.0, 0.0, 1.0)):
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
        if joint.child not in links:
            raise UrdfError(f"urdf joint {joint.name} child", joint.child, "is not a <link> of the URDF")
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
