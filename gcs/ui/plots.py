"""Live plots (viser's uPlot), timed by the telemetry's own timestamps.

The time axis is "seconds before the newest sample", pinned to [-window, 0]: an
auto-ranged time axis can freeze uPlot's window (docs/architecture.md), and a pinned one keeps the
newest sample at the right edge however late a frame is drawn.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.core import palette
from gcs.ui._buffer import COL

__all__ = ["AXES", "MIN_SPANS", "PLOT_SPECS", "LivePlots", "PlotSpec"]

FloatArray = npt.NDArray[np.float64]
WINDOW_S = 15.0
POINTS_PER_S = 30.0  # decimated from 120 Hz: 450 points a series over 15 s, smooth

PlotSpec = tuple[str, tuple[tuple[str, str, float, str], ...]]
"""(title, [(label, column, scale, colour)]); scale converts SI to what a person reads."""

PLOT_SPECS: tuple[PlotSpec, ...] = (
    (
        "x / xd (m)",
        (("x", "x", 1.0, palette.MEASURED), ("xd", "xd", 1.0, palette.REFERENCE)),
    ),
    (
        "y / yd (m)",
        (("y", "y", 1.0, palette.MEASURED), ("yd", "yd", 1.0, palette.REFERENCE)),
    ),
    (
        "z / zd (m)",
        (("z", "z", 1.0, palette.MEASURED), ("zd", "zd", 1.0, palette.REFERENCE)),
    ),
    (
        "sliding variables s",
        (
            ("s_x", "s_x", 1.0, palette.axis_colour("x")),
            ("s_y", "s_y", 1.0, palette.axis_colour("y")),
            ("s_z", "s_z", 1.0, palette.axis_colour("z")),
            ("s_ψ", "s_psi", 1.0, palette.axis_colour("psi")),
        ),
    ),
    (
        "commanded roll φd / pitch θd (deg)",
        (
            ("φd", "roll_d", 180.0 / math.pi, palette.COMMAND[0]),
            ("θd", "pitch_d", 180.0 / math.pi, palette.COMMAND[1]),
        ),
    ),
    ("thrust u1 (N)", (("u1", "thrust", 1.0, palette.THRUST),)),
)


def fit_range(
    current: tuple[float, float] | None, lo: float, hi: float, *, min_span: float = 0.02
) -> tuple[float, float] | None:
    """The y range to show for data in [lo, hi]: the current one while it fits and is not
    more than four times too wide, else a new one with 10 % margins (None: keep)."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    span = max(hi - lo, min_span)
    if current is not None:
        c_lo, c_hi = current
        if c_lo <= lo and hi <= c_hi and (c_hi - c_lo) <= 4.0 * span:
            return None
    return (lo - 0.1 * span, hi + 0.1 * span)


Y_AXIS_PX = 60.0
"""Width of a plot's y axis (values, gap, ticks), CSS px. uPlot's default 50 cut the minus
off a five-character value such as -0.005, which then read 0.005."""
AXES: tuple[dict[str, Any], ...] = ({}, {"size": Y_AXIS_PX})
"""uPlot's axes for every live plot: the x axis as uPlot draws it, the y axis widened."""

MIN_SPANS = (0.02, 0.02, 0.02, 0.02, 0.5, 0.2)  # m, m, m, s, deg, N: flat data stays legible


class LivePlots:
    """A column of live plots of the selected vehicle.

    Args:
        gui: Where to build.
        specs: The plots, top to bottom.
        min_spans: Smallest y span of each plot, in its units (flat data stays legible).
        window_s: Time shown, s.
        aspect: Width over height of each plot.
        visible: Shown at first; a hidden column is not sent (it costs the page nothing).
    """

    def __init__(
        self,
        gui: Any,
        *,
        specs: tuple[PlotSpec, ...] = PLOT_SPECS,
        min_spans: tuple[float, ...] = (),
        window_s: float = WINDOW_S,
        aspect: float = 2.2,
        visible: bool = True,
    ) -> None:
        self.window_s = window_s
        self.specs = specs
        self.min_spans = min_spans or MIN_SPANS
        if len(self.min_spans) != len(specs):
            raise ValueError(f"plots: {len(specs)} plots need as many min_spans")
        self.handles: list[Any] = []
        self._visible = visible
        empty = np.array([-window_s, 0.0])
        for title, series in specs:
            cfg: list[dict[str, Any]] = [{"label": "s ago"}]
            cfg += [
                {"label": label, "stroke": colour, "width": 1.5} for label, _, _, colour in series
            ]
            # Gain changes: points only, at the first series' value when the revision moved.
            cfg.append(
                {
                    "label": "gain change",
                    "stroke": "#000000",
                    "width": 0,
                    "points": {"show": True, "size": 9, "fill": "#ffcc00", "stroke": "#000000"},
                }
            )
            data = (empty, *(np.full(2, np.nan) for _ in range(len(series) + 1)))
            self.handles.append(
                gui.add_uplot(
                    data,
                    tuple(cfg),
                    title=title,
                    scales={"x": {"time": False, "range": [-window_s, 0.0]}},
                    axes=AXES,
                    aspect=aspect,
                    visible=visible,
                )
            )
        self.frames = 0
        self._ranges: list[tuple[float, float] | None] = [None] * len(self.handles)

    @property
    def visible(self) -> bool:
        """Whether the column is shown (and redrawn)."""
        return self._visible

    @visible.setter
    def visible(self, shown: bool) -> None:
        self._visible = shown
        for handle in self.handles:
            handle.visible = shown

    def update(self, rows: FloatArray) -> bool:
        """Redraws from ring rows (oldest first); False when hidden or nothing to draw."""
        if not self._visible or len(rows) < 2:
            return False
        t = rows[:, COL["t"]]
        recent = rows[t >= t[-1] - self.window_s]
        step = max(1, round(len(recent) / (self.window_s * POINTS_PER_S)))
        # Keep the newest sample whatever the stride.
        pick = recent[::-1][::step][::-1]
        ago = pick[:, COL["t"]] - recent[-1, COL["t"]]
        rev = recent[:, COL["gains_rev"]]
        changed_t = recent[1:, COL["t"]][np.diff(rev) != 0]
        mark_idx = np.searchsorted(pick[:, COL["t"]], changed_t).clip(0, len(pick) - 1)
        for k, (handle, (_, series)) in enumerate(zip(self.handles, self.specs, strict=True)):
            cols = [pick[:, COL[col]] * scale for _, col, scale, _ in series]
            marks = np.full(len(pick), np.nan)
            marks[mark_idx] = cols[0][mark_idx]
            self._fit(k, handle, cols)
            handle.data = (ago, *cols, marks)
        self.frames += 1
        return True

    def _fit(self, k: int, handle: Any, cols: list[FloatArray]) -> None:
        # The y range is set here rather than by uPlot: its auto-range turns to NaN on a
        # series with no finite value (the gain-change markers, most of the time), and a
        # range that only moves when the data leaves it keeps the traces from breathing.
        stacked = np.concatenate(cols)
        stacked = stacked[np.isfinite(stacked)]
        if len(stacked) == 0:
            return
        new = fit_range(
            self._ranges[k],
            float(stacked.min()),
            float(stacked.max()),
            min_span=self.min_spans[k],
        )
        if new is not None:
            self._ranges[k] = new
            handle.scales = {
                "x": {"time": False, "range": [-self.window_s, 0.0]},
                "y": {"auto": False, "range": [new[0], new[1]]},
            }
