"""What every panel that acts on the selected vehicle starts from."""

from __future__ import annotations

import html
from collections.abc import Callable

import viser

from gcs.bus.messages import Status
from gcs.ui._bus import BusClient, VehicleFeed

__all__ = ["Notify", "VehiclePanel", "live_status"]

Notify = Callable[[viser.ClientHandle | None, str, bool], None]
"""Shows a one-line result (text, ok) to the browser that acted (None: nobody)."""


class VehiclePanel:
    """A part of the page that acts on whichever vehicle the page has selected.

    Args:
        gui: Where to build (``server.gui``).
        bus: The UI's bus client.
        vehicle: Returns the selected vehicle id (or None).
        notify: Shows a one-line result to the client that acted (or to everyone).

    Attributes:
        result: The panel's one-line result box (a subclass adds it), or None.
        last_result: The text of the last result shown.
    """

    result: viser.GuiMarkdownHandle | None = None

    def __init__(
        self,
        gui: viser.GuiApi,
        bus: BusClient,
        *,
        vehicle: Callable[[], str | None],
        notify: Notify,
    ) -> None:
        self.gui = gui
        self.bus = bus
        self.vehicle = vehicle
        self.notify = notify
        self.last_result = ""
        self._add_widgets(gui)

    def _add_widgets(self, gui: viser.GuiApi) -> None:
        """Adds the panel's widgets (a subclass's; called once, by the constructor)."""

    def show(self, client: viser.ClientHandle | None, text: str, ok: bool) -> bool:
        """Shows one result line in the panel and to the browser that acted; returns ``ok``
        (the one result helper of every panel)."""
        self.last_result = text
        if self.result is not None:
            self.result.content = ("✔ " if ok else "✖ ") + html.escape(text)
        self.notify(client, text, ok)
        return ok


def live_status(feed: VehicleFeed | None) -> Status | None:
    """The vehicle's last status while it is alive; None when it is lost or unknown."""
    if feed is None or not feed.alive:
        return None
    return feed.status
