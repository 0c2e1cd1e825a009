"""The page's own script and the fields that commit on Enter, blur or release.

viser 1.1.1 sends an input's value on every keystroke and every slider step, so a box
that acted on each one sent 1 and then 15 for a typed 15. A field made by
:func:`add_committed` sits alone in a viser form, and the UI acts only on the form's
submit. ``web_assets/ui/page.js``, injected once per tab by :func:`add_page_script`,
submits that form on Enter, on blur and when a slider is released.
"""

from __future__ import annotations

import html
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import viser

__all__ = ["EditTracker", "add_committed", "add_page_script", "page_js", "set_value"]

H = TypeVar("H")
T = TypeVar("T")
EDIT_STALE_S = 20.0  # an edit left this long without a commit no longer holds its field


def set_value(handle: viser.GuiInputHandle[T], value: T) -> None:
    """``handle.value = value``: viser 1.1.1 has the setter, but its typing hides it from
    mypy ("read-only property")."""
    handle.value = value  # type: ignore[misc]


def page_js() -> str:
    """The text of ``web_assets/ui/page.js``."""
    path = Path(__file__).resolve().parents[2] / "web_assets" / "ui" / "page.js"
    return path.read_text(encoding="utf-8")


def add_page_script(gui: viser.GuiApi) -> viser.GuiHtmlHandle:
    """Adds the element that runs the page script in every browser that shows it.

    viser renders HTML with ``innerHTML``, which runs no ``<script>``; an image that fails
    to load runs its ``onerror`` handler, once per mount (the script guards itself).
    """
    code = html.escape(page_js(), quote=True)
    return gui.add_html(f'<img src="data:," alt="" style="display:none" onerror="{code}">')


def add_committed(
    gui: viser.GuiApi,
    add: Callable[[], H],
    on_commit: Callable[[H, viser.ClientHandle], None],
) -> H:
    """Adds the input that ``add`` makes, alone in a form, and calls ``on_commit`` with it
    and the browser that committed it (Enter, blur, slider release)."""
    with gui.add_form(None) as form:
        handle = add()

    def submitted(event: viser.GuiEvent[viser.GuiFormHandle]) -> None:
        if event.client is not None:
            on_commit(handle, event.client)

    form.on_submit(submitted)
    return handle


class EditTracker:
    """Which fields a person is editing (typed or dragged, not yet committed), so that a
    refresh from the bus does not overwrite them mid-edit."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._edited: dict[str, float] = {}

    def edited(self, key: str) -> None:
        """A person changed ``key`` (a viser ``on_update`` from a browser)."""
        with self._lock:
            self._edited[key] = time.monotonic()

    def committed(self, key: str) -> None:
        """``key`` was committed: it follows the bus again."""
        with self._lock:
            self._edited.pop(key, None)

    def editing(self, key: str) -> bool:
        with self._lock:
            at = self._edited.get(key)
            return at is not None and time.monotonic() - at < EDIT_STALE_S
