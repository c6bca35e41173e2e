"""Guards at the dashboard's boundary: what a client may send, and who may connect.

viser 1.1.1 trusts whatever reaches its websocket. Without forking it, this
module adds four small guards, each at the point where the input arrives:

- :class:`MessageScreen` sits in front of viser's message dispatch: a
  ``GuiUpdateMessage`` keeps only the properties a client may change (the
  value), so no client can overwrite a handle's callbacks for every viewer;
  file-upload messages are refused outright (the dashboard has no upload
  control, and viser buffers parts against any input's uuid).
- :class:`OriginPolicy` and :func:`guard_handshakes` wrap the websockets
  server's ``process_request``: a websocket handshake from a foreign
  ``Origin`` and any request with a foreign ``Host`` (DNS rebinding) get 403.
- :class:`OneLineHandshakeErrors` turns a failed opening handshake (a port
  scan, a bare TCP connect) into one log line instead of a traceback.
- :class:`DownloadGate` keeps at most one file download in flight per client.
- :func:`screen_malformed` replaces viser's per-connection message reader: a frame viser cannot decode
  into a message (not msgpack, not a mapping, no or an unknown ``type``, a field missing or extra)
  becomes a :class:`Malformed` that :class:`MessageScreen` drops with one line, at most one per client
  every :data:`MALFORMED_WINDOW_S`, instead of a traceback and the client closed with 1011.

Every refusal is logged on the ``app.guard`` logger, one line each (client
strings shown quoted and cut short), at most :data:`LOG_LIMIT` a minute per
client and per kind of refused handshake.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import gc
import http
import logging
import math
import struct
import threading
import time
import urllib.parse
from collections.abc import Callable, Coroutine, Hashable
from typing import Any

import msgspec
import viser
import websockets.asyncio.server
from viser import _messages, infra
from viser.infra import _infra
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from smrac.faces import normalize_origin

try:  # the kernel's send queue, for DownloadGate (Linux)
    import fcntl
    import termios

    _TIOCOUTQ: int | None = termios.TIOCOUTQ
except (ImportError, AttributeError):  # pragma: no cover - not Linux
    _TIOCOUTQ = None

log = logging.getLogger("app.guard")

LOG_LIMIT = 5
"""Refusals logged per minute and key (a client, or "Host"/"Origin" for handshakes)."""
LOG_WINDOW_S = 60.0
SHOWN_CHARS = 80  # of a client-chosen string in a log line

CLIENT_WRITABLE_PROPS = frozenset({"value"})
"""The only GUI properties viser's own client ever sends in a ``GuiUpdateMessage``."""

REFUSED_MESSAGES: tuple[type[_messages.Message], ...] = (
    _messages.FileTransferStartUpload,
    _messages.FileTransferPart,
)
"""Client messages dropped outright: uploads (the dashboard has no upload control)."""

DOWNLOAD_MESSAGES = (_messages.FileTransferStartDownload, _messages.FileTransferPart)

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]")

MALFORMED_WINDOW_S = 10.0
"""At most one line per client in this many seconds about messages viser cannot decode."""

Dispatch = Callable[[Any, infra.Message], Coroutine[Any, Any, None]]


def _shown(text: object) -> str:
    """A client-chosen string for a log line: quoted (no raw newlines) and cut short."""
    return repr(str(text)[:SHOWN_CHARS])


class _Quota:
    """Logs at most :data:`LOG_LIMIT` lines per key and minute, so a hostile client cannot flood the log."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._windows: dict[Hashable, tuple[float, int]] = {}

    def warn(self, key: Hashable, message: str, *args: object) -> None:
        now = time.monotonic()
        with self._lock:
            if len(self._windows) > 1024:  # one key per client ever seen: forget the quiet ones
                self._windows = {k: w for k, w in self._windows.items() if now - w[0] < LOG_WINDOW_S}
            start, count = self._windows.get(key, (now, 0))
            if now - start >= LOG_WINDOW_S:
                start, count = now, 0
            self._windows[key] = (start, count + 1)
        if count < LOG_LIMIT:
            log.warning(message, *args)
        elif count == LOG_LIMIT:
            log.warning("guard: more refusals for %s in this minute are not logged", key)


# --- 1 and 5: what a client may send ---------------------------------------------------------


def value_fits(current: object, new: object) -> bool:
    """Whether ``new`` is a value of the kind the control now holds (``current``), as viser casts it.

    viser converts a client's value with ``type(current)(new)`` (element-wise for a
    tuple) inside its own handler, so ``"abc"`` for a slider raised there, once per
    message. A number control takes a finite int or float (not a bool), a text
    control a str, a checkbox a bool, a tuple control a list of such of the same length.
    """
    if isinstance(current, tuple):
        return (isinstance(new, (list, tuple)) and len(new) == len(current)
                and all(value_fits(c, n) for c, n in zip(current, new, strict=True)))
    if isinstance(current, bool):
        return isinstance(new, bool)
    if isinstance(current, (int, float)):
        return isinstance(new, (int, float)) and not isinstance(new, bool) and math.isfinite(new)
    if isinstance(current, str):
        return isinstance(new, str)
    return current is None or type(new) is type(current)


class MessageScreen:
    """Filters every message a client sends before viser dispatches it."""

    def __init__(self) -> None:
        self._quota = _Quota()
        self._malformed = _Throttle(MALFORMED_WINDOW_S)
        self._server: viser.ViserServer | None = None

    def screen(self, client_id: int, message: infra.Message, *, report: bool = True) -> infra.Message | None:
        """The message as viser may see it, or ``None`` to drop it."""
        if isinstance(message, Malformed):
            if report:
                self._malformed.say(client_id, message.kind)
            return None
        if isinstance(message, REFUSED_MESSAGES):
            if report:
                self._refuse(client_id, type(message).__name__, "refused: the dashboard accepts no uploads")
            return None
        if not isinstance(message, _messages.GuiUpdateMessage):
            return message
        updates = message.updates if isinstance(message.updates, dict) else {"(not a mapping)": None}
        kept = {name: value for name, value in updates.items() if name in CLIENT_WRITABLE_PROPS}
        if report and len(kept) != len(updates):
            names = ",".join(sorted(_shown(name) for name in updates if name not in CLIENT_WRITABLE_PROPS))
            self._refuse(client_id, f"GuiUpdateMessage {{{names}}}", f"dropped (gui uuid {_shown(message.uuid)})")
        if "value" in kept and not self._fits(message.uuid, kept["value"]):
            if report:
                self._refuse(client_id, f"GuiUpdateMessage value {_shown(kept['value'])}",
                             f"dropped: not a value of that control (gui uuid {_shown(message.uuid)})")
            del kept["value"]
        if not kept:
            return None
        return _messages.GuiUpdateMessage(message.uuid, kept)

    def _fits(self, uuid: object, value: object) -> bool:
        """Whether ``value`` suits the GUI input ``uuid`` (server-wide or a client's); unknown uuids pass
        (viser ignores them)."""
        if self._server is None:
            return True
        apis = [self._server.gui, *(c.gui for c in self._server.get_clients().values())]
        for api in apis:
            handle = api._gui_input_handle_from_uuid.get(uuid)  # type: ignore[call-overload]
            if handle is not None:
                return value_fits(handle._impl.value, value)
        return True

    def _refuse(self, client_id: int, what: str, why: str) -> None:
        self._quota.warn(f"client {client_id}", "guard: client %s sent %s: %s", client_id, what, why)

    def wrap(self, dispatch: Dispatch, *, report: bool) -> Dispatch:
        """``dispatch`` behind the screen; ``report=False`` for the second, per-client dispatcher."""

        async def screened(client_id: Any, message: infra.Message) -> None:
            kept = self.screen(int(client_id), message, report=report)
            if kept is not None:
                await dispatch(client_id, kept)

        return screened

    def install(self, server: viser.ViserServer) -> None:
        """Screen ``server``'s dispatch and every connection's, and drop viser's upload handlers.

        viser hands each message to two dispatchers, the server's (server-wide
        GUI) and the connection's (the client's own GUI); both are screened,
        and only the first reports.
        """
        self._server = server
        screen_malformed()
        websock = server._websock_server
        websock._handle_incoming_message = self.wrap(  # type: ignore[method-assign, assignment]
            websock._handle_incoming_message, report=True
        )

        def screen_connection(connection: Any) -> None:
            connection._handle_incoming_message = self.wrap(connection._handle_incoming_message, report=False)

        websock.on_client_connect(screen_connection)
        for message_cls in REFUSED_MESSAGES:
            if message_cls in websock._incoming_handlers:
                websock.unregister_handler(message_cls)


# --- 12: a message viser cannot decode is one line -------------------------------------------


class Malformed:
    """A frame from a client that viser could not decode into a message; ``kind`` says what it was."""

    __slots__ = ("kind",)

    def __init__(self, kind: str) -> None:
        self.kind = kind


def malformed_kind(raw: object, exc: BaseException) -> str:
    """What was wrong with ``raw`` (one line, client strings quoted and cut short)."""
    if not isinstance(raw, bytes):
        return "a text frame"
    try:
        mapping = msgspec.msgpack.decode(raw)
    except msgspec.DecodeError:
        return f"{len(raw)} bytes that are not msgpack"
    if not isinstance(mapping, dict):
        return f"a msgpack {type(mapping).__name__}, not a message"
    if "type" not in mapping:
        return "a message without a type"
    name = mapping["type"]
    if not isinstance(name, str) or name not in _messages.Message._subclass_from_type_string():
        return f"a message of unknown type {_shown(name)}"
    return f"a {name} viser cannot read ({type(exc).__name__}: {_shown(exc)})"


def _decode(raw: object) -> infra.Message | Malformed:
    """viser's decoding of one frame, or :class:`Malformed` (viser's own reader asserts ``bytes``)."""
    try:
        if not isinstance(raw, bytes):
            raise TypeError("a text frame")
        return _messages.Message.deserialize(raw)
    except Exception as exc:  # whatever the client sent: KeyError, TypeError, AttributeError, DecodeError
        return Malformed(malformed_kind(raw, exc))


async def _screened_consumer(websocket: Any, handle_message: Callable[[Any], None],
                             message_class: type[infra.Message]) -> None:
    """viser's ``_message_consumer`` (viser/infra/_infra.py), its frames decoded by :func:`_decode`."""
    while True:
        handle_message(_decode(await websocket.recv()))


def screen_malformed() -> None:
    """Read every viser connection's frames with :func:`_screened_consumer` (idempotent).

    viser's own reader raises on the first frame it cannot decode; the exception ends the connection's
    handler, which websockets logs with a traceback, and closes that client with 1011. The reader is the
    module function ``viser.infra._infra._message_consumer``, looked up for each new connection, so this
    covers every server in the process; a :class:`Malformed` goes to the dispatchers like any message,
    and only :class:`MessageScreen` does anything with it.
    """
    _infra._message_consumer = _screened_consumer


class _Throttle:
    """One line per key and ``window_s``; the next line counts the ones left unsaid."""

    def __init__(self, window_s: float) -> None:
        self._window_s = window_s
        self._lock = threading.Lock()
        self._last: dict[Hashable, tuple[float, int]] = {}  # key -> (when said, unsaid since)
        self.lines = 0

    def say(self, client_id: int, kind: str) -> None:
        now = time.monotonic()
        with self._lock:
            if len(self._last) > 1024:  # one key per client ever seen: forget the quiet ones
                self._last = {k: w for k, w in self._last.items() if now - w[0] < self._window_s}
            said, unsaid = self._last.get(client_id, (-math.inf, 0))
            if now - said < self._window_s:
                self._last[client_id] = (said, unsaid + 1)
                return
            self._last[client_id] = (now, 0)
            self.lines += 1
        more = f" (and {unsaid} more since the last line)" if unsaid else ""
        log.warning("guard: client %s sent %s: dropped%s", client_id, kind, more)


# --- 4: who may connect ------------------------------------------------------------------------


def _netlocs(name: str, port: int) -> set[str]:
    name = name.lower()
    if ":" in name and not name.startswith("["):
        name = f"[{name}]"  # a bare IPv6 address
    return {f"{name}:{port}", name} if port == 80 else {f"{name}:{port}"}


class OriginPolicy:
    """Which ``Host`` and ``Origin`` headers the dashboard answers.

    Args:
        host: the address the server is bound to.
        port: the port it is bound to.
        allow_origins: further origins allowed to open the websocket (``--allow-origin``);
            each one's host is also accepted as a ``Host`` header.
    """

    def __init__(self, host: str, port: int, allow_origins: tuple[str, ...] = ()) -> None:
        own = set().union(*(_netlocs(name, port) for name in (*LOOPBACK_NAMES, host)))
        extra = {normalize_origin(origin) for origin in allow_origins}
        self.hosts = frozenset(own | {urllib.parse.urlsplit(origin).netloc for origin in extra})
        self.origins = frozenset({f"http://{netloc}" for netloc in own} | extra)

    def refusal(self, headers: Headers) -> str | None:
        """Why a request with these headers is refused, or ``None`` to serve it."""
        hosts = headers.get_all("Host")
        if len(hosts) != 1 or hosts[0].lower() not in self.hosts:
            return f"Host {', '.join(map(_shown, hosts)) or '(none)'} is not this dashboard"
        origins = headers.get_all("Origin")
        if not origins:
            return None  # not a browser: browsers always send Origin on a websocket handshake
        if len(origins) != 1 or origins[0].lower() not in self.origins:
            return f"Origin {', '.join(map(_shown, origins))} may not open the dashboard's websocket"
        return None


def _websockets_server(websock: Any) -> websockets.asyncio.server.Server:
    """The websockets ``Server`` viser started: a local of its server thread, found by its event loop."""
    loop = websock._background_event_loop
    for obj in gc.get_objects():
        if type(obj) is websockets.asyncio.server.Server and obj.loop is loop:
            return obj
    raise RuntimeError("viser's websockets server was not found")


def guard_handshakes(server: viser.ViserServer, policy: OriginPolicy) -> None:
    """Answer 403 to requests ``policy`` refuses, before viser serves a file or opens a websocket.

    Wraps the ``process_request`` of the websockets server instance (read for
    every new connection). The swap runs on the server's event loop, and any
    connection accepted before it is aborted, so none bypasses the check.
    """
    target = _websockets_server(server._websock_server)
    inner: Any = target.process_request
    quota = _Quota()

    def process_request(connection: Any, request: Request) -> Response | None:
        reason = policy.refusal(request.headers)
        if reason is not None:
            peer = (connection.remote_address or ("?",))[0]
            quota.warn(reason.split()[0], "guard: refused %s from %s: %s", _shown(request.path), peer, reason)
            return connection.respond(http.HTTPStatus.FORBIDDEN, f"Forbidden: {reason}.\n")
        return inner(connection, request) if inner is not None else None

    async def swap() -> None:
        target.process_request = process_request
        for connection in list(target.handlers):
            connection.transport.abort()

    asyncio.run_coroutine_threadsafe(swap(), target.loop).result(timeout=10.0)


# --- 11: a failed handshake is one line --------------------------------------------------------


class OneLineHandshakeErrors(logging.Filter):
    """Rewrites websockets' "opening handshake failed" traceback as one line naming the peer and cause."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.msg != "opening handshake failed" or not record.exc_info:
            return True
        exc = record.exc_info[1]
        cause = f" ({exc.__cause__})" if exc is not None and exc.__cause__ is not None else ""
        connection = getattr(record, "websocket", None)
        peer = getattr(connection, "remote_address", None)
        record.msg = "opening handshake failed from %s: %s%s"
        record.args = (peer[0] if peer else "?", exc, cause)
        record.exc_info = None
        record.exc_text = None
        return True


def one_line_handshake_errors() -> None:
    """Install :class:`OneLineHandshakeErrors` first on the ``websockets.server`` logger (idempotent).

    First, because viser adds a filter there that silently drops these records
    once it has served one HTTP request.
    """
    logger = logging.getLogger("websockets.server")
    if not any(isinstance(f, OneLineHandshakeErrors) for f in logger.filters):
        logger.filters.insert(0, OneLineHandshakeErrors())


# --- 3: one download in flight per client -------------------------------------------------------


class DownloadGate:
    """At most one file download in flight per client.

    A download is in flight from the moment it is asked for (while its
    content is built) until its last part has left the client's queue and
    fewer than ``busy_bytes`` remain unsent on its connection, counting the
    kernel's send queue (bytes the client has not acknowledged). A client
    that never reads therefore holds one download's worth of memory, not one
    per click; viser frees its queue when it leaves.

    Attributes:
        sent: downloads queued so far.
        refusals: requests refused because one was in flight.
    """

    def __init__(self, server: viser.ViserServer, *, busy_bytes: int = 1 << 20) -> None:
        self._websock = server._websock_server
        self._busy_bytes = busy_bytes
        self._lock = threading.Lock()
        self._building: set[int] = set()
        self.sent = 0
        self.refusals = 0

    def in_flight(self, client_id: int) -> bool:
        """Whether a download for ``client_id`` is being built, queued or still being written out."""
        if client_id in self._building:
            return True
        loop = self._websock._background_event_loop
        if loop is None:
            return False  # not started

        async def unsent() -> bool:  # on the loop: viser pops a window and writes it without yielding
            return self._unsent(client_id)

        if threading.current_thread() is self._websock._server_thread:
            return self._unsent(client_id)
        try:  # the usual case: from a thread-pool callback
            return asyncio.run_coroutine_threadsafe(unsent(), loop).result(timeout=5.0)
        except concurrent.futures.TimeoutError:
            return True  # a stalled loop sends nothing either

    def _unsent(self, client_id: int) -> bool:
        state = self._websock._client_state_from_id.get(client_id)
        if state is None:
            return False  # gone
        buffer = state.message_buffer
        with buffer.buffer_lock:
            if any(isinstance(m, DOWNLOAD_MESSAGES) for m in buffer.message_from_id.values()):
                return True
        transport = getattr(self._websock._live_connections.get(client_id), "transport", None)
        if transport is None:
            return False
        return transport.get_write_buffer_size() + _kernel_unsent(transport) > self._busy_bytes

    def send(self, client: viser.ClientHandle, filename: str, content: Callable[[], bytes]) -> bool:
        """Build ``content()`` and send it to ``client``, unless a download is in flight (then ``False``)."""
        client_id = client.client_id
        with self._lock:
            if self.in_flight(client_id):
                self.refusals += 1
                return False
            self._building.add(client_id)
        sent = False
        try:
            blob = content()
            if client_id in self._websock._client_state_from_id:  # still connected
                client.send_file_download(filename, blob)
                sent = True
        finally:
            with self._lock:
                self._building.discard(client_id)
                self.sent += sent
        return True


def _kernel_unsent(transport: Any) -> int:
    """Bytes in the socket's kernel send queue not yet acknowledged by the peer (Linux; else 0)."""
    sock = transport.get_extra_info("socket")
    if sock is None or _TIOCOUTQ is None:
        return 0
    try:
        return int(struct.unpack("i", fcntl.ioctl(sock.fileno(), _TIOCOUTQ, b"\0\0\0\0"))[0])
    except (OSError, ValueError):
        return 0
