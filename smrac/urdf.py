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
message, whichever reads it (tests/test_urdf.py holds the two readers to that: its
oracle reads the file with yourdfpy and hands the robot to :func:`geometry_of`, as
:func:`load_arm` hands it ours). The dashboard's scene (``app``) still loads the URDF
with yourdfpy, meshes and all.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Any
from xml.etree import ElementTree

import numpy as np

from smrac.errors import UrdfError

__all__ = ["DEFAULT_URDF", "MAX_INERTIA", "MAX_MASS", "ArmGeometry", "Refusal", "check_inertia", "check_tree",
           "geometry_of", "load_arm", "parse_xml", "quoted"]

DEFAULT_URDF = pathlib.Path(__file__).resolve().parent.parent / "urdf" / "two_link.urdf"

# A point-mass inertial must sit at the link's tip; URDF numbers are decimal text.
_POSITION_TOL = 1e-9
#: [kg], [kg m²] the largest mass and inertia entry a link may have: beyond any arm (a 10⁶ kg link), and far
#: enough from float64's range that M(q), its Cholesky factor and τ stay finite (1e300 overflowed them).
MAX_MASS = 1e6
MAX_INERTIA = 1e6
#: Principal moments within this fraction of the largest count as meeting a bound (a rod's a + b = c, or a
#: point mass's zero, computed through a rotation).
_INERTIA_TOL = 1e-9
_QUOTE = 80  # characters a value from the file is cut to in a message: a 10⁶-character entity made a 1 MB line
_FEW = 8  # how many names a message lists


def quoted(value: object) -> str:
    """``repr`` of the text of a value read from a file, cut to about 80 characters."""
    text = str(value)
    return repr(text if len(text) <= _QUOTE else text[:_QUOTE - 3] + "...")


def listed(names: list[str]) -> str:
    """The first few of ``names``, quoted and cut, and how many more."""
    shown = ", ".join(quoted(n) for n in names[:_FEW])
    return shown + (f" and {len(names) - _FEW} more" if len(names) > _FEW else "")


class Refusal(Exception):  # noqa: N818 - not an error of smrac's: what is wrong with the file
    """What is wrong with a URDF: its reader makes it ``UrdfError("urdf", path, reason)``."""


def check_tree(links: list[str | None], joints: list[tuple[str, str, str]]) -> str:
    """The root link of a URDF whose ``links`` (names, in the file's order) and ``joints`` ((name, parent,
    child) each) form one tree; else Refusal, before anything walks it (a loop was walked forever).

    Checked: every link has a name, no two links and no two joints share one, every joint's parent and child
    are links, no link has two parents, exactly one link has none (the root), and every link lies below the
    root (a link that does not is on, or below, a loop of its own).
    """
    seen: set[str] = set()
    for name in links:
        if name is None:
            raise Refusal("has a <link> without a name")
        if name in seen:
            raise Refusal(f"has two links named {quoted(name)}")
        seen.add(name)
    joint_names: set[str] = set()
    parent_of: dict[str, tuple[str, str]] = {}  # child link: (joint, parent link)
    children: dict[str, list[str]] = {name: [] for name in seen}
    for name, parent, child in joints:
        if name in joint_names:
            raise Refusal(f"has two joints named {quoted(name)}")
        joint_names.add(name)
        for end in (parent, child):
            if end not in seen:
                raise Refusal(f"joint {quoted(name)} names link {quoted(end)}, which is not a <link>")
        if child in parent_of:
            raise Refusal(f"link {quoted(child)} has two parents ({quoted(parent_of[child][0])} and "
                          f"{quoted(name)}): a closed loop, not a serial chain")
        parent_of[child] = (name, parent)
        children[parent].append(child)
    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        raise Refusal(f"has {len(roots)} root links ({listed(roots)}), needs one" if roots  # type: ignore[arg-type]
                      else "has no root link: its joints form a loop")
    root = str(roots[0])
    below, stack = {root}, [root]
    while stack:
        for child in children[stack.pop()]:
            below.add(child)
            stack.append(child)
    if len(below) < len(seen):  # one parent each and one root: a link not below it leads up into a loop
        link = next(name for name in links if name not in below)
        path: list[str] = []
        while link not in path:
            path.append(str(link))
            link = parent_of[str(link)][1]
        loop = set(path[path.index(str(link)):])
        loop_links = [str(name) for name in links if name in loop]
        loop_joints = [name for name, _, child in joints if child in loop]
        raise Refusal(f"link{'s' * (len(loop_links) > 1)} {listed(loop_links)} form{'s' * (len(loop_links) == 1)} "
                      f"a closed loop apart from the root link {quoted(root)} (joint"
                      f"{'s' * (len(loop_joints) > 1)} {listed(loop_joints)})")
    return root


def check_inertia(where: str, inertia: np.ndarray) -> None:
    """Refusal unless the symmetric ``inertia`` (3, 3) [kg m²] of ``where`` is physical, as MuJoCo checks it:
    its entries finite and at most MAX_INERTIA, its principal moments a ≤ b ≤ c not negative, and a + b ≥ c
    (the triangle inequality of a rigid body's moments)."""
    if not np.all(np.isfinite(inertia)):
        raise Refusal(f"{where} <inertia>: is not finite")
    if float(np.abs(inertia).max()) > MAX_INERTIA:
        raise Refusal(f"{where} <inertia>: has an entry beyond {MAX_INERTIA:g} kg m²")
    a, b, c = (float(v) for v in np.linalg.eigvalsh(inertia))
    moments = f"({a:.3g}, {b:.3g}, {c:.3g}) kg m²"
    tol = _INERTIA_TOL * max(abs(a), abs(c))
    if a < -tol:
        raise Refusal(f"{where} <inertia>: its principal moments {moments} must not be negative")
    if a + b < c - tol:
        raise Refusal(f"{where} <inertia>: its principal moments {moments} break the triangle inequality (a + b ≥ c)")


def check_mass(where: str, mass: float, text: object) -> None:
    """Refusal unless a link's mass [kg] (``text`` as the file writes it) lies in [0, MAX_MASS]."""
    if math.isnan(mass):
        raise Refusal(f"{where} <mass value={quoted(text)}>: is not a number")
    if mass < 0.0:
        raise Refusal(f"{where} <mass value={quoted(text)}>: must not be negative")
    if mass > MAX_MASS:
        raise Refusal(f"{where} <mass value={quoted(text)}>: is beyond {MAX_MASS:g} kg")


def check_limit(where: str, attribute: str, value: float | None, text: object) -> float:
    """A joint's ``<limit velocity>`` or ``<limit effort>``: inf when absent or 0 (URDF's "not given"), else
    the positive value; Refusal when it is negative (it was taken as no limit at all) or not a number."""
    if value is None or value == 0.0:
        return math.inf
    if math.isnan(value):
        raise Refusal(f"{where} <limit {attribute}={quoted(text)}>: is not a number")
    if value < 0.0:
        raise Refusal(f"{where} <limit {attribute}={quoted(text)}>: must not be negative (0 means no limit)")
    return value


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
    return geometry_of(robot, str(path))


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
    inertia: np.ndarray | None = None


@dataclasses.dataclass
class _Link:
    name: str
    inertial: _Inertial | None


@dataclasses.dataclass
class _Limit:
    effort: float | None


@dataclasses.dataclass
class _Mimic:
    joint: str | None


@dataclasses.dataclass
class _Joint:
    name: str
    type: str | None
    parent: str | None
    child: str | None
    origin: np.ndarray | None
    axis: np.ndarray
    limit: _Limit | None
    mimic: _Mimic | None = None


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
    inertia_e, inertia = e.find("inertia"), None
    if inertia_e is not None:
        x = inertia_e
        inertia = np.array([[x.get("ixx", default=1.0), x.get("ixy", default=0.0), x.get("ixz", default=0.0)],
                  [x.get("ixy", default=0.0), x.get("iyy", default=1.0), x.get("iyz", default=0.0)],
                  [x.get("ixz", default=0.0), x.get("iyz", default=0.0), x.get("izz", default=1.0)]],
                 dtype=np.float64)
    mass = e.find("mass")
    return _Inertial(origin, None if mass is None else _float(mass.get("value", default=0.0)), inertia)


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
    mimic_e, mimic = e.find("mimic"), None
    if mimic_e is not None:
        mimic = _Mimic(mimic_e.get("joint"))
        _float(mimic_e.get("multiplier", 1.0))
        _float(mimic_e.get("offset", 0.0))
    calibration = e.find("calibration")
    if calibration is not None:
        for key in ("rising", "falling"):
            _float(calibration.get(key))
    safety = e.find("safety_controller")
    if safety is not None:
        for key in ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"):
            _float(safety.get(key))
    return _Joint(name, kind, parent, child, origin, axis, limit, mimic)


def geometry_of(robot: object, where: str) -> ArmGeometry:
    """The two-link's :class:`ArmGeometry` of a parsed robot (ours, :func:`_read_robot`'s, or yourdfpy's
    ``URDF.robot``: the same attributes), or a UrdfError naming what is not the paper's arm; ``where`` is
    the file, for the message."""
    try:
        _check_robot(robot)
    except Refusal as exc:
        raise UrdfError("urdf", where, str(exc)) from None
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
            raise UrdfError(f"urdf joint {_cut(joint.name)} axis", axis.tolist(), "must be z (planar arm)")
    for joint in chain:
        rot = _origin(joint.origin)[:3, :3]
        if not np.allclose(rot, np.eye(3)):
            raise UrdfError(f"urdf joint {_cut(joint.name)} origin", "rpy", "must be unrotated")
    if np.linalg.norm(_origin(j1.origin)[:3, 3]) > _POSITION_TOL:
        raise UrdfError(f"urdf joint {_cut(j1.name)} origin", _origin(j1.origin)[:3, 3].tolist(),
                        "the base joint must sit at the base origin")
    lengths = []
    for joint in (j2, tip):
        offset = _origin(joint.origin)[:3, 3]
        if abs(offset[1]) > _POSITION_TOL or abs(offset[2]) > _POSITION_TOL or offset[0] <= 0:
            raise UrdfError(f"urdf joint {_cut(joint.name)} origin", offset.tolist(),
                            "must lie on the parent link's +x axis")
        lengths.append(float(offset[0]))
    masses = []
    for joint, length in ((j1, lengths[0]), (j2, lengths[1])):
        if joint.child not in links:
            raise UrdfError(f"urdf joint {_cut(joint.name)} child", joint.child, "is not a <link> of the URDF")
        link_ = links[joint.child]
        inertial = link_.inertial
        if inertial is None or inertial.mass is None or not inertial.mass > 0:
            raise UrdfError(f"urdf link {_cut(link_.name)} mass", getattr(inertial, "mass", None),
                            "must be a positive point mass")
        com = _origin(inertial.origin)[:3, 3]
        if np.linalg.norm(com - (length, 0.0, 0.0)) > _POSITION_TOL:
            raise UrdfError(f"urdf link {_cut(link_.name)} inertial origin", com.tolist(),
                            f"must sit at the link end ({length}, 0, 0) for the point-mass model")
        masses.append(float(inertial.mass))
    return ArmGeometry(
        l1=lengths[0], l2=lengths[1], m1=masses[0], m2=masses[1],
        ee_link=tip.child, joint_names=(j1.name, j2.name), effort=(_effort(j1, where), _effort(j2, where)),
    )


def _check_robot(robot: object) -> None:
    """What both readers refuse before the two-link's own checks (Refusal): not one tree (:func:`check_tree`),
    a mimic joint, a non-physical inertial (:func:`check_mass`, :func:`check_inertia`)."""
    joints = list(robot.joints)  # type: ignore[attr-defined]
    check_tree([link.name for link in robot.links],  # type: ignore[attr-defined]
               [(j.name, j.parent, j.child) for j in joints])
    for joint in joints:
        mimic = getattr(joint, "mimic", None)
        if mimic is not None and joint.type != "fixed":
            raise Refusal(_mimic_reason(joint.name, getattr(mimic, "joint", None)))
    for link in robot.links:  # type: ignore[attr-defined]
        inertial = link.inertial
        if inertial is None:
            continue
        where = f"link {quoted(link.name)}"
        if inertial.mass is not None:
            check_mass(where, float(inertial.mass), inertial.mass)
        if getattr(inertial, "inertia", None) is not None:
            check_inertia(where, np.asarray(inertial.inertia, dtype=np.float64))


def _mimic_reason(name: object, leader: object) -> str:
    return (f"joint {quoted(name)} mimics joint {quoted(leader)}: smrac simulates every moving joint of the arm "
            "as independent, so it refuses mimic joints")


def _cut(name: object) -> str:
    """A name from the file, cut as :func:`quoted` cuts it, for a field."""
    return quoted(name)[1:-1]


def _effort(joint: object, where: str) -> float:
    """A joint's ``<limit effort>`` [N·m]; inf when absent or zero (:func:`check_limit`), or not a number
    that yourdfpy reads; UrdfError when it is negative or NaN."""
    limit = getattr(joint, "limit", None)
    effort = getattr(limit, "effort", None)
    try:
        value = float(effort)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.inf
    try:
        return check_limit(f"joint {quoted(getattr(joint, 'name', ''))}", "effort", value, f"{value:g}")
    except Refusal as exc:
        raise UrdfError("urdf", where, str(exc)) from None


def _origin(origin: object) -> np.ndarray:
    return np.eye(4) if origin is None else np.asarray(origin, dtype=float)
