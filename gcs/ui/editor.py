"""The trajectory editor: presets with their parameters, and waypoints as draggable gizmos.

The spline is rebuilt by the core (:class:`~gcs.core.trajectories.WaypointSpline`) and
checked by the core's feasibility check on every edit, dragging included; a segment that
breaks a limit is drawn red with the reason beside it. The controller checks again on
upload and stays the authority.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from gcs.core.trajectories import (
    GENERATORS,
    Trajectory,
    format_waypoints,
    make_trajectory,
    parse_waypoints,
)
from gcs.ui._bus import BusClient
from gcs.ui._editor_model import EditRefused, Fence, History, WaypointPlan
from gcs.ui._geometry import ray_at_height
from gcs.ui._inputs import add_param_input
from gcs.ui._page import add_committed

__all__ = ["PRESET_NAMES", "TrajectoryEditor", "preset_fields", "sample_curve"]

FloatArray = npt.NDArray[np.float64]
PRESET_NAMES = ("hover", "circle", "helix", "figure8", "fig7", "step")
CURVE_POINTS_PER_S = 20.0
MAX_CURVE_POINTS = 2000
REDRAW_INTERVAL_S = 1.0 / 30.0
MAX_UPLOAD_BYTES = 1_000_000
OK_COLOUR = (30, 120, 255)
BAD_COLOUR = (235, 30, 30)


_DEGREE_FIELDS = frozenset({"yaw"})
_FIELD_UNITS = {
    "duration": " (s)",
    "period": " (s)",
    "radius": " (m)",
    "height": " (m)",
    "size": " (m)",
    "climb_per_lap": " (m)",
    "scale": " (×)",
}


def preset_fields(name: str) -> list[dataclasses.Field[Any]]:
    """The parameters a preset takes (its generator's init fields)."""
    cls: Any = GENERATORS[name]
    return [f for f in dataclasses.fields(cls) if f.init]


def sample_curve(traj: Trajectory) -> tuple[FloatArray, FloatArray]:
    """Times and positions along a trajectory, dense enough to draw it smooth."""
    n = int(min(MAX_CURVE_POINTS, max(2, traj.duration * CURVE_POINTS_PER_S)))
    t = np.linspace(0.0, traj.duration, n)
    return t, traj.sample(t)[:, 0:3]


def _default_plan() -> WaypointPlan:
    return WaypointPlan(
        points=((0.0, 0.0, 1.0), (1.0, 0.0, 1.2), (1.0, 1.0, 1.0), (0.0, 1.0, 1.2)),
        yaws_deg=(0.0, 0.0, 0.0, 0.0),
        segment_s=(3.0, 3.0, 3.0),
    )


class TrajectoryEditor:
    """The trajectory folder of the GUI and the waypoint gizmos in the scene.

    Args:
        server: The viser server.
        gui: Where to build the panel.
        bus: The UI's bus client.
        vehicle: Returns the selected vehicle id (or None).
        notify: Shows a one-line result to the client that acted.
        on_uploaded: Called with (vehicle, trajectory) once a vehicle accepted one.
        plugins: Trajectory plugins (a :class:`gcs.plugins.Registry`): each becomes a
            source with an input per declared parameter.
    """

    def __init__(
        self,
        server: Any,
        gui: Any,
        bus: BusClient,
        *,
        vehicle: Callable[[], str | None],
        notify: Callable[[Any, str, bool], None],
        on_uploaded: Callable[[str, Trajectory], None],
        plugins: Any = None,
    ) -> None:
        self.server = server
        self.scene = server.scene
        self.bus = bus
        self.vehicle = vehicle
        self.notify = notify
        self.on_uploaded = on_uploaded
        self.fence = Fence()
        self.limits = {"v_max": 2.0, "a_max": 4.0, "tilt_max_deg": 30.0}
        self.history = History(_default_plan())
        self._lock = threading.RLock()
        self._gizmos: list[Any] = []
        self._labels: list[Any] = []
        self.gizmos_hidden = False
        """Lecture-hall mode: no waypoint gizmos in the 3D view, whatever the source."""
        self._segments: Any = None
        self._last_redraw = 0.0
        self._dragging: int | None = None
        self._drag_pushed = False
        self.violations: list[Any] = []
        self.last_result = ""

        self.plugins = plugins
        self.plugin_names = tuple(plugins.of("trajectory")) if plugins is not None else ()
        self.source = gui.add_dropdown(
            "Source", ("waypoints", *PRESET_NAMES, *self.plugin_names), initial_value="waypoints"
        )
        self.source.on_update(lambda e: self._show_source())
        # Preset parameters, one folder per preset, only the chosen one visible.
        self.preset_inputs: dict[str, dict[str, Any]] = {}
        self.preset_folders: dict[str, Any] = {}
        for name in PRESET_NAMES:
            folder = gui.add_folder(f"{name} parameters", visible=False)
            self.preset_folders[name] = folder
            inputs: dict[str, Any] = {}
            with folder:
                for f in preset_fields(name):
                    inputs[f.name] = self._field_input(name, f)
            self.preset_inputs[name] = inputs
        for name in self.plugin_names:
            # A plugin's inputs come from the parameters it declared (its constructor's).
            plugin = plugins.get("trajectory", name)
            folder = gui.add_folder(f"{name} parameters", visible=False)
            self.preset_folders[name] = folder
            with folder:
                if plugin.summary:
                    gui.add_markdown(f"*{plugin.summary}*")
                self.preset_inputs[name] = {p.name: self._param_input(p) for p in plugin.params}
        self.preset_buttons = gui.add_button_group(
            "Preset", ("Preview", "Edit as waypoints"), visible=False
        )
        self.preset_buttons.on_click(self._preset_action)

        # Waypoint editing.
        self.wp_folder = gui.add_folder("Waypoints")
        with self.wp_folder:
            # Each field commits on Enter or blur, never per keystroke (gcs.ui._page).
            self.selected = add_committed(
                gui,
                lambda: gui.add_number("Selected #", initial_value=0, min=0, max=499, step=1),
                lambda h, c: self._show_selected(),
            )
            self.position = add_committed(
                gui,
                lambda: gui.add_vector3("Position (m)", initial_value=(0.0, 0.0, 1.0), step=0.01),
                self._edit_position,
            )
            self.yaw = add_committed(
                gui,
                lambda: gui.add_number(
                    "Yaw (°)", initial_value=0.0, min=-360.0, max=360.0, step=1.0
                ),
                self._edit_yaw,
            )
            self.segment = add_committed(
                gui,
                lambda: gui.add_number(
                    "Time to next (s)", initial_value=3.0, min=0.2, max=600.0, step=0.1
                ),
                self._edit_segment,
            )
            self.edit_buttons = gui.add_button_group(
                "Edit", ("Add", "Insert after", "Delete", "Up", "Down")
            )
            self.edit_buttons.on_click(self._edit_action)
            self.cruise = gui.add_number(
                "Cruise speed (m/s)", initial_value=0.5, min=0.05, max=5.0, step=0.05
            )
            retime = gui.add_button("Retime all at cruise speed")
            retime.on_click(
                lambda e: self._apply(lambda p: p.retime(float(self.cruise.value)), e.client)
            )
            self.undo_buttons = gui.add_button_group("History", ("Undo", "Redo"))
            self.undo_buttons.on_click(self._undo_action)
            self.table = gui.add_markdown("")
            with gui.add_folder("Import / export", expand_by_default=False):
                self.upload_file = gui.add_upload_button(
                    "Import waypoint file", hint=".toml, .json or .csv"
                )
                self.upload_file.on_upload(self._import)
                self.export_format = gui.add_dropdown("Export format", ("toml", "json", "csv"))
                export = gui.add_button("Download waypoints")
                export.on_click(self._export)
        self.feasibility = gui.add_markdown("")
        self.upload_button = gui.add_button("Upload to vehicle", color="green")
        self.upload_button.on_click(lambda e: self.upload(e.client))
        self.result = gui.add_markdown("")
        self._rebuild_gizmos()
        self._redraw(force=True)
        # Shift-click in the 3D view adds a waypoint where the click's ray meets the height of
        # the last waypoint (a plain click is left to the camera).
        self.scene.on_click(modifier="shift")(self._clicked)

    def _clicked(self, event: Any) -> None:
        if self.source.value != "waypoints":
            return
        plan = self.history.plan
        z = plan.points[-1][2] if plan.count else 1.0
        point = ray_at_height(event.ray_origin, event.ray_direction, z)
        if point is None:
            self._say(event.client, f"add: the click does not meet the plane z = {z:.2f} m", False)
            return
        cruise = float(self.cruise.value)
        if self._apply(lambda p: p.add(point, self.fence, cruise_speed=cruise), event.client):
            self.selected.value = self.history.plan.count - 1
            self._show_selected()

    # ---- inputs --------------------------------------------------------------------------
    def _field_input(self, preset: str, f: dataclasses.Field[Any]) -> Any:
        # Committed on Enter or blur, and the feasibility line follows each commit.
        return add_committed(
            self.server.gui, lambda: self._new_field(f), lambda h, c: self._redraw(force=True)
        )

    def _new_field(self, f: dataclasses.Field[Any]) -> Any:
        gui = self.server.gui
        default: Any = f.default
        label = f.name
        if isinstance(default, tuple):
            return gui.add_vector3(f"{label} (m)", initial_value=default, step=0.01)
        if f.type == "int" or (isinstance(default, bool | int) and not isinstance(default, float)):
            return gui.add_number(label, initial_value=int(default), min=1, max=1000, step=1)
        if f.name in _DEGREE_FIELDS:  # every angle on the page is in degrees
            return gui.add_number(
                f"{label} (°)", initial_value=math.degrees(float(default)), step=1.0
            )
        unit = _FIELD_UNITS.get(f.name, "")
        return gui.add_number(label + unit, initial_value=float(default), step=0.01)

    def _param_input(self, param: Any) -> Any:
        gui = self.server.gui
        return add_committed(
            gui,
            lambda: add_param_input(gui, name=param.name, kind=param.kind, default=param.default),
            lambda h, c: self._redraw(force=True),
        )

    def preset_params(self, name: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, handle in self.preset_inputs[name].items():
            value = handle.value
            if isinstance(value, tuple):
                value = tuple(float(v) for v in value)
            elif key in _DEGREE_FIELDS and name in PRESET_NAMES:
                value = math.radians(float(value))  # shown in degrees, flown in radians
            out[key] = value
        return out

    def preset_trajectory(self, name: str) -> Trajectory:
        """The preset with the panel's parameters (ValueError names a bad one)."""
        if name in self.plugin_names:
            return self.plugins.make_trajectory(name, **self.preset_params(name))  # type: ignore[no-any-return]
        return make_trajectory(name, **self.preset_params(name))

    def _show_source(self) -> None:
        src = self.source.value
        for name, folder in self.preset_folders.items():
            folder.visible = name == src
        self.preset_buttons.visible = src != "waypoints"
        self.wp_folder.visible = src == "waypoints"
        for g in self._gizmos:
            g.visible = self._gizmos_shown()
        for label in self._labels:
            label.visible = self._gizmos_shown()
        self._redraw(force=True)

    def _preset_action(self, event: Any) -> None:
        name = self.source.value
        try:
            traj = self.preset_trajectory(name)
        except ValueError as exc:
            self._say(event.client, str(exc).splitlines()[0], False)
            return
        if event.target.value == "Preview":
            self._redraw(force=True)
            return
        n = int(min(60, max(4, traj.duration / 1.25)))
        times = np.linspace(0.0, traj.duration, n)
        plan = WaypointPlan.from_samples(traj.sample(times), times)
        with self._lock:
            self.history.push(plan)
        self.source.value = "waypoints"
        self._rebuild_gizmos()
        self._say(event.client, f"{name} turned into {n} waypoints to edit", True)

    # ---- edits ---------------------------------------------------------------------------
    def _apply(
        self, edit: Callable[[WaypointPlan], WaypointPlan], client: Any, *, rebuild: bool = True
    ) -> bool:
        with self._lock:
            try:
                plan = edit(self.history.plan)
            except EditRefused as exc:
                self._say(client, str(exc), False)
                self._show_selected()
                return False
            before = self.history.plan.count
            self.history.push(plan)
        if rebuild or plan.count != before:
            self._rebuild_gizmos()
        else:
            self._redraw(force=True)
        return True

    def _index(self) -> int:
        return int(self.selected.value)

    def _edit_position(self, field: viser.GuiVector3Handle, client: viser.ClientHandle) -> None:
        i, value = self._index(), field.value
        self._apply(lambda p: p.move(i, value, self.fence), client)

    def _edit_yaw(self, field: viser.GuiNumberHandle[float], client: viser.ClientHandle) -> None:
        i, value = self._index(), float(field.value)
        self._apply(lambda p: p.set_yaw(i, value), client, rebuild=False)

    def _edit_segment(
        self, field: viser.GuiNumberHandle[float], client: viser.ClientHandle
    ) -> None:
        i, value = self._index(), float(field.value)
        self._apply(lambda p: p.set_segment_time(i, value), client, rebuild=False)

    def _edit_action(self, event: Any) -> None:
        action, i = event.target.value, self._index()
        plan = self.history.plan
        if action == "Add":
            last = plan.points[-1] if plan.count else (0.0, 0.0, 1.0)
            target = (last[0] + 0.5, last[1], last[2])
            if not self.fence.lo[0] <= target[0] <= self.fence.hi[0]:
                target = (last[0] - 0.5, last[1], last[2])
            ok = self._apply(
                lambda p: p.add(target, self.fence, cruise_speed=float(self.cruise.value)),
                event.client,
            )
            if ok:
                self.selected.value = self.history.plan.count - 1
        elif action == "Insert after":
            if self._apply(lambda p: p.insert(i), event.client):
                self.selected.value = i + 1
        elif action == "Delete":
            if plan.count <= 2:
                self._say(event.client, "delete: a trajectory needs at least two waypoints", False)
                return
            if self._apply(lambda p: p.delete(i), event.client):
                self.selected.value = min(i, self.history.plan.count - 1)
        elif action in ("Up", "Down"):
            j = i - 1 if action == "Up" else i + 1
            if not 0 <= j < plan.count:
                self._say(
                    event.client,
                    f"reorder: waypoint {i} is already at the {'start' if j < 0 else 'end'}",
                    False,
                )
                return
            if self._apply(lambda p: p.swap(i, j), event.client):
                self.selected.value = j
        self._show_selected()

    def _undo_action(self, event: Any) -> None:
        with self._lock:
            try:
                if event.target.value == "Undo":
                    self.history.undo()
                else:
                    self.history.redo()
            except EditRefused as exc:
                self._say(event.client, str(exc), False)
                return
        self._rebuild_gizmos()

    def set_fence(self, lo: tuple[float, float, float], hi: tuple[float, float, float]) -> None:
        self.fence = Fence(lo=lo, hi=hi)
        self._rebuild_gizmos()

    # ---- gizmos -------------------------------------------------------------------------
    def _gizmos_shown(self) -> bool:
        return self.source.value == "waypoints" and not self.gizmos_hidden

    def hide_gizmos(self, hidden: bool) -> None:
        """Hides (or shows again) the waypoint gizmos and their labels."""
        self.gizmos_hidden = hidden
        self._show_source()

    def _rebuild_gizmos(self) -> None:
        with self._lock:
            plan = self.history.plan
            for g in self._gizmos:
                g.remove()  # its label is its child and goes with it
            self._gizmos, self._labels = [], []
            visible = self._gizmos_shown()
            limits = tuple((lo, hi) for lo, hi in zip(self.fence.lo, self.fence.hi, strict=True))
            for i, p in enumerate(plan.points):
                g = self.scene.add_transform_controls(
                    f"/editor/wp{i}",
                    scale=0.3,
                    disable_rotations=True,
                    translation_limits=limits,
                    position=p,
                    visible=visible,
                )
                g.on_update(self._dragged(i))
                self._gizmos.append(g)
                self._labels.append(
                    self.scene.add_label(
                        f"/editor/wp{i}/label", f"{i}", position=(0.0, 0.0, 0.08), visible=visible
                    )
                )
        n = self.history.plan.count
        self.selected.max = max(0, n - 1)
        if self._index() > n - 1:
            self.selected.value = max(0, n - 1)
        self._show_selected()
        self._redraw(force=True)

    def _dragged(self, i: int) -> Callable[[Any], Any]:
        # async: viser then runs the phases of one gesture in order (start, updates, end).
        async def on_update(event: Any) -> None:
            pos = tuple(float(v) for v in event.target.position)
            phase = getattr(event, "phase", "update")
            with self._lock:
                if i >= self.history.plan.count:
                    return  # a gizmo removed while its drag was in flight
                if phase == "start" or self._dragging != i:
                    self._dragging, self._drag_pushed = i, False
                try:
                    plan = self.history.plan.move(i, pos, self.fence)
                except EditRefused as exc:
                    self._gizmos[i].position = self.history.plan.points[i]
                    self._say(event.client, str(exc), False)
                    return
                # One undo step per gesture: the first frame that moves pushes, the rest
                # of the drag replaces it.
                if plan != self.history.plan:
                    if self._drag_pushed:
                        self.history.replace(plan)
                    else:
                        self.history.push(plan)
                        self._drag_pushed = True
                if phase == "end":
                    self._dragging = None
            if int(self.selected.value) != i:
                self.selected.value = i
            self._show_selected()
            self._redraw(force=phase == "end")

        return on_update

    # ---- drawing --------------------------------------------------------------------------
    def _show_selected(self) -> None:
        plan = self.history.plan
        i = min(self._index(), plan.count - 1)
        if i < 0:
            return
        self.position.value = plan.points[i]
        self.yaw.value = plan.yaws_deg[i]
        self.segment.disabled = i >= plan.count - 1
        if i < plan.count - 1:
            self.segment.value = plan.segment_s[i]
        rows = ["| # | x | y | z | yaw° | t (s) |", "|---|---|---|---|---|---|"]
        for k, (p, y, t) in enumerate(zip(plan.points, plan.yaws_deg, plan.times, strict=True)):
            mark = "**▶**" if k == i else str(k)
            rows.append(f"| {mark} | {p[0]:.2f} | {p[1]:.2f} | {p[2]:.2f} | {y:.0f} | {t:.2f} |")
            if k >= 24:
                rows.append(f"| … | {plan.count - 25} more | | | | |")
                break
        self.table.content = "\n".join(rows)

    def current_trajectory(self) -> Trajectory:
        """What Upload would send, as the core's trajectory (ValueError says why not)."""
        src = self.source.value
        if src == "waypoints":
            return self.history.plan.spline()
        return self.preset_trajectory(src)

    def _redraw(self, *, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_redraw < REDRAW_INTERVAL_S:
            return
        self._last_redraw = now
        try:
            traj = self.current_trajectory()
        except ValueError as exc:
            self.feasibility.content = f"✖ {str(exc).splitlines()[0]}"
            return
        t, pts = sample_curve(traj)
        knots = getattr(traj, "knots", None)
        from gcs.core.trajectories import check_feasibility

        self.violations = check_feasibility(
            traj,
            v_max=self.limits["v_max"],
            a_max=self.limits["a_max"],
            tilt_max_rad=math.radians(self.limits["tilt_max_deg"]),
        )
        bad_segments = {v.segment for v in self.violations}
        seg_of = (
            np.zeros(len(t), dtype=int)
            if knots is None
            else np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
        )
        colours = np.array(
            [BAD_COLOUR if s in bad_segments else OK_COLOUR for s in seg_of[:-1]], dtype=np.uint8
        )
        segments = np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)
        colours2 = np.stack([colours, colours], axis=1)
        self._segments = self.scene.add_line_segments(
            "/editor/curve", segments, colours2, thickness=4.0, thickness_units="screen"
        )
        outside = _outside(pts, self.fence)
        lines = [f"✖ {v.message}" for v in self.violations[:4]]
        if outside is not None:
            lines.append(
                f"✖ leaves the geofence at ({outside[0]:.2f}, {outside[1]:.2f}, {outside[2]:.2f}) m"
            )
        if not lines:
            lines = [
                f"✔ feasible: {traj.duration:.1f} s, within speed, acceleration, tilt and fence"
            ]
        self.feasibility.content = "  \n".join(lines)

    # ---- upload, import, export -----------------------------------------------------------
    def upload(self, client: Any) -> bool:
        """Sends the current trajectory to the selected vehicle; shows the ack or error."""
        vehicle = self.vehicle()
        if vehicle is None:
            self._say(client, "upload: no vehicle selected", False)
            return False
        src = self.source.value
        # The feasibility line always describes what is sent, whatever was committed last.
        self._redraw(force=True)
        try:
            traj = self.current_trajectory()
        except ValueError as exc:
            self._say(client, f"upload: {str(exc).splitlines()[0]}", False)
            return False
        if src == "waypoints":
            body: dict[str, Any] = {"waypoints": self.history.plan.waypoint_messages()}
        else:
            params = {
                k: list(v) if isinstance(v, tuple) else v
                for k, v in self.preset_params(src).items()
            }
            body = {"name": src, "params": params}
        reply = self.bus.command(vehicle, "trajectory", body)
        if reply.ok:
            duration = reply.data.get("duration", traj.duration)
            text = f"{vehicle} accepted the {src} trajectory ({duration:.1f} s)"
            self.on_uploaded(vehicle, traj)
        else:
            text = f"{vehicle} refused: {reply.error}"
        self._say(client, text, reply.ok)
        return reply.ok

    def _import(self, event: Any) -> None:
        f = event.target.value
        name = getattr(f, "name", "upload")
        suffix = Path(name).suffix.lower().lstrip(".")
        if suffix not in ("toml", "json", "csv"):
            self._say(
                event.client, f"import {name!r}: the file must end in .toml, .json or .csv", False
            )
            return
        if len(f.content) > MAX_UPLOAD_BYTES:
            self._say(
                event.client, f"import {name!r}: larger than {MAX_UPLOAD_BYTES // 1000} kB", False
            )
            return
        try:
            spline = parse_waypoints(f.content.decode("utf-8"), fmt=suffix)  # type: ignore[arg-type]
            plan = WaypointPlan.from_spline(spline)
            for k, p in enumerate(plan.points):
                self.fence.check(f"waypoint {k}", p)
        except UnicodeDecodeError:
            self._say(event.client, f"import {name!r}: not UTF-8 text", False)
            return
        except ValueError as exc:
            self._say(event.client, f"import {name!r}: {str(exc).splitlines()[0]}", False)
            return
        with self._lock:
            self.history.push(plan)
        self.source.value = "waypoints"
        self._rebuild_gizmos()
        self._say(event.client, f"imported {plan.count} waypoints from {name}", True)

    def export_text(self, fmt: str) -> str:
        return format_waypoints(self.history.plan.spline(), fmt)  # type: ignore[arg-type]

    def _export(self, event: Any) -> None:
        fmt = str(self.export_format.value)
        try:
            text = self.export_text(fmt)
        except ValueError as exc:
            self._say(event.client, f"export: {exc}", False)
            return
        if event.client is not None:
            event.client.send_file_download(f"waypoints.{fmt}", text.encode())

    def _say(self, client: Any, text: str, ok: bool) -> None:
        self.last_result = text
        self.result.content = ("✔ " if ok else "✖ ") + text
        self.notify(client, text, ok)


def _outside(points: FloatArray, fence: Fence) -> FloatArray | None:
    lo, hi = np.array(fence.lo), np.array(fence.hi)
    bad = np.nonzero(((points < lo - 1e-9) | (points > hi + 1e-9)).any(axis=1))[0]
    return points[bad[0]] if len(bad) else None
