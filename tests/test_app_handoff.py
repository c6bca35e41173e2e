"""Messages pushed into viser from our own threads reach the clients safely, under load.

viser 1.1.1's ``AsyncMessageBuffer.push`` calls ``asyncio.Event.set()`` in the
pushing thread (docs/viser-notes.md, V24). From any thread but viser's event
loop that walks the event's waiters while the loop may change them: under load
it once raised "deque mutated during iteration". ``app._handoff`` makes every
buffer's event forward a foreign ``set()`` to the loop with
``call_soon_threadsafe``.

The race itself is rare, so the tests run viser's loop in asyncio's debug mode,
where any non-thread-safe call into the loop from another thread raises
``RuntimeError`` at once instead of sometimes corrupting it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from app.dashboard import Dashboard
from tests.support.dashboard import StandInClient, poll, running_dashboard

TIMEOUT = 20.0  # [s] two shared cores, eight pushing threads, the loop and viser
PUSHERS = 8  # threads pushing at once, besides the dashboard's own display and panel threads
HAMMER_S = 3.0  # [s] how long they push while clients come and go
CLIENTS = 12  # connections opened and closed meanwhile
PHI = "phi"
PHI_VALUES = (0.3, 0.35)  # two valid switching fractions: each submit is a real rebuild and a status push


@pytest.fixture
def dash() -> Iterator[Dashboard]:
    with running_dashboard("drag") as dashboard:
        yield dashboard


def debug_loop(dash: Dashboard) -> list[dict[str, Any]]:
    """Put viser's loop in asyncio's debug mode; return the list its unhandled errors land in."""
    loop = dash.server._websock_server._background_event_loop
    assert loop is not None
    errors: list[dict[str, Any]] = []
    loop.set_exception_handler(lambda _loop, context: errors.append(context))
    loop.set_debug(True)
    loop.slow_callback_duration = 10.0  # debug mode's slow-callback warnings are not what we look for
    return errors


def test_a_push_from_another_thread_reaches_an_idle_client(dash: Dashboard) -> None:
    """An idle client's producers wait on the buffers' events; a push from our thread must wake them
    through the loop (before the fix: RuntimeError 'Non-thread-safe operation' in the pushing thread)."""
    loop_errors = debug_loop(dash)
    client = StandInClient(dash.port)
    try:
        client.register()
        client.gizmo_owner(TIMEOUT)
        time.sleep(0.3)  # let its producers park on the events
        raised: list[BaseException] = []

        def push() -> None:
            try:
                dash.server.scene.add_label("/handoff_probe", "probe")  # the broadcast buffer
                for connected in dash.server.get_clients().values():  # and each client's own
                    connected.add_notification("probe", "from another thread", auto_close_seconds=1.0)
            except BaseException as error:
                raised.append(error)

        pusher = threading.Thread(target=push)
        pusher.start()
        pusher.join(TIMEOUT)
        assert raised == []
        poll(lambda: any(m.get("name") == "/handoff_probe" for m in client.messages("LabelMessage")), TIMEOUT)
        poll(lambda: any(n.get("title") == "probe" for n in client.notifications()), TIMEOUT)
    finally:
        client.close()
    assert loop_errors == []
    assert dash.display_errors == 0


def test_many_threads_push_while_clients_connect(dash: Dashboard) -> None:
    """Eight threads push scene, GUI and per-client messages for 3 s while twelve clients connect,
    drag and leave, beside the display thread at 30 Hz and a panel change a push: nothing raises,
    on any thread or on the loop, and the last push still reaches a client that stayed."""
    loop_errors = debug_loop(dash)
    stop = threading.Event()
    raised: list[BaseException] = []
    pushes = [0] * PUSHERS
    readout = dash.server.gui.add_markdown("")

    def pusher(index: int) -> None:
        try:
            while not stop.is_set():
                n = pushes[index]
                with dash.server.atomic():
                    dash.server.scene.add_label(f"/load/{index}", f"{n}")
                    readout.content = f"{index}: {n}"
                for connected in list(dash.server.get_clients().values()):
                    connected.scene.add_frame(f"/load_client/{index}", show_axes=False, position=(0.0, 0.0, 0.001 * n))
                dash.controls.changes.submit(PHI, (PHI_VALUES[n % 2], None))  # the panel's worker pushes too
                pushes[index] = n + 1
        except BaseException as error:
            raised.append(error)

    threads = [threading.Thread(target=pusher, args=(i,)) for i in range(PUSHERS)]
    stayed = StandInClient(dash.port)
    try:
        stayed.register()
        stayed.gizmo_owner(TIMEOUT)
        for thread in threads:
            thread.start()
        deadline = time.monotonic() + HAMMER_S
        opened = 0
        while time.monotonic() < deadline or opened < CLIENTS:
            client = StandInClient(dash.port)
            client.register()
            client.gizmo_owner(TIMEOUT)
            client.drag_start()
            client.drag_to(0.2, 0.5)
            client.close()
            opened += 1
        stop.set()
        for thread in threads:
            thread.join(TIMEOUT)
        assert raised == []
        assert min(pushes) > 0
        last = pushes[0] - 1
        poll(lambda: any(m.get("name") == "/load/0" and m.get("props", {}).get("text") == f"{last}"
                         for m in stayed.messages("LabelMessage")), TIMEOUT)
    finally:
        stop.set()
        stayed.close()
    assert loop_errors == []
    assert dash.display_errors == 0
    assert dash.controls.changes.errors == 0
