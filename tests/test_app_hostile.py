"""The dashboard against hostile clients and pages: the guards of ``app/_guard.py``.

Each test talks to a real viser server on a free port: the stand-in client of
``tests.support.dashboard``, a raw websocket client built here on websockets'
sans-I/O protocol (it reads only when told, so it can play a client that never
reads), plain sockets, and a headless Chromium on a page from another origin.

1. a client may change a GUI input's value, nothing else (not its callbacks);
3. a CSV export spammed by a client that never reads stays one export in flight;
4. only the dashboard's own origin (and ``allow_origins``) opens the websocket,
   and only a loopback or bound ``Host`` is served;
5. upload messages are refused, none buffered;
11. a bare TCP connect logs one line, no traceback;
12. a message viser cannot decode (eight kinds, and text or non-msgpack frames) is dropped with one line
    per client every ``MALFORMED_WINDOW_S``, and the client stays connected.
"""

from __future__ import annotations

import gc
import http.server
import logging
import socket
import threading
import time
import weakref
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import pytest
import viser
import websockets.sync.client
from viser import _messages
from websockets.client import ClientProtocol
from websockets.frames import Frame, Opcode
from websockets.http11 import Response
from websockets.typing import Origin, Subprotocol
from websockets.uri import parse_uri

from app._controls import EXPORT_BUSY_TITLE
from app._guard import LOG_LIMIT, MALFORMED_WINDOW_S, OriginPolicy
from app._server import make_server
from app.dashboard import Dashboard
from smrac.faces import normalize_origin
from tests.support.dashboard import (
    CHROMIUM,
    StandInClient,
    chromium,
    decode_frame,
    free_port,
    poll,
    running_dashboard,
)

TIMEOUT = 15.0  # [s] a server-side effect of a message, on two busy cores
SUBPROTOCOL = Subprotocol(f"viser-v{viser.__version__}")
EXPORT_CLICKS = 40
EXPORT_RSS_BOUND_MB = 250.0  # growth allowed for 40 clicks; unguarded it was ~1100 MB (~16 MB per click)


# --- clients --------------------------------------------------------------------------------


class RawClient:
    """A viser client on a plain socket that reads only when told (websockets' sans-I/O protocol).

    Args:
        port: the server's port (on 127.0.0.1).
        origin: the ``Origin`` header to send, if any.
        host: the ``Host`` header's name (the socket still goes to 127.0.0.1).
        rcvbuf: the socket's receive buffer, small to make a non-reader back-pressure quickly.
    """

    def __init__(self, port: int, *, origin: str | None = None, host: str = "127.0.0.1", rcvbuf: int = 0) -> None:
        self.sock = socket.socket()
        if rcvbuf:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(TIMEOUT)
        self.sock.connect(("127.0.0.1", port))
        self.proto = ClientProtocol(
            parse_uri(f"ws://{host}:{port}"),
            origin=Origin(origin) if origin else None,
            subprotocols=[SUBPROTOCOL],
            max_size=None,
        )
        self.proto.send_request(self.proto.connect())
        self._flush()
        self.status: int | None = None
        """The handshake response's status: 101 when open, 403 when refused."""
        self._frames: list[Frame] = []
        while self.status is None:
            data = self.sock.recv(65536)
            if not data:
                break
            self.proto.receive_data(data)
            for event in self.proto.events_received():
                if isinstance(event, Response):
                    self.status = event.status_code
                elif isinstance(event, Frame):
                    self._frames.append(event)

    def _flush(self) -> None:
        for chunk in self.proto.data_to_send():
            if chunk:
                self.sock.sendall(chunk)

    def send(self, message: _messages.Message) -> None:
        self.proto.send_binary(msgspec.msgpack.encode(message.as_serializable_dict()))
        self._flush()

    def register(self) -> None:
        self.send(
            _messages.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 3.0), fov=0.9, near=0.01, far=100.0,
                image_height=600, image_width=800, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0),
            )
        )

    def read(self, until: Any, timeout: float) -> list[dict[str, Any]]:
        """Read and decode messages until ``until(messages)`` holds; return them all."""
        messages: list[dict[str, Any]] = []
        deadline = time.monotonic() + timeout
        while not until(messages):
            if time.monotonic() > deadline:
                raise TimeoutError(f"not seen within {timeout} s")
            self.proto.receive_data(self.sock.recv(1 << 20))
            self._frames.extend(e for e in self.proto.events_received() if isinstance(e, Frame))
            self._flush()  # pongs
            messages.extend(m for f in self._frames if f.opcode is Opcode.BINARY for m in decode_frame(bytes(f.data)))
            self._frames.clear()
        return messages

    def close(self) -> None:
        self.sock.close()


def http_status(port: int, host_header: str) -> int:
    """The status of ``GET /`` with the given ``Host`` header."""
    with socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT) as sock:
        sock.sendall(f"GET / HTTP/1.1\r\nHost: {host_header}\r\nConnection: close\r\n\r\n".encode())
        return int(sock.makefile("rb").readline().split()[1])


def ws_status(port: int, origin: str | None) -> int:
    """101 if a websocket with this ``Origin`` opens, else the HTTP status it got."""
    try:
        with websockets.sync.client.connect(
            f"ws://127.0.0.1:{port}", origin=Origin(origin) if origin else None, subprotocols=[SUBPROTOCOL],
            open_timeout=TIMEOUT,
        ) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            return 101
    except websockets.exceptions.InvalidStatus as refused:
        return int(refused.response.status_code)


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


# --- fixtures -------------------------------------------------------------------------------

ALLOWED = "http://allowed.test:5173"


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    """A bare dashboard server (no GUI) that also allows :data:`ALLOWED`."""
    srv, _ = make_server("127.0.0.1", free_port(), allow_origins=(ALLOWED + "/",))
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def dash() -> Iterator[Dashboard]:
    with running_dashboard("drag") as dashboard:
        yield dashboard


@pytest.fixture
def client(dash: Dashboard) -> Iterator[StandInClient]:
    before = set(dash.server.get_clients())
    stand_in = StandInClient(dash.port)
    stand_in.register()
    poll(lambda: len(set(dash.server.get_clients()) - before) == 1, TIMEOUT)
    stand_in.gizmo_owner(TIMEOUT)
    yield stand_in
    stand_in.close()


def guard_lines(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "app.guard"]


# --- 1: only the value ----------------------------------------------------------------------


def test_a_client_cannot_unset_the_reset_callback(dash: Dashboard, client: StandInClient,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="app.guard")
    reset = dash.controls.gui_reset._impl
    client.send(_messages.GuiUpdateMessage(reset.uuid, {"update_cb": []}))  # unguarded: Reset dead for all
    client.send(_messages.GuiUpdateMessage(reset.uuid, {"a\nguard: forged line": 1}))
    # Reset still works (messages are dispatched in order: the hostile one went first).
    poll(lambda: dash.loop.snapshot().t > 0.5, TIMEOUT)
    client.set_gui_value(reset.uuid, True)
    poll(lambda: dash.loop.snapshot().t < 0.3, TIMEOUT)
    assert reset.update_cb
    [line] = [line for line in guard_lines(caplog) if "update_cb" in line]  # one line, Python logging
    assert reset.uuid in line
    assert all("\n" not in line for line in guard_lines(caplog))  # a client cannot forge log lines


def test_the_value_is_kept_and_the_rest_dropped(dash: Dashboard, client: StandInClient,
                                                caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="app.guard")
    slider = dash.controls.sliders["gamma2"]._impl
    client.send(_messages.GuiUpdateMessage(slider.uuid, {"value": 3000.0, "update_cb": [], "sync_cb": None,
                                                         "is_button": True}))
    poll(lambda: dash.loop.snapshot().config.gamma2 == 3000.0, TIMEOUT)
    assert slider.update_cb and slider.sync_cb is not None and not slider.is_button
    client.set_gui_value(slider.uuid, 2500.0)  # the slider still reaches the loop
    poll(lambda: dash.loop.snapshot().config.gamma2 == 2500.0, TIMEOUT)
    assert any("{'is_button','sync_cb','update_cb'}" in line for line in guard_lines(caplog))


# --- 5: no uploads --------------------------------------------------------------------------


def test_upload_messages_are_refused(dash: Dashboard, client: StandInClient,
                                     caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="app.guard")
    target = dash.controls.sliders["kd"]._impl.uuid  # any input's uuid was enough
    parts, size = 20, 1 << 20
    client.send(_messages.FileTransferStartUpload(target, "t-hostile", "x.bin", "application/octet-stream",
                                                  parts, parts * size))
    for i in range(parts - 1):  # never completed: unguarded, viser holds these parts until the client leaves
        client.send(_messages.FileTransferPart(target, "t-hostile", i, bytes(size)))
    # Messages are dispatched in order: once this lands, the uploads were seen.
    client.set_gui_value(dash.controls.sliders["gamma1"]._impl.uuid, 250.0)
    poll(lambda: dash.loop.snapshot().config.gamma1 == 250.0, TIMEOUT)
    assert dash.server.gui._current_file_upload_states == {}
    lines = [line for line in guard_lines(caplog) if "accepts no uploads" in line]
    assert lines and len(lines) <= LOG_LIMIT + 1  # one line each, then quiet
    assert "FileTransferStartUpload" in lines[0]


# --- 3: export spam -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def full_dash() -> Iterator[Dashboard]:
    """A dashboard whose loop already holds 30 s of log, so one export is the full ~16 MB."""
    from smrac.config import SimConfig
    from smrac.realtime import RealtimeLoop

    loop = RealtimeLoop(SimConfig(), scenario="paper", realtime=False, stop_at=31.0)
    loop.start()
    assert loop.wait_until(31.0, 60.0)
    dashboard = Dashboard(loop, port=free_port())
    dashboard.start()
    yield dashboard
    dashboard.stop()
    loop.stop()


def test_export_spam_from_a_client_that_never_reads(full_dash: Dashboard) -> None:
    gate = full_dash.controls.export_gate
    export = full_dash.controls.gui_export._impl.uuid
    before = set(full_dash.server.get_clients())
    raw = RawClient(full_dash.port, rcvbuf=4096)
    raw.register()
    [client_id] = poll(lambda: set(full_dash.server.get_clients()) - before, TIMEOUT)
    rss0 = rss_mb()

    for _ in range(EXPORT_CLICKS):
        raw.send(_messages.GuiUpdateMessage(export, {"value": True}))
    poll(lambda: gate.sent + gate.refusals == EXPORT_CLICKS, 60.0)
    assert (gate.sent, gate.refusals) == (1, EXPORT_CLICKS - 1)
    assert gate.in_flight(client_id)  # still unread: the next click is refused too
    grown = rss_mb() - rss0
    assert grown < EXPORT_RSS_BOUND_MB, f"{grown:.0f} MB for {EXPORT_CLICKS} clicks"

    # Once it reads, it gets one CSV and a notice for every refused click, then may ask again.
    def complete(messages: list[dict[str, Any]]) -> bool:
        starts = [m for m in messages if m["type"] == "FileTransferStartDownload"]
        parts = [m for m in messages if m["type"] == "FileTransferPart"]
        busy = [m for m in messages if m["type"] == "NotificationShowMessage"
                and m["props"]["title"] == EXPORT_BUSY_TITLE]
        return len(starts) == 1 and len(parts) == starts[0]["part_count"] and len(busy) == EXPORT_CLICKS - 1

    messages = raw.read(complete, 60.0)
    start = next(m for m in messages if m["type"] == "FileTransferStartDownload")
    assert start["size_bytes"] > 10e6  # the full 30 s
    poll(lambda: not gate.in_flight(client_id), TIMEOUT)
    raw.send(_messages.GuiUpdateMessage(export, {"value": True}))
    poll(lambda: gate.sent == 2, TIMEOUT)

    # Leaving releases what was queued for it.
    buffer = weakref.ref(full_dash.server._websock_server._client_state_from_id[client_id].message_buffer)
    raw.close()
    poll(lambda: client_id not in full_dash.server.get_clients(), TIMEOUT)
    poll(lambda: gc.collect() >= 0 and buffer() is None, TIMEOUT)
    assert not gate.in_flight(client_id)


# --- 4: origin and host ---------------------------------------------------------------------


@pytest.mark.parametrize("origin", ["http://evil.test", "http://127.0.0.1:1", "https://127.0.0.1", "null",
                                    "http://allowed.test"])
def test_a_foreign_origin_cannot_open_the_websocket(server: viser.ViserServer, origin: str) -> None:
    assert ws_status(server.get_port(), origin) == 403


def test_own_and_allowed_origins_open_the_websocket(server: viser.ViserServer) -> None:
    port = server.get_port()
    for origin in (f"http://127.0.0.1:{port}", f"http://localhost:{port}", f"http://[::1]:{port}",
                   f"http://LOCALHOST:{port}", ALLOWED, None):  # None: not a browser (the stand-in client)
        assert ws_status(port, origin) == 101, origin


def test_a_foreign_host_is_refused(server: viser.ViserServer) -> None:
    port = server.get_port()
    assert http_status(port, f"127.0.0.1:{port}") == 200
    assert http_status(port, f"localhost:{port}") == 200
    assert http_status(port, "allowed.test:5173") == 200  # an allowed origin's page is served too
    for host in (f"evil.test:{port}", "127.0.0.1", f"127.0.0.1:{port + 1}", f"rebind.evil.test:{port}"):
        assert http_status(port, host) == 403, host
    # DNS rebinding: same-origin to the page, so the Origin matches its own (foreign) Host.
    rebound = RawClient(port, host="rebind.evil.test", origin=f"http://rebind.evil.test:{port}")
    rebound.close()
    assert rebound.status == 403


def test_origin_policy_details() -> None:
    policy = OriginPolicy("::1", 80)
    assert {"[::1]", "[::1]:80", "localhost", "127.0.0.1:80"} <= policy.hosts
    assert {"http://[::1]", "http://localhost:80"} <= policy.origins
    assert normalize_origin(" HTTP://Example.test:3000/ ") == "http://example.test:3000"
    for bad in ("example.test", "ftp://example.test", "http://example.test/page", "http://"):
        with pytest.raises(ValueError, match="not an origin"):
            normalize_origin(bad)
    with pytest.raises(ValueError, match="not an origin"):
        make_server("127.0.0.1", free_port(), allow_origins=("localhost:3000",))  # refused before it listens


PAGE = """<!doctype html><title>waiting</title><script>
const ws = new WebSocket("ws://127.0.0.1:" + new URLSearchParams(location.search).get("port"), "SUBPROTOCOL");
ws.onopen = () => { document.title = "open"; };
ws.onerror = () => { document.title = "error"; };
</script>""".replace("SUBPROTOCOL", SUBPROTOCOL)


@pytest.fixture(scope="module")
def foreign_page() -> Iterator[str]:
    """A page served from another port on 127.0.0.1: another origin."""

    class Page(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            body = PAGE.encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args: Any) -> None:
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Page)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} is absent (apt-get install chromium)")
def test_a_page_from_another_origin_cannot_connect_in_a_real_browser(server: viser.ViserServer,
                                                                    foreign_page: str) -> None:
    sync_api = pytest.importorskip("playwright.sync_api")
    allowing, _ = make_server("127.0.0.1", free_port(), allow_origins=(foreign_page,))
    try:
        with sync_api.sync_playwright() as playwright, chromium(playwright, width=400, height=300) as context:
            page = context.new_page()
            titles = {}
            for name, srv in (("guarded", server), ("allowing", allowing)):
                page.goto(f"{foreign_page}/?port={srv.get_port()}")
                titles[name] = poll(lambda: (t := page.title()) != "waiting" and t, TIMEOUT)
    finally:
        allowing.stop()
    assert titles == {"guarded": "error", "allowing": "open"}  # the second proves the page would connect


# --- 11: one line for a bare connect --------------------------------------------------------


def test_a_bare_tcp_connect_logs_one_line(server: viser.ViserServer, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="websockets.server")
    for payload in (b"", b"GARBAGE\r\n\r\n"):
        with socket.create_connection(("127.0.0.1", server.get_port()), timeout=TIMEOUT) as sock:
            sock.sendall(payload)
    poll(lambda: len([r for r in caplog.records if "handshake failed" in r.getMessage()]) == 2, TIMEOUT)
    failed = [r for r in caplog.records if "handshake failed" in r.getMessage()]
    assert all(r.exc_info is None and "\n" not in r.getMessage() for r in failed)
    assert "from 127.0.0.1" in failed[0].getMessage() and "HTTP request line" in failed[0].getMessage()
    assert "Traceback" not in caplog.text


# --- 12: messages viser cannot decode ---------------------------------------------------------------

_CAMERA = {"type": "ViewerCameraMessage", "wxyz": [1, 0, 0, 0], "position": [0, 0, 3], "fov": 0.9, "near": 0.01,
           "far": 100.0, "image_height": 600, "image_width": 800, "look_at": [0, 0, 0], "up_direction": [0, 0, 1]}
_CLICK = {"type": "SceneNodeClickMessage", "name": "/arm", "instance_index": None, "ray_origin": [0, 0, 0],
          "ray_direction": [0, 0, 1], "screen_pos": [0.5, 0.5]}
MALFORMED: dict[str, tuple[bytes | str, str]] = {  # kind: (the frame, a word of its line)
    "no_updates": (msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": "x"}), "'updates'"),
    "unknown_type": (msgspec.msgpack.encode({"type": "NoSuchMessage"}), "unknown type 'NoSuchMessage'"),
    "no_type": (msgspec.msgpack.encode({"uuid": "x"}), "without a type"),
    "a_list": (msgspec.msgpack.encode([1, 2, 3]), "a msgpack list"),
    "an_int": (msgspec.msgpack.encode(7), "a msgpack int"),
    "extra_field": (msgspec.msgpack.encode({**_CAMERA, "extra": 1}), "'extra'"),
    "short_camera": (msgspec.msgpack.encode({"type": "ViewerCameraMessage", "wxyz": [1, 0, 0, 0]}),
                     "ViewerCameraMessage viser cannot read"),
    "click_without_modifier": (msgspec.msgpack.encode(_CLICK), "SceneNodeClickMessage viser cannot read"),
    "text_frame": ("not binary", "a text frame"),
    "not_msgpack": (b"\xc1\xc1\xc1", "not msgpack"),
}
MALFORMED_REPEATS = 25  # of each kind: unguarded, the first one closed the client with 1011


def _viser_client(port: int) -> Any:
    return websockets.sync.client.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None,
                                          compression=None)


def _still_served(ws: Any) -> None:
    """The client's connection is open and viser still reads it: a valid message, then a ping answered."""
    ws.send(msgspec.msgpack.encode(_CAMERA))
    assert ws.ping().wait(TIMEOUT)


def _dropped_lines(caplog: pytest.LogCaptureFixture) -> list[str]:
    """The guard's "dropped" lines, once the first is there and the rest of the frames had time to land
    (viser dispatches each frame in a task of its own, after the ping is answered)."""
    poll(lambda: [line for line in guard_lines(caplog) if "dropped" in line], TIMEOUT)
    time.sleep(0.5)
    return [line for line in guard_lines(caplog) if "dropped" in line]


@pytest.mark.parametrize("kind", list(MALFORMED))
def test_a_malformed_message_is_one_line_and_the_client_stays(server: viser.ViserServer, kind: str,
                                                              caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    frame, said = MALFORMED[kind]
    with _viser_client(server.get_port()) as ws:
        for _ in range(MALFORMED_REPEATS):
            ws.send(frame)
        _still_served(ws)
        lines = _dropped_lines(caplog)
        assert len(lines) == 1 and said in lines[0] and "\n" not in lines[0]
    assert not [r for r in caplog.records if r.exc_info is not None]
    assert "Traceback" not in caplog.text and "connection handler failed" not in caplog.text


def test_malformed_messages_of_every_kind_from_one_client_are_one_line(server: viser.ViserServer,
                                                                       caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    started = time.monotonic()
    with _viser_client(server.get_port()) as ws:
        for _ in range(MALFORMED_REPEATS):
            for frame, _ in MALFORMED.values():
                ws.send(frame)
        _still_served(ws)
        lines = _dropped_lines(caplog)
        assert time.monotonic() - started < MALFORMED_WINDOW_S  # else a second line would be due
        assert len(lines) == 1
    assert "Traceback" not in caplog.text
