"""urdf/two_link.urdf and smrac.urdf.load_arm: the single source of l1, l2, m1, m2, and its errors."""

from __future__ import annotations

import math
import pathlib
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest

from smrac import arm as dyn
from smrac.arm_models import arm_chain
from smrac.config import SimConfig
from smrac.errors import UrdfError
from smrac.system import build
from smrac.urdf import DEFAULT_URDF, ArmGeometry, load_arm
from tests.support.oracles import load_arm_yourdfpy

_TOL_PIN = 1e-9  # both sides are exact formulas in float64
_NEGLIGIBLE_INERTIA = 1e-9  # [kg m²] "point mass": far below m l² ≈ 1 kg m²
_SOURCE = DEFAULT_URDF.read_text(encoding="utf-8")


def _write(tmp_path: pathlib.Path, name: str, text: str) -> pathlib.Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _replace_once(text: str, old: str, new: str) -> str:
    assert text.count(old) >= 1, f"fixture edit did not apply: {old!r}"
    return text.replace(old, new, 1)


# --- the file itself --------------------------------------------------------


def test_the_urdf_is_the_papers_arm() -> None:
    """Two revolute joints about z, a fixed tip frame, l = 0.85 m, m = 1.5 kg and 1 kg at the link ends."""
    root = ET.parse(DEFAULT_URDF).getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert [j.get("type") for j in joints.values()] == ["revolute", "revolute", "fixed"]
    for name in ("joint1", "joint2"):
        assert joints[name].find("axis").get("xyz").split() == ["0", "0", "1"]  # type: ignore[union-attr]
    assert joints["ee_joint"].find("child").get("link") == "ee_link"  # type: ignore[union-attr]
    links = {link.get("name"): link for link in root.iter("link")}
    for name, mass in (("link1", 1.5), ("link2", 1.0)):
        inertial = links[name].find("inertial")
        assert inertial is not None
        assert float(inertial.find("mass").get("value")) == mass  # type: ignore[union-attr]
        assert inertial.find("origin").get("xyz").split() == ["0.85", "0", "0"]  # type: ignore[union-attr]
        inertia = inertial.find("inertia")
        assert inertia is not None
        assert all(abs(float(v)) <= _NEGLIGIBLE_INERTIA for v in inertia.attrib.values())
    assert joints["joint2"].find("origin").get("xyz").split() == ["0.85", "0", "0"]  # type: ignore[union-attr]
    assert joints["ee_joint"].find("origin").get("xyz").split() == ["0.85", "0", "0"]  # type: ignore[union-attr]


def test_the_urdf_uses_primitive_geometry_in_two_colours() -> None:
    root = ET.parse(DEFAULT_URDF).getroot()
    assert list(root.iter("mesh")) == []
    shapes = {child.tag for geometry in root.iter("geometry") for child in geometry}
    assert shapes <= {"box", "cylinder", "sphere"}
    colours = {m.get("name"): m.find("color").get("rgba") for m in root.iter("material")
               if m.find("color") is not None}  # type: ignore[union-attr]
    links = {link.get("name"): link for link in root.iter("link")}

    def first_colour(link: str) -> str | None:
        material = links[link].find("visual/material")
        return None if material is None else colours[material.get("name")]

    assert first_colour("link1") is not None
    assert first_colour("link2") is not None
    assert first_colour("link1") != first_colour("link2")


def test_load_arm_reads_the_file() -> None:
    geometry = load_arm()
    assert (geometry.l1, geometry.l2, geometry.m1, geometry.m2) == (0.85, 0.85, 1.5, 1.0)
    assert geometry.ee_link == "ee_link"
    assert geometry.joint_names == ("joint1", "joint2")
    assert geometry.reach == pytest.approx(1.7, abs=1e-15)


def _changed_arm() -> str:
    """The URDF with m2 = 2.5 kg and l2 = 0.6 m."""
    text = _replace_once(_SOURCE, '<mass value="1.0"/>', '<mass value="2.5"/>')
    text = _replace_once(text, '''  <joint name="ee_joint" type="fixed">
    <parent link="link2"/>
    <child link="ee_link"/>
    <origin xyz="0.85 0 0" rpy="0 0 0"/>''', '''  <joint name="ee_joint" type="fixed">
    <parent link="link2"/>
    <child link="ee_link"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>''')
    return text.replace('''      <origin xyz="0.85 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>''', '''      <origin xyz="0.6 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>''')


def test_a_changed_urdf_changes_the_dynamics(tmp_path: pathlib.Path) -> None:
    """The numbers live only in the URDF: edit it, and smrac and pinocchio agree on the new arm."""
    path = _write(tmp_path, "arm.urdf", _changed_arm())
    geometry = load_arm(path)
    assert (geometry.l1, geometry.l2, geometry.m1, geometry.m2) == (0.85, 0.6, 1.5, 2.5)
    system = build(SimConfig(urdf=str(path), x_d=(0.0, 0.7), limit=0.3))  # reach 0.25..1.45 m
    assert (system.model.l2, system.model.m2) == (0.6, 2.5)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    q = np.array([0.4, 1.2])
    M_pin = pin.crba(model, data, q)
    M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
    M = dyn.mass_matrix(geometry, q)
    assert np.all(np.isfinite(M)) and np.all(np.isfinite(M_pin))
    np.testing.assert_allclose(M, M_pin, rtol=0, atol=_TOL_PIN)


# --- errors -----------------------------------------------------------------


def test_a_missing_file_is_reported(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "absent.urdf"
    expected = f"urdf = '{path}': no such file"
    with pytest.raises(UrdfError, match=f"^{re.escape(expected)}$") as info:
        load_arm(path)
    assert info.value.field == "urdf"
    with pytest.raises(UrdfError, match=f"^{re.escape(expected)}$"):
        build(SimConfig(urdf=str(path)))


_CLOSED_ROBOT = "</robot>"


_MALFORMED = [
    ("empty", ""),
    ("not_xml", "this is not xml\n"),
    ("cut_inside_a_tag", _SOURCE[: _SOURCE.index('<joint name="joint2"') + 40]),
    ("cut_in_half", _SOURCE[: len(_SOURCE) // 2]),
    ("unclosed_root", _SOURCE.replace(_CLOSED_ROBOT, "")),
    ("mismatched_tag", _SOURCE.replace("</link>\n" + _CLOSED_ROBOT, "\n" + _CLOSED_ROBOT)),
    ("trailing_garbage", _SOURCE + "<<<\n"),
]


@pytest.mark.parametrize(("case", "text"), [pytest.param(case, text, id=case) for case, text in _MALFORMED])
def test_malformed_xml_is_reported_as_unparseable(
    tmp_path: pathlib.Path, case: str, text: str
) -> None:
    """Every file that is not well-formed XML must be rejected as such.

    ``xml.etree`` (the oracle) refuses each of these texts; load_arm must not
    quietly accept a partially recovered document.
    """
    path = _write(tmp_path, f"{case}.urdf", text)
    with pytest.raises(ET.ParseError):
        ET.parse(path)
    prefix = f"urdf = '{path}': cannot be parsed"
    with pytest.raises(UrdfError, match=f"^{re.escape(prefix)}") as info:
        load_arm(path)
    assert info.value.field == "urdf"
    assert "\n" not in str(info.value)


_JOINT3 = '''  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.85 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="link3"/>
  <joint name="ee_joint" type="fixed">
    <parent link="link3"/>'''


_NOT_THE_CHAIN = [
    pytest.param(
        "three_joints",
        ('  <joint name="ee_joint" type="fixed">\n    <parent link="link2"/>', _JOINT3),
        "urdf", "has 3 revolute joints, needs exactly 2", id="three_joints",
    ),
    pytest.param(
        "prismatic",
        ('<joint name="joint2" type="revolute">', '<joint name="joint2" type="prismatic">'),
        "urdf", "has 1 revolute joints, needs exactly 2", id="prismatic",
    ),
    pytest.param(
        "inertial_off_tip",
        ('      <origin xyz="0.85 0 0" rpy="0 0 0"/>\n      <mass value="1.0"/>',
         '      <origin xyz="0.425 0 0" rpy="0 0 0"/>\n      <mass value="1.0"/>'),
        "urdf link link2 inertial origin",
        "must sit at the link end (0.85, 0, 0) for the point-mass model",
        id="inertial_off_tip",
    ),
    pytest.param(
        "axis_x",
        ('<axis xyz="0 0 1"/>', '<axis xyz="1 0 0"/>'),
        "urdf joint joint1 axis", "must be z (planar arm)", id="axis_x",
    ),
]


@pytest.mark.parametrize(("case", "edit", "field", "reason"), _NOT_THE_CHAIN)
def test_a_urdf_that_is_not_the_planar_two_link_chain_is_rejected(
    tmp_path: pathlib.Path, case: str, edit: tuple[str, str], field: str, reason: str
) -> None:
    path = _write(tmp_path, f"{case}.urdf", _replace_once(_SOURCE, *edit))
    values = {
        "urdf": f"'{path}'",
        "urdf link link2 inertial origin": "[0.425, 0.0, 0.0]",
        "urdf joint joint1 axis": "[1.0, 0.0, 0.0]",
    }
    expected = f"{field} = {values[field]}: {reason}"
    with pytest.raises(UrdfError, match=f"^{re.escape(expected)}$") as info:
        load_arm(path)
    assert info.value.field == field
    # build runs any other serial arm as a chain (smrac.robot), not through the closed forms; the chain
    # reader refuses, in one line, what a chain cannot be (here: three_joints' link3 has no mass)
    try:
        chain = arm_chain(SimConfig(urdf=str(path)))
    except UrdfError as exc:
        if case == "axis_x":  # both point masses on joint 1's axis at q = 0: nothing resists joint 1 there
            assert "its mass matrix M(q) is singular or ill-conditioned at q = (0, 0)" in str(exc)
        else:
            assert case == "three_joints" and "link 'link3' (joint 'joint3') has no <inertial>" in str(exc)
    else:
        assert chain is not None and case not in ("three_joints", "axis_x")


# --- the two readers: xml.etree (load_arm, every command) and yourdfpy (the dashboard's scene) ---------

_LINK2_MASS = '      <mass value="1.0"/>'
_J1_ORIGIN = '<origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis'
_J2_ORIGIN = '<origin xyz="0.85 0 0" rpy="0 0 0"/>\n    <axis'
_TIP_GEOMETRY = '<geometry><sphere radius="0.045"/></geometry>'


def _edit(*edits: tuple[str, str]) -> str:
    text = _SOURCE
    for old, new in edits:
        text = _replace_once(text, old, new)
    return text


_VARIANTS = [
    ("two_link", _SOURCE),
    ("changed_arm", _changed_arm()),
    *[(f"malformed_{case}", text) for case, text in _MALFORMED],
    *[(f"not_the_chain_{p.values[0]}", _edit(p.values[1])) for p in _NOT_THE_CHAIN],
    # read, or refused, by both in the same words
    ("no_effort", _edit((' effort="150"', ""))),
    ("zero_effort", _edit(('effort="330"', 'effort="0"'))),
    ("no_limit", _edit(('    <limit lower="-6.2832" upper="6.2832" effort="150" velocity="20"/>\n', ""))),
    ("continuous", _edit(('<joint name="joint2" type="revolute">', '<joint name="joint2" type="continuous">'))),
    ("a_comment_and_a_namespace", _edit(("<robot ", '<robot xmlns:x="urn:x" '),
                                        ('<link name="link1">', '<link name="link1"><!-- upper arm --><x:note/>'))),
    ("bad_effort", _edit(('effort="330"', 'effort="a lot"'))),
    ("bad_inertia", _edit(('ixx="1e-12"', 'ixx="tiny"'))),
    ("bad_colour", _edit(('rgba="0.35 0.35 0.38 1"', 'rgba="grey"'))),
    ("unknown_geometry", _edit(('<sphere radius="0.045"/>', '<capsule radius="0.045"/>'))),
    ("empty_geometry", _edit((_TIP_GEOMETRY, "<geometry/>"))),
    ("no_geometry", _edit((_TIP_GEOMETRY, ""))),
    ("nameless_robot", _edit(('<robot name="smrac_two_link">', "<robot>"))),
    ("nameless_link", _edit(('<link name="ee_link">', "<link>"))),
    ("no_parent", _edit(('    <parent link="link1"/>\n', ""))),
    ("undeclared_child", _edit(('<link name="link2">', '<link name="link2b">'))),
    ("no_mass", _edit((_LINK2_MASS + "\n", ""))),
    ("massless", _edit((_LINK2_MASS, "      <mass/>"))),
    ("rotated", _edit((_J2_ORIGIN, _J2_ORIGIN.replace('rpy="0 0 0"', 'rpy="0 0 0.1"')))),
    ("one_number_origin", _edit((_J1_ORIGIN, '<origin xyz="0"/>\n    <axis'))),
    ("short_rpy", _edit((_J1_ORIGIN, '<origin rpy="0 0"/>\n    <axis'))),
    ("offset_base", _edit((_J1_ORIGIN, '<origin xyz="0 0.1 0"/>\n    <axis'))),
    ("two_number_axis", _edit(('<axis xyz="0 0 1"/>', '<axis xyz="0 1"/>'))),
    ("no_axis", _edit(('    <axis xyz="0 0 1"/>\n', ""))),
    ("two_roots", _edit(('<parent link="link1"/>', '<parent link="elsewhere"/>'))),
]


def _outcome(read: Callable[[pathlib.Path], ArmGeometry], path: pathlib.Path) -> tuple[object, ...]:
    try:
        arm = read(path)
    except UrdfError as exc:
        return ("refused", exc.field, str(exc))
    return ("arm", arm.l1, arm.l2, arm.m1, arm.m2, arm.joint_names, arm.ee_link, arm.effort)


@pytest.mark.parametrize(("case", "text"), [pytest.param(case, text, id=case) for case, text in _VARIANTS])
def test_the_stdlib_reader_and_yourdfpy_read_the_same_arm(tmp_path: pathlib.Path, case: str, text: str) -> None:
    """load_arm reads the URDF with xml.etree (no trimesh: see tests/test_startup.py), the dashboard's scene
    with yourdfpy: both give the same lengths, masses, joint names, end-effector link and efforts, or refuse
    the file with the same message (yourdfpy's "cannot be parsed (KeyError)" included)."""
    path = _write(tmp_path, f"{case}.urdf", text)
    ours, theirs = _outcome(load_arm, path), _outcome(load_arm_yourdfpy, path)
    assert ours == theirs
    if case == "two_link":
        assert ours == ("arm", 0.85, 0.85, 1.5, 1.0, ("joint1", "joint2"), "ee_link", (330.0, 150.0))
    if case == "no_effort":
        assert ours[-1] == (330.0, math.inf)


def test_the_variants_are_not_all_refused(tmp_path: pathlib.Path) -> None:
    """The comparison above sees arms read as well as files refused, and refusals of several kinds."""
    kinds = {case: _outcome(load_arm, _write(tmp_path, f"{case}.urdf", text)) for case, text in _VARIANTS}
    assert sum(o[0] == "arm" for o in kinds.values()) >= 6
    reasons = {str(o[2]).split(": ", 1)[-1].split(" (")[0] for o in kinds.values() if o[0] == "refused"}
    assert len(reasons) >= 8
