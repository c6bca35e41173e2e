"""The live SMRAC dashboard: a viser page on top of ``smrac.realtime.RealtimeLoop``.

The loop's thread steps physics at 1 kHz; this module never does. It reads
snapshots at display rate (about 30 Hz) to pose the scene, refreshes plots,
trail and readout at 10 Hz, and sends GUI and gizmo input back through the
loop's thread-safe commands. The pieces, one file each:

- ``_server.py``: the viser server, loopback by default, share requests refused;
- ``_scene.py``: arm, safety box, markers, trail, force arrow;
- ``_gizmo.py`` and ``_drag.py``: the per-client end-effector handle and who owns the hand;
- ``_controls.py``: sliders, buttons, scenario, controller;
- ``_plots.py`` and ``_readout.py``: charts and the status text.
"""

from __future__ import annotations

import collections
import threading
import time
import traceback
from typing import Any

import numpy as np
import viser

from app._controls import ControlPanel
from app._drag import HandOwnership, Workspace
from app._gizmo import GizmoSet
from app._plot_inputs import PlotLimits
from app._plots import MAX_POINTS, WINDOW_S, PlotPanel
from app._readout import format_error, format_readout
from app._robot import ArmVisual, dashboard_arm
from app._scene import SceneView
from app._server import ShareRefusal, make_server
from app._torque import TorqueBars
from smrac.hand import HAND_REACH_MARGIN  # the hand point is clamped this far inside the arm's reach

DISPLAY_HZ = 30.0  # scene pose rate; ViserUrdf.update_cfg costs ~1.5 ms, never call it at physics rate
DRAG_DISPLAY_HZ = 60.0  # while a hand is held: halves the wait from motion to scene (~10 % of a core)
SLOW_HZ = 10.0  # plots, trail and readout; scheduled by the clock, so late frames do not slow them
#: With no page open, the scene, plots and readout are drawn at this rate, enough to keep viser's state
#: (what a page that connects is sent first) fresh; a page that connects wakes the display at once.
#: At 30 Hz with nobody watching, drawing took 10 % of a core (the two-link) and 14 % (the Panda).
IDLE_DISPLAY_HZ = 2.0
TRAIL_S = 3.0  # [s] length of the fading end-effector trail
TRAIL_POINTS = 90
PUBLISHED_KEPT = 256  # display frames and hand events remembered for the latency benchmark

CAMERA_POSITION = (0.0, -1.55, 3.1)  # [m] oblique view of the XY plane, +x to the right on screen
CAMERA_LOOK_AT = (0.0, 0.35, 0.0)
CAMERA_FOV = 0.9  # [rad] vertical
#: A spatial arm's camera, from x_d: in front of it, to its right and above, so that +x comes toward the
#: viewer and to the right, +y goes to the right and into the picture, +z is up on screen.
SPATIAL_CAMERA_OFFSET = (1.05, -1.05, 0.45)  # [m]
SPATIAL_LOOK_BELOW = 0.1  # [m] the camera looks this far below x_d (the arm's base stays in the picture)
SPATIAL_GIZMO_SCALE = 0.22  # [m] the Panda's box is ±0.15 m: the two-link's 0.35 m arrows would swamp it

def help_text(n_axes: int) -> str:
    """The page's help for an arm with ``n_axes`` task axes: a box and its edges (planar), or a cube and its
    faces (spatial)."""
    planar = n_axes == 2
    handle = "the square" if planar else "the squares"
    axes = "" if planar else ", in x, y and z,"
    held = "" if planar else "; the hand's orientation is held"
    shape = "box" if planar else "cube"
    colour = ("Each axis's edges turn **green** in the compliant region Ω1 and **red** in the stiff region Ω2"
              if planar else "The outline of each face turns **green** while its axis (the face's normal) is in "
                             "the compliant region Ω1 and **red** in the stiff region Ω2")
    return (f"**Drag the handle at the arm's tip** (the arrows{axes} or {handle}) to pull the end-effector through a "
            f"spring, F = sat(k_s (p_hand − x) − d_s ẋ){held}. The {shape} is the safety limit ±L around x_d; the "
            f"inner {shape} is the switching threshold (1−φ)L. {colour}. The faint sphere is the reference x_r.")


def camera_pose(x_d: Any, n_axes: int) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(position, look_at) [m] of the first view: the two-link's for a planar arm, else one aimed at x_d."""
    if n_axes == 2:
        return CAMERA_POSITION, CAMERA_LOOK_AT
    x = np.asarray(x_d, dtype=np.float64)[:3]
    look = (float(x[0]), float(x[1]), float(x[2]) - SPATIAL_LOOK_BELOW)
    position = tuple(float(v + o) for v, o in zip(look, SPATIAL_CAMERA_OFFSET, strict=True))
    return position, look  # type: ignore[return-value]


def arm_reach(system: Any) -> float:
    """The arm's outer reach [m]: the two-link's from its URDF, a chain's bounded by its offsets."""
    return float(system.arm.reach)


def compile_estimate(loop: Any) -> str:
    """What a first run on a machine costs to compile, said on the page and in the terminal.

    Measured on this 2-core machine from launch to a running loop on an empty cache: the two-link 14 s
    idle and 25 s beside two CPU-burning processes; a chain's family compiles in about 37 s idle (the
    Panda's, the other family beside it in a helper process, smrac.warmup).
    """
    system = getattr(loop, "system", None)
    if system is None or system.arm.arrays is None:  # the closed forms' step: the smaller compile
        return "about 15 s here, 30 s on a busy machine"
    return "about 40 s here, 90 s on a busy machine"


def format_compiling(loop: Any) -> str | None:
    """The page's banner while the loop's thread compiles its kernels, with the time so far; None after."""
    compiling = getattr(loop, "compiling", None)
    if compiling is None or not compiling.is_set():
        return None
    started = getattr(loop, "compile_started", None)
    so_far = "" if started is None else f" {time.perf_counter() - started:.0f} s so far."
    after = "The arm starts moving when it is done; the page works meanwhile"
    cached = getattr(loop, "from_cache", False)
    if cached is None:  # numba is still looking in its cache
        return f"**⏳ Getting the controller ready.**{so_far}  \n{after}."
    if cached:
        return f"**⏳ Loading the compiled controller** (slow: the machine is busy).{so_far}  \n{after}."
    return (f"**⏳ Compiling the controller** (first run on this machine, {compile_estimate(loop)}).{so_far}  \n"
            f"{after}, and later starts take a second.")


class Dashboard:
    """Serves the dashboard for a running (or about to run) loop.

    Args:
        loop: a ``smrac.realtime.RealtimeLoop``; the caller starts and stops it.
        arm: what the scene draws (:func:`~app._robot.dashboard_arm` of the loop's System: meshes loaded, q
            mapped onto the URDF's joints); default: that.
        host: interface to bind; loopback unless the user asked otherwise.
        port: preferred port; viser moves to the next free one if busy.
        allow_origins: further web origins whose pages may open the websocket.
    """

    def __init__(self, loop: Any, arm: ArmVisual | None = None, *, host: str = "127.0.0.1", port: int = 8080,
                 allow_origins: tuple[str, ...] = ()) -> None:
        self.loop = loop
        snap = loop.snapshot()
        cfg = snap.config
        system = loop.system
        self.n_axes = n_axes = int(system.model.n_axes)
        n_joints = int(system.model.n_joints)
        camera_position, camera_look_at = camera_pose(cfg.x_d, n_axes)
        self.server: viser.ViserServer
        self.share_refusal: ShareRefusal
        self.server, self.share_refusal = make_server(host, port, allow_origins=allow_origins)
        self.server.initial_camera.position = camera_position
        self.server.initial_camera.look_at = camera_look_at
        self.server.initial_camera.fov = CAMERA_FOV
        self.server.scene.set_up_direction("+z")

        gui = self.server.gui
        gui.add_markdown(help_text(n_axes))
        with gui.add_folder("Status"):
            self.gui_readout = gui.add_markdown(format_readout(snap))
            self.torques = TorqueBars(gui, snap.tau_max)
            self.gui_error = gui.add_markdown("", visible=False)
        self.controls = ControlPanel(self.server, loop, cfg, snap.scenario)
        self.plots = PlotPanel(self.server, cfg.limit, n_axes=n_axes, n_joints=n_joints)

        self.scene = SceneView(self.server, dashboard_arm(system) if arm is None else arm, x_d=cfg.x_d,
                               limit=cfg.limit, phi=cfg.phi, n_joints=n_joints)
        # The hand stays a little inside the reach read from the URDF.
        reach = arm_reach(system)
        self.ownership = HandOwnership(self._set_hand, Workspace(r_max=reach - HAND_REACH_MARGIN))
        if n_axes == 2:
            self.gizmos = GizmoSet(self.ownership)
        else:
            self.gizmos = GizmoSet(self.ownership, scale=SPATIAL_GIZMO_SCALE, n_axes=n_axes)

        self._stop = threading.Event()
        # Set on hand changes, on a page's connect and on stop; made before the handlers, which viser runs
        # at once for a page already open.
        self._wake = threading.Event()

        @self.server.on_client_connect
        async def _(client: viser.ClientHandle) -> None:
            # Queue-only work: fine on the event loop, and ordered with disconnects.
            client.camera.up_direction = (0.0, 0.0, 1.0)
            client.camera.position = camera_position
            client.camera.look_at = camera_look_at
            client.camera.fov = CAMERA_FOV
            ee = self.loop.snapshot().ee
            self.gizmos.attach(client, tuple(float(v) for v in ee[:n_axes]))
            self._wake.set()  # from the idle rate to DISPLAY_HZ

        @self.server.on_client_disconnect
        async def _(client: viser.ClientHandle) -> None:
            # viser also synthesizes a drag "end"; either one releases the hand.
            self.gizmos.detach(client.client_id)

        self._thread: threading.Thread | None = None
        self.frames = 0
        """Display frames drawn so far (for tests and the benchmark)."""
        self.display_errors = 0
        self.hand_events: collections.deque[tuple[float, tuple[float, ...] | None]] = \
            collections.deque(maxlen=PUBLISHED_KEPT)
        """(time.monotonic(), hand point) of each hand change that reached the loop."""
        self.published: collections.deque[tuple[float, float, float]] = collections.deque(maxlen=PUBLISHED_KEPT)
        """(time.monotonic(), ee_x, ee_y) of each scene pose sent, for the latency benchmark."""

    def _set_hand(self, point: tuple[float, ...] | None) -> None:
        self.loop.set_hand(point)
        self.hand_events.append((time.monotonic(), point))
        self._wake.set()  # the display rate may change

    @property
    def port(self) -> int:
        """The port actually bound."""
        return self.server.get_port()

    def start(self) -> None:
        """Start the display thread."""
        self._thread = threading.Thread(target=self._display_loop, name="smrac-display", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the display thread and the server. Idempotent."""
        self._stop.set()
        self._wake.set()
        self.controls.close()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self.server.stop()

    def _display_loop(self) -> None:
        """Fixed-rate display loop with a rate limiter that never bursts.

        The scene runs at DISPLAY_HZ, at IDLE_DISPLAY_HZ while no page is open, and at
        DRAG_DISPLAY_HZ while someone drags (a grab or a page that connects wakes the
        loop, so the faster rate starts at once): a pull shows
        up in the scene within the physics response plus at most 17 ms. Plots,
        trail and readout stay at SLOW_HZ.
        """
        slow_period = 1.0 / SLOW_HZ
        next_slow = time.perf_counter()
        while not self._stop.is_set():
            started = now = time.perf_counter()
            slow = now >= next_slow
            if slow:
                # Catch up by at most one period: steady 10 Hz, never a burst.
                next_slow = max(next_slow + slow_period, now - slow_period)
            try:
                self.draw(slow=slow)
            except Exception:
                # A bad frame must not kill the display; show it in the log.
                self.display_errors += 1
                if self.display_errors <= 5:
                    traceback.print_exc()
            self.frames += 1
            # Wait out the frame period; a hand event may shorten it (the rate is re-read).
            while not self._stop.is_set():
                hz = (DRAG_DISPLAY_HZ if self.ownership.owner is not None
                      else DISPLAY_HZ if self.server.get_clients() else IDLE_DISPLAY_HZ)
                delay = started + 1.0 / hz - time.perf_counter()
                if delay <= 0.0 or not self._wake.wait(delay):
                    break
                self._wake.clear()

    def draw(self, *, slow: bool) -> None:
        """Draw one frame from the latest snapshot."""
        snap = self.loop.snapshot()
        cfg = snap.config
        c = snap.switching_gain
        with self.server.atomic():
            self.scene.set_geometry(cfg.x_d, cfg.limit, snap.threshold, c)
            if c:  # the surface is on σ = Δ_m1 + cΔ_m2: in position it sits at ±(1−φ)L − cΔ_m2
                centre = np.asarray(cfg.x_d, dtype=np.float64) - c * snap.dm[:, 1]
                self.scene.set_switching_box(tuple(float(v) for v in centre), snap.threshold)
            self.scene.pose(snap)
            self.gizmos.follow(np.asarray(snap.ee))
        self.published.append((time.monotonic(), float(snap.ee[0]), float(snap.ee[1])))
        self.controls.show_paused(bool(snap.paused))
        if not slow:
            return
        trail = self.loop.history(window_s=TRAIL_S, max_points=TRAIL_POINTS)
        history = self.loop.history(window_s=WINDOW_S, max_points=MAX_POINTS)
        limits = PlotLimits(limit=float(cfg.limit), threshold=float(snap.threshold),
                            switching_gain=snap.switching_gain, walls=snap.filter_walls)
        with self.server.atomic():
            self.scene.set_trail(trail["ee_x"], trail["ee_y"], trail.get("ee_z"))
            self.gui_readout.content = format_readout(snap)
            self.torques.update(snap.tau, snap.tau_applied, snap.tau_max)
            error = format_compiling(self.loop) or format_error(snap)
            if error is not None:  # the words first: a reader that sees the panel shown finds them in it
                self.gui_error.content = error
            self.gui_error.visible = error is not None
        self.plots.update(history, limits, snap.dm, snap.certificate)
