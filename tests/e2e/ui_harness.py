"""A real UI stack for tests: a ``gcs controller`` child, the ground station in this
process (so a test can read its panels), and Debian's chromium driven by Playwright.

Chromium comes from apt (``make test`` installs it); Playwright never downloads a browser
here. Every wait is bounded.
"""

from __future__ import annotations

import contextlib
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.bench._browser import CHROMIUM, CHROMIUM_FLAGS, dismiss_webgl_alert, wait_settled
from gcs.bus.session import default_config, free_tcp_port, open_session
from gcs.ui.app import GroundStation, UiConfig

from .conftest import BusClient, ControllerProcess

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-output" / "ui"


def wait_until(
    predicate: Callable[[], Any], timeout: float, what: str | Callable[[], str], step: float = 0.05
) -> Any:
    """Polls ``predicate`` until it returns something truthy (bounded in count and time).

    ``what`` names what was waited for; a callable is asked only on timeout, so that it can
    say what the state was then.
    """
    deadline = time.monotonic() + timeout
    for _ in range(int(timeout / step) + 2):
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            break
        time.sleep(step)
    pytest.fail(f"timed out after {timeout:g} s waiting for {what() if callable(what) else what}")


class UiStack:
    """One sim controller and one ground station talking over loopback Zenoh."""

    def __init__(
        self,
        tmp: Path,
        *,
        vehicle: str = "ui1",
        controller_args: tuple[str, ...] = (),
        plugin_dirs: tuple[str, ...] = (),
        operator_token: str | None = None,
        render_hz: float = 15.0,
        predict_horizon_s: float = 10.0,
    ) -> None:
        self.vehicle = vehicle
        plugins = [arg for d in plugin_dirs for arg in ("--plugins", d)]
        self.controller = ControllerProcess(
            vehicle, "--operator-timeout", "0", *plugins, *controller_args, log_dir=tmp / "logs"
        )
        self.controller.wait_listening()
        self.session = open_session(default_config(connect=[self.controller.endpoint]))
        self.port = free_tcp_port()
        self.station = GroundStation(
            self.session,
            config=UiConfig(
                port=self.port,
                preset_dir=tmp / "presets",
                operator="ui-test",
                plugin_dirs=plugin_dirs,
                operator_token=operator_token,
                # 15 Hz, not the product's 40: chromium draws this page in software here
                # (SwiftShader) at 3-5 frames/s, and every update costs it a frame. Measured
                # at 1280x720: 40 Hz 1.7 frames/s, 15 Hz 5.2 (the rate has its own tests).
                render_hz=render_hz,
                predict_horizon_s=predict_horizon_s,
            ),
        )
        self.station.start()
        self.url = self.station.url
        self.probe = BusClient(self.controller.endpoint, vehicle)
        wait_until(lambda: self.feed() and self.feed().status, 30.0, "the vehicle in the UI")  # type: ignore[union-attr]
        wait_until(lambda: self.station.selected() == vehicle, 10.0, "the vehicle selected")

    def feed(self) -> Any:
        return self.station.bus.vehicles.get(self.vehicle)

    def ui_trajectory(self) -> Any:
        """The trajectory the UI holds for the vehicle (None until it has one)."""
        return self.station._references.get(self.vehicle)

    def state(self) -> str | None:
        st = self.probe.latest_status()
        return st.flight_state if st else None

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.probe.close()
        with contextlib.suppress(Exception):
            self.station.close()
        with contextlib.suppress(Exception):
            self.session.close()
        self.controller.stop()


def require_chromium() -> str:
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        pytest.fail(f"{CHROMIUM} is missing: `make test` installs it (apt-get install -y chromium)")
    return CHROMIUM


@contextlib.contextmanager
def browser() -> Iterator[Any]:
    """A headless chromium (Playwright's sync API)."""
    from playwright.sync_api import sync_playwright

    exe = require_chromium()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=CHROMIUM_FLAGS, headless=True)
        try:
            yield b
        finally:
            b.close()


def open_page(
    b: Any, url: str, *, width: int = 1280, height: int = 720, uncovered: bool = True
) -> Any:
    """Opens the UI and waits until it is connected and drawn (and, with ``uncovered``,
    until nothing covers E-STOP)."""
    page = b.new_page(viewport={"width": width, "height": height})
    # 30 s a step: with software WebGL a frame of this page takes 0.1-0.4 s on an idle
    # 2-core machine (measured: 3-8 frames/s), and a click waits for two stable frames.
    page.set_default_timeout(30_000)
    page.goto(url)
    # 90 s: chromium's first paint on this shared 2-core machine took over 20 s under load.
    page.get_by_text("Connected").first.wait_for(timeout=90_000)
    page.get_by_role("button", name="E-STOP").wait_for(timeout=90_000)
    if uncovered:
        dismiss_webgl_alert(page)
    wait_settled(page)
    return page


def slider_root(page: Any, label: str) -> Any:
    """The slider whose ``<label>`` reads ``label`` (its thumb's aria-label is empty)."""
    lab = page.locator("label", has_text=label).first
    fid = lab.get_attribute("for")
    return page.locator(f"[id='{fid}']")


def slider_number_box(page: Any, label: str) -> Any:
    return slider_root(page, label).locator("xpath=..").locator("input[inputmode='decimal']")


def save(page: Any, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path))
    return path


def nonblank(path: Path) -> float:
    """Fraction of pixels that differ from the most common colour (0 for a blank page)."""
    from PIL import Image

    img = Image.open(path).convert("RGB").resize((200, 125))
    colours = img.getcolors(200 * 125) or []
    top = max(count for count, _ in colours) if colours else 200 * 125
    return 1.0 - top / (200 * 125)


# Text that does not fit its box: cut where the box hides overflow, a horizontal scrollbar
# where it scrolls, or past the window's right edge. viser's own 3D canvas is left out.
_OVERFLOW_JS = """() => {
  const out = [];
  const vw = document.documentElement.clientWidth;
  for (const el of document.querySelectorAll("body *")) {
    if (el.closest("canvas")) continue;
    const r = el.getBoundingClientRect();
    if (r.width === 0 || r.height === 0) continue;
    const cs = getComputedStyle(el);
    if (cs.visibility === "hidden") continue;
    const text = (el.innerText || "").trim().replace(/\\s+/g, " ");
    if (!text) continue;
    const wide = el.scrollWidth > el.clientWidth + 1;
    const hides = ["hidden", "clip"].includes(cs.overflowX) || cs.textOverflow === "ellipsis";
    if (hides && wide) out.push(`cut: ${el.tagName} "${text.slice(0, 60)}"`);
    else if (["auto", "scroll"].includes(cs.overflowX) && wide)
      out.push(`scrolls: ${el.tagName} "${text.slice(0, 60)}"`);
    if (r.right > vw + 1 && el.children.length === 0)
      out.push(`past the edge: ${el.tagName} "${text.slice(0, 60)}"`);
  }
  return out;
}"""


def overflowing(page: Any) -> list[str]:
    """What on the page is cut off, scrolls sideways or pokes out of the window."""
    found: list[str] = page.evaluate(_OVERFLOW_JS)
    return found
