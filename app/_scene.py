"""The 3D scene: the arm, the safety box, markers, trail and force arrow.

Everything lives in the arm's base frame. A planar arm (2 task axes) moves in
the XY plane at z = 0 and the overlays float a few centimetres above it so that
they stay visible from the default camera; a spatial arm's (3 axes) are drawn
where they are. The scene only *reads* snapshots.

Colours per axis: the parts of the box that bound an axis show that axis's
region, green for compliant (Ω1) and red for stiff (Ω2). For 2 axes those are
the square's edges (x = x_d ± L for x, y = x_d ± L for y); for 3 axes the
cube's faces (x = x_d ± L for x, and so on), each drawn as its outline set a
little inside the cube's edges, so that the two faces meeting at an edge show
two colours side by side. The inner, thinner box is the switching threshold (1 − φ)L.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import numpy.typing as npt
import viser
from viser.extras import ViserUrdf
from viser.transforms import SO3

from app._robot import COLLISION_GREY, ArmVisual, joint_transform, moving_joint_values

RGB = tuple[int, int, int]

REGION_COLOURS: dict[int, RGB] = {1: (40, 170, 90), 2: (220, 50, 40)}
"""Region 1 (compliant, Ω1) and region 2 (stiff, Ω2)."""
THRESHOLD_TINT = 0.45  # how far the threshold lines fade toward white
OVERLAY_Z = 0.09  # [m] height of markers and lines above the arm's plane
FORCE_SCALE = 0.025  # [m/N] arrow length per newton: F_max = 20 N -> 0.5 m
FORCE_MIN = 0.05  # [N] below this the arrow is hidden (a zero-length arrow renders badly)
TRAIL_OLD: RGB = (225, 228, 235)  # oldest trail colour, close to the background
TRAIL_NEW: RGB = (30, 90, 200)  # newest trail colour
POSE_TOLERANCE = 1e-6  # [rad or m] a chain is re-posed when a joint moved more than this (1 µm at 1 m)
FACE_INSET = 0.06  # of the half-width: a cube face's outline sits this far inside the cube's edges
#: [m] a cube's line thickness is this fraction of L at most (the two-link's 12 mm would fill a ±0.15 m box)
CUBE_THICKNESS = 0.04


class SceneSnapshot(Protocol):
    """The fields of ``smrac.realtime.Snapshot`` the scene reads."""

    q: npt.NDArray[np.float64]
    ee: npt.NDArray[np.float64]
    xr: npt.NDArray[np.float64]
    x_d: npt.NDArray[np.float64]
    force: npt.NDArray[np.float64]
    region: npt.NDArray[np.int_]
    hand: npt.NDArray[np.float64] | None


def _lift(xy: npt.ArrayLike, z: float = OVERLAY_Z) -> npt.NDArray[np.float32]:
    """(..., 2) XY points -> (..., 3) at height ``z``; (..., 3) points are returned as they are."""
    xy = np.asarray(xy, dtype=np.float32)
    if xy.shape[-1] == 3:
        return xy
    return np.concatenate([xy, np.full((*xy.shape[:-1], 1), z, np.float32)], axis=-1)


def _tint(colour: RGB, amount: float) -> RGB:
    """Move ``colour`` toward white by ``amount`` in [0, 1]."""
    return tuple(round(c + (255 - c) * amount) for c in colour)  # type: ignore[return-value]


def box_segments(
    centre: npt.ArrayLike, half_width: float
) -> npt.NDArray[np.float32]:
    """The four edges of a square, (4, 2, 3): x-min, x-max, y-min, y-max.

    Edges 0 and 1 (x = const) bound the x axis; 2 and 3 bound the y axis.
    """
    cx, cy = (float(v) for v in np.asarray(centre)[:2])
    h = float(half_width)
    corners = [
        [(cx - h, cy - h), (cx - h, cy + h)],
        [(cx + h, cy - h), (cx + h, cy + h)],
        [(cx - h, cy - h), (cx + h, cy - h)],
        [(cx - h, cy + h), (cx + h, cy + h)],
    ]
    return _lift(corners)


def box_colours(region: npt.ArrayLike, tint: float = 0.0) -> npt.NDArray[np.uint8]:
    """Per-vertex colours (4, 2, 3) of :func:`box_segments` for ``region``."""
    rx, ry = (int(r) for r in np.asarray(region)[:2])
    cx = _tint(REGION_COLOURS.get(rx, (128, 128, 128)), tint)
    cy = _tint(REGION_COLOURS.get(ry, (128, 128, 128)), tint)
    return np.array([[cx, cx], [cx, cx], [cy, cy], [cy, cy]], dtype=np.uint8)


def cube_segments(centre: npt.ArrayLike, half_width: float) -> npt.NDArray[np.float32]:
    """The six faces of a cube as outlines, (24, 2, 3): four edges each, x-min, x-max, y-min, y-max, z-min,
    z-max in that order, so that segments 8a..8a+7 bound axis a.

    Each outline is set FACE_INSET of the half-width inside the cube's edges.
    """
    c = np.asarray(centre, dtype=np.float64)[:3]
    h = float(half_width)
    inner = h * (1.0 - FACE_INSET)
    square = np.array([[(-1, -1), (-1, 1)], [(1, -1), (1, 1)], [(-1, -1), (1, -1)], [(-1, 1), (1, 1)]], np.float64)
    segments = np.empty((24, 2, 3))
    for a in range(3):
        b, d = (a + 1) % 3, (a + 2) % 3  # the face's own two axes
        for side_index, side in enumerate((-1.0, 1.0)):
            rows = slice(8 * a + 4 * side_index, 8 * a + 4 * side_index + 4)
            segments[rows, :, a] = c[a] + side * h
            segments[rows, :, b] = c[b] + inner * square[..., 0]
            segments[rows, :, d] = c[d] + inner * square[..., 1]
    return segments.astype(np.float32)


def cube_colours(region: npt.ArrayLike, tint: float = 0.0) -> npt.NDArray[np.uint8]:
    """Per-vertex colours (24, 2, 3) of :func:`cube_segments` for ``region`` (3,)."""
    colours = [_tint(REGION_COLOURS.get(int(r), (128, 128, 128)), tint) for r in np.asarray(region)[:3]]
    return np.repeat(np.array(colours, dtype=np.uint8), 8, axis=0)[:, None, :].repeat(2, axis=1)


def safety_segments(centre: npt.ArrayLike, half_width: float, n_axes: int) -> npt.NDArray[np.float32]:
    """The box of half-width ``half_width`` about ``centre``: :func:`box_segments` for 2 axes, else cubes."""
    return box_segments(centre, half_width) if n_axes == 2 else cube_segments(centre, half_width)


def safety_colours(region: npt.ArrayLike, n_axes: int, tint: float = 0.0) -> npt.NDArray[np.uint8]:
    """The colours of :func:`safety_segments`."""
    return box_colours(region, tint) if n_axes == 2 else cube_colours(region, tint)


def trail_segments(
    x: npt.NDArray[np.float64], y: npt.NDArray[np.float64], z: npt.NDArray[np.float64] | None = None
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """Segments (N-1, 2, 3) joining the path (in the plane unless ``z`` is given), and colours fading with age."""
    points = _lift(np.stack([x, y] if z is None else [x, y, z], axis=-1), OVERLAY_Z * 0.5)
    segments = np.stack([points[:-1], points[1:]], axis=1)
    n = len(points)
    age = np.linspace(0.0, 1.0, n, dtype=np.float64)[:, None]  # 0 oldest, 1 newest
    colours = np.asarray(TRAIL_OLD) * (1.0 - age) + np.asarray(TRAIL_NEW) * age
    colours = colours.round().astype(np.uint8)
    return segments, np.stack([colours[:-1], colours[1:]], axis=1)


class SceneView:
    """Builds the scene once and re-poses it from snapshots.

    Args:
        server: the viser server.
        arm: what to draw (:func:`~app._robot.dashboard_arm` of a System, or :func:`~app._robot.load_arm_visual`
            of a URDF): its meshes, and q mapped onto the URDF's joints.
        x_d: desired location (n_axes,) [m].
        limit: safety limit L [m].
        phi: switching margin φ (threshold (1 − φ)L).
        n_joints: the loop's joints (the length of q).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        arm: ArmVisual,
        *,
        x_d: npt.ArrayLike,
        limit: float,
        phi: float,
        n_joints: int = 2,
    ) -> None:
        scene = server.scene
        self._server = server
        self.n_axes = len(np.asarray(x_d))
        # ViserUrdf wants a Path (a str fails with a bare AssertionError) and
        # does not create its root frame (docs/viser-notes.md). In viser 1.1.1 its
        # target is the server itself, not server.scene.
        scene.add_frame("/arm", show_axes=False)
        self.arm = arm
        # a collision mesh has no material: one grey for all
        grey = COLLISION_GREY if self.arm.geometry == "collision" else None
        self._urdf = ViserUrdf(server, self.arm.urdf, root_node_name="/arm",
                               load_meshes=self.arm.geometry == "visual",
                               load_collision_meshes=self.arm.geometry == "collision",
                               collision_mesh_color_override=grey)
        self._q: npt.NDArray[np.float64] | None = None
        self.pose_arm(np.zeros(n_joints))
        # Shadows of a planar arm on its own plane add little, and they are the
        # costliest part of a frame in software WebGL (the headless tests).
        scene.configure_default_lights(enabled=True, cast_shadow=False)

        if self.n_axes == 2:
            scene.add_grid(
                "/grid",
                width=4.0,
                height=4.0,
                cell_size=0.1,
                section_size=0.5,
                position=(0.0, 0.3, -0.1),
                plane="xy",
            )
        else:  # the floor the arm stands on
            scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1, section_size=0.5, plane="xy")
        self._geometry: tuple[float, ...] | None = None
        self._region: tuple[int, ...] | None = None
        n = self.n_axes
        ones = (1,) * n
        thick = 0.012 if n == 2 else min(0.012, CUBE_THICKNESS * float(limit))
        self._box = scene.add_line_segments(
            "/safety/limit", safety_segments(x_d, limit, n), safety_colours(ones, n), thickness=thick
        )
        self._threshold = scene.add_line_segments(
            "/safety/threshold",
            safety_segments(x_d, (1.0 - phi) * limit, n),
            safety_colours(ones, n, THRESHOLD_TINT),
            thickness=thick / 2.0,
        )
        self._box_label = scene.add_label(
            "/safety/label", "±L", position=(0.0, 0.0, OVERLAY_Z), anchor="bottom-left",  # the top-left corner
            font_screen_scale=0.8,
        )
        self._threshold_centre: tuple[float, ...] | None = None
        self.set_geometry(x_d, limit, (1.0 - phi) * limit)

        self._x_d = scene.add_icosphere(
            "/markers/x_d", radius=0.03, color=(20, 120, 60), position=tuple(_lift(x_d))
        )
        self._x_d_label = scene.add_label(
            "/markers/x_d/label", "x_d", position=(-0.04, -0.04, 0.0), anchor="top-right",
            font_screen_scale=0.8,
        )
        self._ghost = scene.add_icosphere(
            "/markers/x_r", radius=0.04, color=(90, 110, 200), opacity=0.35,
            position=tuple(_lift(x_d)), cast_shadow=False,
        )
        self._trail = scene.add_line_segments(
            "/markers/trail",
            np.zeros((1, 2, 3), np.float32),
            np.zeros((1, 2, 3), np.uint8),
            thickness=0.008,
            visible=False,
        )
        self._force = scene.add_arrows(
            "/force/arrow",
            np.zeros((1, 2, 3), np.float32),
            (235, 120, 20),
            shaft_radius=0.012,
            head_radius=0.03,
            head_length=0.06,
            visible=False,
        )
        self._force_label = scene.add_label(
            "/force/label", "0.0 N", position=(0.0, 0.0, OVERLAY_Z), anchor="bottom-left"
        )
        self._force_label.visible = False
        self._hand = scene.add_icosphere(
            "/hand/point", radius=0.025, color=(235, 120, 20), visible=False
        )
        self._spring = scene.add_line_segments(
            "/hand/spring",
            np.zeros((1, 2, 3), np.float32),
            (235, 120, 20),
            thickness=0.004,
            visible=False,
        )

    def set_geometry(self, x_d: npt.ArrayLike, limit: float, threshold: float,
                     switching_gain: float | None = 0.0) -> None:
        """Redraw the safety box and the label if x_d, L, the threshold or c changed."""
        centre = tuple(float(v) for v in np.asarray(x_d)[: self.n_axes])
        geometry = (*centre, float(limit), float(threshold), switching_gain)
        if geometry == self._geometry:
            return
        self._geometry = geometry  # type: ignore[assignment]
        self._box.points = safety_segments(centre, limit, self.n_axes)
        self._threshold_centre = None
        self.set_switching_box(centre, threshold)
        # at the box's top-left corner, growing rightward over the box: at the top-right corner it ran
        # under the docked panel and was cut off (a cube's: its top, left, far corner)
        cx, cy = centre[0], centre[1]
        top = OVERLAY_Z if self.n_axes == 2 else centre[2] + limit
        self._box_label.position = (cx - limit, cy + limit, top)
        text = f"threshold (1−φ)L = {threshold:.3f} m"
        if switching_gain:  # the inner box is where σ = Δ_m1 + cΔ_m2 switches: it moves by −cΔ_m2
            text = f"switching |Δ_m1 + {switching_gain:.3g} s·Δ_m2| = {threshold:.3f} m (inner box moves)"
        elif switching_gain is None:
            text = "no single switching surface"
        self._box_label.text = f"L = {limit:.2f} m, {text}"

    def set_switching_box(self, centre: tuple[float, ...], threshold: float) -> None:
        """Draw the switching threshold as a box of half-width ``threshold`` about ``centre``.

        In position space the surface |Δ_m1 + c Δ_m2| = (1−φ)L sits at
        Δ_m1 = ±(1−φ)L − c Δ_m2 per axis: the threshold box of x_d shifted by −c Δ_m2.
        """
        key = (*(round(v, 4) for v in centre[: self.n_axes]), threshold)
        if key == self._threshold_centre:
            return
        self._threshold_centre = key
        self._threshold.points = safety_segments(centre, threshold, self.n_axes)

    def set_region(self, region: npt.ArrayLike) -> None:
        """Colour each axis's box edges (a cube's faces) by its region (1 or 2)."""
        key = tuple(int(r) for r in np.asarray(region)[: self.n_axes])
        if key == self._region:
            return
        self._region = key
        self._box.colors = safety_colours(key, self.n_axes)
        self._threshold.colors = safety_colours(key, self.n_axes, THRESHOLD_TINT)

    def pose_arm(self, q: npt.ArrayLike) -> None:
        """Pose the URDF from joint angles q (n_joints,) [rad or m], if they changed.

        ``update_cfg`` costs about 1.5 ms for the two-link arm (docs/viser-notes.md; the Panda's
        11 frames cost more): display rate only, and not at all while the arm is still.
        """
        q = np.array(q, dtype=np.float64)
        if self._q is not None and np.array_equal(q, self._q):
            return
        # A chain at rest still drifts by rounding: re-posing it for that would send frames for nothing
        if self._q is not None and np.abs(q - self._q).max() < POSE_TOLERANCE:
            return
        first = self._q is None
        self._q = q
        if first:
            self._urdf.update_cfg(self.arm.configuration(q))
        else:
            self._pose_moving_frames(self.arm.configuration(q))

    def _pose_moving_frames(self, configuration: npt.NDArray[np.float64]) -> None:
        """``ViserUrdf.update_cfg`` for the moving joints' frames only, from their own transforms.

        ``update_cfg`` recomputes yourdfpy's whole scene graph and every joint's frame, fixed ones
        included: ~12 ms a frame for the Panda (measured), ~2 ms this way. Its first call posed the
        fixed frames, which never move. Reads ViserUrdf's private ``_joint_map_values`` and
        ``_joint_frames`` (the frames it made, one per joint in that order; docs/viser-notes.md V25).
        """
        values = moving_joint_values(self._urdf._urdf, configuration)
        for joint, frame in zip(self._urdf._joint_map_values, self._urdf._joint_frames, strict=True):
            value = values.get(joint.name)
            if value is None:
                continue
            T = joint_transform(joint, value)
            frame.wxyz = SO3.from_matrix(T[:3, :3]).wxyz
            frame.position = T[:3, 3]

    def pose(self, snap: SceneSnapshot) -> None:
        """Re-pose the arm and the per-frame markers (call at display rate)."""
        self.pose_arm(snap.q)
        self.set_region(snap.region)
        self._x_d.position = tuple(_lift(snap.x_d))
        self._ghost.position = tuple(_lift(snap.xr))

        n = self.n_axes
        force = np.asarray(snap.force, dtype=np.float64)
        magnitude = float(np.hypot(force[0], force[1])) if n == 2 else float(np.linalg.norm(force[:n]))
        if magnitude >= FORCE_MIN and np.isfinite(magnitude):
            tail = np.asarray(snap.ee, dtype=np.float64)[:n]
            tip = tail + FORCE_SCALE * force[:n]
            self._force.points = _lift(np.array([[tail, tip]]), OVERLAY_Z + 0.02)
            self._force.visible = True
            self._force_label.text = f"{magnitude:.1f} N"
            self._force_label.position = tuple(_lift(tip, OVERLAY_Z + 0.02))
            self._force_label.visible = True
        else:
            self._force.visible = False
            self._force_label.visible = False

        if snap.hand is None:
            self._hand.visible = False
            self._spring.visible = False
        else:
            hand = np.asarray(snap.hand, dtype=np.float64)[:n]
            self._hand.position = tuple(_lift(hand))
            self._spring.points = _lift(np.array([[snap.ee[:n], hand]]))
            self._hand.visible = True
            self._spring.visible = True

    def set_trail(self, x: npt.NDArray[np.float64], y: npt.NDArray[np.float64],
                  z: npt.NDArray[np.float64] | None = None) -> None:
        """Draw the recent end-effector path (oldest faint, newest strong); ``z`` for a spatial arm."""
        finite = np.isfinite(x) & np.isfinite(y)
        if z is not None:
            finite &= np.isfinite(z)
            z = z[finite]
        x, y = x[finite], y[finite]
        if len(x) < 2:
            self._trail.visible = False
            return
        segments, colours = trail_segments(x, y, z)
        self._trail.points = segments
        self._trail.colors = colours
        self._trail.visible = True
