"""The dashboard's server side, driven by stand-in websocket clients.

Each test runs the real loop (``smrac.realtime.RealtimeLoop``) behind a real
viser server on a free port, and talks to it with
:class:`tests.support.dashboard.StandInClient`, which speaks viser's wire protocol. The
assertions poll the server-side effect with a timeout: viser runs callbacks
on its event loop and the loop applies commands at its next step boundary.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from app._gizmo import HAND_TAKEN_TITLE
from app._guard import LOG_LIMIT
from app._server import SHARE_REFUSED_BODY
from app.dashboard import Dashboard
from tests.support.dashboard import StandInClient, poll, running_dashboard

TIMEOUT = 15.0  # [s] generous: two cores shared with the loop, viser and pytest
F_TOL = 1e-9  # [N] float round-off on the saturated force norm


@pytest.fixture
def dash() -> Iterator[Dashboard]:
    with running_dashboard("drag") as dashboard:
        yield dashboard


@pytest.fixture
def connect(dash: Dashboard) -> Iterator[Any]:
    clients: list[StandInClient] = []

    def _connect() -> StandInClient:
        before = set(dash.server.get_clients())
        client = StandInClient(dash.port)
        client.register()
        poll(lambda: len(set(dash.server.get_clients()) - before) == 1, TIMEOUT)
        client.gizmo_owner(TIMEOUT)  # our gizmo exists
        clients.append(client)
        return client

    yield _connect
    for client in clients:
        client.close()


def client_id(client: StandInClient) -> int:
    return int(client.gizmo_owner())


def test_share_request_is_refused(dash: Dashboard, connect: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    import viser._viser

    tunnels: list[object] = []
    # Would viser's own handler still run, it would build one of these (and dial out).
    monkeypatch.setattr(viser._viser, "ViserTunnel", lambda *args, **kwargs: tunnels.append(args))
    client = connect()
    client.request_share_url()
    poll(lambda: dash.share_refusal.count == 1, TIMEOUT)
    assert dash.share_refusal.last_client_id == client_id(client)
    assert dash.server._share_tunnel is None
    poll(lambda: client.messages("ShareUrlUpdated"), TIMEOUT)
    assert all(m["share_url"] is None for m in client.messages("ShareUrlUpdated"))
    poll(lambda: any(n.get("body") == SHARE_REFUSED_BODY for n in client.notifications()), TIMEOUT)
    # No other path opens a tunnel either.
    assert dash.server.request_share_url() is None
    assert dash.server._share_tunnel is None
    assert tunnels == []


def test_drag_pulls_the_arm_along_plus_x(dash: Dashboard, connect: Any) -> None:
    client = connect()
    ee0 = dash.loop.snapshot().ee.copy()
    client.drag_start()
    client.drag_to(ee0[0] + 0.3, ee0[1])
    snap = poll(lambda: (s := dash.loop.snapshot()).force[0] > 0.5 and s.ee[0] > ee0[0] + 0.05 and s, TIMEOUT)
    assert snap.hand is not None
    np.testing.assert_allclose(snap.hand, (ee0[0] + 0.3, ee0[1]))
    assert abs(snap.force[1]) < abs(snap.force[0])
    assert dash.ownership.owner == client_id(client)


def test_release_zeroes_the_force_and_the_gizmo_follows_again(dash: Dashboard, connect: Any) -> None:
    client = connect()
    ee0 = dash.loop.snapshot().ee.copy()
    client.drag_start()
    client.drag_to(ee0[0] + 0.3, ee0[1])
    poll(lambda: dash.loop.snapshot().force[0] > 0.5, TIMEOUT)
    client.drag_end()
    snap = poll(lambda: (s := dash.loop.snapshot()).hand is None and s, TIMEOUT)
    assert dash.ownership.owner is None
    # The next published step has F_ext = 0 exactly (drag scenario, no hand).
    snap = poll(lambda: (s := dash.loop.snapshot()).t > snap.t + 0.01 and s, TIMEOUT)
    assert np.all(snap.force == 0.0)
    gizmo = dash.gizmos._gizmos[client_id(client)]
    poll(lambda: np.allclose(gizmo.position[:2], dash.loop.snapshot().ee, atol=0.02), TIMEOUT)


def test_disconnect_mid_drag_releases_the_force(dash: Dashboard, connect: Any) -> None:
    client = connect()
    ee0 = dash.loop.snapshot().ee.copy()
    client.drag_start()
    client.drag_to(ee0[0] + 0.3, ee0[1])
    poll(lambda: dash.loop.snapshot().force[0] > 0.5, TIMEOUT)
    client.close()
    snap = poll(lambda: (s := dash.loop.snapshot()).hand is None and s, TIMEOUT)
    snap = poll(lambda: (s := dash.loop.snapshot()).t > snap.t + 0.01 and s, TIMEOUT)
    assert np.all(snap.force == 0.0)
    assert dash.ownership.owner is None
    poll(lambda: not dash.gizmos._gizmos, TIMEOUT)  # nothing kept for a gone client


def test_force_saturates_at_f_max(dash: Dashboard, connect: Any) -> None:
    client = connect()
    f_max = dash.loop.snapshot().config.f_max
    client.drag_start()
    client.drag_to(1.6, 0.3)  # ~1.6 m away: k_s * 1.6 = 64 N before saturation
    snap = poll(lambda: (s := dash.loop.snapshot()).ee[0] > 0.2 and s, TIMEOUT)
    history = dash.loop.history(window_s=30.0, max_points=100000)
    magnitude = np.hypot(history["f_x"], history["f_y"])
    assert not np.isnan(magnitude).any()
    assert magnitude.max() == pytest.approx(f_max, abs=F_TOL)
    assert np.hypot(*snap.force) <= f_max + F_TOL


def test_two_clients_first_grabber_owns_the_hand(dash: Dashboard, connect: Any) -> None:
    first, second = connect(), connect()
    ee0 = dash.loop.snapshot().ee.copy()
    first.drag_start()
    first.drag_to(ee0[0] + 0.2, ee0[1])
    poll(lambda: dash.loop.snapshot().hand is not None, TIMEOUT)

    second.drag_start()
    second.drag_to(ee0[0] - 0.4, ee0[1] + 0.2)
    poll(lambda: any(n.get("title") == HAND_TAKEN_TITLE for n in second.notifications()), TIMEOUT)
    assert not any(n.get("title") == HAND_TAKEN_TITLE for n in first.notifications())
    assert dash.gizmos.refusals == 1
    second.drag_end()
    poll(lambda: not dash.ownership.is_dragging(client_id(second)), TIMEOUT)
    np.testing.assert_allclose(dash.loop.snapshot().hand, (ee0[0] + 0.2, ee0[1]))
    assert dash.ownership.owner == client_id(first)

    first.drag_end()
    poll(lambda: dash.loop.snapshot().hand is None, TIMEOUT)
    second.drag_start()
    second.drag_to(ee0[0] - 0.1, ee0[1])
    poll(lambda: dash.ownership.owner == client_id(second), TIMEOUT)
    snap = poll(lambda: (s := dash.loop.snapshot()).hand is not None and s, TIMEOUT)
    np.testing.assert_allclose(snap.hand, (ee0[0] - 0.1, ee0[1]))


def test_slider_change_reaches_the_loop(dash: Dashboard, connect: Any) -> None:
    client = connect()
    slider = dash.controls.sliders["gamma1"]
    client.set_gui_value(slider._impl.uuid, 300.0)
    poll(lambda: dash.loop.snapshot().config.gamma1 == 300.0, TIMEOUT)
    assert dash.controls.gui_settings.content == "✓ Γ1 = 300 applied."


def test_rejected_setting_is_shown_and_not_applied(dash: Dashboard, connect: Any) -> None:
    client = connect()
    slider = dash.controls.sliders["gamma1"]
    client.set_gui_value(slider._impl.uuid, -5.0)  # a page can send what its slider would not
    poll(lambda: dash.controls.rejections == 1, TIMEOUT)
    expected = "Γ1 = -5 not applied: gamma1 = -5.0: must be > 0 (Γ positive definite)"
    assert dash.controls.gui_settings.content == f"**⚠ {expected}**"
    poll(lambda: any(n.get("body") == expected for n in client.notifications()), TIMEOUT)
    poll(lambda: slider.value == 200.0, TIMEOUT)  # back on the value the loop uses
    assert dash.loop.snapshot().config.gamma1 == 200.0


def test_pause_resume_and_reset_buttons(dash: Dashboard, connect: Any) -> None:
    client = connect()
    pause = dash.controls.gui_pause._impl.uuid
    client.set_gui_value(pause, True)
    poll(lambda: dash.loop.snapshot().paused, TIMEOUT)
    poll(lambda: dash.controls.gui_pause.label == "Resume", TIMEOUT)
    t_paused = dash.loop.snapshot().t
    client.set_gui_value(pause, True)
    poll(lambda: dash.loop.snapshot().t > t_paused + 0.05, TIMEOUT)
    poll(lambda: dash.controls.gui_pause.label == "Pause", TIMEOUT)
    poll(lambda: dash.loop.snapshot().t > 0.5, TIMEOUT)
    client.set_gui_value(dash.controls.gui_reset._impl.uuid, True)
    poll(lambda: dash.loop.snapshot().t < 0.3, TIMEOUT)


def test_scenario_choice_reaches_the_loop(dash: Dashboard, connect: Any) -> None:
    client = connect()
    client.set_gui_value(dash.controls.gui_scenario._impl.uuid, "paper")
    poll(lambda: dash.loop.snapshot().scenario == "paper", TIMEOUT)
    poll(lambda: np.hypot(*dash.loop.snapshot().force) > 1.0, TIMEOUT)  # 7.5 N sinusoid, no hand


def test_loop_error_is_shown_and_reset_recovers(dash: Dashboard, connect: Any) -> None:
    import dataclasses

    from smrac.commands import SwapSystem

    client = connect()
    # The panel refuses every setting that would make the loop fail (test_app_limits.py), so
    # the failure is injected behind it: a compiled model whose arm loop diverges (K_p = 1e9).
    system = dash.loop.system
    dash.loop._commands.put(SwapSystem(dataclasses.replace(system, model=system.model._replace(kp=1e9))))
    poll(lambda: dash.gui_error.visible, TIMEOUT)
    error = dash.loop.snapshot().error
    assert error is not None and error in dash.gui_error.content
    assert "Press **Reset** to recover" in dash.gui_error.content
    poll(lambda: dash.controls.gui_pause.label == "Resume", TIMEOUT)
    assert dash.server.get_clients()  # the server is still up

    client.set_gui_value(dash.controls.sliders["kp"]._impl.uuid, 410.0)  # a valid setting rebuilds the model
    poll(lambda: dash.loop.snapshot().config.kp == 410.0, TIMEOUT)
    client.set_gui_value(dash.controls.gui_reset._impl.uuid, True)
    poll(lambda: not dash.gui_error.visible, TIMEOUT)
    poll(lambda: (s := dash.loop.snapshot()).error is None and not s.paused and s.t > 0.1, TIMEOUT)
    poll(lambda: dash.controls.gui_pause.label == "Pause", TIMEOUT)


def test_plots_stream_at_ten_hertz_or_more(dash: Dashboard, connect: Any) -> None:
    connect()  # to a page: with none open the display idles (IDLE_DISPLAY_HZ)
    poll(lambda: dash.plots.updates > 0, TIMEOUT)
    start, t0 = dash.plots.updates, time.monotonic()
    poll(lambda: dash.plots.updates >= start + 20, TIMEOUT)
    rate = 20 / (time.monotonic() - t0)
    assert rate >= 9.0  # 10 Hz nominal; a little slack for a loaded machine


def test_many_connections_leave_nothing_behind(dash: Dashboard) -> None:
    for _ in range(10):
        client = StandInClient(dash.port)
        client.register()
        client.gizmo_owner(TIMEOUT)
        client.drag_start()
        client.close()
    poll(lambda: not dash.server.get_clients(), TIMEOUT)
    poll(lambda: not dash.gizmos._gizmos, TIMEOUT)
    assert dash.ownership.owner is None
    assert dash.loop.snapshot().hand is None


def test_a_release_is_not_held_up_by_a_burst_of_slow_rebuilds() -> None:
    """The adversarial pass: φ dragged with certified selected rebuilt the certificate on viser's event
    loop (~0.3 s a value), and a hand that let go and left kept pushing for a minute. Now the burst goes
    to the panel's worker and coalesces; the release and the disconnect reach the loop at once."""
    from smrac.config import SimConfig

    burst = 40
    with running_dashboard("drag", SimConfig(controller="certified")) as dash:
        client = StandInClient(dash.port)
        client.register()
        poll(lambda: dash.server.get_clients(), TIMEOUT)
        client.gizmo_owner(TIMEOUT)
        ee0 = dash.loop.snapshot().ee.copy()
        client.drag_start()
        client.drag_to(ee0[0] + 0.3, ee0[1])
        poll(lambda: dash.loop.snapshot().force[0] > 0.5, TIMEOUT)
        slider = dash.controls.sliders["phi"]._impl.uuid
        for k in range(burst):
            client.set_gui_value(slider, 0.01 + 0.001 * k)
        client.drag_end()
        sent = time.monotonic()
        poll(lambda: dash.loop.snapshot().hand is None, TIMEOUT)
        released = time.monotonic() - sent
        assert dash.ownership.owner is None
        poll(lambda: dash.controls.changes.idle(0.0) and dash.controls.accepted["phi"] > 0.0489, 120.0)
        poll(lambda: dash.loop.snapshot().config.phi == dash.controls.accepted["phi"], TIMEOUT)
        assert dash.loop.snapshot().config.phi == pytest.approx(0.01 + 0.001 * (burst - 1))
        # every value went through the one worker, and values were skipped for a newer one: alone 4-8 of the 40
        # are applied (beside two CPU burners, 4), but 24 beside the whole suite, where the sends come slower than
        # the rebuilds; what the release needs is that the burst coalesces at all, and that it is not waited on
        assert dash.controls.changes.applied < burst
        assert dash.controls.changes.errors == 0
        # the same with a disconnect in place of the release
        client.drag_start()
        client.drag_to(ee0[0] - 0.3, ee0[1])
        poll(lambda: dash.loop.snapshot().hand is not None, TIMEOUT)
        for k in range(burst):
            client.set_gui_value(slider, 0.1 + 0.001 * k)
        client.close()
        sent = time.monotonic()
        poll(lambda: dash.loop.snapshot().hand is None, TIMEOUT)
        left = time.monotonic() - sent
        assert dash.ownership.owner is None
    # 40 builds on the event loop took 10+ s before the release got through; here neither the release
    # nor the disconnect waits for any of them (seconds of slack: two cores shared with loop and build)
    assert released < 3.0
    assert left < 3.0


def test_a_value_of_the_wrong_type_is_dropped_at_the_guard(dash: Dashboard, connect: Any,
                                                            caplog: pytest.LogCaptureFixture) -> None:
    """A page can send "abc" to a slider; viser's handler casts it with float() and raised, once per message
    ("Task exception was never retrieved"). The guard drops it with one quota'd log line instead."""
    client = connect()
    slider = dash.controls.sliders["gamma1"]
    with caplog.at_level(logging.WARNING):
        for bad in ("abc", [1, 2], None, True, float("nan")):
            client.set_gui_value(slider._impl.uuid, bad)
        client.set_gui_value(dash.controls.gui_scenario._impl.uuid, 3)
        client.set_gui_value(slider._impl.uuid, 300.0)  # and the control still works
        poll(lambda: dash.loop.snapshot().config.gamma1 == 300.0, TIMEOUT)
    refused = [r.getMessage() for r in caplog.records if "not a value of that control" in r.getMessage()]
    assert len(refused) == LOG_LIMIT  # six refusals, the guard's quota of log lines, and a line that says so
    assert any("are not logged" in r.getMessage() for r in caplog.records)
    assert dash.controls.gui_scenario.value == "drag"
    assert not [r for r in caplog.records if r.exc_info or "never retrieved" in r.getMessage()]
    assert dash.controls.changes.errors == 0


def test_a_refused_scenario_puts_the_dropdown_back(dash: Dashboard, connect: Any) -> None:
    client = connect()
    client.set_gui_value(dash.controls.gui_scenario._impl.uuid, "evil")
    poll(lambda: dash.controls.rejections == 1, TIMEOUT)
    poll(lambda: dash.controls.gui_scenario.value == "drag", TIMEOUT)
    assert dash.loop.snapshot().scenario == "drag"
    assert "Scenario not applied" in dash.controls.gui_settings.content


def test_the_page_answers_while_a_first_run_compiles(monkeypatch: pytest.MonkeyPatch) -> None:
    """`smrac dashboard` on a cold cache printed nothing for 73-219 s: the loop compiled before the server
    started. With warm=False (what serve() uses) the server answers first and the page says it compiles; a
    warm-up made 6 s slow here stands for the compile."""
    import urllib.request

    from smrac.config import SimConfig
    from smrac.realtime import RealtimeLoop
    from tests.support.dashboard import free_port

    real = RealtimeLoop._warm_up

    def slow(self: RealtimeLoop) -> None:
        self.from_cache = False  # as numba says on a cold cache, before it compiles
        time.sleep(6.0)
        real(self)

    monkeypatch.setattr(RealtimeLoop, "_warm_up", slow)
    started = time.monotonic()
    loop = RealtimeLoop(SimConfig(), scenario="paper", warm=False)
    dashboard = Dashboard(loop, port=free_port())
    try:
        loop.start()
        dashboard.start()
        with urllib.request.urlopen(f"http://127.0.0.1:{dashboard.port}/", timeout=TIMEOUT) as page:
            assert page.status == 200
        answered = time.monotonic() - started
        assert loop.compiling.is_set()  # the page answered before the loop could run
        assert answered < 6.0
        poll(lambda: "Compiling the controller" in dashboard.gui_error.content and dashboard.gui_error.visible,
             TIMEOUT)
        assert loop.snapshot().t == 0.0
        poll(lambda: not loop.compiling.is_set(), 600.0)  # a cold cache on a busy machine: minutes
        poll(lambda: loop.snapshot().t > 0.1, TIMEOUT)
        poll(lambda: not dashboard.gui_error.visible, TIMEOUT)
        assert loop.compile_seconds is not None and loop.compile_seconds >= 6.0
    finally:
        dashboard.stop()
        loop.stop()


def test_with_no_page_open_the_display_idles_and_a_page_wakes_it(dash: Dashboard, connect: Any) -> None:
    """No client: the scene is drawn at IDLE_DISPLAY_HZ (2 Hz), not 30. One connects: DISPLAY_HZ at once."""
    from app.dashboard import DISPLAY_HZ, IDLE_DISPLAY_HZ

    time.sleep(0.5)  # past the first frames
    before, start = dash.frames, time.monotonic()
    time.sleep(2.0)
    idle = (dash.frames - before) / (time.monotonic() - start)
    assert idle <= 1.5 * IDLE_DISPLAY_HZ, f"{idle:.1f} frames/s with no page open"
    connect()
    before, start = dash.frames, time.monotonic()
    time.sleep(1.0)
    watched = (dash.frames - before) / (time.monotonic() - start)
    assert watched >= 0.3 * DISPLAY_HZ, f"{watched:.1f} frames/s with a page open"  # 9: three times idle
