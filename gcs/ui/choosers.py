"""Choosers for what the controller process loaded: its controller, its sim disturbances.

What can be chosen comes from the vehicle's own configuration (``controllers`` and
``plant_options``), since the controller process, not the UI, loaded the plugins; each
plugin's inputs are built from the parameters it declared. The controller's checks stay
the authority: a bad value, or a switch it does not allow now, is refused there, and the
refusal is shown.
"""

from __future__ import annotations

import html
import json
from typing import Any

from gcs.ui._bus import VehicleFeed
from gcs.ui._inputs import add_param_input
from gcs.ui._panel import VehiclePanel, live_status

__all__ = ["ControllerPanel", "DisturbancePanel"]


def _catalog(config: dict[str, Any] | None, key: str = "controllers") -> list[dict[str, Any]]:
    """The well-formed entries of a config's catalog ``key`` (others are skipped)."""
    raw = config.get(key) if isinstance(config, dict) else None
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


class _Chooser(VehiclePanel):
    """A dropdown over a config catalog, each entry's inputs, and the buttons below.

    Args:
        gui: The viser GUI API (inside the tab it belongs to).
        bus: The UI's bus client.
        vehicle: Returns the selected vehicle id.
        notify: Shows one line to the browser that acted.
    """

    catalog_key = ""  # the config's list this chooser offers
    label = ""  # the dropdown's label
    title = ""  # the folder's title
    hint = ""  # the dropdown's hint

    def _add_widgets(self, gui: Any) -> None:
        self._seen: str | None = None  # what the vehicle reported last
        self.folder = gui.add_folder(self.title)
        with self.folder:
            self.live = gui.add_html("")
            self.choice = gui.add_dropdown(self.label, ("(none loaded)",), hint=self.hint)
            self.result = gui.add_markdown("")
            self._buttons()
        self.choice.on_update(lambda e: self._show_inputs())
        self.inputs: dict[str, dict[str, Any]] = {}
        self.folders: dict[str, Any] = {}
        self._key = ""

    def _buttons(self) -> None:
        raise NotImplementedError

    @property
    def _first_button(self) -> Any:
        raise NotImplementedError

    def _build(self, catalog: list[dict[str, Any]]) -> None:
        """(Re)builds the options and each plugin's inputs for a new catalog."""
        for folder in self.folders.values():
            folder.remove()
        # Built aside and swapped in at the end: a button's callback (viser's thread pool)
        # reads them meanwhile.
        folders: dict[str, Any] = {}
        inputs: dict[str, dict[str, Any]] = {}
        names = tuple(str(e["name"]) for e in catalog)
        current = self.choice.value
        self.choice.options = names
        self.choice.value = current if current in names else names[0]
        gui = self.gui
        for entry in catalog:
            if not entry["params"] and not entry.get("summary"):
                continue
            with self.folder:
                # Just above the buttons: choose, set, then send, top to bottom.
                folder = gui.add_folder(
                    f"{entry['name']} parameters", order=self._first_button.order - 0.5
                )
            with folder:
                summary = entry.get("summary")
                if isinstance(summary, str) and summary:
                    gui.add_markdown(f"*{html.escape(summary)}*")
                inputs[entry["name"]] = {
                    p["name"]: add_param_input(
                        gui, name=p["name"], kind=p.get("kind"), default=p.get("default")
                    )
                    for p in entry["params"]
                }
            folders[entry["name"]] = folder
        self.folders, self.inputs = folders, inputs
        self._seen = None  # the live choice is shown again over the new options
        self._show_inputs()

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

    def _send(self, command: str, body: dict[str, Any], done: str, client: Any) -> None:
        vehicle = self.vehicle()
        if vehicle is None:
            text, ok = f"{command}: no vehicle selected", False
        else:
            reply = self.bus.command(vehicle, command, body)
            ok = reply.ok
            text = f"{done} ({vehicle})" if ok else str(reply.error)
        self.show(client, text, ok)

    def _sync_catalog(self, feed: VehicleFeed | None) -> bool:
        """Rebuilds for a new catalog; whether there is one."""
        catalog = _catalog(feed.config if feed is not None else None, self.catalog_key)
        key = json.dumps(catalog, sort_keys=True, default=str)
        if key != self._key and catalog:
            self._key = key
            self._build(catalog)
        return bool(catalog)

    def _show_live(self, text: str) -> None:
        content = f"<div data-testid='live-{self.catalog_key}'>{text}</div>"
        if self.live.content != content:
            self.live.content = content


class ControllerPanel(_Chooser):
    """The law that flies: a built-in or a controller plugin, switched while DISARMED
    (arguments as :class:`_Chooser`'s)."""

    catalog_key = "controllers"
    label = "Controller"
    title = "Controller"
    hint = "the law that flies; switch while DISARMED"

    on_chosen: Any = None
    """Called with the law a browser chose in the dropdown (not yet sent): the predictor
    flies it ahead beside the law flying."""

    def _buttons(self) -> None:
        self.button = self.gui.add_button("Use this controller", disabled=True)
        self.button.on_click(lambda e: self.send(e.client))
        self.choice.on_update(self._chosen)

    def _chosen(self, event: Any) -> None:
        if event.client is not None and self.on_chosen is not None:
            self.on_chosen(str(self.choice.value))

    @property
    def _first_button(self) -> Any:
        return self.button

    def send(self, client: Any) -> None:
        """Asks the selected vehicle to fly the chosen controller; shows its answer."""
        name = str(self.choice.value)
        body: dict[str, Any] = {"name": name}
        params = self.params(name)
        if params:
            body["params"] = params
        self._send("controller", body, f"controller: {name} flies", client)

    def update(self, feed: VehicleFeed | None) -> None:
        """Follows the vehicle: its catalog, its live controller, whether it may switch."""
        self._sync_catalog(feed)
        status = feed.status if feed is not None else None
        live = status.controller if status is not None else None
        self._show_live(f"Flying: <b>{html.escape(live or '?')}</b>")
        if live != self._seen and live in self.choice.options:
            self._seen = live
            self.choice.value = live
        alive = live_status(feed)
        ok = alive is not None and alive.flight_state == "DISARMED" and alive.plant != "replay"
        self.button.disabled = not ok


class DisturbancePanel(_Chooser):
    """Plant plugins (a gust, ground effect…) switched on and off on the sim vehicle, in
    any flight state (arguments as :class:`_Chooser`'s)."""

    catalog_key = "plant_options"
    label = "Disturbance"
    title = "Disturbances (sim)"
    hint = "a plant plugin's force on the sim vehicle; its clock starts at Switch on"

    def _buttons(self) -> None:
        self.on_button = self.gui.add_button("Switch on", disabled=True)
        self.off_button = self.gui.add_button("Switch all off", disabled=True)
        self.on_button.on_click(lambda e: self.switch_on(e.client))
        self.off_button.on_click(
            lambda e: self._send("plant_options", {"options": []}, "disturbances off", e.client)
        )

    @property
    def _first_button(self) -> Any:
        return self.on_button

    def switch_on(self, client: Any) -> None:
        """Replaces the vehicle's disturbances with the chosen one and its inputs."""
        name = str(self.choice.value)
        body = {"options": [{"name": name, "params": self.params(name)}]}
        self._send("plant_options", body, f"{name} on", client)

    def update(self, feed: VehicleFeed | None) -> None:
        """Follows the vehicle: its catalog, what is on, whether its plant is the sim's."""
        have = self._sync_catalog(feed)
        status = feed.status if feed is not None else None
        on = list(status.plant_options) if status is not None else []
        self._show_live(f"On: <b>{html.escape(', '.join(on) or 'none')}</b>")
        alive = live_status(feed)
        sim = alive is not None and alive.plant == "sim"
        self.on_button.disabled = not (sim and have)
        self.off_button.disabled = not (sim and on)
