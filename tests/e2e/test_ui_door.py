"""The page's door in two real browsers: with an operator token set, a browser without it
is read-only (its controls disabled, and the server drops what it sends anyway), and the
one that gave the token commands, keyboard shortcuts included."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from .ui_harness import UiStack, browser, open_page, save, wait_until

pytestmark = [pytest.mark.browser, pytest.mark.slow]

TOKEN = "lab-token-4711"


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[UiStack]:
    s = UiStack(tmp_path_factory.mktemp("door"), vehicle="door1", operator_token=TOKEN)
    s.station.scene_rate.value = "paused"  # two software-WebGL pages on two shared cores
    try:
        yield s
    finally:
        s.close()


def _commands(stack: UiStack, *, after: set[tuple[int, str]] | None = None) -> list[str]:
    """The commands the vehicle reported, but those in ``after`` (seen before)."""
    return [
        e.name
        for e in stack.probe.snapshot_events()
        if e.kind == "command" and (e.stamp_ns, e.name) not in (after or set())
    ]


def _seen(stack: UiStack) -> set[tuple[int, str]]:
    # The stack outlives a first attempt: its rerun must not count that attempt's
    # commands (the operator's E-STOP, the clean-up's disarm and reset).
    return {(e.stamp_ns, e.name) for e in stack.probe.snapshot_events() if e.kind == "command"}


def test_without_the_token_a_browser_watches_and_with_it_commands(stack: UiStack) -> None:
    wait_until(lambda: stack.state() == "DISARMED", 20.0, "DISARMED")
    before = _seen(stack)
    with browser() as chrome:
        watcher = open_page(chrome, stack.url, width=1280, height=720, uncovered=False)
        operator = open_page(chrome, stack.url, width=1280, height=720, uncovered=False)
        for p in (watcher, operator):
            p.set_default_timeout(45_000)
        try:
            watcher.bring_to_front()
            # DOM clicks: Playwright's own wait for two still frames of two pages drawn in
            # software (SwiftShader) on two shared cores ran past 45 s.
            watcher.get_by_role("button", name="Watch read-only").dispatch_event("click")
            assert watcher.get_by_test_id("read-only").is_visible()
            estop = watcher.get_by_role("button", name="E-STOP")
            assert estop.evaluate("b => getComputedStyle(b).pointerEvents") == "none"
            save(watcher, "21-read-only")
            # Past the style: a click delivered to the button itself, and the shortcut.
            watcher.get_by_role("button", name="Reset sim vehicle").dispatch_event("click")
            estop.dispatch_event("click")
            watcher.locator("body").click(position={"x": 640, "y": 400}, force=True)
            watcher.keyboard.press("Shift+E")
            wait_until(
                lambda: watcher.get_by_text("read-only page").count() > 0, 10.0, "the refusal"
            )
            time.sleep(1.0)
            assert stack.station.door.refused >= 1
            reached = _commands(stack, after=before)
            assert reached == [], f"a read-only browser's command reached the vehicle: {reached}"
            assert stack.state() == "DISARMED"

            operator.bring_to_front()
            # viser 1.1.1's label points at an id its text input does not carry, so the box
            # is found as the one input of the token's modal.
            token_box = operator.get_by_role("dialog").locator("input").first
            token_box.fill("not-the-token")
            operator.get_by_role("button", name="Unlock", exact=True).dispatch_event("click")
            wait_until(lambda: operator.get_by_text("wrong token").count() > 0, 10.0, "refusal")
            token_box.fill(TOKEN)
            operator.get_by_role("button", name="Unlock", exact=True).dispatch_event("click")
            wait_until(
                lambda: operator.get_by_text("this page may command").count() > 0, 10.0, "unlock"
            )
            assert operator.get_by_test_id("read-only").count() == 0
            # E-STOP from the keyboard, no confirmation, from anywhere but a text field.
            operator.evaluate("() => document.activeElement && document.activeElement.blur()")
            operator.keyboard.press("Shift+E")
            wait_until(lambda: stack.state() == "ESTOP", 10.0, "ESTOP from the shortcut")
            assert "estop" in _commands(stack, after=before)
            save(operator, "22-operator-estop-shortcut")
            # The watcher still may not: it is read-only until it gives the token.
            assert not stack.station.door.may_command(None)
        finally:
            watcher.close()
            operator.close()
            stack.probe.command("disarm")
            stack.probe.command("reset")
