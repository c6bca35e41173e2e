"""The 3D scene: the arm, the safety box, markers, trail and force arrow.

Everything lives in the arm's base frame; the arm moves in the XY plane at
z = 0 and the overlays float a few centimetres above it so that they stay
visible from the default camera. The scene only *reads* snapshots.

Colours per axis: the box edges that bound an axis (x = x_d ± L for x,
y = x_d ± L for y) show that axis's region, green for compliant (Ω1) and red
for stiff (Ω2). The inner, thinner box is the switching threshold (1 − φ)L.
"""

from __future__ import annotations

import pathlib
from typing import Protocol

import numpy as np
import numpy.typing as npt
import viser
from viser.extras import ViserUrdf

RGB = tuple[int, int, int]

REGION_COLOURS: dict[int, RGB] = {1: (40, 170, 90), 2: (220, 50, 40)}
"""Region 1 (compliant, Ω1) and region 2 (stiff, Ω2)."""
THRESHOLD_TINT = 0.45  # how far the threshold lines fade toward white
OVERLAY_Z = 0.09  # [m] height of markers and lines above the arm's plane
FORCE_SCALE = 0.025  # [m/N] arrow length per newton: F_max = 20 N -> 0.5 m
FORCE_MIN = 0.05  # [N] below this the arrow is hidden (a zero-length arrow renders badly)
TRAIL_OLD: RGB = (225, 228, 235)  # oldest trail colour, close to the background
TRAIL_NEW: RGB = (30, 90, 200)  # newest trail colour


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
    """(..., 2) XY points -> (..., 3) at height ``z``."""
    xy = np.asarray(xy, dtype=np.float32)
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


def trail_segments(
    x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """Segments (N-1, 2, 3) joining the path, and colours fading with age."""
    points = _lift(np.stack([x, y], axis=-1), OVERLAY_Z * 0.5)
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
        urdf_path: the arm's URDF (``smrac.urdf.DEFAULT_URDF``).
        x_d: desired location (2,) [m].
        limit: safety limit L [m].
        phi: switching margin φ (threshold (1 − φ)L).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        urdf_path: pathlib.Path,
        *,
        x_d: npt.ArrayLike,
        limit: float,
        phi: float,
    ) -> None:
        scene = server.scene
        self._server = server
        # ViserUrdf wants a Path (a str fails with a bare AssertionError) and
        # does not create its root frame (docs/viser-notes.md). In viser 1.1.1 its
        # target is the server itself, not server.scene.
        scene.add_frame("/arm", show_axes=False)
        self._urdf = ViserUrdf(server, pathlib.Path(urdf_path), root_node_name="/arm")
        self._q: npt.NDArray[np.float64] | None = None
        self.pose_arm(np.zeros(2))
        # Shadows of a planar arm on its own plane add little, and they are the
        # costliest part of a frame in software WebGL (the headless tests).
        scene.configure_default_lights(enabled=True, cast_shadow=False)

        scene.add_grid(
            "/grid",
            width=4.0,
            height=4.0,
            cell_size=0.1,
            section_size=0.5,
            position=(0.0, 0.3, -0.1),
            plane="xy",
        )
        self._geometry: tuple[float, float, float, float, float | None] | None = None
        self._region: tuple[int, int] | None = None
        self._box = scene.add_line_segments(
            "/safety/limit", box_segments(x_d, limit), box_colours((1, 1)), thickness=0.012
        )
        self._threshold = scene.add_line_segments(
            "/safety/threshold",
            box_segments(x_d, (1.0 - phi) * limit),
            box_colours((1, 1), THRESHOLD_TINT),
            thickness=0.006,
        )
        self._box_label = scene.add_label(
            "/safety/label", "±L", position=(0.0, 0.0, OVERLAY_Z), anchor="bottom-left",  # the top-left corner
            font_screen_scale=0.8,
        )
        self._threshold_centre: tuple[float, float, float] | None = None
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
        cx, cy = (float(v) for v in np.asarray(x_d)[:2])
        geometry = (cx, cy, float(limit), float(threshold), switching_gain)
        if geometry == self._geometry:
            return
        self._geometry = geometry
        self._box.points = box_segments((cx, cy), limit)
        self._threshold_centre = None
        self.set_switching_box((cx, cy), threshold)
        # at the box's top-left corner, growing rightward over the box: at the top-right corner it ran
        # under the docked panel and was cut off
        self._box_label.position = (cx - limit, cy + limit, OVERLAY_Z)
        text = f"threshold (1−φ)L = {threshold:.3f} m"
        if switching_gain:  # the inner box is where σ = Δ_m1 + cΔ_m2 switches: it moves by −cΔ_m2
            text = f"switching |Δ_m1 + {switching_gain:.3g} s·Δ_m2| = {threshold:.3f} m (inner box moves)"
        elif switching_gain is None:
            text = "no single switching surface"
        self._box_label.text = f"L = {limit:.2f} m, {text}"

    def set_switching_box(self, centre: tuple[float, float], threshold: float) -> None:
        """Draw the switching threshold as a box of half-width ``threshold`` about ``centre``.

        In position space the surface |Δ_m1 + c Δ_m2| = (1−φ)L sits at
        Δ_m1 = ±(1−φ)L − c Δ_m2 per axis: the threshold box of x_d shifted by −c Δ_m2.
        """
        key = (round(centre[0], 4), round(centre[1], 4), threshold)
        if key == self._threshold_centre:
            return
        self._threshold_centre = key
        self._threshold.points = box_segments(centre, threshold)

    def set_region(self, region: npt.ArrayLike) -> None:
        """Colour each axis's box edges by its region (1 or 2)."""
        key = tuple(int(r) for r in np.asarray(region)[:2])
        if key == self._region:
            return
        self._region = key  # type: ignore[assignment]
        self._box.colors = box_colours(key)
        self._threshold.colors = box_colours(key, THRESHOLD_TINT)

    def pose_arm(self, q: npt.ArrayLike) -> None:
        """Pose the URDF from joint angles q (2,) [rad], if they changed.

        ``update_cfg`` costs about 1.5 ms (docs/viser-notes.md): display rate only,
        and not at all while the arm is still.
        """
        q = np.array(q, dtype=np.float64)
        if self._q is not None and np.array_equal(q, self._q):
            return
        self._q = q
        self._urdf.update_cfg(q)

    def pose(self, snap: SceneSnapshot) -> None:
        """Re-pose the arm and the per-frame markers (call at display rate)."""
        self.pose_arm(snap.q)
        self.set_region(snap.region)
        self._x_d.position = tuple(_lift(snap.x_d))
        self._ghost.position = tuple(_lift(snap.xr))

        force = np.asarray(snap.force, dtype=np.float64)
        magnitude = float(np.hypot(force[0], force[1]))
        if magnitude >= FORCE_MIN and np.isfinite(magnitude):
            tail = np.asarray(snap.ee, dtype=np.float64)[:2]
            tip = tail + FORCE_SCALE * force[:2]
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
            hand = np.asarray(snap.hand, dtype=np.float64)[:2]
            self._hand.position = tuple(_lift(hand))
            self._spring.points = _lift(np.array([[snap.ee[:2], hand]]))
            self._hand.visible = True
            self._spring.visible = True

    def set_trail(self, x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> None:
        """Draw the recent end-effector path (oldest faint, newest strong)."""
        finite = np.isfinite(x) & np.isfinite(y)
        x, y = x[finite], y[finite]
        if len(x) < 2:
            self._trail.visible = False
            return
        segments, colours = trail_segments(x, y)
        self._trail.points = segments
        self._trail.colors = colours
        self._trail.visible = True
