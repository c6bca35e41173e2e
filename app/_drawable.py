"""A URDF's XML made drawable: meshes found only where they may be, whatever cannot be drawn made plain.

:func:`drawable` works on the element tree :func:`smrac.urdf.parse_xml` read (the reader of ``smrac
run``), on a copy, before yourdfpy sees it; the rules are in :mod:`app._robot`'s docstring. Each mesh
kept has its ``filename`` replaced by the resolved file (:func:`smrac.robot.meshes.resolve_mesh`), so
the filename handler yourdfpy calls later needs no search of its own. :func:`lxml_root` hands the result
to yourdfpy's parser without a DTD or an entity left in it.
"""

from __future__ import annotations

import copy
import importlib.util
import math
import os
import pathlib
from collections.abc import Sequence
from typing import Any, Literal
from xml.etree import ElementTree

from smrac.errors import UrdfError
from smrac.robot.meshes import resolve_mesh
from smrac.text import printable

__all__ = ["PLAIN_RADIUS", "Geometry", "bare", "drawable", "lxml_root", "notes_line"]

Geometry = Literal["visual", "collision"]
PLAIN_RADIUS = 0.03  # [m] the sphere drawn for what cannot be drawn: small beside any link, visible
_MAX_SIZE = 100.0  # [m] a primitive larger than this is not an arm's part (and 1e300 overflows float32)
_MOVING = ("revolute", "continuous", "prismatic")
_SHOWN = 3  # how many problems the terminal line names


def drawable(root: ElementTree.Element, urdf_dir: pathlib.Path, package_dirs: Sequence[os.PathLike[str]],
             joint_names: Sequence[str] | None) -> tuple[ElementTree.Element, Geometry, list[str]]:
    """A drawable copy of ``root``, the geometry to draw (visual, else collision), and what was changed.

    Every ``<visual>`` and ``<collision>`` is made parseable (yourdfpy parses both whichever it draws).

    Args:
        root: the URDF's ``<robot>``.
        urdf_dir, package_dirs: where meshes may come from (:func:`smrac.robot.meshes.resolve_mesh`).
        joint_names: the loop's joints (their ``<mimic>`` is dropped); None: none.
    """
    root = copy.deepcopy(root)
    if root.get("name") is None:  # yourdfpy needs the robot's name (KeyError); the run's reader does not
        root.set("name", "robot")
    notes = _mimics(root, set(joint_names or ()))
    visual = [fixed for e, link in _elements(root, "visual") if (fixed := _fix(e, link, "visual", urdf_dir,
                                                                               package_dirs))]
    collision = [fixed for e, link in _elements(root, "collision") if (fixed := _fix(e, link, "collision",
                                                                                     urdf_dir, package_dirs))]
    if not any(mesh for _, mesh in visual) or not _elements(root, "collision"):  # no collision to draw
        return root, "visual", notes + [note for note, _ in visual]
    for link in root.findall("link"):
        if link.findall("visual") and not link.findall("collision"):
            _make_plain(ElementTree.SubElement(ElementTree.SubElement(link, "collision"), "geometry"))
    return root, "collision", notes + [note for note, mesh in visual if mesh] + [note for note, _ in collision]


def bare(root: ElementTree.Element) -> ElementTree.Element:
    """A copy of ``root`` with only what places and shapes the links: every mesh a plain shape, no material,
    and no joint ``<limit>``, ``<dynamics>``, ``<calibration>``, ``<safety_controller>`` or ``<mimic>``
    (for a file yourdfpy fails on as given: a broken mesh file, a colour it cannot convert, a number it
    reads where the run's reader does not)."""
    root = copy.deepcopy(root)
    for kind in ("visual", "collision"):
        for e, _ in _elements(root, kind):
            geometry = e.find("geometry")
            if geometry is not None and geometry.find("mesh") is not None:
                _make_plain(geometry)
            for material in e.findall("material"):
                e.remove(material)
    for material in root.findall("material"):
        root.remove(material)
    for joint in root.findall("joint"):
        for tag in ("limit", "dynamics", "calibration", "safety_controller", "mimic"):
            for child in joint.findall(tag):
                joint.remove(child)
    return root


def lxml_root(root: ElementTree.Element) -> Any:
    """``root`` as the lxml element yourdfpy's parser takes: serialised (no DTD, every entity already
    expanded by the stdlib reader) and read back without DTD, entities or network."""
    from lxml import etree

    parser = etree.XMLParser(remove_blank_text=True, resolve_entities=False, no_network=True, load_dtd=False)
    return etree.fromstring(ElementTree.tostring(root), parser=parser)


def notes_line(notes: Sequence[str], geometry: Geometry) -> str | None:
    """The one terminal line that says what is not drawn as the URDF gives it, naming the first few; None
    when everything is."""
    if not notes and geometry == "visual":
        return None
    shown = "; ".join(notes[:_SHOWN]) + (f"; and {len(notes) - _SHOWN} more" if len(notes) > _SHOWN else "")
    if geometry == "collision":
        return ("smrac dashboard: the arm's visual meshes cannot all be drawn here; drawing its collision meshes"
                + (f" ({shown})" if shown else ""))
    return f"smrac dashboard: {len(notes)} part(s) of the arm drawn other than the URDF says: {shown}"


def _elements(root: ElementTree.Element, kind: str) -> list[tuple[ElementTree.Element, str]]:
    return [(e, link.get("name", "?")) for link in root.findall("link") for e in link.findall(kind)]


def _mimics(root: ElementTree.Element, loop_joints: set[str]) -> list[str]:
    """Drop each ``<mimic>`` that follows no moving, unmimicked joint, or that sits on a loop's joint."""
    joints = root.findall("joint")
    leaders = {j.get("name") for j in joints if j.get("type") in _MOVING and j.find("mimic") is None}
    notes = []
    for joint in joints:
        mimic = joint.find("mimic")
        if mimic is None:
            continue
        name = joint.get("name", "?")
        if name in loop_joints:
            why = "is one of the loop's joints, moved by q"
        elif mimic.get("joint") not in leaders or mimic.get("joint") == name:
            why = f"follows {printable(mimic.get('joint'))!r}, not a moving joint of its own"
        else:
            continue
        joint.remove(mimic)
        notes.append(f"the mimic of joint {printable(name)!r} dropped ({why})")
    return notes


def _fix(e: ElementTree.Element, link: str, kind: str, urdf_dir: pathlib.Path,
         package_dirs: Sequence[os.PathLike[str]]) -> tuple[str, bool] | None:
    """Check one ``<visual>`` or ``<collision>``; when it cannot be drawn, make it a plain sphere and say why
    (and whether it was a mesh)."""
    origin = e.find("origin")
    if origin is not None and (problem := _origin_problem(origin)) is not None:  # viser cannot place NaN
        e.remove(origin)  # at the link's own frame, and drawn plain: where it was meant to be is unknown
        geometry = e.find("geometry")
        if geometry is None:
            geometry = ElementTree.SubElement(e, "geometry")
        _make_plain(geometry)
        return f"link {printable(link)!r} {kind}: {problem}", False
    geometry = e.find("geometry")
    shapes = [] if geometry is None else list(geometry)
    mesh = bool(shapes) and shapes[0].tag == "mesh"
    if not shapes:
        why: str | None = "no <geometry>" if geometry is None else "an empty <geometry>"
    elif mesh:
        why = _mesh_problem(shapes[0], urdf_dir, package_dirs)
    else:
        why = _primitive_problem(shapes[0])
    if why is None:
        return None
    if geometry is None:
        geometry = ElementTree.SubElement(e, "geometry")
    _make_plain(geometry)
    return f"link {printable(link)!r} {kind}: {why}", mesh


def _make_plain(geometry: ElementTree.Element) -> None:
    for child in list(geometry):
        geometry.remove(child)
    ElementTree.SubElement(geometry, "sphere", radius=str(PLAIN_RADIUS))


def _mesh_problem(shape: ElementTree.Element, urdf_dir: pathlib.Path,
                  package_dirs: Sequence[os.PathLike[str]]) -> str | None:
    """Why the ``<mesh>`` cannot be drawn, or None (its filename then set to the resolved file)."""
    filename = shape.get("filename")
    if filename is None:
        return "a <mesh> without a filename"
    try:
        path = resolve_mesh(filename, urdf_dir, package_dirs)
    except UrdfError as exc:
        return str(exc)
    if not _readable_format(path.suffix.lower()):
        return f"mesh = {printable(filename)!r}: is not a mesh format trimesh reads here"
    scale = shape.get("scale")
    if scale is not None and not _numbers(scale.replace(",", " "), (0, 1, 3), positive=False):
        return f"mesh scale = {printable(scale)!r}: is not 1 or 3 finite numbers"
    shape.set("filename", str(path))
    return None


def _readable_format(suffix: str) -> bool:
    import trimesh

    if suffix == ".dae" and importlib.util.find_spec("collada") is None:
        return False
    return suffix.lstrip(".") in trimesh.available_formats()


def _primitive_problem(shape: ElementTree.Element) -> str | None:
    """Why a ``<box>``, ``<cylinder>`` or ``<sphere>`` cannot be drawn, or None."""
    sizes = {"box": (("size", 3),), "cylinder": (("radius", 1), ("length", 1)), "sphere": (("radius", 1),)}
    if shape.tag not in sizes:
        return f"an unknown geometry <{printable(shape.tag)}>"
    for attribute, count in sizes[shape.tag]:
        text = shape.get(attribute)
        if text is None or not _numbers(text.replace(",", " "), (count,), positive=True):
            return f"<{shape.tag} {attribute}> = {printable(text)!r}: is not {count} positive finite number(s)"
    return None


def _origin_problem(origin: ElementTree.Element) -> str | None:
    """Why an ``<origin>`` cannot place a shape (xyz and rpy: 3 finite numbers each, default 0), or None."""
    for attribute in ("xyz", "rpy"):
        text = origin.get(attribute)
        if text is not None and not _numbers(text, (3,), positive=False):
            return f"<origin {attribute}> = {printable(text)!r}: is not 3 finite numbers; drawn at the link's frame"
    return None


def _numbers(text: str, counts: tuple[int, ...], positive: bool) -> bool:
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        return False
    return len(values) in counts and all(
        math.isfinite(v) and abs(v) <= _MAX_SIZE and (v > 0.0 or not positive) for v in values)
