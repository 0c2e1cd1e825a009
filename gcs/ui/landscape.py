"""The gain landscape of the loaded trajectory, in the Gains tab: a grid of two gains flown
in the batched simulator, drawn as a heatmap; a chosen cell is staged, so the predictor
previews it before anything flies.

Each cell flies the loaded trajectory from its start for up to 20 s with the gains flying,
but for the two swept ones, on the UI's model (``gcs ui --model``, else the paper's), as
``gcs tune sweep`` flies a cell (the metrics window, noise and seed are ``gcs sim``'s). The
cells fly 16 to a compiled call on a worker thread, so the page keeps drawing between
calls.
"""

from __future__ import annotations

import dataclasses
import html
import math
import threading
import time
from collections.abc import Callable
from typing import Any, Final, cast

import numpy as np
import numpy.typing as npt

from gcs.core.controller import CONTROLLER_KINDS, ControllerName
from gcs.core.estimator import MocapNoise
from gcs.core.settings import ALL_NAMES, ControllerSettings, check_gain
from gcs.core.trajectories import Trajectory
from gcs.core.vehicle_model import VehicleModel
from gcs.sim.batch import simulate_batch
from gcs.sim.runner import Scenario
from gcs.ui._staging import StagingHooks

__all__ = ["CHATTER_MAX", "LANDSCAPE_GAINS", "Landscape", "LandscapeView", "fly_landscape"]

FloatArray = npt.NDArray[np.float64]
LANDSCAPE_GAINS: Final = (
    "lambda_x",
    "lambda_y",
    "sigma_x",
    "sigma_y",
    "epsilon",
    "lambda_z",
    "sigma_z",
)
"""The gains a landscape can sweep."""
CHATTER_MAX: Final = 1.0
"""deg/tick: the best cell is the least RMSE among those that chatter no more."""
_CELLS_PER_CALL = 16
_DURATION_MAX_S = 20.0
_SYMBOL = {
    "lambda_x": "λx", "lambda_y": "λy", "lambda_z": "λz", "sigma_x": "σx", "sigma_y": "σy",
    "sigma_z": "σz", "epsilon": "ε",
}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Landscape:
    """A flown grid.

    Attributes:
        x_name, y_name: The swept gains.
        xs, ys: Their values, columns and rows.
        rmse_xy: √(RMSE x² + RMSE y²) per cell (rows × columns), mm.
        chatter: Chatter per cell, deg/tick.
        max_tilt: Largest commanded tilt per cell, deg.
        vehicle_seconds: Simulated vehicle-seconds flown.
        wall_seconds: How long it took, s.
    """

    x_name: str
    y_name: str
    xs: FloatArray
    ys: FloatArray
    rmse_xy: FloatArray
    chatter: FloatArray
    max_tilt: FloatArray
    vehicle_seconds: float
    wall_seconds: float

    def best(self) -> tuple[int, int] | None:
        """(row, column) of the least RMSE that chatters ≤ :data:`CHATTER_MAX` (None: no
        cell does)."""
        ok = np.where(self.chatter <= CHATTER_MAX, self.rmse_xy, np.inf)
        if not np.isfinite(ok).any():
            return None
        i, j = np.unravel_index(int(np.argmin(ok)), ok.shape)
        return int(i), int(j)

    def ranked(self) -> list[tuple[int, int]]:
        """Every cell, the best first: those within the chatter bound by RMSE, then the rest."""
        cells = [(i, j) for i in range(self.ys.size) for j in range(self.xs.size)]
        return sorted(cells, key=lambda c: (self.chatter[c] > CHATTER_MAX, float(self.rmse_xy[c])))


def fly_landscape(
    *,
    trajectory: Trajectory,
    controller: str,
    gains: dict[str, float],
    x: tuple[str, float, float, int],
    y: tuple[str, float, float, int],
    model: VehicleModel | None,
    progress: Callable[[int, int], None] | None = None,
) -> Landscape:
    """Flies every cell of the x × y grid.

    Args:
        trajectory: Flown from its start, for up to 20 s.
        controller: A built-in law's name.
        gains: The gains of every cell but the two swept, by bus name.
        x, y: (gain, low, high, count) of the columns and of the rows.
        model: The identified model, or None for the paper's plant.
        progress: Called with (cells flown, cells) after each compiled call.

    Raises:
        ValueError: One line naming what is wrong: an unknown or out-of-range gain, the
            same gain twice, a count outside [2, 16], or a law that cannot batch.
    """
    if controller not in CONTROLLER_KINDS:
        raise ValueError(f"landscape: controller {controller!r} is not a built-in law")
    axes = []
    for which, (name, lo, hi, n) in (("x", x), ("y", y)):
        if name not in LANDSCAPE_GAINS:
            raise ValueError(f"landscape {which}: gain must be one of {', '.join(LANDSCAPE_GAINS)}")
        check_gain(name, lo, who=f"landscape {which} low")
        check_gain(name, hi, who=f"landscape {which} high")
        if not lo < hi:
            raise ValueError(f"landscape {which}: low must be below high, got {lo:g} and {hi:g}")
        if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= 16:
            raise ValueError(
                f"landscape {which}: cells must be a whole number in [2, 16], got {n!r}"
            )
        axes.append(np.linspace(lo, hi, n))
    if x[0] == y[0]:
        raise ValueError(f"landscape: x and y must be different gains, both are {x[0]}")
    base = ControllerSettings().apply({k: v for k, v in gains.items() if k in ALL_NAMES})
    duration = min(trajectory.duration, _DURATION_MAX_S)
    template = Scenario(
        name="landscape",
        trajectory=trajectory,
        duration=duration,
        controller=cast(ControllerName, controller),
        pid_gains=base.pid_gains,
        options=base.options,
        plant="autopilot" if model is None else "identified",
        model=model,
        mocap=MocapNoise(),
    )
    xs, ys = axes
    cells = [
        dataclasses.replace(template, gains=base.gains.replace({x[0]: float(vx), y[0]: float(vy)}))
        for vy in ys
        for vx in xs
    ]
    start = time.perf_counter()
    rmse = np.empty(len(cells))
    chatter = np.empty(len(cells))
    tilt = np.empty(len(cells))
    flown = 0.0
    for k0 in range(0, len(cells), _CELLS_PER_CALL):
        batch = simulate_batch(cells[k0 : k0 + _CELLS_PER_CALL])
        flown += batch.sim_seconds
        for i in range(len(batch.scenarios)):
            s = batch.summary(i)
            rmse[k0 + i] = math.hypot(s["rmse_mm"]["x"], s["rmse_mm"]["y"])
            chatter[k0 + i] = s["chatter_deg_per_tick"]
            tilt[k0 + i] = s["max_tilt_cmd_deg"]
        if progress is not None:
            progress(min(k0 + _CELLS_PER_CALL, len(cells)), len(cells))
    shape = (ys.size, xs.size)
    return Landscape(
        x[0], y[0], xs, ys, rmse.reshape(shape), chatter.reshape(shape), tilt.reshape(shape),
        flown, time.perf_counter() - start,
    )  # fmt: skip


def _colour(value: float, lo: float, hi: float) -> str:
    """Viridis-like, dark (low RMSE) to yellow (high), on a log scale."""
    stops = ((68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37))
    if not math.isfinite(value):
        return "#bbbbbb"
    u = 0.0 if hi <= lo else (math.log(value) - math.log(lo)) / (math.log(hi) - math.log(lo))
    u = min(max(u, 0.0), 1.0) * (len(stops) - 1)
    k = min(int(u), len(stops) - 2)
    f = u - k
    rgb = [round(a + f * (b - a)) for a, b in zip(stops[k], stops[k + 1], strict=True)]
    return f"#{rgb[0]:02x}{rgb[1]:02x}{rgb[2]:02x}"


def landscape_html(land: Landscape, *, current: tuple[float, float] | None) -> str:
    """The heatmap as an HTML table: one coloured cell per gain pair with its RMSE (mm);
    ○ marks the best cell, × the nearest to the gains flying, and a striped cell chatters
    over the bound."""
    finite = land.rmse_xy[np.isfinite(land.rmse_xy) & (land.rmse_xy > 0)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (1.0, 1.0)
    best = land.best()
    near = None
    if current is not None:
        near = (
            int(np.argmin(np.abs(land.ys - current[1]))),
            int(np.argmin(np.abs(land.xs - current[0]))),
        )
    sx, sy = _SYMBOL[land.x_name], _SYMBOL[land.y_name]
    head = (
        f"<tr><th>{html.escape(sy)} \\ {html.escape(sx)}</th>"
        + "".join(f"<th>{v:.3g}</th>" for v in land.xs)
        + "</tr>"
    )
    body = ""
    for i in range(land.ys.size - 1, -1, -1):  # high y at the top, as on a plot
        body += f"<tr><th>{land.ys[i]:.3g}</th>"
        for j in range(land.xs.size):
            v = float(land.rmse_xy[i, j])
            mark = ("○" if best == (i, j) else "") + ("×" if near == (i, j) else "")
            over = land.chatter[i, j] > CHATTER_MAX
            ink = "#000" if v > math.sqrt(lo * hi) else "#fff"
            style = f"background:{_colour(v, lo, hi)};color:{ink}"
            if over:
                style += ";opacity:0.45"
            body += (
                f"<td style='{style}' data-testid='cell-{i}-{j}' title='chatter "
                f"{land.chatter[i, j]:.2f} °/tick, tilt {land.max_tilt[i, j]:.1f}°'>"
                f"{v:.1f}{mark}</td>"
            )
        body += "</tr>"
    rate = land.vehicle_seconds / land.wall_seconds if land.wall_seconds > 0 else math.nan
    return (
        "<div style='padding:0 0.75em;font-size:0.75em' data-testid='landscape'>"
        f"<b>RMSE √(x²+y²) mm</b> <span style='color:#666'>({land.rmse_xy.size} cells, "
        f"{land.vehicle_seconds:.0f} vehicle-s in {land.wall_seconds:.1f} s, {rate:.0f} "
        "vehicle-s/s)</span>"
        f"<table style='width:100%;text-align:center;border-collapse:collapse'>{head}{body}"
        "</table><div style='color:#666'>○ best with chatter ≤ 1 °/tick, × the gains flying; "
        "faded: chatters more. Stage a cell below to see it predicted.</div></div>"
    )


def cell_label(land: Landscape, cell: tuple[int, int]) -> str:
    i, j = cell
    return (
        f"{_SYMBOL[land.x_name]} {land.xs[j]:.3g}, {_SYMBOL[land.y_name]} {land.ys[i]:.3g}: "
        f"{land.rmse_xy[i, j]:.1f} mm, chatter {land.chatter[i, j]:.2f}"
    )


class LandscapeView:
    """The Landscape folder: two gains and their ranges, *Fly landscape*, the heatmap, and
    a cell to stage.

    Args:
        gui: Where to build (the Gains tab).
        hooks: The page's context, staging, model and notifications.
    """

    def __init__(self, gui: Any, *, hooks: StagingHooks) -> None:
        self.hooks = hooks
        self.landscape: Landscape | None = None
        self._busy = threading.Lock()
        self.flown = 0  # landscapes drawn (tests wait on it)
        with gui.add_folder("Landscape", expand_by_default=False):
            self.x_gain = gui.add_dropdown("x gain", LANDSCAPE_GAINS, initial_value="lambda_x")
            self.x_range = gui.add_vector2("x from, to", (1.0, 6.0), step=0.01)
            self.y_gain = gui.add_dropdown("y gain", LANDSCAPE_GAINS, initial_value="sigma_x")
            self.y_range = gui.add_vector2("y from, to", (0.5, 5.0), step=0.01)
            self.cells = gui.add_slider("Cells a side", min=2, max=16, step=1, initial_value=8)
            self.fly = gui.add_button("Fly landscape")
            self.fly.on_click(lambda e: self._start(e.client))
            self.progress = gui.add_html("")
            self.heatmap = gui.add_html("")
            self.choice = gui.add_dropdown("Cell", ("(fly a landscape first)",))
            self.stage_button = gui.add_button("Stage this cell", disabled=True)
            self.stage_button.on_click(lambda e: self._stage_choice(e.client))
        self._cells: dict[str, tuple[int, int]] = {}

    def _start(self, client: Any) -> None:
        ctx = self.hooks.context()
        if isinstance(ctx, str):
            self.hooks.notify(client, ctx, False)
            return
        if not self._busy.acquire(blocking=False):
            self.hooks.notify(client, "landscape: one is being flown already", False)
            return
        trajectory, controller, flying = ctx
        n = int(self.cells.value)
        x = (str(self.x_gain.value), float(self.x_range.value[0]), float(self.x_range.value[1]), n)
        y = (str(self.y_gain.value), float(self.y_range.value[0]), float(self.y_range.value[1]), n)
        threading.Thread(
            target=self._run, args=(client, trajectory, controller, flying, x, y),
            name="gcs-ui-landscape", daemon=True,
        ).start()  # fmt: skip

    def _run(self, client: Any, trajectory: Trajectory, controller: str,
             flying: dict[str, float], x: Any, y: Any) -> None:  # fmt: skip
        try:
            self.progress.content = "<div style='padding:0 0.75em'>flying the landscape…</div>"
            land = fly_landscape(
                trajectory=trajectory, controller=controller, gains=flying, x=x, y=y,
                model=self.hooks.model, progress=self._show_progress,
            )  # fmt: skip
        except ValueError as exc:
            self.progress.content = ""
            self.hooks.notify(client, str(exc), False)
            return
        finally:
            self._busy.release()
        self.landscape = land
        current = (flying.get(land.x_name, math.nan), flying.get(land.y_name, math.nan))
        self.heatmap.content = landscape_html(land, current=current)
        self._cells = {cell_label(land, c): c for c in land.ranked()}
        labels = tuple(self._cells)
        self.choice.options = labels
        self.choice.value = labels[0]
        self.stage_button.disabled = False
        self.progress.content = ""
        self.flown += 1

    def _show_progress(self, done: int, total: int) -> None:
        bar = round(20 * done / total)
        self.progress.content = (
            "<div style='padding:0 0.75em;font-family:monospace' data-testid='landscape-progress'>"
            f"[{'#' * bar}{'.' * (20 - bar)}] {done} of {total} cells</div>"
        )

    def _stage_choice(self, client: Any) -> None:
        land = self.landscape
        cell = self._cells.get(str(self.choice.value))
        if land is None or cell is None:
            self.hooks.notify(client, "landscape: fly a landscape first", False)
            return
        i, j = cell
        self.hooks.stage({land.x_name: float(land.xs[j]), land.y_name: float(land.ys[i])}, client)
