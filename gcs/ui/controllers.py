"""The controller chooser: a built-in law or a controller plugin, switched while DISARMED.

What can be chosen comes from the vehicle's own configuration (``controllers``), since the
controller process, not the UI, loaded the plugins; each plugin's inputs are built from the
parameters it declared. The controller's checks stay the authority: a bad value or a
switch in the air is refused there, and the refusal is shown.
"""

from __future__ import annotations

import html
import json
from collections.abc import Callable
from typing import Any

from gcs.ui._bus import BusClient, VehicleFeed

__all__ = ["ControllerPanel"]


def _catalog(config: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The well-formed entries of a config's ``controllers`` (others are skipped)."""
    raw = config.get("controllers") if isinstance(config, dict) else None
    if not isinstance(raw, list):
        return []
    out = []
    for entry in raw:
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            continue
        params = [
            p
            for p in entry.get("params") or []
            if isinstance(p, dict) and isinstance(p.get("name"), str)
        ]
        out.append({**entry, "params": params})
    return out


class ControllerPanel:
    """A dropdown of the vehicle's controllers, each plugin's inputs, and a switch button.

    Args:
        gui: The viser GUI API (inside the tab it belongs to).
        bus: The UI's bus client.
        vehicle: Returns the selected vehicle id.
        notify: Shows one line to the browser that acted.
    """

    def __init__(
        self,
        gui: Any,
        bus: BusClient,
        *,
        vehicle: Callable[[], str | None],
        notify: Callable[[Any, str, bool], None],
    ) -> None:
        self.gui = gui
        self.bus = bus
        self.vehicle = vehicle
        self.notify = notify
        self.folder = gui.add_folder("Controller")
        with self.folder:
            self.live = gui.add_html("")
            self.choice = gui.add_dropdown(
                "Controller",
                ("smc", "smc-pid", "pid"),
                hint="the law that flies; switch while DISARMED",
            )
            self.hint = gui.add_markdown("")
            self.button = gui.add_button("Use this controller", disabled=True)
        self.choice.on_update(lambda e: self._show_inputs())
        self.button.on_click(lambda e: self.send(e.client))
        self.inputs: dict[str, dict[str, Any]] = {}
        self.folders: dict[str, Any] = {}
        self._catalog_key = ""
        self._seen: str | None = None  # the live controller last shown
        self.results: list[tuple[bool, str]] = []

    def _build(self, catalog: list[dict[str, Any]]) -> None:
        """(Re)builds the options and each plugin's inputs for a new catalog."""
        for folder in self.folders.values():
            folder.remove()
        self.folders, self.inputs = {}, {}
        names = tuple(str(e["name"]) for e in catalog) or ("smc",)
        current = self.choice.value
        self.choice.options = names
        self.choice.value = current if current in names else names[0]
        gui = self.gui
        for entry in catalog:
            if not entry["params"] and entry.get("kind") == "built-in":
                continue
            with self.folder:
                # Just above the button: choose, set, then switch, top to bottom.
                folder = gui.add_folder(
                    f"{entry['name']} parameters", order=self.button.order - 0.5
                )
            with folder:
                summary = entry.get("summary")
                if isinstance(summary, str) and summary:
                    gui.add_markdown(f"*{html.escape(summary)}*")
                self.inputs[entry["name"]] = {p["name"]: self._input(p) for p in entry["params"]}
            self.folders[entry["name"]] = folder
        self._show_inputs()

    def _input(self, param: dict[str, Any]) -> Any:
        gui, kind, default, name = self.gui, param.get("kind"), param.get("default"), param["name"]
        if kind == "vector3" and isinstance(default, list) and len(default) == 3:
            return gui.add_vector3(name, initial_value=tuple(float(v) for v in default), step=0.01)
        if kind == "bool":
            return gui.add_checkbox(name, initial_value=bool(default))
        if kind == "str":
            return gui.add_text(name, initial_value=str(default))
        number = float(default) if isinstance(default, int | float) else 0.0
        if kind == "int":
            return gui.add_number(name, initial_value=int(number), step=1)
        return gui.add_number(name, initial_value=number, step=0.01)

    def _show_inputs(self) -> None:
        for name, folder in self.folders.items():
            folder.visible = name == self.choice.value

    def params(self, name: str) -> dict[str, Any]:
        """The inputs' values for plugin ``name`` (built-ins have none)."""
        out: dict[str, Any] = {}
        for key, handle in self.inputs.get(name, {}).items():
            value = handle.value
            out[key] = [float(v) for v in value] if isinstance(value, tuple) else value
        return out

    def send(self, client: Any) -> None:
        """Asks the selected vehicle to fly the chosen controller; shows its answer."""
        vehicle = self.vehicle()
        name = str(self.choice.value)
        if vehicle is None:
            text, ok = "controller: no vehicle selected", False
        else:
            body: dict[str, Any] = {"name": name}
            params = self.params(name)
            if params:
                body["params"] = params
            reply = self.bus.command(vehicle, "controller", body)
            ok = reply.ok
            text = f"controller: {name} flies {vehicle}" if ok else str(reply.error)
        self.results.append((ok, text))
        self.hint.content = ("✔ " if ok else "✖ ") + html.escape(text)
        self.notify(client, text, ok)

    def update(self, feed: VehicleFeed | None) -> None:
        """Follows the vehicle: its catalog, its live controller, whether it may switch."""
        catalog = _catalog(feed.config if feed is not None else None)
        key = json.dumps(catalog, sort_keys=True, default=str)
        if key != self._catalog_key and catalog:
            self._catalog_key = key
            self._build(catalog)
        status = feed.status if feed is not None else None
        live = status.controller if status is not None else None
        if live != self._seen:
            self._seen = live
            self.live.content = (
                f"<div data-testid='live-controller'>Flying: <b>{html.escape(live or '?')}</b>"
                "</div>"
            )
            if live in self.choice.options:
                self.choice.value = live
        disarmed = status is not None and feed is not None and feed.alive
        disarmed = disarmed and status is not None and status.flight_state == "DISARMED"
        replay = status is not None and status.plant == "replay"
        self.button.disabled = not disarmed or replay
