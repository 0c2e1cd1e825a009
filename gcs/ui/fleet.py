"""Several vehicles at once: one colour per vehicle, shared by its tag in the 3D view and
its trace in the overlay plot of every vehicle's tracking error (a teacher's ``gcs demo
--vehicles 3``; the other plots follow the selected vehicle only)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.ui._buffer import COL
from gcs.ui.plots import AXES

__all__ = ["FLEET_COLOURS", "FleetPlot", "fleet_colour", "tracking_error_mm"]

FloatArray = npt.NDArray[np.float64]
FLEET_COLOURS: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
    (148, 103, 189), (140, 86, 75), (227, 119, 194), (23, 190, 207),
)  # fmt: skip
"""Matplotlib's tab10 without its grey and olive: told apart on a projector."""
MAX_VEHICLES = len(FLEET_COLOURS)
POINTS = 300  # over the window: 20 a second for 15 s


def fleet_colour(index: int) -> tuple[int, int, int]:
    """The colour of the ``index``-th vehicle in sorted order."""
    return FLEET_COLOURS[index % len(FLEET_COLOURS)]


def _hex(rgb: tuple[int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def tracking_error_mm(rows: FloatArray, ago_s: FloatArray) -> FloatArray:
    """|position − reference| in mm at ``ago_s`` seconds before the newest row (NaN where
    the rows do not reach back that far).

    Args:
        rows: Telemetry ring rows, oldest first (columns of ``gcs.ui._buffer``).
        ago_s: Times before the newest row, s (≤ 0, increasing).
    """
    out = np.full(len(ago_s), np.nan)
    if len(rows) < 2:
        return out
    t = rows[:, COL["t"]]
    err = rows[:, [COL["x"], COL["y"], COL["z"]]] - rows[:, [COL["xd"], COL["yd"], COL["zd"]]]
    norm = np.linalg.norm(err, axis=1) * 1e3
    at = t[-1] + ago_s
    inside = at >= t[0]
    out[inside] = np.interp(at[inside], t, norm)
    return out


class FleetPlot:
    """The overlay plot of every vehicle's tracking error, shown with two or more.

    Args:
        gui: The GUI API.
        container: The folder it lives in (a plot made again later, from the render
            thread, must go back there).
        window_s: Time shown, s.
    """

    def __init__(self, gui: Any, *, container: Any, window_s: float = 15.0) -> None:
        self.window_s = window_s
        self.ago = np.linspace(-window_s, 0.0, POINTS)
        self.vehicles: tuple[str, ...] = ()
        self._order: dict[str, int] = {}  # first seen, first coloured: colours never move
        self._gui = gui
        self._container = container
        self.handle = self._new_plot(())

    def _new_plot(self, names: tuple[str, ...], order: float | None = None) -> Any:
        # One series per vehicle; a new vehicle makes a new plot in the old one's place,
        # since its series and its data must reach the page in one message.
        empty = np.full(POINTS, np.nan)
        with self._container:
            return self._gui.add_uplot(
                (self.ago, *(empty for _ in range(max(1, len(names))))),
                self._series(names),
                title="tracking error |e| (mm), every vehicle",
                scales={"x": {"time": False, "range": [-self.window_s, 0.0]}},
                axes=AXES,
                aspect=2.2,
                visible=len(names) >= 2,
                order=order,
            )

    def colour_of(self, vehicle: str) -> tuple[int, int, int]:
        """The vehicle's colour: the next free one the first time it is asked for."""
        index = self._order.setdefault(vehicle, len(self._order))
        return fleet_colour(index)

    def update(self, rings: dict[str, FloatArray]) -> bool:
        """Redraws from each vehicle's ring rows; hidden (False) with fewer than two."""
        for v in sorted(rings):
            self.colour_of(v)
        names = tuple(sorted(rings, key=self._order.__getitem__))[:MAX_VEHICLES]
        shown = len(names) >= 2
        if not shown:
            if self.handle.visible:
                self.handle.visible = False
            return False
        traces = [tracking_error_mm(rings[v], self.ago) for v in names]
        if names != self.vehicles:
            self.vehicles = names
            order = self.handle.order
            self.handle.remove()
            self.handle = self._new_plot(names, order)
        self.handle.data = (self.ago, *traces)
        return True

    def _series(self, names: tuple[str, ...]) -> tuple[dict[str, Any], ...]:
        if not names:
            return ({"label": "s ago"}, {"label": "–", "stroke": "#888888", "width": 1.5})
        return (
            {"label": "s ago"},
            *({"label": v, "stroke": _hex(self.colour_of(v)), "width": 2.0} for v in names),
        )
