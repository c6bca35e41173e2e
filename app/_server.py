"""The viser server: bound to loopback by default, and never shared.

Two facts about viser 1.1.1 (docs/viser-notes.md) shape this file:

- ``ViserServer()`` defaults to ``host="0.0.0.0"`` with no authentication;
  we always pass the host explicitly, loopback unless the user asks.
- A client can send ``ShareUrlRequest`` and the server then opens a public
  tunnel, even when the share button is hidden. We unregister viser's handler
  for that message, answer with "no share URL", and tell the client why.

The other guards at the boundary (which GUI properties a client may set, no
uploads, the Host/Origin check, one-line handshake errors) are in ``_guard.py``; the thread-safe
wake-up of viser's loop on every push from our threads is in ``_handoff.py``.
"""

from __future__ import annotations

import threading

import viser
from viser import _messages

from app._guard import MessageScreen, OriginPolicy, guard_handshakes, one_line_handshake_errors
from app._handoff import route_wakeups_through_loop
from smrac.faces import normalize_origin

LOOPBACK_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})

SHARE_REFUSED_BODY = (
    "This dashboard never opens a public share link: anyone holding it could "
    "move the arm. Forward the port yourself if you need remote access."
)


def is_loopback(host: str) -> bool:
    """Whether ``host`` only accepts connections from this machine."""
    return host in LOOPBACK_HOSTS or host.startswith("127.")


def exposure_warning(host: str) -> str | None:
    """The warning to print when serving beyond loopback, else ``None``."""
    if is_loopback(host):
        return None
    return (
        f"warning: serving on {host}: anyone who can reach this machine on "
        "that network can open the dashboard and move the arm "
        "(there is no authentication). Browsers are let in only at the bound address or with "
        "--allow-origin http://ADDRESS:PORT for another address of this machine."
    )


class ShareRefusal:
    """Counts and answers refused share-tunnel requests.

    Attributes:
        count: refused requests so far.
        last_client_id: the client that asked last, or ``None``.
    """

    def __init__(self, server: viser.ViserServer) -> None:
        self._server = server
        self._lock = threading.Lock()
        self.count = 0
        self.last_client_id: int | None = None

    def __call__(self, client_id: int, message: _messages.ShareUrlRequest) -> None:
        # Runs inline on viser's event loop: queue messages only, never block.
        with self._lock:
            self.count += 1
            self.last_client_id = client_id
        client = self._server.get_clients().get(client_id)
        if client is None:
            return
        # Clears the client's "connecting" state: there is no URL.
        client._websock_connection.queue_message(_messages.ShareUrlUpdated(None))
        client.add_notification(
            "Share link refused",
            SHARE_REFUSED_BODY,
            color="red",
            auto_close_seconds=8.0,
        )


def _no_share_url(*args: object, **kwargs: object) -> None:
    """Stand-in for ``ViserServer.request_share_url``: never opens a tunnel."""
    return None


def refuse_share_requests(server: viser.ViserServer) -> ShareRefusal:
    """Make ``server`` refuse every share-tunnel request.

    Replaces viser's ``ShareUrlRequest`` handler (which opens a tunnel to
    share.viser.studio) with a :class:`ShareRefusal`, and shadows
    ``request_share_url`` on the instance so no other path can open one.
    """
    websock = server._websock_server
    websock.unregister_handler(_messages.ShareUrlRequest)
    refusal = ShareRefusal(server)
    websock.register_handler(_messages.ShareUrlRequest, refusal)
    server.request_share_url = _no_share_url  # type: ignore[method-assign]
    return refusal


def make_server(
    host: str, port: int, *, label: str = "SMRAC dashboard", allow_origins: tuple[str, ...] = ()
) -> tuple[viser.ViserServer, ShareRefusal]:
    """Start a viser server on ``host:port`` that refuses share requests.

    Only the dashboard's own origin (``http://<loopback name or host>:<port>``)
    and ``allow_origins`` (``--allow-origin``) may open its websocket; a bad
    origin raises ``ValueError`` before anything starts. A busy port makes
    viser move to the next free one: read ``server.get_port()`` for the real port.
    """
    allow_origins = tuple(normalize_origin(origin) for origin in allow_origins)
    one_line_handshake_errors()  # before the server listens
    server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
    route_wakeups_through_loop(server)  # before any of our threads pushes (app/_handoff.py)
    MessageScreen().install(server)
    guard_handshakes(server, OriginPolicy(host, server.get_port(), allow_origins))
    refusal = refuse_share_requests(server)
    server.gui.configure_theme(control_width="large", show_share_button=False)
    # Docked, so the panel never covers the arm or the gizmo.
    server.gui.main_panel.dock_right()
    return server, refusal
