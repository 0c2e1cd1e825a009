"""The low-battery line in the Safety panel, in a real chromium: ``gcs vehicle-emulator``
starts with its pack at 3.45 V a cell (below the 3.5 V warning level), ``gcs controller``
flies it over MAVLink and raises ``battery_low``, and the floating Safety panel, beside
E-STOP, says so in amber with the voltage and the level crossed."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.e2e.test_mavlink import _emulator, _free_udp_port
from tests.e2e.ui_harness import UiStack, browser, open_page, save, wait_until

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def test_the_safety_panel_warns_of_a_low_battery(tmp_path: Path) -> None:
    port = _free_udp_port()
    with _emulator(port, tmp_path, "--autopilot", "px4", "--battery-start", "3.45"):
        stack = UiStack(
            tmp_path,
            vehicle="bat1",
            controller_args=(
                *("--plant", "mavlink", "--mavlink", f"udpout:127.0.0.1:{port}"),
                *("--autopilot", "px4", "--mocap-hold", "0.25"),
            ),
        )
        try:
            st = stack.probe.wait_status(lambda s: "battery_low" in s.faults, 30.0)
            assert st is not None, stack.probe.latest_status()
            with browser() as b:
                page = open_page(b, stack.url)
                line = page.get_by_test_id("safety-battery")
                line.wait_for(timeout=60_000)
                text = line.inner_text()
                save(page, "safety-battery-low")
                assert "battery low 3.45 < 3.50 V a cell" in text, text
                assert "10.35 V: no arming; land soon" in text, text
                assert line.evaluate("e => getComputedStyle(e).color") == "rgb(204, 136, 0)"
                # In the floating Safety panel, under E-STOP, and inside the window.
                estop = page.get_by_role("button", name="E-STOP").bounding_box()
                box = line.bounding_box()
                assert estop is not None and box is not None
                assert box["y"] > estop["y"] and abs(box["x"] - estop["x"]) < 100, (box, estop)
                assert box["x"] + box["width"] <= 1280 and box["y"] + box["height"] <= 720
                # Not cut off by the panel: what the page shows at its first and last
                # lines is it (a 175 px panel showed the first line only).
                shown = line.evaluate(
                    "e => { const r = e.getBoundingClientRect(); const x = r.x + 20;"
                    " return [r.y + 4, r.bottom - 4].map("
                    "y => e.contains(document.elementFromPoint(x, y))); }"
                )
                assert shown == [True, True], f"the battery line is cut off: {shown}"
                wait_until(
                    lambda: "battery" in stack.station.commands.banner.content, 5.0, "banner"
                )
        finally:
            stack.close()
