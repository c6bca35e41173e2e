"""urdf/two_link.urdf and smrac.robot.two_link.load_arm: the single source of l1, l2, m1, m2, and its errors."""

from __future__ import annotations

import math
import pathlib
import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from smrac import arm as dyn
from smrac.arm_models import arm_chain
from smrac.config import SimConfig
from smrac.errors import UrdfError
from smrac.robot.two_link import ArmGeometry, load_arm
from smrac.system import build
from smrac.urdf import DEFAULT_URDF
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


_JOINT3 = """  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.85 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="ee_joint" type="fixed">
    <parent link="link3"/>"""


_NOT_THE_CHAIN = [
    pytest.param(
        "three_joints",
        ('  <joint name="ee_joint" type="fixed">\n    <parent link="link2"/>', _JOINT3),
        "urdf", "has 3 moving joints (3 revolute), needs exactly 2 revolute ones", id="three_joints",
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
        "urdf joint joint2 body centre of mass",
        "must sit at the link end (0.85, 0, 0) for the point-mass model",
        id="inertial_off_tip",
    ),
    pytest.param(
        "axis_minus_z",  # the closed forms turn about +z: about −z the arm is the mirror image, a chain
        ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 -1"/>'),
        "urdf joint joint1 axis", "must be +z (planar arm)", id="axis_minus_z",
    ),
]


@pytest.mark.parametrize(("case", "edit", "field", "reason"), _NOT_THE_CHAIN)
def test_a_urdf_that_is_not_the_planar_two_link_chain_is_rejected(
    tmp_path: pathlib.Path, case: str, edit: tuple[str, str], field: str, reason: str
) -> None:
    path = _write(tmp_path, f"{case}.urdf", _replace_once(_SOURCE, *edit))
    values = {
        "urdf": f"'{path}'",
        "urdf joint joint2 body centre of mass": "[0.425, 0.0, 0.0]",
        "urdf joint joint1 axis": "[0.0, 0.0, -1.0]",
    }
    expected = f"{field} = {values[field]}: {reason}"
    with pytest.raises(UrdfError, match=f"^{re.escape(expected)}$") as info:
        load_arm(path)
    assert info.value.field == field
    # build runs any other serial arm as a chain (smrac.robot), not through the closed forms
    chain = arm_chain(SimConfig(urdf=str(path)))
    assert chain is not None and chain.n == (3 if case == "three_joints" else 2)


def test_an_axis_along_x_is_refused_by_the_one_reader(tmp_path: pathlib.Path) -> None:
    """Both point masses on joint 1's axis at q = 0: nothing resists joint 1 there, so the chain reader refuses
    the file before the two-link's checks see it."""
    path = _write(tmp_path, "axis_x.urdf", _replace_once(_SOURCE, '<axis xyz="0 0 1"/>', '<axis xyz="1 0 0"/>'))
    for read in (load_arm, lambda p: arm_chain(SimConfig(urdf=str(p)))):
        with pytest.raises(UrdfError, match=re.escape("its mass matrix M(q) is singular or ill-conditioned at "
                                                      "q = (0, 0)")):
            read(path)


# --- one reader (smrac.robot.chain, every command), held to a second (yourdfpy, the dashboard's scene) ----

_LINK2_MASS = '      <mass value="1.0"/>'
_J1_ORIGIN = '<origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis'
_J2_ORIGIN = '<origin xyz="0.85 0 0" rpy="0 0 0"/>\n    <axis'
_TIP_GEOMETRY = '<geometry><sphere radius="0.045"/></geometry>'


def _edit(*edits: tuple[str, str]) -> str:
    text = _SOURCE
    for old, new in edits:
        text = _replace_once(text, old, new)
    return text


#: (case, text, what load_arm says: None when it reads the arm, else a piece of its one-line refusal)
_VARIANTS: list[tuple[str, str, str | None]] = [
    ("two_link", _SOURCE, None),
    ("changed_arm", _changed_arm(), None),
    *[(f"malformed_{case}", text, "cannot be parsed (not well-formed XML") for case, text in _MALFORMED],
    *[(f"not_the_chain_{p.values[0]}", _edit(p.values[1]), str(p.values[3])) for p in _NOT_THE_CHAIN],
    ("no_effort", _edit((' effort="150"', "")), None),
    ("zero_effort", _edit(('effort="330"', 'effort="0"')), None),
    ("no_limit", _edit(('    <limit lower="-6.2832" upper="6.2832" effort="150" velocity="20"/>\n', "")), None),
    ("continuous", _edit(('<joint name="joint2" type="revolute">', '<joint name="joint2" type="continuous">')),
     None),
    ("a_comment_and_a_namespace", _edit(("<robot ", '<robot xmlns:x="urn:x" '),
                                        ('<link name="link1">', '<link name="link1"><!-- upper arm --><x:note/>')),
     None),
    ("bad_effort", _edit(('effort="330"', 'effort="a lot"')), "<limit effort='a lot'>: not a number"),
    ("bad_inertia", _edit(('ixx="1e-12"', 'ixx="tiny"')), "<inertia ixx='tiny'>: not a number"),
    # what the arm's reader does not read (colours, geometry, the robot's name): yourdfpy fails on these, and
    # the dashboard draws the arm bare (app._robot)
    ("bad_colour", _edit(('rgba="0.35 0.35 0.38 1"', 'rgba="grey"')), None),
    ("unknown_geometry", _edit(('<sphere radius="0.045"/>', '<capsule radius="0.045"/>')), None),
    ("empty_geometry", _edit((_TIP_GEOMETRY, "<geometry/>")), None),
    ("no_geometry", _edit((_TIP_GEOMETRY, "")), None),
    ("nameless_robot", _edit(('<robot name="smrac_two_link">', "<robot>")), None),
    ("nameless_link", _edit(('<link name="ee_link">', "<link>")), "has a <link> without a name"),
    ("no_parent", _edit(('    <parent link="link1"/>\n', "")), "needs <parent link> and <child link>"),
    ("undeclared_child", _edit(('<link name="link2">', '<link name="link2b">')),
     "names link 'link2', which is not a <link>"),
    ("no_mass", _edit((_LINK2_MASS + "\n", "")), "link 'link2' <inertial> has no <mass value>"),
    ("massless", _edit((_LINK2_MASS, "      <mass/>")), "link 'link2' <inertial> has no <mass value>"),
    ("rotated", _edit((_J2_ORIGIN, _J2_ORIGIN.replace('rpy="0 0 0"', 'rpy="0 0 0.1"'))), "must be unrotated"),
    ("one_number_origin", _edit((_J1_ORIGIN, '<origin xyz="0"/>\n    <axis')), "<origin xyz='0'>: needs 3 numbers"),
    ("short_rpy", _edit((_J1_ORIGIN, '<origin rpy="0 0"/>\n    <axis')), "<origin rpy='0 0'>: needs 3 numbers"),
    ("offset_base", _edit((_J1_ORIGIN, '<origin xyz="0 0.1 0"/>\n    <axis')),
     "the base joint must sit at the base origin"),
    ("two_number_axis", _edit(('<axis xyz="0 0 1"/>', '<axis xyz="0 1"/>')), "<axis xyz='0 1'>: needs 3 numbers"),
    ("no_axis", _edit(('    <axis xyz="0 0 1"/>\n', "")), "mass matrix M(q) is singular or ill-conditioned"),
    ("two_roots", _edit(('<parent link="link1"/>', '<parent link="elsewhere"/>')),
     "names link 'elsewhere', which is not a <link>"),
]
#: The variants yourdfpy fails on as given (what the dashboard then draws bare).
_YOURDFPY_FAILS = {"bad_colour", "unknown_geometry", "empty_geometry", "no_geometry", "nameless_robot"}


def _geometry(arm: ArmGeometry) -> tuple[object, ...]:
    return (arm.l1, arm.l2, arm.m1, arm.m2, arm.joint_names, arm.ee_link, arm.effort)


@pytest.mark.parametrize(("case", "text", "refusal"),
                         [pytest.param(case, text, refusal, id=case) for case, text, refusal in _VARIANTS])
def test_the_one_reader_reads_what_yourdfpy_reads(tmp_path: pathlib.Path, case: str, text: str,
                                                   refusal: str | None) -> None:
    """load_arm reads the URDF through the chain reader (xml.etree, no trimesh: see tests/test_startup.py); a
    file it reads, yourdfpy reads to the same lengths, masses, joint names, end-effector link and efforts (or
    fails on, for what the arm's reader does not read); a file it refuses gets one line naming the reason."""
    path = _write(tmp_path, f"{case}.urdf", text)
    if refusal is not None:
        with pytest.raises(UrdfError) as info:
            load_arm(path)
        assert refusal in str(info.value) and "\n" not in str(info.value)
        return
    ours = _geometry(load_arm(path))
    from app._robot import load_arm_visual

    assert load_arm_visual(path).urdf is not None  # the dashboard draws every arm a run reads (bare if it must)
    if case in _YOURDFPY_FAILS:
        with pytest.raises(Exception):  # noqa: B017 - yourdfpy raises a different kind for each
            load_arm_yourdfpy(path)
    else:
        assert ours == _geometry(load_arm_yourdfpy(path))
    if case == "two_link":
        assert ours == (0.85, 0.85, 1.5, 1.0, ("joint1", "joint2"), "ee_link", (330.0, 150.0))
    if case == "no_effort":
        assert ours[-1] == (330.0, math.inf)


def test_a_mass_on_the_end_effector_link_is_part_of_the_tip_mass(tmp_path: pathlib.Path) -> None:
    """Body 2 is everything joint 2 moves (the chain reader's rule): a point mass on the end-effector link, at the
    tip, adds to m2 (the old two-link reader read link2's mass alone and dropped it); one off the tip moves the
    body's centre of mass off the link's end, and the closed forms refuse the file, which runs as a chain."""
    tip = '<link name="ee_link">'
    at_tip = tip + '\n    <inertial><origin xyz="0 0 0"/><mass value="0.25"/>' \
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
    arm = load_arm(_write(tmp_path, "tip.urdf", _replace_once(_SOURCE, tip, at_tip)))
    assert (arm.l1, arm.l2, arm.m1, arm.m2) == (0.85, 0.85, 1.5, 1.25)
    off = _write(tmp_path, "off.urdf", _replace_once(_SOURCE, tip, at_tip.replace('xyz="0 0 0"', 'xyz="0.1 0 0"')))
    with pytest.raises(UrdfError, match=r"^urdf joint joint2 body centre of mass = \[0\.87, 0\.0, 0\.0\]: must sit "):
        load_arm(off)
    assert arm_chain(SimConfig(urdf=str(off), x_d=(0.0, 0.7), limit=0.3)) is not None
