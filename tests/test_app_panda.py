"""The served Panda dashboard, driven by a stand-in websocket client (tests/support/dashboard.py): its
gizmo moves in z, a drag along z lifts the end-effector, and release or disconnect stop the push at once,
as they do for the two-link arm (issue 14, section 6). A real browser does the same in
``tests/test_browser_e2e.py``."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from app._gizmo import GIZMO_NAME
from app._robot import ArmVisual
from app.dashboard import Dashboard
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.robot.catalog import resolve_arm
from tests.support.dashboard import StandInClient, poll, running_dashboard

try:
    PANDA = resolve_arm("panda")
except ConfigError:  # pragma: no cover - the robots extra is not installed
    pytest.skip("example-robot-data is not installed", allow_module_level=True)

EFFECT_TIMEOUT = 30.0  # [s] for a server-side effect of a client's message (a loaded 2-core machine)
LIFT = 0.1  # [m] the hand is put this far above the end-effector
MIN_RISE = 0.02  # [m] of end-effector travel in z that counts as "followed"


@pytest.fixture(scope="module")
def dash() -> Iterator[Dashboard]:
    with running_dashboard("drag", SimConfig(arm="panda", x_d=PANDA.x_d, limit=PANDA.limit)) as dashboard:
        yield dashboard


def _gizmo_messages(client: StandInClient) -> list[dict[str, object]]:
    return [m for m in client.messages("TransformControlsMessage") if m.get("name") == GIZMO_NAME]


def _meshes(client: StandInClient) -> list[dict[str, object]]:
    return [m for m in client.received if m.get("type") in ("MeshMessage", "GlbMessage", "SkinnedMeshMessage")]


def test_the_panda_is_drawn_with_its_meshes_and_a_cube(dash: Dashboard) -> None:
    assert isinstance(dash.scene.arm, ArmVisual) and dash.scene.arm.geometry == "visual"
    assert dash.n_axes == 3 and dash.scene.n_axes == 3
    client = StandInClient(dash.port)
    try:
        client.register()
        poll(lambda: _gizmo_messages(client), EFFECT_TIMEOUT)
        props = _gizmo_messages(client)[-1]["props"]
        assert props["active_axes"] == (True, True, True) or list(props["active_axes"]) == [True, True, True]
        # the Panda's link meshes, not primitives: they may arrive after the gizmo (a fresh clone's suite at load 10
        # once saw none yet when the gizmo came)
        poll(lambda: len(_meshes(client)) >= 10, EFFECT_TIMEOUT)
    finally:
        client.close()


def test_a_drag_along_z_lifts_the_end_effector_and_release_stops_the_push(dash: Dashboard) -> None:
    loop = dash.loop
    client = StandInClient(dash.port)
    try:
        client.register()
        poll(lambda: loop.snapshot().hand is None, EFFECT_TIMEOUT)
        ee0 = loop.snapshot().ee.copy()
        client.drag_start()
        client.drag_to(float(ee0[0]), float(ee0[1]), float(ee0[2]) + LIFT)
        snap = poll(lambda: (s := loop.snapshot()).ee[2] > ee0[2] + MIN_RISE and s, EFFECT_TIMEOUT)
        assert snap.hand is not None and snap.hand[2] == pytest.approx(ee0[2] + LIFT)
        assert snap.force[2] > 0.0
        assert abs(snap.ee[0] - ee0[0]) < MIN_RISE and abs(snap.ee[1] - ee0[1]) < MIN_RISE  # z only
        client.drag_end()
        snap = poll(lambda: (s := loop.snapshot()).hand is None and s, EFFECT_TIMEOUT)
        poll(lambda: not np.any(loop.snapshot().force), EFFECT_TIMEOUT)  # no spring, no force
    finally:
        client.close()


def test_a_disconnect_mid_drag_stops_the_push(dash: Dashboard) -> None:
    loop = dash.loop
    client = StandInClient(dash.port)
    client.register()
    ee0 = loop.snapshot().ee.copy()
    client.drag_start()
    client.drag_to(float(ee0[0]), float(ee0[1]), float(ee0[2]) + LIFT)
    poll(lambda: loop.snapshot().hand is not None, EFFECT_TIMEOUT)
    client.close()  # no drag end: the disconnect must release the hand
    poll(lambda: loop.snapshot().hand is None and dash.ownership.owner is None, EFFECT_TIMEOUT)


def test_the_panda_loop_holds_real_time_behind_the_page(dash: Dashboard) -> None:
    client = StandInClient(dash.port)  # a page open: the display draws at DISPLAY_HZ, not the idle rate
    try:
        client.register()
        poll(lambda: dash.server.get_clients(), EFFECT_TIMEOUT)
        start = dash.frames
        poll(lambda: dash.frames > start + 30, EFFECT_TIMEOUT)
        assert dash.display_errors == 0
        snap = dash.loop.snapshot()
        assert snap.error is None and not snap.behind
    finally:
        client.close()
