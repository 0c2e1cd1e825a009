"""The Lessons tab: a lesson's page, one button to set it up, its variants, and the one
metric to watch, computed live from the telemetry the UI already receives.

Setting up sends the same acknowledged commands an operator would (arm, takeoff, gains,
trajectory, start), on a worker thread so that the browser never waits on a flight.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gcs.core.smc import SlidingModeGains
from gcs.lessons import LESSONS, Lesson, get_lesson
from gcs.ui._buffer import COL
from gcs.ui._bus import BusClient, VehicleFeed
from gcs.ui.plots import MIN_SPANS, PLOT_SPECS, LivePlots

__all__ = ["LessonPanel", "lesson_assets", "lesson_metric", "set_up_lesson"]

_log = logging.getLogger(__name__)
WINDOW_S = 2.0  # chatter and offset: the last two seconds
RMSE_WINDOW_S = 10.0  # one lap of the lessons' circle
HOVER_WAIT_S = 25.0

LESSON_PLOTS: dict[str, tuple[int, ...]] = {
    "error_x": (0,),
    "offset_x": (0,),
    "chatter": (4,),  # commanded roll φd / pitch θd: chattering is seen there
    "rmse_ratio": (0, 1),
    "rmse": (0, 1),
}
"""Each metric's plots, by index into :data:`gcs.ui.plots.PLOT_SPECS`: the lesson shows
them first, right under its metric, so a room sees the metric and the curve together."""

FULL_SIZE_CSS = (
    "<style>.mantine-Modal-content{flex:0 0 min(1400px,94vw)!important;"
    "max-width:94vw!important}.mantine-Modal-body img{width:auto!important;"
    "max-width:100%!important;max-height:calc(100vh - 200px)!important;"
    "height:auto!important}</style>"
)


def lesson_assets() -> Path:
    """``web_assets/lessons/`` of the checkout."""
    return Path(__file__).resolve().parents[2] / "web_assets" / "lessons"


def lesson_page(lesson: Lesson) -> tuple[str, str]:
    """The lesson's markdown as (text, pictures): the picture lines apart, because viser
    inlines an image by a greedy match that would swallow the text after it."""
    try:
        text = (lesson_assets() / lesson.page).read_text(encoding="utf-8")
    except OSError:
        return f"# {lesson.title}\n\n(page {lesson.page} not found)\n\n{lesson.expect}", ""
    lines = text.splitlines()
    pictures = [line for line in lines if line.startswith("![")]
    body = [line for line in lines if not line.startswith("![")]
    return "\n".join(body), "\n\n".join(pictures)


def lesson_metric(lesson: Lesson, rows: Any) -> str:
    """The lesson's metric over telemetry rows (columns of :data:`gcs.ui._buffer.COL`)."""
    if rows is None or len(rows) < 3:
        return "waiting for telemetry"
    t = rows[:, COL["t"]]
    ex = rows[:, COL["x"]] - rows[:, COL["xd"]]
    ey = rows[:, COL["y"]] - rows[:, COL["yd"]]
    recent = t >= t[-1] - WINDOW_S
    if lesson.watch == "error_x":
        return f"x error now **{1e3 * ex[-1]:+.0f} mm**"
    if lesson.watch == "offset_x":
        return f"x offset (mean, last 2 s) **{1e3 * float(np.mean(ex[recent])):+.1f} mm**"
    if lesson.watch == "chatter":
        pitch = rows[recent, COL["pitch_d"]]
        chatter = float(np.degrees(np.mean(np.abs(np.diff(pitch))))) if pitch.size > 1 else 0.0
        return f"chatter (mean |Δθd|, last 2 s) **{chatter:.2f} °/tick**"
    lap = t >= t[-1] - RMSE_WINDOW_S
    rx = 1e3 * float(np.sqrt(np.mean(ex[lap] ** 2)))
    ry = 1e3 * float(np.sqrt(np.mean(ey[lap] ** 2)))
    if lesson.watch == "rmse_ratio":
        ratio = ry / rx if rx > 1e-9 else float("nan")
        return f"RMSE y / x **{ratio:.2f}** (x {rx:.1f} mm, y {ry:.1f} mm, last 10 s)"
    return f"RMSE x **{rx:.1f} mm**, y **{ry:.1f} mm** (last 10 s)"


def _wait_state(bus: BusClient, vehicle: str, wanted: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        feed = bus.vehicles.get(vehicle)
        if feed is not None and feed.status is not None and feed.status.flight_state == wanted:
            return True
        time.sleep(0.05)
    return False


def lesson_gains(lesson: Lesson, variant: dict[str, float] | None = None) -> dict[str, float]:
    """The gains a lesson sends: every gain it or its variants touch, at the lesson's value
    or Table I's, then the variant's."""
    table = SlidingModeGains().as_dict()
    names = set(lesson.gains)
    for v in lesson.variants:
        names |= set(v.gains)
    out = {n: float(lesson.gains.get(n, table.get(n, 0.0))) for n in sorted(names)}
    out.update(variant or {})
    return out


def lesson_controller(lesson: Lesson, index: int, started_with: str | None) -> str:
    """The controller vehicle ``index`` of ``lesson`` flies: the lesson's own, except that a
    lesson flown by ``smc`` takes the one its process was started with (``gcs demo
    --lesson NAME --controller X``, as :meth:`VehicleSpec.controller_args` does)."""
    spec = lesson.vehicles[min(index, len(lesson.vehicles) - 1)]
    if spec.controller == "smc" and started_with:
        return started_with
    return spec.controller


def set_up_lesson(
    bus: BusClient, vehicle: str, lesson: Lesson, *, index: int = 0
) -> tuple[bool, str]:
    """Flies ``lesson``'s set-up on ``vehicle`` (its ``index``-th vehicle): its controller,
    hover at 1 m, its gains, its trajectory, start. Returns (ok, one line saying what
    happened or what refused)."""
    feed = bus.vehicles.get(vehicle)
    state = feed.status.flight_state if feed is not None and feed.status is not None else None
    config = feed.config if feed is not None and isinstance(feed.config, dict) else {}
    started = config.get("started_with")  # not `controller`: that follows every switch
    wanted = lesson_controller(lesson, index, started if isinstance(started, str) else None)
    live = feed.status.controller if feed is not None and feed.status is not None else wanted
    if live != wanted:
        # The controller switches only on the ground; a vehicle in the air is left alone.
        if state not in (None, "DISARMED", "ESTOP"):
            return False, f"{vehicle}: flies {live}; land it so the lesson can switch to {wanted}"
        if state == "ESTOP":
            bus.command(vehicle, "reset")
            bus.command(vehicle, "disarm")
            state = "DISARMED"
        reply = bus.command(vehicle, "controller", {"name": wanted})
        if not reply.ok:
            return False, f"{vehicle}: {reply.error}"
    if state in ("TRACKING", "TAKEOFF", "LANDING"):
        bus.command(vehicle, "hold")
        _wait_state(bus, vehicle, "HOVER", HOVER_WAIT_S)
    elif state in (None, "DISARMED", "ESTOP"):
        if state == "ESTOP":
            bus.command(vehicle, "reset")
        for name, body in (("arm", {}), ("takeoff", {"height": 1.0})):
            reply = bus.command(vehicle, name, body)
            if not reply.ok:
                return False, f"{vehicle}: {reply.error}"
        if not _wait_state(bus, vehicle, "HOVER", HOVER_WAIT_S):
            return False, f"{vehicle}: did not reach HOVER in {HOVER_WAIT_S:g} s"
    steps: list[tuple[str, dict[str, Any]]] = []
    gains = lesson_gains(lesson)
    if gains:
        steps.append(("gains", {"gains": gains}))
    steps += [("trajectory", dict(lesson.trajectory)), ("start", {})]
    for name, body in steps:
        reply = bus.command(vehicle, name, body)
        if not reply.ok:
            return False, f"{vehicle}: {reply.error}"
    return True, f"{vehicle}: {lesson.name} set up"


class LessonPanel:
    """The Lessons tab.

    Args:
        gui: Where to build it (inside the tab).
        bus: The UI's bus client.
        notify: Shows a one-line result to the client that acted.
        initial: The lesson shown first (``gcs lesson NAME``).
        estop: What the full-size figure's E-STOP does, with the browser that pressed it.
    """

    def __init__(
        self,
        gui: Any,
        bus: BusClient,
        *,
        notify: Callable[[Any, str, bool], None],
        initial: str | None = None,
        estop: Callable[[Any], None] | None = None,
    ) -> None:
        self.bus = bus
        self.notify = notify
        self.estop: Callable[[Any], None] = estop or (lambda client: None)
        first = get_lesson(initial).name if initial else next(iter(LESSONS))
        self.select = gui.add_dropdown("Lesson", tuple(LESSONS), initial_value=first)
        self.setup = gui.add_button("Set up this lesson", color="green")
        self.variants: dict[str, Any] = {}
        for name, lesson in LESSONS.items():
            if lesson.variants:
                group = gui.add_button_group(
                    "Try", tuple(v.label for v in lesson.variants), visible=name == first
                )
                group.on_click(self._variant)
                self.variants[name] = group
        self.metric = gui.add_markdown("")
        # Hidden (and so not sent) until a lesson is set up, or opened by gcs lesson NAME.
        self.plots: dict[tuple[int, ...], LivePlots] = {}
        for picks in dict.fromkeys(LESSON_PLOTS.values()):
            self.plots[picks] = LivePlots(
                gui, specs=tuple(PLOT_SPECS[i] for i in picks),
                min_spans=tuple(MIN_SPANS[i] for i in picks), aspect=2.4, visible=False,
            )  # fmt: skip
        self.plotting = initial is not None
        text, pictures = lesson_page(get_lesson(first))
        self.page = gui.add_markdown(text)
        self.picture = gui.add_markdown(pictures, image_root=lesson_assets())
        self.full_size = gui.add_button(
            "Reference figure, full size",
            hint="opens the lesson's figure as large as the window; E-STOP stays on it",
            visible=bool(pictures),
        )
        self.full_size.on_click(lambda e: self.open_full_size(e.client))
        self._busy = threading.Lock()
        self._show_plots()
        self.select.on_update(lambda e: self._show())
        self.setup.on_click(lambda e: self.start_setup(e.client))

    @property
    def lesson(self) -> Lesson:
        """The lesson shown."""
        return get_lesson(str(self.select.value))

    def _show(self) -> None:
        lesson = self.lesson
        for name, group in self.variants.items():
            group.visible = name == lesson.name
        self.page.content, self.picture.content = lesson_page(lesson)
        self.full_size.visible = bool(self.picture.content)
        self.metric.content = ""
        self._show_plots()

    def _show_plots(self) -> None:
        picks = LESSON_PLOTS[self.lesson.watch]
        for key, plots in self.plots.items():
            plots.visible = self.plotting and key == picks

    def update_plots(self, rows: Any) -> bool:
        """Redraws the lesson's plots from the selected vehicle's ring rows (False when
        none is shown)."""
        if not self.plotting:
            return False
        return self.plots[LESSON_PLOTS[self.lesson.watch]].update(rows)

    def open_full_size(self, client: Any) -> Any:
        """Shows ``client`` the lesson's figure as wide as its window, in a modal that
        also holds an E-STOP (a modal covers the page's own). Returns the modal."""
        _, pictures = lesson_page(self.lesson)
        if client is None or not pictures:
            return None
        estop = self.estop
        with client.gui.add_modal(self.lesson.title) as modal:
            client.gui.add_html(FULL_SIZE_CSS)
            # Above the figure, which is sized to leave them in view on a 720 px screen.
            stop = client.gui.add_button("E-STOP", color="red")
            close = client.gui.add_button("Close")
            client.gui.add_markdown(pictures, image_root=lesson_assets())
        stop.on_click(lambda e: estop(e.client))
        close.on_click(lambda _: modal.close())
        return modal

    def _vehicles(self) -> list[str]:
        """The lesson's vehicles: the first N on the bus, by id (``gcs lesson`` names them
        sim1, sim2 … in the lesson's order)."""
        names = sorted(f.vehicle for f in self.bus.feeds() if f.alive)
        return names[: len(self.lesson.vehicles)]

    def start_setup(self, client: Any) -> threading.Thread | None:
        """Sets the lesson up on its vehicles, on a worker thread (returned)."""
        vehicles = self._vehicles()
        if not vehicles:
            self.notify(client, "lesson: no vehicle on the bus", False)
            return None
        if not self._busy.acquire(blocking=False):
            self.notify(client, "lesson: still setting up", False)
            return None
        lesson = self.lesson
        self.plotting = True
        self._show_plots()

        def run() -> None:
            try:
                results: dict[int, tuple[bool, str]] = {}

                def one(i: int, v: str) -> None:
                    results[i] = set_up_lesson(self.bus, v, lesson, index=i)

                # Vehicles take off together: a two-vehicle lesson is ready in one wait.
                threads = [threading.Thread(target=one, args=iv) for iv in enumerate(vehicles)]
                for th in threads:
                    th.start()
                for th in threads:
                    th.join()
                done = [results[i] for i in sorted(results)]
                ok = len(done) == len(vehicles) and all(r[0] for r in done)
                text = "; ".join(r[1] for r in done)
                if len(vehicles) < len(lesson.vehicles):
                    want = len(lesson.vehicles)
                    text += f" (this lesson wants {want} vehicles: gcs lesson {lesson.name})"
                self.notify(client, text, ok)
            except Exception:  # a bus hiccup must not kill the UI's worker
                _log.exception("lesson set-up failed")
            finally:
                self._busy.release()

        thread = threading.Thread(target=run, name="gcs-ui-lesson", daemon=True)
        thread.start()
        return thread

    def _variant(self, event: Any) -> None:
        lesson = self.lesson
        chosen = next((v for v in lesson.variants if v.label == event.target.value), None)
        if chosen is None:
            return
        texts, ok = [], True
        for v in self._vehicles():
            reply = self.bus.command(v, "gains", {"gains": dict(chosen.gains)})
            ok = ok and reply.ok
            texts.append(f"{v}: {chosen.label}" if reply.ok else f"{v}: {reply.error}")
        self.notify(event.client, "; ".join(texts) or "lesson: no vehicle", ok and bool(texts))

    def update(self, feeds: list[VehicleFeed]) -> None:
        """Refreshes the live metric (the UI's slow render path, about 5 Hz)."""
        lesson = self.lesson
        by_name = {f.vehicle: f for f in feeds}
        lines = [f"**Watch** ({lesson.title})"]
        for spec, v in zip(lesson.vehicles, self._vehicles(), strict=False):
            feed = by_name.get(v)
            if feed is None:
                continue
            state = feed.status.flight_state if feed.status else "?"
            label = f" ({spec.label})" if spec.label else ""
            if state in ("TRACKING", "HOVER"):
                metric = lesson_metric(lesson, feed.ring.snapshot())
            else:
                metric = f"{state}: press Set up"
            lines.append(f"- {v}{label}: {metric}")
        lines.append(f"\n*Expect:* {lesson.expect}")
        text = "  \n".join(lines[:1]) + "\n\n" + "\n".join(lines[1:])
        if self.metric.content != text:
            self.metric.content = text
