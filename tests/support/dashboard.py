"""Drive a running dashboard from outside, for the tests and the benchmark.

viser has no public test client (docs/viser-notes.md), so this module offers two:

- :class:`StandInClient`, a bare websocket client speaking viser's wire
  protocol: it registers with a camera message, sends gizmo drags, GUI
  updates and share requests, and records what the server sends back;
- helpers for a real headless Chromium through Playwright (docs/viser-notes.md):
  launch flags, scene readiness, and locating the gizmo on screen.

This is test and benchmark scaffolding, not product code: the dashboard never
imports it. Its third-party needs (msgspec, websockets, zstandard, playwright)
are declared in the ``test`` extra.
"""

from __future__ import annotations

import collections
import contextlib
import os
import shutil
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import msgspec
import viser
import websockets.sync.client
import zstandard
from viser import _messages

from app._gizmo import GIZMO_NAME, GIZMO_SCALE

#: The browser the tests drive: $SMRAC_CHROMIUM, else chromium on PATH (Debian's package).
CHROMIUM = os.environ.get("SMRAC_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
#: The test pages' size [px]. Software WebGL renders every frame on the CPU, so a page costs CPU in
#: proportion to its pixels for as long as it is open: at 1600 × 900 the Panda's module took 88 CPU-s, and
#: 60 at 1024 × 576. The README's pictures (SMRAC_UPDATE_SCREENSHOT=1) are taken at 1600 × 900.
VIEWPORT = (1600, 900) if os.environ.get("SMRAC_UPDATE_SCREENSHOT") == "1" else (1024, 576)
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
SCENE_READY_JS = """() => {
  const m = window.__viserMutable;
  // viser fades the canvas in from 5 % opacity over five rendered frames once the environment map is
  // loaded (HDRJPGEnvironment.tsx): a screenshot before the fade ends is washed out, the box invisible.
  return !!(m && m.scene && m.scene.environment && m.camera && m.canvas
            && m.canvas.style.opacity === "1"
            && m.nodeRefFromName["GIZMO"] !== undefined);
}""".replace("GIZMO", GIZMO_NAME)
TWO_FRAMES_JS = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))"
PROJECT_JS = """([name, local]) => {
  const m = window.__viserMutable;
  const obj = m.nodeRefFromName[name];
  obj.updateWorldMatrix(true, false);
  const v = obj.position.clone();
  v.set(local[0], local[1], local[2]);
  obj.localToWorld(v);
  v.project(m.camera);
  const rect = m.canvas.getBoundingClientRect();
  return [rect.left + (v.x + 1) / 2 * rect.width, rect.top + (1 - v.y) / 2 * rect.height];
}"""
ARROW_GRIP = 0.6  # fraction of the x arrow where the mouse grabs it (the invisible cylinder spans it)


def free_port() -> int:
    """A TCP port that was free a moment ago on 127.0.0.1."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@contextlib.contextmanager
def running_dashboard(scenario: str = "drag", config: Any = None) -> Iterator[Any]:
    """A started loop and dashboard on a free port, both stopped on exit (``config``: a SimConfig,
    the defaults if None)."""
    from app._robot import dashboard_arm
    from app.dashboard import Dashboard
    from smrac.config import SimConfig
    from smrac.realtime import RealtimeLoop

    loop = RealtimeLoop(config or SimConfig(), scenario=scenario)  # type: ignore[arg-type]
    dashboard = Dashboard(loop, dashboard_arm(loop.system), port=free_port())
    loop.start()
    dashboard.start()
    try:
        yield dashboard
    finally:
        dashboard.stop()
        loop.stop()


def poll(predicate: Callable[[], Any], timeout: float, interval: float = 0.02) -> Any:
    """Return the first truthy ``predicate()`` within ``timeout`` s, else raise."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"condition not met within {timeout} s")
        time.sleep(interval)


def decode_frame(frame: bytes) -> list[dict[str, Any]]:
    """The messages in one server->client websocket frame (see viser.infra)."""
    size = int.from_bytes(frame[:8], "little")
    compressed_size = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16 : 16 + compressed_size], max_output_size=size)
    return list(msgspec.msgpack.decode(inner)["messages"])


class StandInClient:
    """A minimal viser client over a real websocket.

    Args:
        port: the dashboard's port.
        keep: how many received messages to keep (a bounded ring).
    """

    def __init__(self, port: int, *, keep: int = 5000) -> None:
        self._ws = websockets.sync.client.connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[websockets.Subprotocol(f"viser-v{viser.__version__}")],
            max_size=None,
            compression=None,
        )
        self.received: collections.deque[dict[str, Any]] = collections.deque(maxlen=keep)
        self._owner: str | None = None
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        try:
            for frame in self._ws:
                if isinstance(frame, bytes):
                    messages = decode_frame(frame)
                    with self._lock:
                        self.received.extend(messages)
        except websockets.exceptions.ConnectionClosed:
            pass

    def messages(self, type_name: str) -> list[dict[str, Any]]:
        """Received messages of one type, oldest first."""
        with self._lock:
            return [m for m in self.received if m.get("type") == type_name]

    def send(self, message: _messages.Message) -> None:
        self._ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))

    def register(self) -> None:
        """Send the first camera message; viser then counts us as connected."""
        self.send(
            _messages.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(0.0, 0.0, 3.0),
                fov=0.9,
                near=0.01,
                far=100.0,
                image_height=600,
                image_width=800,
                look_at=(0.0, 0.0, 0.0),
                up_direction=(0.0, 0.0, 1.0),
            )
        )

    def gizmo_owner(self, timeout: float = 10.0) -> str:
        """The owner stamp of our gizmo, which every gizmo message must echo.

        Kept once seen: the bounded ring of received messages drops the gizmo's within seconds on a
        busy page (the Panda's charts and frames).
        """
        if self._owner is not None:
            return self._owner

        def find() -> str | None:
            for m in self.messages("TransformControlsMessage"):
                if m.get("name") == GIZMO_NAME:
                    return str(m.get("owner", ""))
            return None

        self._owner = str(poll(find, timeout))
        return self._owner

    def drag_start(self) -> None:
        self.send(_messages.TransformControlsDragStartMessage(GIZMO_NAME, owner=self.gizmo_owner()))

    def drag_to(self, x: float, y: float, z: float = 0.0) -> None:
        self.send(
            _messages.TransformControlsUpdateMessage(
                GIZMO_NAME, (1.0, 0.0, 0.0, 0.0), (x, y, z), owner=self.gizmo_owner()
            )
        )

    def drag_end(self) -> None:
        self.send(_messages.TransformControlsDragEndMessage(GIZMO_NAME, owner=self.gizmo_owner()))

    def set_gui_value(self, uuid: str, value: Any) -> None:
        self.send(_messages.GuiUpdateMessage(uuid, {"value": value}))

    def request_share_url(self) -> None:
        self.send(_messages.ShareUrlRequest())

    def notifications(self) -> list[dict[str, Any]]:
        """The ``props`` of every notification shown to us."""
        return [m.get("props", {}) for m in self.messages("NotificationShowMessage")]

    def close(self) -> None:
        self._ws.close()
        self._reader.join(timeout=5.0)


@contextlib.contextmanager
def chromium(playwright: Any, *, width: int = VIEWPORT[0], height: int = VIEWPORT[1]) -> Iterator[Any]:
    """A persistent headless Chromium context with a fresh profile, closed and its profile removed on exit."""
    with tempfile.TemporaryDirectory(prefix="smrac-chromium-", ignore_cleanup_errors=True) as profile:
        context = playwright.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            args=list(CHROMIUM_ARGS),
            headless=True,
            viewport={"width": width, "height": height},
        )
        try:
            yield context
        finally:
            context.close()


def wait_for_scene(page: Any, timeout_s: float = 60.0) -> None:
    """Wait for the environment, the end of the canvas's fade-in and the gizmo node, then two frames
    (docs/viser-notes.md, B3)."""
    page.wait_for_function(SCENE_READY_JS, timeout=timeout_s * 1000.0)
    page.evaluate(TWO_FRAMES_JS)


def gizmo_point(page: Any, local_x: float, axis: int = 0) -> tuple[float, float]:
    """Page pixels of the point ``local_x`` [m] along the gizmo's arrow of ``axis`` (0 x, 1 y, 2 z)."""
    local = [0.0, 0.0, 0.0]
    local[axis] = local_x
    x, y = page.evaluate(PROJECT_JS, [GIZMO_NAME, local])
    return float(x), float(y)


@contextlib.contextmanager
def mouse_drag_x(page: Any, distance: float, *, steps: int = 10) -> Iterator[None]:
    """Drag the gizmo's x arrow by ``distance`` [m] in world x with the mouse.

    The button stays down inside the ``with`` block and is released on exit.
    """
    with mouse_drag_axis(page, 0, distance, steps=steps):
        yield


@contextlib.contextmanager
def mouse_drag_axis(page: Any, axis: int, distance: float, *, scale: float = GIZMO_SCALE,
                    steps: int = 10) -> Iterator[None]:
    """Drag the gizmo's arrow of ``axis`` (0 x, 1 y, 2 z; the gizmo's arrows are ``scale`` [m] long) by
    ``distance`` [m] with the mouse. The button stays down inside the ``with`` block, released on exit."""
    grip = ARROW_GRIP * scale
    start = gizmo_point(page, grip, axis)
    end = gizmo_point(page, grip + distance, axis)
    page.mouse.move(*start)
    page.mouse.down()
    page.mouse.move(*end, steps=steps)
    try:
        yield
    finally:
        page.mouse.up()
