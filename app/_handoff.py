"""Every push into viser from our threads wakes viser's event loop through the loop itself.

viser 1.1.1's ``AsyncMessageBuffer.push`` (docs/viser-notes.md, V24) appends the
message under a ``threading.Lock`` (thread-safe) and then calls
``self.message_event.set()`` in the pushing thread. ``asyncio.Event.set`` is not
thread-safe: it walks the event's deque of waiters and resolves their futures,
while the loop may be adding and removing waiters in that deque. Our display
thread, the panel's change worker and viser's own thread pool all push (scene
poses, plots, status text, notifications), and under load one such ``set()``
raised "deque mutated during iteration".

:func:`route_wakeups_through_loop` replaces the ``message_event`` of the
server's broadcast buffer, and of each client's buffer as the client connects
(before its producers run), with a :class:`LoopEvent`, whose ``set()`` called off
the loop is handed to the loop with ``call_soon_threadsafe``. The message itself
is still buffered at once, in the pushing thread, so the order of messages and
``server.atomic()`` groups are unchanged; only the wake-up moves to the loop
(which ``push`` also schedules itself, so none is lost).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading

import viser
from viser.infra import _async_message_buffer, _infra

HANDOFF_TIMEOUT_S = 10.0  # [s] how long make_server waits for the loop to swap the broadcast event


class LoopEvent(asyncio.Event):
    """An ``asyncio.Event`` whose ``set()`` is safe from any thread: off the loop, it goes through it.

    Args:
        loop: the event loop that waits on this event (viser's).
    """

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        super().__init__()
        self._home = loop

    def set(self) -> None:
        try:
            on_loop = asyncio.get_running_loop() is self._home
        except RuntimeError:  # no loop runs in this thread: one of ours, or viser's pool
            on_loop = False
        if on_loop:
            super().set()
            return
        # A closed loop (a push after stop()) has nothing waiting any more, as in viser's own push.
        with contextlib.suppress(RuntimeError):
            self._home.call_soon_threadsafe(super().set)


def _swap_event(buffer: _async_message_buffer.AsyncMessageBuffer, loop: asyncio.AbstractEventLoop) -> None:
    """Give ``buffer`` a LoopEvent; on the loop only, and wake whatever waited on the old event."""
    old = buffer.message_event
    if isinstance(old, LoopEvent):
        return
    buffer.message_event = LoopEvent(loop)
    if old.is_set():
        buffer.message_event.set()
    old.set()  # on the loop: a producer parked on the old event wakes and waits on the new one next


def route_wakeups_through_loop(server: viser.ViserServer) -> None:
    """Make every message buffer of ``server`` (broadcast and per client) wake its loop thread-safely."""
    websock = server._websock_server
    loop = websock._background_event_loop
    assert loop is not None, "the server is started by its constructor"

    def connected(connection: _infra.WebsockClientConnection) -> None:
        # Runs on the loop when a client connects, before its producers start and before our own
        # on_client_connect callbacks hand the client to any thread.
        _swap_event(connection._state.message_buffer, loop)

    websock.on_client_connect(connected)
    swapped = threading.Event()

    def swap_broadcast() -> None:
        _swap_event(websock._broadcast_buffer, loop)
        swapped.set()

    loop.call_soon_threadsafe(swap_broadcast)
    if not swapped.wait(HANDOFF_TIMEOUT_S):
        raise RuntimeError(f"viser's event loop did not answer within {HANDOFF_TIMEOUT_S:g} s")
