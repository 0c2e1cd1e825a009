"""The ground station: a viser server bound to the Zenoh bus.

The UI only reads the bus and sends commands; it is never in the control path. One render
thread draws at :attr:`UiConfig.render_hz` from what the bus threads stored; viser's own
workers run the browser callbacks, which send commands and wait for their acks.
"""

from __future__ import annotations

import dataclasses
import datetime
import html
import logging
import os
import socket
import threading
import time
from pathlib import Path
from typing import Any

import viser

from gcs.bus.messages import Event
from gcs.core.trajectories import Trajectory
from gcs.core.vehicle_model import VehicleModel
from gcs.ui._buffer import COL, MODE_CODES
from gcs.ui._bus import BusClient, VehicleFeed
from gcs.ui._door import Door, is_loopback, read_only_html
from gcs.ui._page import add_page_script, set_value
from gcs.ui._rmse import error_units
from gcs.ui._staging import StagingHooks
from gcs.ui.autotune import AutotuneView
from gcs.ui.choosers import ControllerPanel, DisturbancePanel
from gcs.ui.editor import TrajectoryEditor, sample_curve
from gcs.ui.fleet import FleetPlot
from gcs.ui.gains import GainPanel, default_preset_dir
from gcs.ui.landscape import LandscapeView
from gcs.ui.panels import CommandBar, ReplayControls, RmsePanel, StatusPanel
from gcs.ui.plots import LivePlots
from gcs.ui.predictor import PredictView
from gcs.ui.scene import Stage, VehicleView, load_vehicle_model
from gcs.ui.tuning import SHOW_ALL, TuneView

__all__ = ["GroundStation", "PortBusy", "UiConfig", "check_port_free"]

_log = logging.getLogger(__name__)
REFERENCE_COLOUR = (120, 120, 255)
SCENE_RATES = ("live", "10 Hz", "2 Hz", "paused")


class PortBusy(RuntimeError):
    """The UI's port is taken (viser would silently move to the next one)."""


PRESENT_CSS = (
    "<style data-gcs-present='1'>html { font-size: 125% !important; }"
    " .u-title { font-size: 1.3em !important; } .u-legend { font-size: 1.1em !important; }"
    "</style>"
)
"""Lecture-hall mode's page style: everything in rem grows a quarter, plot titles more."""

SOFTWARE_WEBGL_HINT = (
    "<style>.gcs-swgl-hint{display:none}"
    "html[data-gcs-software-webgl='1'] .gcs-swgl-hint{display:block}</style>"
    "<div class='gcs-swgl-hint' data-testid='software-webgl-hint' style='padding:0.3em 0.75em;"
    "font-size:0.8em;background:#fff4d6;border-radius:4px'>This browser draws the 3D view "
    "without a GPU, which slows the whole page: <b>View › 3D view updates › paused</b> (or "
    "10 Hz) gives the plots and clicks their speed back.</div>"
)
"""The page's offer to pause the 3D view, shown by CSS once the page script has seen
viser's software-WebGL notice (it sets ``data-gcs-software-webgl`` on the page)."""

TOASTS_BELOW_CSS = (
    "<style>.mantine-Notifications-root{top:auto!important;bottom:16px!important}</style>"
)
"""viser shows its notifications at the top left of the 3D view, which at 1280 px wide
overlaps the Safety panel floating at its top right: they go to the bottom left instead.
(A ``<style>`` in viser's HTML applies to the whole page; it is not a script.)"""


@dataclasses.dataclass(frozen=True, kw_only=True)
class UiConfig:
    """How the UI runs.

    Attributes:
        host: Interface to serve on (loopback unless told otherwise).
        port: HTTP/websocket port.
        preset_dir: Folder of named gain presets.
        operator: Name the UI signs commands and heartbeats with.
        render_hz: Scene and plot refresh rate, Hz (40: above the 30 Hz target with margin).
        plugin_dirs: Plugin folders besides the checkout's ``plugins/`` (``--plugins``).
        lesson: The lesson to open on, first among the tabs (``gcs lesson NAME``).
        present: Lecture-hall mode at start (``--present``; a toggle in the View tab).
        operator_token: The token a browser must give to command (see
            :mod:`gcs.ui._door`); None leaves the page open, which only loopback allows.
        model: The vehicle model staged gains are predicted on (None: the paper's).
        model_label: How the page names it.
        predict_horizon_s: Seconds staged gains are flown ahead, s.
    """

    host: str = "127.0.0.1"
    port: int = 8080
    preset_dir: Path = dataclasses.field(default_factory=default_preset_dir)
    operator: str = dataclasses.field(default_factory=lambda: f"ui-{os.getpid()}")
    render_hz: float = 40.0
    plugin_dirs: tuple[str, ...] = ()
    lesson: str | None = None
    operator_token: str | None = None
    present: bool = False
    model: VehicleModel | None = None
    model_label: str = "the paper's model"
    predict_horizon_s: float = 10.0

    def __post_init__(self) -> None:
        if self.operator_token is None and not is_loopback(self.host):
            raise ValueError(
                f"--host {self.host} is not loopback: the page needs an operator token "
                "(--operator-token TOKEN; gcs ui makes one when it is not given)"
            )
        if not 1 <= self.port <= 65535:
            raise ValueError(f"--port must be in [1, 65535], got {self.port}")
        if not 1.0 <= self.render_hz <= 60.0:
            raise ValueError(f"render rate must be in [1, 60] Hz, got {self.render_hz:g}")
        if not 0.5 <= self.predict_horizon_s <= 120.0:
            raise ValueError(
                f"--predict-horizon must be in [0.5, 120] s, got {self.predict_horizon_s:g}"
            )


def check_port_free(host: str, port: int) -> None:
    """Raises :class:`PortBusy` if ``host:port`` cannot be bound."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            raise PortBusy(f"--port {port}: {host}:{port} is in use ({exc.strerror})") from None


class GroundStation:
    """The browser UI of every vehicle on the bus.

    Args:
        session: An open Zenoh session (the caller closes it after :meth:`close`).
        config: How to run.
    """

    def __init__(self, session: Any, *, config: UiConfig) -> None:
        self.config = config
        check_port_free(config.host, config.port)
        self.server = viser.ViserServer(host=config.host, port=config.port, verbose=False)
        if self.server.get_port() != config.port:
            self.server.stop()
            raise PortBusy(f"--port {config.port}: in use (taken while the UI started)")
        self.url = f"http://{config.host}:{config.port}"
        self.door = Door(config.operator_token)
        self.door.install(self.server, on_refused=self._refused)
        self._changed = threading.Event()
        self.bus = BusClient(session, operator=config.operator, on_change=self._changed.set)
        self._parts = load_vehicle_model()
        from gcs.plugins import discover

        self.plugins = discover(config.plugin_dirs)
        for problem in self.plugins.problems:
            _log.warning("plugin skipped: %s", problem)
        self.views: dict[str, VehicleView] = {}
        self._references: dict[str, Trajectory] = {}
        self._reference_key: dict[str, Any] = {}
        self._rmse_seq: dict[str, float] = {}
        self._lap_origin: dict[str, tuple[float, float]] = {}  # vehicle -> (t0, period)
        self._last_state: dict[str, str] = {}
        self._stop = threading.Event()
        self.frames = 0
        self._scene_drawn = 0.0
        self.render_s: list[float] = []
        self._build()
        self._thread = threading.Thread(target=self._render_loop, name="gcs-ui-render", daemon=True)

    # ---- layout -----------------------------------------------------------------------
    def _build(self) -> None:
        server = self.server
        gui = server.gui
        gui.configure_theme(control_width="large", show_share_button=False, dark_mode=False)
        server.scene.add_light_hemisphere("/light/sky")
        self.stage = Stage(server)
        server.initial_camera.position = (-2.2, -3.2, 2.6)
        server.initial_camera.look_at = (0.0, 0.0, 1.0)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        gui.main_panel.dock_right()
        safety = gui.add_panel()
        safety_tab = safety.add_tab("Safety")
        # Floating over the top right of the 3D view: never scrolled away, never hidden
        # by a tab, movable if it covers something.
        safety.float(x=-15, y=15, width=260, height=215)  # room for two warnings
        with safety_tab:
            self.vehicle_select = gui.add_dropdown("Vehicle", ("(none)",))
            # Here because the Safety panel is always shown: the script runs on every load.
            add_page_script(gui)
            gui.add_html(TOASTS_BELOW_CSS)
        # Shown only in a browser that draws WebGL in software (the page script marks it).
        gui.add_html(SOFTWARE_WEBGL_HINT)
        self.commands = CommandBar(
            gui, self.bus, vehicle=self.selected, notify=self.notify, safety=safety_tab
        )
        self.replay = ReplayControls(gui, self.bus, vehicle=self.selected, notify=self.notify)
        self.status = StatusPanel(gui)
        tabs = gui.add_tab_group()
        if self.config.lesson is not None:
            self._lessons_tab(gui, tabs)  # gcs lesson NAME: the lesson is the first tab
        with tabs.add_tab("RMSE"):
            self.rmse = RmsePanel(gui)
            self.events = gui.add_html("")
        with tabs.add_tab("Gains"):
            self.gains = GainPanel(
                gui, self.bus, vehicle=self.selected, notify=self.notify,
                preset_dir=self.config.preset_dir,
            )  # fmt: skip
            self.predict_view = PredictView(
                gui, server.scene, horizon_s=self.config.predict_horizon_s,
                model=self.config.model, model_label=self.config.model_label,
            )  # fmt: skip
            hooks = StagingHooks(
                context=self._landscape_context, stage=self.gains.stage,
                model=self.config.model, notify=self.notify,
            )  # fmt: skip
            self.landscape = LandscapeView(gui, hooks=hooks)
            self.autotune = AutotuneView(gui, hooks=hooks)
            self.gains.on_staged = self._staged_changed
            self.gains.on_applied = lambda staged, before: self._predict(
                staged, promise=True, flying=before
            )
            self.controllers = ControllerPanel(
                gui, self.bus, vehicle=self.selected, notify=self.notify
            )
            self.controllers.on_chosen = self._law_chosen
            self.disturbances = DisturbancePanel(
                gui, self.bus, vehicle=self.selected, notify=self.notify
            )
        with tabs.add_tab("Trajectory"):
            self.editor = TrajectoryEditor(
                server, gui, self.bus, vehicle=self.selected, notify=self.notify,
                on_uploaded=self._uploaded, plugins=self.plugins,
            )  # fmt: skip
        with tabs.add_tab("View"):
            # Each 3D frame costs the browser a full WebGL render; on a machine without a
            # GPU (software WebGL) that starves the plots, so the operator can slow it.
            self.scene_rate = gui.add_dropdown(
                "3D view updates",
                SCENE_RATES,
                initial_value="live",
                hint="live: every frame; 10 Hz or paused leave the browser to the plots",
            )
            self.present = gui.add_checkbox(
                "Lecture-hall mode",
                initial_value=self.config.present,
                hint="large type, a narrow plot column of the lesson's axis, no waypoint "
                "gizmos: for a projector (gcs demo --present)",
            )
            self.present.on_update(lambda _: self.apply_present())
            # A <style> in viser's HTML applies to the whole page (it is not a script).
            self.present_style = gui.add_html("")
        if self.config.lesson is None:
            self._lessons_tab(gui, tabs)
        panel = gui.add_panel()
        with panel.add_tab("Live plots"):
            # The folder comes first so that the tuning view sits above the column it hides.
            tune_slot = gui.add_folder("Tuning", expand_by_default=True)
            fleet_slot = gui.add_folder("Every vehicle", expand_by_default=True, visible=False)
            self.plots = LivePlots(gui)
            with tune_slot:
                self.tune = TuneView(gui, gains=self.gains, rmse=self.rmse, all_plots=self.plots)
            self.fleet = FleetPlot(gui, container=fleet_slot)  # it builds in the folder
            self._fleet_slot, self._fleet_shown = fleet_slot, False
        panel.dock_left()
        panel.set_width(420)
        self._plot_panel = panel
        self._safety_tab = safety_tab
        server.on_client_connect(self._client_connected)
        server.on_client_disconnect(lambda client: self.door.forget(client.client_id))
        if self.config.present:
            self.apply_present()

    def apply_present(self) -> None:
        """Lecture-hall mode on or off, from the View tab's checkbox: type a quarter larger,
        the plots column narrowed to the tuning view of x (the 3D view gets the room), and
        no waypoint gizmos."""
        on = bool(self.present.value)
        self.present_style.content = PRESENT_CSS if on else ""
        self.editor.hide_gizmos(on)
        self._plot_panel.set_width(360 if on else 420)
        set_value(self.tune.show, "tune x" if on else SHOW_ALL)
        self.tune.apply()

    def _lessons_tab(self, gui: Any, tabs: Any) -> None:
        from gcs.ui.lessons import LessonPanel

        with tabs.add_tab("Lessons"):
            self.lessons = LessonPanel(
                gui, self.bus, notify=self.notify, initial=self.config.lesson,
                estop=self._estop_from_modal,
            )  # fmt: skip

    def _estop_from_modal(self, client: Any) -> None:
        # A browser's own modal is not behind the door (it gates the shared GUI only).
        if client is None or not self.door.may_command(client.client_id):
            self.notify(client, "E-STOP: this browser is read-only (unlock it first)", False)
            return
        self.commands.emergency_stop(client)

    def _client_connected(self, client: viser.ClientHandle) -> None:
        if not self.door.may_command(client.client_id):
            self._lock(client)
        feed = self.selected_feed()
        if feed is not None and feed.status is not None:
            self.gains.remember_page_open(client.client_id, dict(feed.status.gains))

    # ---- the door: read-only browsers -------------------------------------------------
    def _lock(self, client: viser.ClientHandle) -> None:
        """Shows ``client`` it is read-only, disables its command controls (a style in its
        page only) and offers the token."""
        with self._safety_tab:
            unlock = client.gui.add_button("Unlock with operator token…", color="yellow")
            # viser gives a button its uuid as DOM id; no public name for it.
            lock = client.gui.add_html(read_only_html(exempt=unlock._impl.uuid))
        unlock.on_click(lambda e: self._ask_token(client, unlock, lock))
        self._ask_token(client, unlock, lock)

    def _ask_token(
        self,
        client: viser.ClientHandle,
        unlock: viser.GuiButtonHandle,
        lock: viser.GuiHtmlHandle,
    ) -> None:
        with client.gui.add_modal("This page is read-only") as modal:
            client.gui.add_markdown(
                "Served beyond this machine, the page commands only with the operator "
                "token that `gcs ui` printed. Without it you can watch."
            )
            field = client.gui.add_text("Operator token", initial_value="")
            go = client.gui.add_button("Unlock", color="green")
            watch = client.gui.add_button("Watch read-only")

        def try_token(event: viser.GuiEvent[viser.GuiButtonHandle]) -> None:
            if self.door.unlock(client.client_id, str(field.value)):
                modal.close()
                unlock.remove()
                lock.remove()
                self.notify(client, "operator: this page may command", True)
            else:
                self.notify(client, "operator token: wrong token; the page stays read-only", False)

        go.on_click(try_token)
        watch.on_click(lambda e: modal.close())

    def _refused(self, client_id: int) -> None:
        client = self.server.get_clients().get(client_id)
        self.notify(client, "read-only page: unlock with the operator token to command", False)

    def notify(self, client: Any, text: str, ok: bool) -> None:
        """One line to the browser that acted (every browser sees the panels change)."""
        if client is None:
            return
        try:
            client.add_notification(
                "Done" if ok else "Refused", text, auto_close_seconds=4.0 if ok else 8.0,
                color="green" if ok else "red",
            )  # fmt: skip
        except Exception:  # the browser went away meanwhile
            _log.debug("notification failed", exc_info=True)

    # ---- selection --------------------------------------------------------------------
    def selected(self) -> str | None:
        value = str(self.vehicle_select.value)
        return None if value == "(none)" else value

    def selected_feed(self) -> VehicleFeed | None:
        v = self.selected()
        return None if v is None else self.bus.vehicles.get(v)

    def _uploaded(self, vehicle: str, traj: Trajectory) -> None:
        self._references[vehicle] = traj
        self._reference_key[vehicle] = ("local", id(traj))
        view = self.views.get(vehicle)
        if view is not None:
            view.show_reference(sample_curve(traj)[1], color=REFERENCE_COLOUR)

    # ---- predict before apply ---------------------------------------------------------
    def _landscape_context(self) -> tuple[Trajectory, str, dict[str, float]] | str:
        feed = self.selected_feed()
        if feed is None or feed.status is None:
            return "landscape: no vehicle selected"
        trajectory = self._references.get(feed.vehicle)
        if trajectory is None:
            return "landscape: load a trajectory first"
        return trajectory, str(feed.status.controller), dict(feed.status.gains)

    def _staged_changed(self, staged: dict[str, float]) -> None:
        if staged or self._staged_law() is not None:
            self._predict(staged, promise=False)
        else:
            self.predict_view.clear()

    def _staged_law(self) -> str | None:
        """The law chosen in the Controller dropdown when it is not the one flying."""
        feed = self.selected_feed()
        chosen = str(self.controllers.choice.value)
        flying = feed.status.controller if feed is not None and feed.status else None
        if flying is None or chosen == flying or chosen.startswith("("):
            return None  # the same law, or the dropdown's "(none loaded)" before its catalog
        return chosen

    def _law_chosen(self, law: str) -> None:
        self._staged_changed(self.gains.staged)

    def _predict(
        self, staged: dict[str, float], *, promise: bool, flying: dict[str, float] | None = None
    ) -> None:
        feed = self.selected_feed()
        if feed is None:
            self.predict_view.submit("predict: no vehicle selected")
            return
        origin = self._lap_origin.get(feed.vehicle)
        ramp = (feed.config or {}).get("gain_ramp_s", 0.0)
        law = None if promise else self._staged_law()
        self.predict_view.submit(
            self.predict_view.request(
                vehicle=feed.vehicle,
                trajectory=self._references.get(feed.vehicle),
                rows=feed.ring.snapshot(),
                status=feed.status,
                staged=staged,
                origin=None if origin is None else origin[0],
                promise=promise,
                flying=flying,
                ramp_s=float(ramp) if isinstance(ramp, int | float) else 0.0,
                staged_controller=law,
            )
        )

    # ---- running ----------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=3.0)
        self.predict_view.close()
        self.autotune.stop()
        self.bus.close()
        self.server.stop()

    def _render_loop(self) -> None:
        period = 1.0 / self.config.render_hz
        next_t = time.monotonic()
        slow_every = max(1, round(self.config.render_hz / 5.0))
        k = 0
        while not self._stop.is_set():
            start = time.monotonic()
            try:
                self.render_frame(slow=k % slow_every == 0 or self._changed.is_set())
            except Exception:  # a drawing bug must not end the UI
                _log.exception("render frame failed")
            self.render_s.append(time.monotonic() - start)
            del self.render_s[:-1000]
            k += 1
            next_t += period
            delay = next_t - time.monotonic()
            if delay < 0:
                next_t = time.monotonic()  # late: skip, never burst
                delay = 0.0
            self._stop.wait(delay)

    def render_frame(self, *, slow: bool = True) -> None:
        """Draws one frame: vehicles, plots; panels too when ``slow`` (about 5 Hz)."""
        self._changed.clear()
        feeds = self.bus.feeds()
        if slow:
            self._sync_vehicles(feeds)
        selected = self.selected()
        rate = str(self.scene_rate.value)
        now = time.monotonic()
        interval = {"live": 0.0, "10 Hz": 0.1, "2 Hz": 0.5}.get(rate)
        draw_scene = interval is not None and now - self._scene_drawn >= interval
        if draw_scene:
            self._scene_drawn = now
        rings: dict[str, Any] = {}
        for feed in feeds:
            view = self.views.get(feed.vehicle)
            if view is None:
                continue
            view.set_lost(not feed.alive)
            rows = feed.ring.snapshot()
            if feed.alive:
                rings[feed.vehicle] = rows
            if feed.alive and draw_scene:
                view.update(rows)
            if feed.vehicle == selected:
                self._track_rmse(feed, rows)
                if self.plots.update(rows) or self.tune.update(rows):
                    self.frames += 1
                self.lessons.update_plots(rows)
            if slow:
                self._sync_reference(feed, view)
        if self.fleet.update(rings) != self._fleet_shown:
            self._fleet_shown = not self._fleet_shown
            self._fleet_slot.visible = self._fleet_shown
        if slow:
            chosen = self.selected_feed()
            self.status.update(chosen)
            self.commands.update(chosen)
            self.controllers.update(chosen)
            self.disturbances.update(chosen)
            self.replay.update(chosen)
            chosen_rows = chosen.ring.snapshot() if chosen is not None else None
            if chosen_rows is not None:
                self.rmse.after = self.predict_view.promise_html(chosen_rows)
            self.rmse.update()
            self.tune.update_line()
            self.lessons.update(feeds)
            if chosen is not None:
                if chosen.status is not None:
                    self.gains.sync(dict(chosen.status.gains))
                self._show_events(chosen)

    def _sync_vehicles(self, feeds: list[VehicleFeed]) -> None:
        names = sorted(f.vehicle for f in feeds)
        for feed in sorted(feeds, key=lambda f: f.vehicle):  # colours by name at start
            if feed.vehicle not in self.views:
                self.views[feed.vehicle] = VehicleView(
                    self.server, feed.vehicle, self._parts,
                    tag_colour=self.fleet.colour_of(feed.vehicle),
                )  # fmt: skip
        options = tuple(names) if names else ("(none)",)
        if tuple(self.vehicle_select.options) != options:
            current = self.vehicle_select.value
            self.vehicle_select.options = options
            self.vehicle_select.value = current if current in options else options[0]  # type: ignore[misc]
        chosen = self.selected_feed()
        if chosen is not None and chosen.config is not None:
            cfg = chosen.config
            key = ("limits", id(cfg))
            if self._reference_key.get("__cfg__") != key:
                self._reference_key["__cfg__"] = key
                self._apply_config(cfg)

    def _apply_config(self, cfg: dict[str, Any]) -> None:
        limits = cfg.get("limits", {})
        lo, hi = limits.get("fence_min"), limits.get("fence_max")
        if isinstance(lo, list) and isinstance(hi, list) and len(lo) == len(hi) == 3:
            lo_t = (float(lo[0]), float(lo[1]), float(lo[2]))
            hi_t = (float(hi[0]), float(hi[1]), float(hi[2]))
            self.stage.set_fence(lo_t, hi_t)
            self.editor.set_fence(lo_t, hi_t)
        for key, name in (
            ("max_speed", "v_max"),
            ("max_accel", "a_max"),
            ("tilt_max_deg", "tilt_max_deg"),
        ):
            if isinstance(limits.get(key), int | float):
                self.editor.limits[name] = float(limits[key])
        gain_limits = cfg.get("gain_limits")
        if isinstance(gain_limits, dict):
            self.gains.set_limits(gain_limits)

    def _sync_reference(self, feed: VehicleFeed, view: VehicleView) -> None:
        """Draws the vehicle's loaded trajectory: ours if we uploaded it, otherwise the
        named one its status reports (a CLI or another UI loaded it)."""
        info = feed.status.trajectory if feed.status else None
        if info is None:
            return
        key = ("status", info.name, repr(sorted(info.params.items())), info.duration)
        local = self._references.get(feed.vehicle)
        if local is not None and abs(local.duration - info.duration) < 1e-9:
            return
        if self._reference_key.get(feed.vehicle) == key or info.name == "waypoints":
            return
        self._reference_key[feed.vehicle] = key
        try:
            traj = self.plugins.make_trajectory(info.name, **info.params)
        except (ValueError, TypeError):
            return
        self._references[feed.vehicle] = traj
        view.show_reference(sample_curve(traj)[1], color=REFERENCE_COLOUR)

    def _track_rmse(self, feed: VehicleFeed, rows: Any) -> None:
        if len(rows) == 0:
            return
        v = feed.vehicle
        last_seq = self._rmse_seq.get(v, -1.0)
        if rows[-1, COL["seq"]] < last_seq:  # a restarted controller or a replay's seek
            last_seq = -1.0
            self.rmse.reset()
        new = rows[rows[:, COL["seq"]] > last_seq]
        if len(new) == 0:
            return
        self._rmse_seq[v] = float(new[-1, COL["seq"]])
        status = feed.status
        state = status.flight_state if status else None
        if state == "TRACKING" and self._last_state.get(v) != "TRACKING":
            self.rmse.reset()  # a new run of the trajectory: count from its start
            self._lap_origin.pop(v, None)
        self._last_state[v] = state or ""
        info = status.trajectory if status else None
        self.rmse.trajectory = info.name if info else None
        if state == "HOVER":
            for r in new:  # holding a point: every sample counts, there are no laps
                if r[COL["mode"]] == MODE_CODES["HOVER"]:
                    self.rmse.add(float(r[COL["t"]]), _row_error(r), None)
            return
        if state != "TRACKING" or info is None:
            return
        period = info.params.get("period") if isinstance(info.params, dict) else None
        if v not in self._lap_origin and 0.0 < info.progress < 1.0:
            # The trajectory proper began progress × duration before the status was sent.
            self._lap_origin[v] = (status.t - info.progress * info.duration, float(period or 0.0))  # type: ignore[union-attr]
        origin = self._lap_origin.get(v)
        for r in new:
            if r[COL["mode"]] != MODE_CODES["TRACKING"]:
                continue  # the tick's own state: the status lags it
            lap = None
            if origin is not None:
                tau = r[COL["t"]] - origin[0]
                if tau < 0.0:
                    continue  # still on the approach leg
                if origin[1] > 0.0:
                    lap = int(tau // origin[1])
            elif info.progress <= 0.0:
                continue
            self.rmse.add(float(r[COL["t"]]), _row_error(r), lap)

    def _show_events(self, feed: VehicleFeed) -> None:
        text = events_html(list(feed.events))
        if self.events.content != text:
            self.events.content = text


def events_html(events: list[Event], *, shown: int = 8) -> str:
    """The last ``shown`` events, newest first, stamped in seconds since the last arming
    before each (``T+12.3 s``; before any arming, the controller's clock), with the wall
    clock time in a tooltip."""
    lines = []
    armed_at: float | None = None
    stamped: list[tuple[Event, float | None]] = []
    for ev in events:  # oldest first: the arming that precedes each event
        if ev.kind == "state" and ev.name == "ARMED":
            armed_at = ev.t
        stamped.append((ev, armed_at))
    for ev, since in stamped[-shown:][::-1]:
        mark = "✔" if ev.ok else "✖"
        detail = f": {html.escape(ev.detail)}" if ev.detail and ev.detail != "accepted" else ""
        clock = datetime.datetime.fromtimestamp(ev.stamp_ns / 1e9).strftime("%H:%M:%S")
        when = f"T+{ev.t - since:.1f} s" if since is not None else f"t={ev.t:.1f} s"
        lines.append(
            f"<div>{mark} <span title='{clock}' style='color:#555'>{when}</span> "
            f"{html.escape(ev.kind)} <b>{html.escape(ev.name)}</b>{detail}</div>"
        )
    if not lines:
        return ""
    return (
        "<div style='font-size:0.8em;padding:0 0.75em' data-testid='events'>"
        "<b>Events</b> <span style='color:#666'>(T+: since arming; hover for the clock)</span>"
        + "".join(lines)
        + "</div>"
    )


def _row_error(r: Any) -> Any:
    return error_units(
        r[[COL["x"], COL["y"], COL["z"]]],
        r[[COL["xd"], COL["yd"], COL["zd"]]],
        float(r[COL["psi"]]),
        float(r[COL["psid"]]),
    )
