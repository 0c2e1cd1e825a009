"""The tuning view: one axis's gains, its RMSE and its two plots together, in the left
panel, so that an operator tuning λx while the vehicle flies sees x against xd, the sliding
variable s_x and the numbers without scrolling (1280×720 and up).

The left panel shows either every plot or one axis's view (the *Show* dropdown). The plots
that are hidden are not sent, so a tuning view costs the page two plots, not six.
"""

from __future__ import annotations

import html
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.core import palette
from gcs.ui._rmse import PAPER_FIGURES_MM
from gcs.ui.gains import GAIN_SYMBOLS, GainPanel
from gcs.ui.panels import RmsePanel
from gcs.ui.plots import LivePlots, PlotSpec

__all__ = ["AXES", "SHOW_ALL", "TuneView", "axis_specs"]

FloatArray = npt.NDArray[np.float64]
SHOW_ALL = "all plots"
AXES: tuple[str, ...] = ("x", "y", "z", "psi")
_AXIS_LABEL = {"x": "x", "y": "y", "z": "z", "psi": "ψ"}
_DEG = 180.0 / math.pi


def axis_specs(axis: str) -> tuple[PlotSpec, ...]:
    """The tuning view's two plots of ``axis``: the axis against its reference, and its
    sliding variable s (the paper's eq. 10)."""
    label = _AXIS_LABEL[axis]
    if axis == "psi":
        track: PlotSpec = (
            "ψ / ψd (deg)",
            (("ψ", "psi", _DEG, palette.MEASURED), ("ψd", "psid", _DEG, palette.REFERENCE)),
        )
    else:
        track = (
            f"{label} / {label}d (m)",
            (
                (label, axis, 1.0, palette.MEASURED),
                (f"{label}d", f"{axis}d", 1.0, palette.REFERENCE),
            ),
        )
    surface: PlotSpec = (
        f"sliding variable s_{label}",
        ((f"s_{label}", f"s_{axis}", 1.0, palette.SLIDING),),
    )
    return (track, surface)


class TuneView:
    """The *Show* dropdown and, per axis, its RMSE line, plots and gain sliders.

    Args:
        gui: Where to build (inside the left panel's tab).
        gains: The gain panel whose sliders these mirror.
        rmse: The RMSE panel whose figures the line shows.
        all_plots: The panel's full column of plots, hidden while an axis is tuned.
    """

    def __init__(
        self, gui: Any, *, gains: GainPanel, rmse: RmsePanel, all_plots: LivePlots
    ) -> None:
        self.rmse = rmse
        self.all_plots = all_plots
        self.show = gui.add_dropdown(
            "Show",
            (SHOW_ALL, *(f"tune {_AXIS_LABEL[a]}" for a in AXES)),
            initial_value=SHOW_ALL,
            hint="tune one axis: its gains, RMSE and two plots together, without scrolling",
        )
        self.line = gui.add_html("")
        self.line.visible = False
        self.plots: dict[str, LivePlots] = {}
        self.folders: dict[str, Any] = {}
        for axis in AXES:
            folder = gui.add_folder(f"Gains of {_AXIS_LABEL[axis]}", visible=False)
            with folder:
                gains.add_mirror(gui, (f"lambda_{axis}", f"sigma_{axis}", "epsilon"))
            self.folders[axis] = folder
            self.plots[axis] = LivePlots(
                gui, specs=axis_specs(axis), min_spans=(0.02 if axis != "psi" else 0.5, 0.02),
                aspect=2.6, visible=False,
            )  # fmt: skip
        self.show.on_update(lambda _: self.apply())
        self._text = ""

    @property
    def axis(self) -> str | None:
        """The axis being tuned (None: every plot is shown)."""
        value = str(self.show.value)
        for a in AXES:
            if value == f"tune {_AXIS_LABEL[a]}":
                return a
        return None

    def apply(self) -> None:
        """Shows what the *Show* dropdown says."""
        axis = self.axis
        self.all_plots.visible = axis is None
        self.line.visible = axis is not None
        for a in AXES:
            self.folders[a].visible = a == axis
            self.plots[a].visible = a == axis
        self._text = ""

    def update(self, rows: FloatArray) -> bool:
        """Redraws the tuned axis's plots (False when none is tuned or nothing to draw)."""
        axis = self.axis
        return axis is not None and self.plots[axis].update(rows)

    def update_line(self) -> None:
        """The tuned axis's RMSE: the last 10 s, since start, the last lap, the paper's."""
        axis = self.axis
        if axis is None:
            return
        text = self.render_line(axis)
        if text != self._text:
            self._text = text
            self.line.content = text

    def render_line(self, axis: str) -> str:
        k = AXES.index(axis)
        window, total, laps = self.rmse.rows()
        unit = "°" if axis == "psi" else "mm"

        def fmt(row: Any) -> str:
            v = row.rmse[k] if row is not None else math.nan
            return f"{v:.2f}" if math.isfinite(v) and row.samples else "–"

        paper = PAPER_FIGURES_MM.get(self.rmse.trajectory or "", {}).get(axis)
        parts = [
            f"<b>last {self.rmse.tracker.window_s:g} s {fmt(window)}</b>",
            f"since start {fmt(total)}",
            f"last lap {fmt(laps[-1] if laps else None)}",
        ]
        if paper is not None:
            parts.append(f"paper {paper}")
        symbol = GAIN_SYMBOLS.get(f"lambda_{axis}", axis)
        return (
            f"<div style='padding:0 0.75em;font-size:0.85em' data-testid='tune-line'>"
            f"RMSE {html.escape(_AXIS_LABEL[axis])} ({unit}): {' · '.join(parts)}"
            f"<div style='font-size:0.8em;color:#666'>{html.escape(symbol)} sets how fast the "
            "error decays on the surface; σ how hard the switching pushes; ε the boundary "
            "layer (smaller: tighter, more chatter)</div></div>"
        )
