"""Plugins and lessons in a real browser: the inputs a plugin's parameters declare, an
upload of a plugin trajectory to a real controller, and a lesson set up with one click."""

from __future__ import annotations

import re
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .ui_harness import UiStack, browser, open_page, save, wait_until

# Every wait on what the page shows or sends is generous: chromium draws this page in
# software here (SwiftShader) at a few frames per second.
pytestmark = [pytest.mark.browser, pytest.mark.slow]

ZIGZAG = '''
"""A student's trajectory: back and forth along x."""
import dataclasses
import numpy as np
from gcs.core.trajectories import TrajectoryBase


@dataclasses.dataclass(frozen=True, kw_only=True)
class Zigzag(TrajectoryBase):
    """Back and forth along x at a fixed height."""

    amplitude: float = 0.4
    period: float = 8.0
    turns: int = 3
    height: float = 1.0

    @property
    def duration(self) -> float:
        return self.period * self.turns

    def sample(self, t):
        t = np.clip(np.asarray(t, float).reshape(-1), 0.0, self.duration)
        w = 2 * np.pi / self.period
        out = np.zeros((t.size, 12))
        out[:, 0] = self.amplitude * np.sin(w * t)
        out[:, 2] = self.height
        out[:, 3] = self.amplitude * w * np.cos(w * t)
        out[:, 6] = -self.amplitude * w * w * np.sin(w * t)
        return out


TRAJECTORIES = {"zigzag": Zigzag}
'''


class PluginStack(UiStack):
    """A controller and a ground station that both read a tmp plugins folder."""

    def __init__(self, tmp: Path) -> None:
        self.plugins = tmp / "plugins"
        self.plugins.mkdir()
        (self.plugins / "zigzag.py").write_text(textwrap.dedent(ZIGZAG), encoding="utf-8")
        (self.plugins / "broken.py").write_text("import not_here\n", encoding="utf-8")
        super().__init__(
            tmp,
            vehicle="pl1",
            plugin_dirs=(str(self.plugins),),
            controller_args=("--gain-envelope", "off"),  # as gcs lesson: ε = 1e-3 in flight
        )


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[PluginStack]:
    s = PluginStack(tmp_path_factory.mktemp("plugins-ui"))
    try:
        yield s
    finally:
        s.close()


@pytest.fixture
def page(stack: PluginStack) -> Iterator[Any]:
    with browser() as b:
        p = open_page(b, stack.station.url)
        try:
            yield p
        finally:
            p.close()


def _choose(page: Any, label: str, option: str) -> None:
    page.get_by_label(label, exact=True).first.click()
    page.get_by_role("option", name=option, exact=True).first.click()


def test_a_plugin_s_parameters_become_inputs_and_its_trajectory_flies(
    page: Any, stack: PluginStack
) -> None:
    # The broken file was reported and skipped; the good one loaded, in both processes.
    assert any("broken.py" in p for p in stack.station.plugins.problems)
    page.get_by_role("tab", name="Trajectory").first.click()
    _choose(page, "Source", "zigzag")
    # One input per declared parameter, built from the dataclass's fields.
    for name in ("amplitude", "period", "turns", "height"):
        page.get_by_label(name, exact=True).first.wait_for(state="visible", timeout=20_000)
    page.get_by_text("Back and forth along x at a fixed height.").first.wait_for()
    box = page.get_by_label("amplitude", exact=True).first
    box.fill("0.3")
    box.press("Enter")
    editor = stack.station.editor
    wait_until(lambda: editor.preset_params("zigzag")["amplitude"] == 0.3, 15.0, "amplitude 0.3")
    save(page, "plugins-01-zigzag-inputs")
    page.get_by_role("button", name="Upload to vehicle").click()
    wait_until(
        lambda: (
            (s := stack.probe.latest_status())
            and s.trajectory
            and s.trajectory.name == "zigzag"
            and s.trajectory.params.get("amplitude") == 0.3
        ),
        10.0,
        "the controller to accept the plugin trajectory",
    )
    # The checkout's examples are sources too.
    _choose(page, "Source", "lissajous")
    page.get_by_label("ratio", exact=True).first.wait_for(state="visible", timeout=20_000)


def test_a_controller_plugin_is_chosen_in_the_page_and_flies(page: Any, stack: PluginStack) -> None:
    probe = stack.probe
    page.get_by_role("tab", name="Gains").first.click()
    _choose(page, "Controller", "pd")
    # The inputs come from the controller process's catalog (its config), not the UI's.
    box = page.get_by_label("kp", exact=True).first
    box.wait_for(state="visible", timeout=20_000)
    box.fill("5")
    box.press("Enter")
    wait_until(lambda: stack.station.controllers.params("pd").get("kp") == 5.0, 15.0, "kp = 5")
    use = page.get_by_role("button", name="Use this controller")
    use.click()
    wait_until(lambda: (s := probe.latest_status()) and s.controller == "pd", 20.0, "pd to fly")
    page.get_by_test_id("live-controllers").get_by_text("pd").first.wait_for(timeout=20_000)
    save(page, "plugins-03-controller-pd")
    # The student's law flies the vehicle to a hover; meanwhile no switch is offered.
    probe.ok("arm")
    probe.ok("takeoff", {"height": 1.0})
    wait_until(lambda: stack.state() == "HOVER", 30.0, "HOVER under pd")
    wait_until(lambda: use.is_disabled(), 15.0, "the switch to be disabled in flight")
    refused = probe.command("controller", {"name": "smc"})
    assert not refused.ok and "only while DISARMED" in (refused.error or "")
    st = probe.latest_status()
    assert st is not None and st.controller == "pd" and "plugin" not in st.faults
    probe.ok("estop")
    probe.ok("disarm")
    wait_until(lambda: not use.is_disabled(), 15.0, "the switch offered again on the ground")
    _choose(page, "Controller", "smc")
    use.click()
    wait_until(lambda: (s := probe.latest_status()) and s.controller == "smc", 20.0, "smc back")
    probe.command("reset")


def test_a_gust_switched_on_in_the_page_pushes_the_hovering_vehicle(
    page: Any, stack: PluginStack
) -> None:
    probe = stack.probe
    wait_until(lambda: stack.state() == "DISARMED", 20.0, "DISARMED")
    probe.ok("arm")
    probe.ok("takeoff", {"height": 1.0})
    wait_until(lambda: stack.state() == "HOVER", 30.0, "HOVER")
    time.sleep(2.0)  # settled
    page.get_by_role("tab", name="Gains").first.click()
    _choose(page, "Disturbance", "gust")
    for name, value in (("peak", "0.4"), ("start", "0.5"), ("length", "4")):
        box = page.get_by_label(name, exact=True).first
        box.wait_for(state="visible", timeout=20_000)
        box.fill(value)
        box.press("Enter")
    chooser = stack.station.disturbances
    wait_until(lambda: chooser.params("gust").get("length") == 4.0, 15.0, "the gust's inputs")
    n0 = len(probe.snapshot_telemetry())
    page.get_by_role("button", name="Switch on").click()
    wait_until(
        lambda: (s := probe.latest_status()) and s.plant_options == ["gust"], 15.0, "gust on"
    )
    page.get_by_test_id("live-plant_options").get_by_text("gust").first.wait_for(timeout=20_000)
    time.sleep(3.0)  # the gust's peak comes 2.5 s after switch-on
    save(page, "plugins-04-gust")
    pushed = max(t.state.pos[0] for _, t in probe.snapshot_telemetry()[n0:])
    assert pushed > 0.02, f"the gust moved the vehicle {pushed * 1e3:.1f} mm along x"
    page.get_by_role("button", name="Switch all off").click()
    wait_until(lambda: (s := probe.latest_status()) and s.plant_options == [], 15.0, "gust off")
    assert stack.state() == "HOVER"
    probe.ok("estop")
    probe.ok("disarm")
    probe.command("reset")


def _chatter(page: Any) -> float | None:
    text = page.get_by_text(re.compile(r"chatter \(mean")).first.inner_text(timeout=2000)
    m = re.search(r"([0-9.]+) °/tick", text)
    return float(m.group(1)) if m else None


def test_a_lesson_sets_up_with_one_click_and_shows_its_metric(
    page: Any, stack: PluginStack
) -> None:
    page.get_by_role("tab", name="Lessons").first.click()
    _choose(page, "Lesson", "chattering")
    page.get_by_text("What you should see").first.wait_for()
    page.get_by_role("button", name="Set up this lesson").click()
    wait_until(lambda: stack.state() == "TRACKING", 40.0, "the lesson's hover to be flown")
    wait_until(
        lambda: (s := stack.probe.latest_status()) and s.gains["epsilon"] == 0.5, 15.0, "ε = 0.5"
    )
    time.sleep(3.0)  # two seconds of the metric's window, at ε = 0.5
    calm = wait_until(lambda: _chatter(page), 20.0, "the chatter metric")
    page.get_by_role("button", name="ε = 1e-3").click()
    wait_until(
        lambda: (s := stack.probe.latest_status()) and s.gains["epsilon"] == 0.001,
        5.0,
        "ε = 1e-3",
    )
    time.sleep(3.0)
    rough = wait_until(lambda: _chatter(page), 20.0, "the chatter metric")
    save(page, "plugins-02-lesson-chattering")
    assert rough > 2.0 * calm, (calm, rough)  # the lesson's claim, live
    # The plot that shows chattering comes first: under the metric, above the lesson text.
    # (The plots panel has its own copy, in another column.)
    text_box = page.get_by_text("What you should see").first.bounding_box()
    assert text_box is not None
    titles = page.locator(".u-title", has_text="commanded roll φd / pitch θd").filter(visible=True)

    def in_lesson_column() -> list[dict[str, float]]:
        boxes = [titles.nth(i).bounding_box() for i in range(titles.count())]
        return [b for b in boxes if b is not None and abs(b["x"] - text_box["x"]) < 150]

    plot_box = wait_until(in_lesson_column, 10.0, "the lesson's θd plot")[0]
    assert plot_box["y"] < text_box["y"], (plot_box, text_box)
    # The reference figure opens as wide as the window, and its modal has an E-STOP.
    page.get_by_role("button", name="Reference figure, full size").click()
    dialog = page.get_by_role("dialog")
    dialog.wait_for()
    figure = dialog.locator("img").first
    wait_until(lambda: (figure.bounding_box() or {}).get("width", 0) > 900, 10.0, "a big figure")
    # The modal covers the page's E-STOP, so its own is in view, as is the whole figure.
    for el in (dialog.get_by_role("button", name="E-STOP"), figure):
        box = el.bounding_box()
        assert box is not None and 0 <= box["y"] and box["y"] + box["height"] <= 720, box
    save(page, "plugins-03-lesson-figure-full-size")
    dialog.get_by_role("button", name="E-STOP").click()
    wait_until(lambda: stack.state() == "ESTOP", 10.0, "E-STOP from the figure's modal")
    dialog.get_by_role("button", name="Close").click()
    dialog.wait_for(state="detached")
