"""The dashboard on other arms than the two-link: the pure pieces (cube, charts, readout, mesh loading,
the hand's 3-D workspace) and the live loop and its snapshot on chains (issue 14, section 6).

The served Panda dashboard, dragged along z by a stand-in client, is in ``tests/test_app_panda.py``;
through a real browser in ``tests/test_browser_e2e.py``.
"""

from __future__ import annotations

import dataclasses
import io
import math
import pathlib

import numpy as np
import pytest

from app._controls import export_csv
from app._plot_inputs import PlotLimits
from app._plots import CHARTS, JOINTS_PER_CHART, chart_data, charts
from app._readout import format_readout
from app._robot import ArmVisual, load_arm_visual, resolve_mesh
from app._scene import FACE_INSET, REGION_COLOURS, THRESHOLD_TINT, _tint, cube_colours, cube_segments
from app.dashboard import arm_reach, camera_pose
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.hand import HandWorkspace, chain_reach
from smrac.layout import layout
from smrac.realtime import RealtimeLoop
from smrac.robot.catalog import resolve_arm
from smrac.system import build

_EXACT = 1e-6  # [m] float32 geometry


def _panda_installed() -> bool:
    try:
        resolve_arm("panda")
    except ConfigError:
        return False
    return True


needs_panda = pytest.mark.skipif(not _panda_installed(), reason="example-robot-data is not installed")


# --- the cube ------------------------------------------------------------------------------------


def test_cube_faces_bound_each_axis_inside_the_edges() -> None:
    centre, h = np.array([0.45, 0.0, 0.45]), 0.15
    segments = cube_segments(centre, h)
    assert segments.shape == (24, 2, 3) and not np.isnan(segments).any()
    for a in range(3):
        faces = segments[8 * a: 8 * a + 8]
        np.testing.assert_allclose(faces[:4, :, a], centre[a] - h, atol=_EXACT)  # the −L face
        np.testing.assert_allclose(faces[4:, :, a], centre[a] + h, atol=_EXACT)  # the +L face
        others = [b for b in range(3) if b != a]
        offsets = np.abs(faces[:, :, others] - centre[others])
        np.testing.assert_allclose(offsets, h * (1.0 - FACE_INSET), atol=_EXACT)  # inset, never on an edge


def test_cube_colours_follow_each_axis_region() -> None:
    colours = cube_colours((2, 1, 2))
    assert colours.shape == (24, 2, 3) and colours.dtype == np.uint8
    for a, region in enumerate((2, 1, 2)):
        assert (colours[8 * a: 8 * a + 8] == REGION_COLOURS[region]).all()
    tinted = cube_colours((1, 1, 2), THRESHOLD_TINT)
    assert (tinted[16:] == _tint(REGION_COLOURS[2], THRESHOLD_TINT)).all()


# --- charts and readout ------------------------------------------------------------------------


def test_two_link_charts_are_todays() -> None:
    assert [(tab, [c.title for c in cs]) for tab, cs in charts(2, 2)] == [
        (tab, [c.title for c in cs]) for tab, cs in CHARTS]
    torques = CHARTS[2][1][1]
    assert torques.title == "Joint torques" and [line.label for line in torques.lines] == ["τ1", "τ2"]


def test_seven_joints_are_split_into_readable_torque_charts() -> None:
    force = dict(charts(3, 7))["Force"]
    torque_charts = [c for c in force if c.title.startswith("Joint torques")]
    assert [c.title for c in torque_charts] == ["Joint torques τ1–τ4", "Joint torques τ5–τ7"]
    assert [[line.label for line in c.lines] for c in torque_charts] == [["τ1", "τ2", "τ3", "τ4"], ["τ5", "τ6", "τ7"]]
    assert all(len(c.lines) <= JOINTS_PER_CHART for c in torque_charts)
    assert [c.title for c in dict(charts(2, 3))["Force"]] == ["F_ext", "Joint torques"]  # three_link: one chart


@pytest.mark.parametrize(("n_axes", "n_joints"), [(2, 3), (3, 7)])
def test_every_chart_reads_columns_of_its_arm(n_axes: int, n_joints: int) -> None:
    lay = layout(n_joints, n_axes)
    rng = np.random.default_rng(14)
    history = {name: rng.normal(size=50) for name in lay.LOG_COLUMNS}
    history["t"] = np.linspace(0.0, 1.0, 50)
    limits = PlotLimits(limit=0.15, threshold=0.1, walls=((-0.1, 0.1),) * n_axes)
    tabs = charts(n_axes, n_joints)
    assert [c.title for c in dict(tabs)["Δ"]] == [
        f"Δ_{a}: admittance output vs reference model; σ switches at ±(1−φ)L" for a in "xyz"[:n_axes]]
    for _, tab_charts in tabs:
        for chart in tab_charts:
            data = chart_data(chart, history, limits)
            assert len(data) == len(chart.lines) + 1 and all(len(d) == 50 for d in data)
            assert not any(np.isnan(d).any() for d in data)
    v = dict(tabs)["Region, V"][1]
    np.testing.assert_allclose(chart_data(v, history, limits)[-1],
                               sum(history[f"lyap_{a}"] for a in "xyz"[:n_axes]), rtol=1e-6)


@dataclasses.dataclass
class _Snap:  # the readout's fields of a spatial snapshot
    t: float = 1.5
    rtf: float = 1.0
    behind: bool = False
    dropped: float = 0.0
    paused: bool = False
    error: str | None = None
    ee: np.ndarray = dataclasses.field(default_factory=lambda: np.array([0.45, -0.01, 0.52]))
    force: np.ndarray = dataclasses.field(default_factory=lambda: np.array([1.0, 2.0, 2.0]))
    region: tuple[int, ...] = (1, 1, 2)
    violation: float = 0.0
    cqlf_ok: bool = True
    cqlf_message: str = "ok"
    scenario: str = "drag"
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    controller: str = "paper"
    certificate: None = None
    filter_walls: None = None
    filter_now: None = None
    ee_violation: float = 0.0
    switching_gain: float | None = 0.0
    config: SimConfig = dataclasses.field(default_factory=SimConfig)


def test_readout_is_per_axis_for_a_spatial_arm() -> None:
    text = format_readout(_Snap())  # type: ignore[arg-type]
    assert "**Region** x: 1 · compliant · y: 1 · compliant · z: 2 · stiff" in text
    assert "**F_ext** (+1.00, +2.00, +2.00) N · |F| 3.00 N" in text
    assert "**End-effector** (+0.450, -0.010, +0.520) m" in text


def test_readout_of_a_planar_arm_is_todays() -> None:
    snap = _Snap(ee=np.array([0.1, 0.3]), force=np.array([3.0, -4.0]), region=(2, 1))
    text = format_readout(snap)  # type: ignore[arg-type]
    assert "**Region** x: 2 · stiff · y: 1 · compliant" in text
    assert "**F_ext** (+3.00, -4.00) N · |F| 5.00 N" in text
    assert "**End-effector** (+0.100, +0.300) m" in text


def test_camera_of_a_planar_arm_is_todays_and_a_spatial_one_looks_at_x_d() -> None:
    from app.dashboard import CAMERA_LOOK_AT, CAMERA_POSITION, SPATIAL_LOOK_BELOW

    assert camera_pose((0.0, 0.9), 2) == (CAMERA_POSITION, CAMERA_LOOK_AT)
    position, look = camera_pose((0.45, 0.0, 0.45), 3)
    assert look == pytest.approx((0.45, 0.0, 0.45 - SPATIAL_LOOK_BELOW))
    assert position[0] > look[0] and position[1] < look[1] and position[2] > look[2]  # front, right, above


# --- the hand's workspace ------------------------------------------------------------------------


def test_a_spatial_hand_is_clamped_into_the_shell() -> None:
    shell = HandWorkspace(r_min=0.05, r_max=1.0)
    assert shell.clamp((0.3, 0.2, 0.5)) == (0.3, 0.2, 0.5)  # inside: unchanged, bit for bit
    far = shell.clamp((3.0, 0.0, 4.0))
    assert far == pytest.approx((0.6, 0.0, 0.8))
    assert shell.clamp((0.0, 0.0, 0.01)) == pytest.approx((0.0, 0.0, 0.05))
    assert shell.clamp((0.0, 0.0, 0.0)) == (0.05, 0.0, 0.0)
    with pytest.raises(ValueError, match="hand point must be finite"):
        shell.clamp((0.1, math.nan, 0.2))
    assert shell.clamp((3.0, 4.0)) == pytest.approx((0.6, 0.8))  # planar points as before


def test_chain_reach_bounds_the_end_effector() -> None:
    assert chain_reach([[0.0, 0.0, 0.3], [0.4, 0.0, 0.0]], [0.0, 0.3, 0.0]) == pytest.approx(1.0)
    assert chain_reach([[0.0, 0.0, 0.0]], [0.1, 0.0, 0.0], [0.5, math.inf]) == pytest.approx(0.6)
    system = build(SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4))
    reach = arm_reach(system)
    from smrac.robot.dynamics import forward_kinematics

    rng = np.random.default_rng(14)
    for q in rng.uniform(-math.pi, math.pi, size=(200, system.arm.chain.n)):
        assert np.linalg.norm(forward_kinematics(system.arm.chain, q)[0]) <= reach + 1e-12


# --- meshes -----------------------------------------------------------------------------------


def test_package_uris_resolve_in_the_package_dirs(tmp_path: pathlib.Path) -> None:
    mesh = tmp_path / "share" / "robot_description" / "meshes" / "a.stl"
    mesh.parent.mkdir(parents=True)
    mesh.write_bytes(b"solid a\nendsolid a\n")
    found = resolve_mesh(fname="package://robot_description/meshes/a.stl", urdf_dir=tmp_path,
                         package_dirs=(tmp_path / "elsewhere", tmp_path / "share"))
    assert found == str(mesh)


_URDF = """<robot name="r">
  <link name="base"/>
  <link name="l1">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://missing/l1.dae"/></geometry></visual>
    <collision><geometry><box size="0.1 0.1 0.5"/></geometry></collision>
  </link>
  <link name="finger"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="f" type="prismatic"><parent link="l1"/><child link="finger"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="10" velocity="1"/></joint>
</robot>
"""


def test_an_unreadable_visual_mesh_falls_back_to_the_collision_geometry(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "r.urdf"
    path.write_text(_URDF)
    arm = load_arm_visual(path, (), ["j1"])
    assert arm.geometry == "collision"
    assert arm.urdf.collision_scene is not None and len(arm.urdf.collision_scene.geometry) == 1
    np.testing.assert_array_equal(arm.configuration([0.7]), [0.7, 0.0])  # the finger stays closed


@needs_panda
def test_the_panda_draws_its_visual_meshes_and_maps_q_onto_its_joints() -> None:
    from smrac.robot.chain import load_chain

    source = resolve_arm("panda")
    chain = load_chain(source.urdf, source.ee_frame)
    arm = load_arm_visual(source.urdf, source.package_dirs, chain.joint_names)
    assert isinstance(arm, ArmVisual) and arm.geometry == "visual"
    assert arm.urdf.scene is not None and len(arm.urdf.scene.geometry) > 0
    q = np.arange(1.0, 8.0) / 10.0
    full = arm.configuration(q)
    names = list(arm.urdf.actuated_joint_names)
    for k, name in enumerate(chain.joint_names):
        assert full[names.index(name)] == q[k]
    assert full[names.index("panda_finger_joint1")] == 0.0


# --- the live loop and its snapshot on chains ------------------------------------------------------


@pytest.fixture(scope="module")
def three_link_loop() -> RealtimeLoop:
    return RealtimeLoop(SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4), scenario="drag", realtime=False,
                        stop_at=0.5)


@pytest.mark.slow
def test_a_planar_chains_snapshot_has_its_shapes(three_link_loop: RealtimeLoop) -> None:
    snap = three_link_loop.snapshot()
    assert snap.q.shape == (3,) and snap.tau is not None and snap.tau.shape == (3,)
    assert snap.ee.shape == snap.xr.shape == snap.force.shape == (2,) and snap.dm.shape == (2, 2)
    assert len(snap.region) == 2 and len(snap.tau_max) == 3
    np.testing.assert_allclose(snap.ee, (0.0, 0.9), atol=1e-6)  # the IK's start


def test_a_planar_chains_hand_takes_two_numbers(three_link_loop: RealtimeLoop) -> None:
    three_link_loop.set_hand((0.1, 0.8))
    with pytest.raises(ConfigError, match="must be 2 finite numbers"):
        three_link_loop.set_hand((0.1, 0.8, 0.0))
    three_link_loop.set_hand(None)


def test_a_chains_csv_download_has_its_columns() -> None:
    loop = RealtimeLoop(SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4), scenario="paper", realtime=False,
                        stop_at=0.2)
    loop.start()
    try:
        assert loop.wait_until(0.2, 120.0)
    finally:
        loop.stop()
    text = export_csv(loop).decode("ascii")
    columns = layout(3, 2).CSV_COLUMNS
    assert text.splitlines()[0] == ",".join(columns)
    assert "tau3" in columns and "q3" in columns
    data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
    assert data.shape == (200, len(columns))


@needs_panda
def test_a_spatial_chains_hand_and_snapshot() -> None:
    source = resolve_arm("panda")
    loop = RealtimeLoop(SimConfig(arm="panda", x_d=source.x_d, limit=source.limit), scenario="drag",
                        realtime=False, stop_at=0.3)
    snap = loop.snapshot()
    assert snap.q.shape == (7,) and snap.ee.shape == (3,) and snap.dm.shape == (3, 2) and len(snap.region) == 3
    np.testing.assert_allclose(snap.ee, source.x_d, atol=1e-6)
    loop.set_hand((0.5, 0.1))  # no z: the end-effector's
    assert loop._hand == (0.5, 0.1, float(snap.ee[2]))
    with pytest.raises(ConfigError, match="must be 3 finite numbers"):
        loop.set_hand((0.5, 0.1, math.inf))
    loop.set_hand((0.45, 0.0, 0.55))
    loop.start()
    try:
        assert loop.wait_until(0.3, 120.0)
    finally:
        loop.stop()
    snap = loop.snapshot()
    assert snap.error is None and snap.hand is not None
    np.testing.assert_array_equal(snap.hand, (0.45, 0.0, 0.55))
    assert snap.force[2] > 0.0 and snap.ee[2] > source.x_d[2]  # pulled up
    history = loop.history(window_s=0.3, max_points=50)
    assert {"ee_z", "tau7", "region_z", "dm1_z"} <= set(history)


def test_a_served_planar_chain_keeps_the_planar_view_and_drags_in_x() -> None:
    from app._robot import ArmVisual as Visual
    from tests.support.dashboard import StandInClient, poll, running_dashboard

    config = SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4)
    with running_dashboard("drag", config) as dash:
        assert isinstance(dash.scene.arm, Visual) and dash.n_axes == 2 and dash.gizmos.n_axes == 2
        titles = [chart.title for chart, _ in dash.plots._handles]
        assert titles == [chart.title for _, tab in charts(2, 3) for chart in tab]
        assert not any("_z" in title for title in titles) and "Joint torques" in titles
        loop = dash.loop
        client = StandInClient(dash.port)
        try:
            client.register()
            ee0 = loop.snapshot().ee.copy()
            client.drag_start()
            client.drag_to(float(ee0[0]) + 0.2, float(ee0[1]))
            snap = poll(lambda: (s := loop.snapshot()).ee[0] > ee0[0] + 0.02 and s, 30.0)
            assert snap.hand is not None and snap.hand.shape == (2,) and snap.force[0] > 0.0
            client.drag_end()
            poll(lambda: loop.snapshot().hand is None, 30.0)
        finally:
            client.close()
        assert dash.display_errors == 0


_POSE_TOLERANCE = 1e-9  # float64 transforms of the same joints, two ways


@needs_panda
def test_the_fast_pose_of_a_chain_is_viser_urdfs_own() -> None:
    import viser
    from viser.extras import ViserUrdf

    from app._scene import SceneView
    from smrac.robot.chain import load_chain
    from tests.support.dashboard import free_port

    source = resolve_arm("panda")
    chain = load_chain(source.urdf, source.ee_frame)
    arm = load_arm_visual(source.urdf, source.package_dirs, chain.joint_names)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        scene = SceneView(server, arm, x_d=source.x_d, limit=0.15, phi=0.0, n_joints=7)
        reference = ViserUrdf(server, arm.urdf, root_node_name="/reference")
        rng = np.random.default_rng(14)
        for q in rng.uniform(-2.5, 2.5, size=(5, 7)):
            scene.pose_arm(q)  # the fast path: only the first pose went through update_cfg
            reference.update_cfg(arm.configuration(q))
            for ours, theirs in zip(scene._urdf._joint_frames, reference._joint_frames, strict=True):
                assert not np.isnan(ours.position).any()
                np.testing.assert_allclose(ours.position, theirs.position, atol=_POSE_TOLERANCE)
                sign = np.sign(np.dot(ours.wxyz, theirs.wxyz))  # q and −q are one rotation
                np.testing.assert_allclose(sign * np.asarray(ours.wxyz), theirs.wxyz, atol=_POSE_TOLERANCE)
    finally:
        server.stop()
