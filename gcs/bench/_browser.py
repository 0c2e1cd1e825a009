"""Driving Debian's chromium at the ground station's page: shared by ``gcs bench ui`` and
the browser tests.

Without a GPU chromium draws with SwiftShader (software WebGL). Measured on a 2-core
machine: the page draws 0.4 frames/s for its first ~12 s while every shader compiles, then
3-5 frames/s; a click waits for two stable frames. Hence the settle wait below, and why
viser's "Software WebGL rendering detected" notice (which covers half of E-STOP) is closed.
"""

from __future__ import annotations

import contextlib
import os
from typing import Any

__all__ = ["CHROMIUM", "CHROMIUM_FLAGS", "dismiss_webgl_alert", "wait_settled"]

CHROMIUM = os.environ.get("GCS_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

# Resolves once `calm` frames in a row each came within `frameMs` of the one before, or
# after `limitMs` (returns false then): the first frames compile every shader in software.
_SETTLED_JS = """([calm, frameMs, limitMs]) => new Promise(resolve => {
  const t0 = performance.now(); let last = t0, run = 0;
  function frame(t) {
    run = (t - last) < frameMs ? run + 1 : 0; last = t;
    if (run >= calm) resolve(true);
    else if (t - t0 > limitMs) resolve(false);
    else requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);
  setTimeout(() => resolve(false), limitMs + 1000);  // a page behind another draws nothing
})"""


def wait_settled(
    page: Any, *, calm: int = 3, frame_ms: float = 600.0, limit_s: float = 60.0
) -> bool:
    """Waits (bounded) until the page draws steadily again, so that the next click is not
    queued behind seconds of shader compiling; True when it did settle.

    Args:
        page: A Playwright page.
        calm: Frames in a row that must each come within ``frame_ms``.
        frame_ms: Longest gap between two calm frames, ms.
        limit_s: Longest wait, s.
    """
    with contextlib.suppress(Exception):
        return bool(page.evaluate(_SETTLED_JS, [calm, frame_ms, limit_s * 1000.0]))
    return False


def dismiss_webgl_alert(page: Any) -> None:
    """Closes viser's software-WebGL notice if it is shown, and hides it for good.

    The page's own script closes it too; this is the fallback for a page still too busy
    drawing to have run it.
    """
    with contextlib.suppress(Exception):
        page.get_by_text("Software WebGL rendering detected").wait_for(timeout=3000)
        page.locator("#webgl-software-rendering button").first.click(timeout=2000)
    # Hidden, not removed, if the close button did not take (React owns the node).
    page.add_style_tag(content="#webgl-software-rendering { display: none !important; }")
