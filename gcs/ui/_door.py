"""The page's own door: who may command from a browser.

On loopback the page is open, as before. Served on any other interface, the page needs the
operator token (``gcs ui --host ...`` prints one, or takes ``--operator-token``). A browser
without it is read-only, enforced twice:

- on the server, at viser's message handlers: every input, button, form submit, shortcut
  and upload of the shared GUI that comes from a read-only browser is dropped before any of
  the UI's callbacks runs, so it can neither command a vehicle nor move a control that the
  other browsers see;
- in that browser, a style disables every command control, and a banner says why.

The token is compared in constant time (:func:`hmac.compare_digest`); it travels in the
page's websocket, so off loopback it protects against a room of students, not against
someone who can read the network (serve behind TLS for that).
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import secrets
import threading
import time
from collections.abc import Callable
from typing import Any

import viser
from viser import _messages

__all__ = ["Door", "is_loopback", "new_token", "read_only_html"]

_log = logging.getLogger(__name__)
NOTICE_EVERY_S = 3.0  # a dragged slider sends 20 messages a second: one notice is enough

# viser's handlers of what a browser does, by the message that carries it (GuiApi's own).
_GATED: dict[type[_messages.Message], str] = {
    _messages.GuiUpdateMessage: "_handle_gui_updates",
    _messages.GuiButtonHoldMessage: "_handle_gui_button_hold",
    _messages.GuiFormSubmitMessage: "_handle_gui_form_submit",
    _messages.CommandTriggerMessage: "_handle_command_trigger",
    _messages.FileTransferStartUpload: "_handle_file_transfer_start",
    _messages.FileTransferPart: "_handle_file_transfer_part",
}


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) is a loopback interface."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def read_only_html(*, exempt: str) -> str:
    """The banner and style of a read-only browser: every button, field and slider of the
    page is disabled but the element with DOM id ``exempt`` and dialogs (the token's)."""
    return (
        "<style>"
        f"button:not([id='{exempt}']), input, textarea, .mantine-Slider-root"
        "{pointer-events:none !important;opacity:0.45 !important}"
        ".mantine-Modal-root button, .mantine-Modal-root input"
        "{pointer-events:auto !important;opacity:1 !important}"
        "</style>"
        "<div data-testid='read-only' style='text-align:center;font-size:0.85em;color:#a60'>"
        "<b>read-only</b>: commands need the operator token</div>"
    )


def new_token() -> str:
    """A fresh operator token (96 random bits, URL-safe)."""
    return secrets.token_urlsafe(12)


class Door:
    """Which browsers may command.

    Args:
        token: The operator token, or None for an open page (every browser commands).
    """

    def __init__(self, token: str | None) -> None:
        if token is not None and not 8 <= len(token) <= 200:
            raise ValueError("--operator-token must be 8-200 characters")
        self._token = token
        self._lock = threading.Lock()
        self._operators: set[int] = set()
        self._noticed: dict[int, float] = {}
        self.refused = 0  # messages dropped from read-only browsers

    @property
    def open(self) -> bool:
        """True when every browser may command (no token set)."""
        return self._token is None

    def may_command(self, client_id: int | None) -> bool:
        if self._token is None:
            return True
        with self._lock:
            return client_id in self._operators

    def unlock(self, client_id: int, token: str) -> bool:
        """Makes ``client_id`` an operator if ``token`` is right."""
        if self._token is None:
            return True
        ok = hmac.compare_digest(token.strip().encode(), self._token.encode())
        if ok:
            with self._lock:
                self._operators.add(client_id)
        return ok

    def forget(self, client_id: int) -> None:
        with self._lock:
            self._operators.discard(client_id)
            self._noticed.pop(client_id, None)

    def install(self, server: viser.ViserServer, *, on_refused: Callable[[int], None]) -> None:
        """Puts the door in front of the shared GUI's handlers.

        viser 1.1.1 has no hook for this; its server registers one handler per message type
        (``register_handler``), which this swaps for a gated copy. ``on_refused`` is called
        with the client id of a dropped message, at most every :data:`NOTICE_EVERY_S`.
        """
        if self._token is None:
            return
        gui = server.gui

        def shared(message: Any) -> bool:
            # A browser's own elements (its token box) are handled by its own GuiApi; the
            # shared GUI's handler would ignore them, and they earn no "read-only" notice.
            uuid = getattr(message, "uuid", None)
            return (
                uuid in gui._gui_input_handle_from_uuid
                or uuid in gui._container_handle_from_uuid
                or uuid in gui._command_handle_from_uuid
            )

        ws = server._websock_server
        for message_type, name in _GATED.items():
            handler = getattr(gui, name)
            ws.unregister_handler(message_type, handler)
            ws.register_handler(message_type, self._gated(handler, shared, on_refused))

    def _gated(
        self,
        handler: Callable[[int, Any], Any],
        shared: Callable[[Any], bool],
        on_refused: Callable[[int], None],
    ) -> Callable[[int, Any], Any]:
        async def gated(client_id: int, message: Any) -> None:
            if self.may_command(client_id):
                result = handler(client_id, message)
                if result is not None:
                    await result
                return
            if not shared(message):
                return
            self.refused += 1
            now = time.monotonic()
            with self._lock:
                due = now - self._noticed.get(client_id, -1e9) >= NOTICE_EVERY_S
                if due:
                    self._noticed[client_id] = now
            if due:
                on_refused(client_id)

        return gated
