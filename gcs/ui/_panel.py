"""What every panel that acts on the selected vehicle starts from."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from gcs.bus.messages import Status
from gcs.ui._bus import BusClient, VehicleFeed

__all__ = ["VehiclePanel", "live_status"]


class VehiclePanel:
    """A part of the page that acts on whichever vehicle the page has selected.

    Args:
        gui: Where to build (``server.gui``).
        bus: The UI's bus client.
        vehicle: Returns the selected vehicle id (or None).
        notify: Shows a one-line result to the client that acted (or to everyone).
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
        self._add_widgets(gui)

    def _add_widgets(self, gui: Any) -> None:
        """Adds the panel's widgets (a subclass's; called once, by the constructor)."""


def live_status(feed: VehicleFeed | None) -> Status | None:
    """The vehicle's last status while it is alive; None when it is lost or unknown."""
    if feed is None or not feed.alive:
        return None
    return feed.status
