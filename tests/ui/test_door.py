"""The page's door without a browser: loopback detection, tokens, the CLI's messages."""

from __future__ import annotations

import pytest

from gcs.ui._door import Door, is_loopback, new_token
from gcs.ui.app import UiConfig
from gcs.ui.cli import operator_token


@pytest.mark.parametrize(
    ("host", "loopback"),
    [("127.0.0.1", True), ("127.0.0.2", True), ("::1", True), ("localhost", True),
     ("0.0.0.0", False), ("192.168.1.5", False), ("::", False), ("lab-pc", False)],
)  # fmt: skip
def test_loopback_hosts(host: str, loopback: bool) -> None:
    assert is_loopback(host) is loopback


def test_a_door_with_a_token_lets_in_only_who_gave_it() -> None:
    door = Door("s3cret-token")
    assert not door.open and not door.may_command(1)
    assert not door.unlock(1, "wrong-token")
    assert not door.may_command(1)
    assert door.unlock(1, " s3cret-token ")
    assert door.may_command(1) and not door.may_command(2)
    door.forget(1)
    assert not door.may_command(1)


def test_an_open_door_lets_everyone_in() -> None:
    door = Door(None)
    assert door.open and door.may_command(7) and door.may_command(None)


def test_a_short_token_is_refused_in_one_line() -> None:
    with pytest.raises(ValueError, match=r"^--operator-token must be 8-200 characters$"):
        Door("short")


def test_new_tokens_differ() -> None:
    assert len({new_token() for _ in range(20)}) == 20


def test_a_host_off_loopback_needs_a_token() -> None:
    with pytest.raises(ValueError, match=r"--host 192\.168\.1\.5 is not loopback"):
        UiConfig(host="192.168.1.5")
    assert UiConfig(host="192.168.1.5", operator_token="given-token").operator_token


def test_the_cli_prints_a_new_token_once_and_warns_on_every_interface(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert operator_token("127.0.0.1", None, banner="gcs ui") is None
    assert capsys.readouterr().err == ""
    token = operator_token("0.0.0.0", None, banner="gcs ui")
    err = capsys.readouterr().err
    assert token is not None and err.count(token) == 1
    assert "WARNING: --host 0.0.0.0 serves the page on every interface" in err
    assert operator_token("10.0.0.2", "given-token", banner="gcs ui") == "given-token"
    assert "given-token" not in capsys.readouterr().err
