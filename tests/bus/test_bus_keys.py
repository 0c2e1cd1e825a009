"""Key expressions of the bus."""

from __future__ import annotations

import pytest

from gcs.bus import keys


def test_keys_of_one_vehicle() -> None:
    assert keys.alive("qd1") == "gcs/qd1/alive"
    assert keys.telemetry("qd1") == "gcs/qd1/telemetry"
    assert keys.status("qd1") == "gcs/qd1/status"
    assert keys.events("qd1") == "gcs/qd1/events"
    assert keys.cmd("qd1", "gains") == "gcs/qd1/cmd/gains"
    assert keys.cmd_all("qd1") == "gcs/qd1/cmd/*"
    assert keys.config("qd1") == "gcs/qd1/config"
    assert keys.heartbeat("qd1") == "gcs/qd1/operator/heartbeat"
    assert keys.mocap("qd1") == "gcs/qd1/mocap"


def test_wildcards() -> None:
    assert keys.ALIVE_ANY == "gcs/*/alive"
    assert keys.TELEMETRY_ANY == "gcs/*/telemetry"
    assert keys.STATUS_ANY == "gcs/*/status"
    assert keys.EVENTS_ANY == "gcs/*/events"


def test_command_names() -> None:
    assert keys.COMMAND_NAMES == (
        "gains",
        "trajectory",
        "arm",
        "disarm",
        "takeoff",
        "land",
        "hold",
        "start",
        "resume",
        "estop",
        "plant",
        "reset",
        "controller",
        "plant_options",
    )
    for name in keys.COMMAND_NAMES:
        assert keys.command_of(keys.cmd("v", name)) == name


@pytest.mark.parametrize("good", ["a", "QD_1", "x-2", "A" * 32, "0"])
def test_valid_ids(good: str) -> None:
    assert keys.vehicle_of(keys.telemetry(good)) == good


@pytest.mark.parametrize("bad", ["", "A" * 33, "a/b", "a*", "**", "$x", "a b", "ü", "a.b"])
def test_invalid_ids_name_the_vehicle_id(bad: str) -> None:
    with pytest.raises(ValueError, match=r"^vehicle id must be 1-32 characters"):
        keys.telemetry(bad)


def test_non_string_id_is_refused() -> None:
    with pytest.raises(ValueError, match="vehicle id"):
        keys.alive(7)  # type: ignore[arg-type]


def test_unknown_command() -> None:
    with pytest.raises(ValueError, match=r"^command must be one of gains, trajectory"):
        keys.cmd("qd1", "fly")


@pytest.mark.parametrize("bad", ["gcs", "gcs/qd1", "other/qd1/alive", "gcs/*/alive", "gcs//x"])
def test_vehicle_of_refuses_foreign_keys(bad: str) -> None:
    with pytest.raises(ValueError, match=r"^key must look like gcs/ID/"):
        keys.vehicle_of(bad)


def test_vehicle_of_takes_any_stringable() -> None:
    class KeyExpr:
        def __str__(self) -> str:
            return "gcs/qd7/status"

    assert keys.vehicle_of(KeyExpr()) == "qd7"


def test_command_of_refuses_other_keys() -> None:
    with pytest.raises(ValueError, match="gcs/ID/cmd/NAME"):
        keys.command_of("gcs/qd1/status/x")
