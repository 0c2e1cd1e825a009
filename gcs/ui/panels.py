"""Status, flight commands and the RMSE panel."""

from __future__ import annotations

import html
import math
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import viser

from gcs.bus.messages import Status
from gcs.ui._bus import BusClient, VehicleFeed
from gcs.ui._commands import allowed
from gcs.ui._panel import VehiclePanel, live_status
from gcs.ui._rmse import PAPER_FIGURES_MM, RmseTracker

if TYPE_CHECKING:
    from viser._messages import HotkeyKey, KeyModifier

__all__ = ["SHORTCUTS", "CommandBar", "ReplayControls", "RmsePanel", "StatusPanel"]

_SHORTCUT_KEYS: dict[str, tuple[str, HotkeyKey, KeyModifier | None]] = {
    "estop": ("E-STOP", "E", "shift"),
    "hold": ("Hold", "H", None),
    "land": ("Land", "L", None),
}
LOOP_DEGRADED = "loop_degraded"
"""The controller's fault for a loop below its rate, overrunning or jittering."""
SHORTCUTS: dict[str, str] = {
    name: f"{mod.capitalize()}+{key}" if mod else key
    for name, (_, key, mod) in _SHORTCUT_KEYS.items()
}
"""The keyboard shortcut of each command that has one, as shown in tooltips and docs."""


def _age(value: float | None) -> str:
    if value is None:
        return "–"
    return f"{value * 1e3:.0f} ms" if value < 10 else f"{value:.0f} s"


_LEVEL_COLOURS = {"ok": "#080", "degraded": "#c80", "bad": "#d00", "lost": "#d00"}


def _health_row(s: Status) -> list[tuple[str, str]]:
    """The MAVLink vehicle's health, colour-coded (none for the sim plant)."""
    parts = []
    if s.battery_v is not None:
        pct = "" if s.battery_remaining_pct is None else f" {s.battery_remaining_pct} %"
        amps = "" if s.battery_current_a is None else f" {s.battery_current_a:.1f} A"
        low = next((f for f in ("battery_critical", "battery_low") if f in s.faults), None)
        colour = {"battery_critical": "#d00", "battery_low": "#c80"}.get(low or "", "inherit")
        parts.append(f"<span style='color:{colour}'>battery {s.battery_v:.2f} V{pct}{amps}</span>")
    if s.estimator is not None:
        colour = _LEVEL_COLOURS.get(s.estimator, "#000")
        why = html.escape(s.estimator_reason)
        parts.append(
            f"EKF <b style='color:{colour}' title='{why}' data-testid='estimator'>"
            f"{html.escape(s.estimator)}</b>" + (f" ({why})" if s.estimator != "ok" and why else "")
        )
    if s.rc is not None:
        rssi = "" if s.rc_rssi_pct is None else f" {s.rc_rssi_pct} %"
        colour = _LEVEL_COLOURS.get(s.rc, "#000")
        parts.append(f"RC <span style='color:{colour}'>{html.escape(s.rc)}</span>{rssi}")
    if s.gps_fix is not None:
        parts.append(f"GPS {html.escape(s.gps_fix)}")
    if s.vision is not None:
        parts.append(f"vision {html.escape(s.vision)}")
    return [("Health", ", ".join(parts))] if parts else []


def _battery_warning(feed: VehicleFeed | None, s: Status | None) -> str:
    """The Safety panel's low-battery line while ``battery_low`` or ``battery_critical``
    stands ("" otherwise): the pack and cell voltage, the level crossed (from the fault's
    event) and what follows."""
    if s is None:
        return ""
    fault = next((f for f in ("battery_critical", "battery_low") if f in s.faults), None)
    if fault is None:
        return ""
    events = list(feed.events) if feed is not None else []  # a bus thread appends to it
    raised = next((e for e in reversed(events) if e.name == fault and e.kind == "fault"), None)
    limit = raised.data.get("limit_v") if raised is not None else None
    below = f" < {limit:.2f}" if isinstance(limit, int | float) else ""
    cell = "" if s.battery_cell_v is None else f" {s.battery_cell_v:.2f}{below} V a cell"
    pack = "" if s.battery_v is None else f"{s.battery_v:.2f} V: "
    critical = fault == "battery_critical"
    colour, what = ("#d00", "critical") if critical else ("#c80", "low")
    then = "landing" if critical else "no arming; land soon"
    # Two short lines: the floating panel is 260 px wide.
    return (
        f"<div style='color:{colour};font-weight:bold' data-testid='safety-battery'>"
        f"⚠ battery {what}{cell}<br><span style='font-weight:normal'>{pack}{then}</span></div>"
    )


_BUTTON_HINTS = {
    "start": "fly the loaded trajectory from its start",
    "resume": "after a Hold while tracking: fly the rest of the trajectory from where it stopped",
}


class StatusPanel:
    """Vehicle, plant, armed, flight state, loop, link ages, faults."""

    def __init__(self, gui: Any) -> None:
        self.html = gui.add_html("<i>waiting for a vehicle…</i>")
        self.text = ""

    def update(self, feed: VehicleFeed | None) -> None:
        if feed is None:
            body = "<i>no vehicle on the bus yet (start one with <code>gcs controller</code>)</i>"
        elif feed.status is None:
            body = f"<b>{html.escape(feed.vehicle)}</b>: waiting for status…"
        else:
            body = self._body(feed, feed.status)
        if body != self.text:
            self.text = body
            self.html.content = body

    @staticmethod
    def _body(feed: VehicleFeed, s: Status) -> str:
        state_colour = {
            "DISARMED": "#666", "ARMED": "#c80", "TAKEOFF": "#08c", "HOVER": "#080",
            "TRACKING": "#060", "LANDING": "#08c", "ESTOP": "#d00",
        }.get(s.flight_state, "#000")  # fmt: skip
        alive = "LOST" if not feed.alive else ("replay" if s.plant == "replay" else "live")
        faults = ", ".join(html.escape(f) for f in s.faults) or "none"
        traj = "none"
        if s.trajectory is not None:
            info = s.trajectory
            traj = f"{html.escape(info.name)} {info.duration:.1f} s, {100 * info.progress:.0f} %"
            if info.repeat:
                traj += f", repeating (lap {info.laps_flown + 1})"
            if info.resume_at_s is not None:
                traj += f", held at {info.resume_at_s:.1f} s: Resume goes on from there"
        loop = (
            f"{s.loop.rate_hz:.1f} Hz, jitter p99 {s.loop.jitter_p99_ms:.2f} ms, "
            f"{s.loop.overruns} overruns"
        )
        if LOOP_DEGRADED in s.faults:
            loop = (
                f"<b style='color:#d00' data-testid='loop-degraded'>⚠ degraded</b>: {loop} "
                "(tracking and RMSE suffer: free the CPU)"
            )
        rows = [
            ("Vehicle", f"<b>{html.escape(s.vehicle)}</b> ({alive})"),
            ("Plant", f"<b>{html.escape(s.plant.upper())}</b>"),
            ("Armed", "<b style='color:#c00'>ARMED</b>" if s.armed else "disarmed"),
            (
                "Flight state",
                f"<b style='color:{state_colour}' data-testid='flight-state'>{s.flight_state}</b>",
            ),
            ("Controller", html.escape(s.controller)),
            ("Loop", loop),
            (
                "Link / mocap / operator age",
                f"{_age(s.link_age_s)} / {_age(s.mocap_age_s)} / {_age(s.operator_age_s)}",
            ),
            ("Trajectory", traj),
            *_health_row(s),
            ("Gains rev", str(s.gains_rev)),
            ("Faults", f"<span style='color:{'#d00' if s.faults else '#080'}'>{faults}</span>"),
        ]
        cells = "".join(f"<tr><td>{k}</td><td>{v}</td></tr>" for k, v in rows)
        return f"<table style='font-size:0.8em;width:100%' data-testid='status'>{cells}</table>"


class CommandBar(VehiclePanel):
    """E-STOP (always on), Arm with confirmation, Takeoff, Start, Hold, Land, and the plant
    (arguments as :class:`~gcs.ui._panel.VehiclePanel`'s, and ``safety``, the floating
    panel E-STOP goes in)."""

    def __init__(
        self,
        gui: Any,
        bus: BusClient,
        *,
        vehicle: Callable[[], str | None],
        notify: Callable[[Any, str, bool], None],
        safety: Any,
    ) -> None:
        super().__init__(gui, bus, vehicle=vehicle, notify=notify)
        # E-STOP lives in its own panel that never scrolls away (see the app's layout).
        with safety:
            self.estop = gui.add_button(
                "E-STOP", color="red", icon=None, hint=f"stop the motors now ({SHORTCUTS['estop']})"
            )
            self.estop.on_click(lambda e: self._send("estop", {}, e.client))
            self.banner = gui.add_html("")
        self.buttons: dict[str, viser.GuiButtonHandle] = {}
        for name, label in (
            ("arm", "Arm…"),
            ("takeoff", "Takeoff"),
            ("start", "Start trajectory"),
            ("resume", "Resume"),
            ("hold", "Hold"),
            ("land", "Land"),
            ("disarm", "Disarm"),
            ("reset", "Reset sim vehicle"),
        ):
            key = SHORTCUTS.get(name)
            hint = _BUTTON_HINTS.get(name, "") + (f" (key: {key})" if key else "")
            button = gui.add_button(label, disabled=True, hint=hint.strip() or None)
            self.buttons[name] = button
            if name == "start":
                self.repeat = gui.add_checkbox(
                    "Repeat until stopped",
                    initial_value=False,
                    hint="fly a closed trajectory (a circle, a figure eight) again and again "
                    "until Hold or Land: time to tune while it flies",
                )
        # Keyboard shortcuts (viser's command palette): they fire from anywhere on the page
        # but inside a text field; E-STOP asks for no confirmation.
        self.shortcuts: dict[str, viser.CommandHandle] = {}
        for name, (label, key, modifier) in _SHORTCUT_KEYS.items():
            command = gui.add_command(
                label, description=f"{SHORTCUTS[name]}", hotkey=key, modifier=modifier
            )
            command.on_trigger(self._shortcut(name))
            self.shortcuts[name] = command
        self.buttons["arm"].on_click(lambda e: self._confirm_arm(e.client))
        self.height = gui.add_number(
            "Takeoff height (m)", initial_value=1.0, min=0.2, max=3.0, step=0.1
        )
        self.buttons["takeoff"].on_click(
            lambda e: self._send("takeoff", {"height": float(self.height.value)}, e.client)
        )
        self.buttons["start"].on_click(
            lambda e: self._send("start", {"repeat": bool(self.repeat.value)}, e.client)
        )
        for name in ("resume", "hold", "land", "disarm", "reset"):
            self.buttons[name].on_click(self._sender(name))
        self.plant = gui.add_dropdown("Plant", ("sim", "mavlink"), visible=False)
        self.plant_button = gui.add_button("Switch plant", visible=False)
        self.plant_button.on_click(
            lambda e: self._send("plant", {"plant": str(self.plant.value)}, e.client)
        )
        self.result = gui.add_markdown("")
        self._state: str | None = "?"
        self._resumable = False
        self._degraded = False
        self._battery = ""
        self._plant: str | None = None

    def emergency_stop(self, client: Any) -> None:
        """E-STOP from elsewhere on the page (a modal's own button), as the panel's does."""
        self._send("estop", {}, client)

    def _sender(self, name: str) -> Callable[[viser.GuiEvent[viser.GuiButtonHandle]], None]:
        return lambda e: self._send(name, {}, e.client)

    def _shortcut(self, name: str) -> Callable[[viser.CommandEvent], None]:
        def triggered(event: viser.CommandEvent) -> None:
            if name != "estop" and not allowed(name, self._state):
                self.show(event.client, f"{name} ({SHORTCUTS[name]}): not in {self._state}", False)
                return
            self._send(name, {}, event.client)

        return triggered

    def _confirm_arm(self, client: Any) -> None:
        if client is None:
            return
        with client.gui.add_modal("Arm the vehicle?") as modal:
            client.gui.add_markdown(
                f"Arming **{html.escape(self.vehicle() or '?')}** lets it take off. "
                "Clear the flight volume first."
            )
            yes = client.gui.add_button("Arm now", color="red")
            no = client.gui.add_button("Cancel")

            def do_arm(event: Any) -> None:
                modal.close()
                self._send("arm", {}, event.client)

            yes.on_click(do_arm)
            no.on_click(lambda e: modal.close())

    def _send(self, name: str, body: dict[str, Any], client: Any) -> None:
        vehicle = self.vehicle()
        if vehicle is None:
            self.show(client, f"{name}: no vehicle selected", False)
            return
        if name == "estop":
            # E-STOP goes at once and to nothing else first; its answer comes after.
            threading.Thread(
                target=self._send_now, args=(vehicle, name, body, client), daemon=True
            ).start()
            return
        self._send_now(vehicle, name, body, client)

    def _send_now(self, vehicle: str, name: str, body: dict[str, Any], client: Any) -> None:
        reply = self.bus.command(vehicle, name, body)
        if reply.ok:
            state = reply.data.get("flight_state")
            text = f"{name}: accepted" + (f" → {state}" if state else "")
        else:
            text = f"{name}: {reply.error}"
        self.show(client, text, reply.ok)

    def update(self, feed: VehicleFeed | None) -> None:
        """Enables what fits the vehicle's state; the plant switch shows only while DISARMED."""
        alive = live_status(feed)
        state = alive.flight_state if alive is not None else None
        degraded = alive is not None and LOOP_DEGRADED in alive.faults
        plant = alive.plant if alive is not None else None
        info = alive.trajectory if alive is not None else None
        resumable = info is not None and info.resume_at_s is not None
        battery = _battery_warning(feed, alive)
        if (state, degraded, plant, resumable, battery) == (
            self._state, self._degraded, self._plant, self._resumable, self._battery
        ):  # fmt: skip
            return
        self._state, self._degraded, self._plant = state, degraded, plant
        self._resumable, self._battery = resumable, battery
        who = feed.vehicle if feed is not None else "no vehicle"
        warning = (
            "<div style='color:#d00;font-weight:bold' data-testid='safety-loop-degraded'>"
            "⚠ control loop degraded</div>"
            if degraded
            else ""
        )
        self.banner.content = (
            f"<div style='text-align:center;font-size:0.85em' data-testid='banner'>"
            f"<b>{html.escape(who)}</b> · {html.escape(state or 'no status')}{warning}"
            f"{battery}</div>"
        )
        replay = alive is not None and alive.plant == "replay"  # a replay refuses them all
        for name, button in self.buttons.items():
            button.disabled = replay or not allowed(name, state)
        if not resumable:
            self.buttons["resume"].disabled = True  # HOVER, but no Hold while tracking
        show_plant = state == "DISARMED"
        self.plant.visible = self.plant_button.visible = show_plant
        if feed is not None and feed.status is not None:
            current = feed.status.plant
            if current in self.plant.options:
                self.plant.value = current


class RmsePanel:
    """Per-axis RMSE over a rolling window, since the start and per lap, with the paper's
    figures beside them."""

    def __init__(self, gui: Any) -> None:
        self.tracker = RmseTracker(window_s=10.0)
        self.html = gui.add_html("")
        reset = gui.add_button("Reset RMSE")
        reset.on_click(lambda e: self.reset())
        self.trajectory: str | None = None
        self.after = ""
        """HTML shown under the table: after an Apply, what was predicted and what flew."""
        self.text = ""
        self._lock = threading.Lock()

    def reset(self) -> None:
        with self._lock:
            self.tracker.reset()

    def add(self, t: float, error: Any, lap: int | None) -> None:
        with self._lock:
            self.tracker.add(t, error, lap=lap)

    def rows(self) -> tuple[Any, Any, list[Any]]:
        """The rolling window's row, the since-start row and the laps' rows."""
        with self._lock:
            return self.tracker.window(), self.tracker.total(), self.tracker.laps()

    def render(self) -> str:
        with self._lock:
            rows = [self.tracker.window(), self.tracker.total(), *self.tracker.laps()[-5:]]
            total = self.tracker.total()
        paper = PAPER_FIGURES_MM.get(self.trajectory or "", {})

        def fmt(v: float) -> str:
            return f"{v:.2f}" if math.isfinite(v) else "–"

        head = "<tr><th></th><th>x mm</th><th>y mm</th><th>z mm</th><th>ψ °</th><th>n</th></tr>"
        body = "".join(
            f"<tr data-testid='rmse-{r.label.replace(' ', '-')}'><td>{r.label}</td>"
            + "".join(f"<td>{fmt(v)}</td>" for v in r.rmse)
            + f"<td>{r.samples}</td></tr>"
            for r in rows
        )
        body += (
            "<tr><td>max |e|</td>"
            + "".join(f"<td>{fmt(v)}</td>" for v in total.max_abs)
            + "<td></td></tr>"
        )
        if paper:
            body += (
                "<tr style='color:#666'><td>paper "
                f"({html.escape(self.trajectory or '')}, hardware)</td>"
                + "".join(f"<td>{paper.get(a, '')}</td>" for a in ("x", "y", "z"))
                + "<td></td><td></td></tr>"
            )
        # Inset like the buttons: viser's HTML box spans the panel's whole width, and a
        # full-width table ran its last column past the edge.
        return (
            "<div style='padding:0 0.75em'>"
            "<table style='font-size:0.8em;width:100%;text-align:right' data-testid='rmse'>"
            f"{head}{body}</table><div style='font-size:0.7em;color:#666'>estimate vs reference, "
            f"from telemetry; since start counts from Start</div></div>{self.after}"
        )

    def update(self) -> None:
        text = self.render()
        if text != self.text:
            self.text = text
            self.html.content = text


class ReplayControls(VehiclePanel):
    """Pause, resume, seek and speed of a replayed flight (``gcs replay``); shown only
    while the selected vehicle is a replay (arguments as
    :class:`~gcs.ui._panel.VehiclePanel`'s)."""

    SPEEDS = ("0.25", "0.5", "1", "2", "4", "10")

    def _add_widgets(self, gui: Any) -> None:
        self.folder = gui.add_folder("Replay", visible=False)
        with self.folder:
            self.buttons = gui.add_button_group("Playback", ("Pause", "Resume"))
            self.buttons.on_click(
                lambda e: self._send({"action": e.target.value.lower()}, e.client)
            )
            self.seek = gui.add_slider(
                "Flight time (s)", min=0.0, max=1.0, step=0.1, initial_value=0.0,
                hint="seconds since the start of the file; drag to seek",
            )  # fmt: skip
            self.seek.on_update(self._seek)
            self.speed = gui.add_dropdown("Speed", self.SPEEDS, initial_value="1")
            self.speed.on_update(self._speed)
            self.info = gui.add_markdown("")
        self._syncing = False
        self._shown_for: str | None = None
        self.last: dict[str, Any] = {}
        self._t0 = 0.0  # the file's first controller time: the seek slider counts from it

    def _send(self, body: dict[str, Any], client: Any) -> None:
        v = self.vehicle()
        if v is None:
            return
        reply = self.bus.replay(v, body)
        if not reply.ok:
            self.notify(client, reply.error or "replay: refused", False)
            return
        self._show(reply.data)

    def _seek(self, event: Any) -> None:
        if event.client is not None and not self._syncing:
            self._send({"action": "seek", "t": self._t0 + float(self.seek.value)}, event.client)

    def _speed(self, event: Any) -> None:
        if event.client is not None and not self._syncing:
            self._send({"action": "speed", "speed": float(self.speed.value)}, event.client)

    def _show(self, state: dict[str, Any]) -> None:
        self.last = state
        lo, hi, t = state.get("t_start"), state.get("t_end"), state.get("t")
        speed = state.get("speed")
        self._syncing = True
        try:
            if isinstance(lo, int | float) and isinstance(hi, int | float) and hi > lo:
                self._t0 = float(lo)
                self.seek.min, self.seek.max = 0.0, float(hi) - float(lo)
                if isinstance(t, int | float):
                    self.seek.value = min(max(float(t) - self._t0, 0.0), self.seek.max)
            if isinstance(speed, int | float):
                shown = f"{float(speed):g}"
                if shown not in self.speed.options:
                    self.speed.options = (*self.speed.options, shown)
                self.speed.value = shown  # the speed it plays at, not the dropdown's default
        finally:
            self._syncing = False
        paused = "paused" if state.get("paused") else "playing"
        end = " (at the end)" if state.get("at_end") else ""
        self.info.content = (
            f"{html.escape(str(state.get('file', '')))}: {paused} at ×{state.get('speed', 1)}{end}"
        )

    def update(self, feed: VehicleFeed | None) -> None:
        is_replay = feed is not None and feed.status is not None and feed.status.plant == "replay"
        self.folder.visible = is_replay
        if is_replay and feed is not None and self._shown_for != feed.vehicle:
            self._shown_for = feed.vehicle
            threading.Thread(
                target=self._send, args=({"action": "info"}, None), daemon=True
            ).start()
        if not is_replay:
            self._shown_for = None
        elif feed is not None and feed.last_telemetry is not None and not self.last.get("paused"):
            self._syncing = True  # the slider follows the playback
            try:
                t = feed.last_telemetry.t - self._t0
                if self.seek.min <= t <= self.seek.max:
                    self.seek.value = t
            finally:
                self._syncing = False
