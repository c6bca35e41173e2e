"""What every URDF must be before smrac reads an arm from it, and the reading of its XML.

There is one reader of an arm, :func:`smrac.robot.chain.load_chain` (the paper's two-link arm is a chain
that :func:`smrac.robot.two_link.two_link_geometry` accepts for its closed forms). This module holds what it
and the dashboard's scene share: :func:`parse_xml`, which reads the file with the standard library's XML
parser (no external entity, no DTD), and the checks that run before anything walks or simulates the file,
as MuJoCo checks them: one tree (:func:`check_tree`; a loop was walked forever), a physical mass and inertia
(:func:`check_mass`, :func:`check_inertia`) and a joint limit that is not negative (:func:`check_limit`).
Each refusal is a :class:`Refusal`, which the reader makes a one-line ``UrdfError("urdf", path, reason)``.

yourdfpy, which imports trimesh, networkx and scipy.spatial (over a second), stays the dashboard's scene
reader (``app``), meshes and all; a file it fails on is drawn bare.
"""

from __future__ import annotations

import math
import pathlib
from xml.etree import ElementTree

import numpy as np

from smrac.errors import UrdfError

__all__ = ["DEFAULT_URDF", "MAX_INERTIA", "MAX_MASS", "Refusal", "check_inertia", "check_limit", "check_mass",
           "check_tree", "listed", "parse_xml", "quoted"]

DEFAULT_URDF = pathlib.Path(__file__).resolve().parent.parent / "urdf" / "two_link.urdf"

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


def parse_xml(path: pathlib.Path) -> ElementTree.Element:
    """The root element of the XML file ``path`` (checked to be a regular file), or a one-line UrdfError
    (field ``urdf``) saying why it cannot be read; for the arm's reader (:mod:`smrac.robot.chain`) and the
    dashboard's scene."""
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
