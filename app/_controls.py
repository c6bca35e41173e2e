"""The control panel: live parameter sliders, run buttons, scenario and controller choice.

Every change goes to the loop through ``RealtimeLoop.set_params``,
``set_controller`` or ``set_scenario`` (validated and built, then applied at the
next step boundary). Building a system can take a few hundred milliseconds (the
certified controller re-derives its certificate), so none of it runs on viser's
event loop, where it would hold up every client's messages, a drag's end and a
disconnect included: the callbacks hand each change to :class:`ChangeWorker`, one
thread that applies the latest value of each control in turn, so a slider dragged
through a hundred values costs two builds, not a hundred.
A change the library rejects, for example one that breaks the CQLF condition
or a reference model's stability, or a controller that cannot run here
(certified with F_max/K2 > L), raises ``ConfigError``; the panel then shows
the message, tells the client that moved the control, and puts the control
back on the value the loop still uses.
"""

from __future__ import annotations

import dataclasses
import io
import math
import threading
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import viser

from app._guard import DownloadGate
from smrac.controllers import CONTROLLER_NAMES, CONTROLLERS
from smrac.csv_log import write_csv
from smrac.errors import ConfigError
from smrac.realtime import SCENARIOS


@dataclasses.dataclass(frozen=True)
class SliderSpec:
    """One live parameter: config field, label, range and hint."""

    field: str
    label: str
    min: float
    max: float
    step: float
    hint: str


SLIDERS: tuple[SliderSpec, ...] = (
    SliderSpec("gamma1", "Γ1", 10.0, 5000.0, 10.0, "Adaptation gain in the compliant region Ω1 (Γ1 = γ1·I)."),
    SliderSpec("gamma2", "Γ2", 50.0, 20000.0, 50.0, "Adaptation gain in the stiff region Ω2 (Γ2 = γ2·I)."),
    SliderSpec("phi", "φ", 0.0, 0.49, 0.001, "Switching margin: Ω1 while |Δ_m1| ≤ (1−φ)L."),
    SliderSpec("limit", "L [m]", 0.1, 1.5, 0.01, "Safety limit L around x_d, per axis."),
    SliderSpec("spring_k", "k_s [N/m]", 0.0, 200.0, 1.0, "Hand spring stiffness: F = sat(k_s (p_hand − x) − d_s ẋ)."),
    SliderSpec("spring_d", "d_s [N·s/m]", 0.0, 20.0, 0.1, "Hand spring damping."),
    SliderSpec("kp", "K_p", 10.0, 2000.0, 10.0, "Arm tracking stiffness (feedback linearization)."),
    SliderSpec("kd", "K_d", 1.0, 200.0, 1.0, "Arm tracking damping."),
    SliderSpec("payload", "payload [kg]", 0.0, 2.0, 0.05,
               "An unknown point mass at the end-effector: the plant changes, the controller's model does not."),
    SliderSpec("sensor_noise", "sensor σ [N]", 0.0, 3.0, 0.05,
               "White noise on the force the controller measures (seeded); the plant feels the true force."),
)
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Adaptation and switching", ("gamma1", "gamma2", "phi", "limit")),
    ("Hand spring", ("spring_k", "spring_d")),
    ("Arm controller", ("kp", "kd")),
    ("Plant and sensor (unknown to the controller)", ("payload", "sensor_noise")),
)


CONTROLLER_HINT = " · ".join(f"{name}: {what}" for name, what in CONTROLLERS.items())

EXPORT_WINDOW_S = 30.0  # [s] of log in the download (the loop's ring keeps 30 s)
EXPORT_NAME = "smrac-last-30s.csv"
EXPORT_BUSY_TITLE = "Download already on its way"
EXPORT_BUSY_BODY = "The previous CSV is still being sent to this page; try again once it has arrived."


def export_csv(loop: Any) -> bytes:
    """The loop's last EXPORT_WINDOW_S seconds as CSV bytes, the ``smrac run`` schema of the loop's arm."""
    buffer = io.StringIO()
    write_csv(buffer, loop.recent_log(EXPORT_WINDOW_S), layout=loop.system.layout)
    return buffer.getvalue().encode("ascii")


class LoopCommands(Protocol):
    """The part of ``smrac.realtime.RealtimeLoop`` the panel commands."""

    def set_params(self, **changes: float) -> None: ...
    def check_params(self, **changes: float) -> None: ...
    def set_scenario(self, name: str) -> None: ...
    def set_controller(self, name: str) -> object: ...
    def pause(self) -> None: ...
    def resume(self) -> None: ...
    def reset(self) -> None: ...


class ChangeWorker:
    """Applies the panel's changes on one background thread, the latest value of each control.

    ``submit(key, value)`` replaces any value of ``key`` still waiting, so a burst
    of slider positions coalesces to the last one; keys are applied in the order
    their latest value arrived. ``apply(key, value)`` runs on the worker thread and
    must catch what it expects: anything else is counted in ``errors`` and the
    worker goes on.
    """

    def __init__(self, apply: Callable[[str, Any], None]) -> None:
        self._apply = apply
        self._pending: dict[str, Any] = {}
        self._busy = False
        self._closed = False
        self._cv = threading.Condition()
        self.applied = 0
        """Changes applied so far (for tests: fewer than submitted when they coalesced)."""
        self.errors = 0
        self._thread = threading.Thread(target=self._run, name="smrac-panel-changes", daemon=True)
        self._thread.start()

    def submit(self, key: str, value: Any) -> None:
        with self._cv:
            self._pending.pop(key, None)  # to the end: the newest value of a key goes last
            self._pending[key] = value
            self._cv.notify()

    def idle(self, timeout: float) -> bool:
        """Wait until nothing is pending or being applied; False on timeout."""
        with self._cv:
            return self._cv.wait_for(lambda: not self._pending and not self._busy, timeout)

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._pending.clear()
            self._cv.notify_all()

    def _run(self) -> None:
        while True:
            with self._cv:
                self._busy = False
                self._cv.notify_all()
                self._cv.wait_for(lambda: self._pending or self._closed)
                if self._closed:
                    return
                key = next(iter(self._pending))
                value = self._pending.pop(key)
                self._busy = True
            try:
                self._apply(key, value)
            except Exception:  # a bug, not a user error: keep the panel alive, count it
                self.errors += 1
            self.applied += 1


class ControlPanel:
    """Builds the controls and routes them to the loop.

    Args:
        server: the viser server.
        loop: the running loop.
        config: the loop's initial ``SimConfig`` (slider start values).
        scenario: the loop's initial scenario.
    """

    def __init__(
        self, server: viser.ViserServer, loop: LoopCommands, config: Any, scenario: str
    ) -> None:
        gui = server.gui
        self._loop = loop
        self._lock = threading.Lock()
        self._paused = False
        self.accepted: dict[str, float] = {s.field: float(getattr(config, s.field)) for s in SLIDERS}
        """The value of each slider's field that the loop accepted last."""
        self.accepted_controller: str = str(config.controller)
        """The controller the loop accepted last."""
        self.accepted_scenario: str = scenario if scenario in SCENARIOS else "drag"
        """The scenario the loop accepted last."""
        self._specs = {s.field: s for s in SLIDERS}
        self.changes = ChangeWorker(self._apply)
        """Where every change is built and applied, off viser's event loop."""
        self.rejections = 0
        """Changes refused with ConfigError (for tests)."""
        self.export_gate = DownloadGate(server)
        """One CSV export in flight per client: each is ~16 MB queued for that client."""

        with gui.add_folder("Run"):
            self.gui_pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.gui_reset = gui.add_button(
                "Reset", icon=viser.Icon.REFRESH, hint="Back to the initial state; also recovers from a loop error."
            )
            self.gui_export = gui.add_button(
                "Download last 30 s (CSV)", icon=viser.Icon.DOWNLOAD,
                hint="Every physics step of the last 30 s, in the smrac run CSV schema.",
            )
            self.gui_scenario = gui.add_dropdown(
                "Scenario",
                SCENARIOS,
                initial_value=self.accepted_scenario,
                hint="drag: force from the hand only · paper: the paper's 7.5 N sinusoid · off: no force",
            )
            self.gui_controller = gui.add_dropdown(
                "Controller", CONTROLLER_NAMES, initial_value=self.accepted_controller, hint=CONTROLLER_HINT
            )
        self.gui_settings = gui.add_markdown("All settings applied.")
        self.sliders: dict[str, viser.GuiSliderHandle[float]] = {}
        for title, fields in GROUPS:
            with gui.add_folder(title):
                for field in fields:
                    self.sliders[field] = self._add_slider(gui, self._specs[field])

        @self.gui_pause.on_click
        async def _(event: viser.GuiEvent) -> None:
            if self._paused:
                loop.resume()
            else:
                loop.pause()

        @self.gui_reset.on_click
        async def _(event: viser.GuiEvent) -> None:
            loop.reset()

        @self.gui_export.on_click
        def _(event: viser.GuiEvent) -> None:  # plain def: formatting 30 000 rows takes ~0.3 s
            client = event.client
            if client is not None and not self.export_gate.send(client, EXPORT_NAME, lambda: export_csv(loop)):
                client.add_notification(EXPORT_BUSY_TITLE, EXPORT_BUSY_BODY, color="yellow", auto_close_seconds=5.0)

        @self.gui_scenario.on_update
        async def _(event: viser.GuiEvent) -> None:
            self.changes.submit("scenario", (self.gui_scenario.value, event.client))

        @self.gui_controller.on_update
        async def _(event: viser.GuiEvent) -> None:
            self.changes.submit("controller", (self.gui_controller.value, event.client))

    def _add_slider(self, gui: viser.GuiApi, spec: SliderSpec) -> viser.GuiSliderHandle[float]:
        start = self.accepted[spec.field]
        slider = gui.add_slider(
            spec.label,
            min=min(spec.min, start),
            max=max(spec.max, start),
            step=spec.step,
            initial_value=start,
            hint=spec.hint,
        )

        # async and queue-only: the value is read here, in message order, and the build runs on
        # the worker (a plain def would run in viser's pool, where an older position could land last).
        @slider.on_update
        async def _(event: viser.GuiEvent) -> None:
            self.changes.submit(spec.field, (slider.value, event.client))

        return slider

    def _apply(self, key: str, change: tuple[object, viser.ClientHandle | None]) -> None:
        """Apply one change on the worker thread (ChangeWorker)."""
        value, client = change
        if key == "scenario":
            self._choose_scenario(value, client)
        elif key == "controller":
            self._choose_controller(value, client)
        else:
            self._set_param(self._specs[key], value, client)

    def _set_param(self, spec: SliderSpec, raw: object, client: viser.ClientHandle | None) -> None:
        slider = self.sliders[spec.field]
        with self._lock:
            try:
                # A page can send anything: a number of the wrong kind is refused before float() sees it.
                if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                    raise ConfigError(spec.field, raw, "must be a number")
                value = float(raw)
                if value == self.accepted[spec.field]:
                    return  # our own revert, or no change
                # A page can send any number; the server holds the control's own range.
                self._check_range(spec, slider, value)
                self._loop.set_params(**{spec.field: value})
            except ConfigError as err:
                self.rejections += 1
                shown = f"{raw:g}" if isinstance(raw, float) else repr(raw)
                message = f"{spec.label} = {shown} not applied: {err}"
                revert = self.accepted[spec.field]
            else:
                self.accepted[spec.field] = value
                self.gui_settings.content = f"✓ {spec.label} = {value:g} applied."
                return
        self._reject(spec.label, message, client)
        # Re-enters the slider's callback, which queues the accepted value: a no-change. (The ignore:
        # viser's props class hides the value setter from mypy.)
        slider.value = revert  # type: ignore[misc]

    def _choose_scenario(self, name: object, client: viser.ClientHandle | None) -> None:
        """Switch the loop's force source; a refusal is shown and the dropdown put back."""
        self._choose("scenario", "Scenario", SCENARIOS, self._loop.set_scenario, self.gui_scenario, name, client)

    def _choose_controller(self, name: object, client: viser.ClientHandle | None) -> None:
        """Switch the loop to ``name``; a refusal is shown and the dropdown put back."""
        self._choose("controller", "Controller", CONTROLLER_NAMES, self._loop.set_controller, self.gui_controller,
                     name, client)

    def _choose(self, field: str, label: str, options: Sequence[str], apply: Callable[[str], object],
                dropdown: Any, name: object, client: viser.ClientHandle | None) -> None:
        """One dropdown's change: applied, or refused with the reason shown and the dropdown put back."""
        accepted = f"accepted_{field}"
        with self._lock:
            if name == getattr(self, accepted):
                return  # our own revert, or no change
            try:
                if name not in options:  # a page can send what its dropdown does not offer
                    raise ConfigError(field, name, f"must be one of {', '.join(options)}")
                apply(str(name))
            except ConfigError as err:
                self.rejections += 1
                message = f"{label} not applied: {err}"  # err names the value, cut short
            else:
                setattr(self, accepted, str(name))
                self.gui_settings.content = f"✓ {label} {name} applied."
                return
        self._reject(label, message, client)
        # Re-enters the dropdown's callback, which queues a no-change.
        dropdown.value = getattr(self, accepted)

    def _check_range(self, spec: SliderSpec, slider: viser.GuiSliderHandle[float], value: float) -> None:
        """ConfigError unless ``value`` is finite and within the slider's range.

        The library's own verdict comes first, so that a value that is wrong in
        itself (Γ1 = −5) is explained as such rather than as out of range.
        """
        if math.isfinite(value) and slider.min <= value <= slider.max:
            return
        self._loop.check_params(**{spec.field: value})
        raise ConfigError(spec.field, value, f"is outside the control's range [{slider.min:g}, {slider.max:g}]")

    def _reject(self, what: str, message: str, client: viser.ClientHandle | None) -> None:
        self.gui_settings.content = f"**⚠ {message}**"
        if client is not None:
            client.add_notification(f"{what}: not applied", message, color="red", auto_close_seconds=8.0)

    def close(self) -> None:
        """Stop the change worker (changes still waiting are dropped)."""
        self.changes.close()

    def show_paused(self, paused: bool) -> None:
        """Keep the pause button's label in step with the loop."""
        if paused == self._paused:
            return
        self._paused = paused
        self.gui_pause.label = "Resume" if paused else "Pause"
        self.gui_pause.icon = viser.Icon.PLAYER_PLAY if paused else viser.Icon.PLAYER_PAUSE
