"""Bounded input: sizes before decoding, string lengths, numbers that cannot be floats."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest

from gcs.bus import messages as m


def _refused(name: str, body: Any) -> str:
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    with pytest.raises(m.BadRequest) as info:
        m.decode_request(name, data)
    text = str(info.value)
    assert "\n" not in text
    return text


def test_a_million_point_trajectory_is_refused_by_its_size_in_milliseconds() -> None:
    point = b'{"t": 1.000000, "x": 0.1234567, "y": 0.1234567, "z": 1.0000000},'
    blob = b'{"waypoints": [' + point * 500_000 + point[:-1] + b"]}"
    assert len(blob) > 32_000_000
    start = time.perf_counter()
    text = _refused("trajectory", blob)
    took = time.perf_counter() - start
    limit = m.MAX_REQUEST_BYTES["trajectory"]
    assert text == f"trajectory: payload is {len(blob)} bytes, at most {limit}"
    assert took < 0.05  # the size alone: microseconds; generous for a loaded machine


def test_the_size_cap_admits_the_largest_trajectory_the_controller_takes() -> None:
    # 500 waypoints (the controller's cap), pretty-printed with long decimals.
    wps = [
        {"t": i * 0.1234567, "x": 1.2345678, "y": -2.3456789, "z": 1.0, "yaw": 0.1}
        for i in range(500)
    ]
    blob = json.dumps({"waypoints": wps, "requester": "x" * 128}, indent=2).encode()
    assert len(blob) < m.MAX_REQUEST_BYTES["trajectory"]
    req = m.decode_request("trajectory", blob)
    assert isinstance(req, m.TrajectoryRequest) and req.waypoints is not None
    assert len(req.waypoints) == 500


@pytest.mark.parametrize("name", sorted(m.REQUEST_TYPES))
def test_every_command_has_a_size_cap_before_decoding(name: str) -> None:
    limit = m.MAX_REQUEST_BYTES[name]
    blob = b"{" + b" " * limit + b"}"  # valid JSON, one byte too long
    assert _refused(name, blob) == f"{name}: payload is {limit + 2} bytes, at most {limit}"


def test_a_long_requester_is_refused_and_never_echoed() -> None:
    huge = "A" * 10_000
    text = _refused("arm", {"requester": huge})
    assert text == f"arm: requester must be at most {m.MAX_NAME_CHARS} characters, got 10000"
    ok = m.decode_request("arm", json.dumps({"requester": "a" * m.MAX_NAME_CHARS}).encode())
    assert ok.requester == "a" * m.MAX_NAME_CHARS


@pytest.mark.parametrize(
    ("name", "body", "where"),
    [
        ("trajectory", {"name": "n" * 300}, "name"),
        ("plant", {"plant": "p" * 300}, "plant"),
        ("controller", {"name": "c" * 300}, "name"),
        ("trajectory", {"name": "circle", "params": {"label": "l" * 300}}, "params.label"),
        ("plant_options", {"options": [{"name": "g" * 300}]}, "options[0].name"),
    ],
)
def test_every_string_is_bounded(name: str, body: dict[str, Any], where: str) -> None:
    text = _refused(name, body)
    assert text == f"{name}: {where} must be at most {m.MAX_STRING_CHARS} characters, got 300"


def test_a_long_dict_key_is_refused_without_echo() -> None:
    text = _refused("trajectory", {"name": "circle", "params": {"k" * 5000: 1}})
    assert text == f"trajectory: params has a key of 5000 characters, at most {m.MAX_STRING_CHARS}"


def test_an_unknown_long_field_name_is_clipped() -> None:
    text = _refused("arm", {"z" * 5000: 1})
    assert text.startswith("arm: unknown field 'zzz") and len(text) < 80


BIG = int("9" * 400)


@pytest.mark.parametrize(
    ("name", "body", "where"),
    [
        ("trajectory", {"name": "circle", "params": {"center": [BIG, 0, 1]}}, "params.center[0]"),
        ("trajectory", {"name": "step", "params": {"offset": [0, BIG, 0]}}, "params.offset[1]"),
        ("trajectory", {"name": "circle", "params": {"laps": BIG}}, "params.laps"),
        (
            "plant_options",
            {"options": [{"name": "gust", "params": {"direction": [BIG, 0, 0]}}]},
            "options[0].params.direction[0]",
        ),
        ("controller", {"name": "pd", "params": {"kp": -BIG}}, "params.kp"),
    ],
)
def test_a_400_digit_integer_is_a_one_line_error_naming_the_field(
    name: str, body: dict[str, Any], where: str
) -> None:
    text = _refused(name, body)
    assert text == f"{name}: {where} must be a finite number, got a 400-digit integer"


def test_typed_fields_with_huge_numbers_name_the_field() -> None:
    assert (
        _refused("takeoff", b'{"height": ' + b"9" * 400 + b"}") == "takeoff: height must be finite"
    )
    assert _refused("gains", b'{"gains": {"lambda_x": ' + b"9" * 5000 + b"}}").startswith(
        "gains: gains."
    )


def test_integers_that_fit_in_64_bits_still_pass() -> None:
    req = m.decode_request(
        "trajectory", b'{"name": "circle", "params": {"laps": 3, "seed": 9007199254740993}}'
    )
    assert isinstance(req, m.TrajectoryRequest) and req.params["laps"] == 3


def test_heartbeat_operator_and_size_are_bounded() -> None:
    beat = json.dumps({"operator": "o" * 1000, "stamp_ns": 1}).encode()
    with pytest.raises(
        m.BadMessage, match=r"^heartbeat: operator must be at most 128 characters, got 1000$"
    ):
        m.decode_heartbeat(beat)
    with pytest.raises(m.BadMessage, match=r"^pose: payload is \d+ bytes, at most 4096$"):
        m.decode_pose(b"{" + b" " * 5000 + b"}")


def test_encode_request_sends_the_struct_and_refuses_like_the_controller() -> None:
    data = m.encode_request("takeoff", {"height": 1.5}, requester="ui@lab")
    assert json.loads(data) == {"schema": 1, "requester": "ui@lab", "height": 1.5}
    assert m.decode_request("takeoff", data) == m.TakeoffRequest(height=1.5, requester="ui@lab")
    with pytest.raises(m.BadRequest) as info:
        m.encode_request("takeoff", {"height": "high"}, requester="ui")
    assert str(info.value) == _refused("takeoff", {"height": "high"})
    with pytest.raises(m.BadRequest, match=r"^takeoff: values must be finite numbers$"):
        m.encode_request("takeoff", {"height": float("nan")}, requester="ui")
    seek = m.encode_request("replay", {"action": "seek", "t": 2.0}, requester="ui")
    assert m.decode_replay_request(seek).t == 2.0


def _plain(value: Any) -> Any:
    """JSON without the null and empty fields (the defaults Config adds)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items() if v not in (None, [], {})}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def test_config_of_a_controller_decodes_whole() -> None:
    from gcs.controller.node import ControllerNode, NodeConfig

    snapshot = ControllerNode(NodeConfig(clock="sim")).config_snapshot()
    config = m.decode_config(json.dumps(snapshot).encode())
    # Every field of the reply is a field of Config: nothing is dropped on the way.
    assert _plain(json.loads(m.encode(config))) == _plain(snapshot)
    assert config.clock == "sim" and config.operator.action == snapshot["operator"]["action"]
    assert config.controllers[0].name == "smc"


def test_config_keeps_reading_unknown_fields_and_old_files() -> None:
    config = m.decode_config(b'{"vehicle": "qd1", "added_later": 1, "replay": {"file": "a.mcap"}}')
    assert config.vehicle == "qd1" and config.replay == {"file": "a.mcap"}
    with pytest.raises(m.BadMessage, match=r"^config: rate_hz must be a number, got 'fast'$"):
        m.decode_config(b'{"vehicle": "qd1", "rate_hz": "fast"}')


def test_a_zenoh_payload_is_measured_before_it_is_copied() -> None:
    class Huge:
        def __len__(self) -> int:
            return 32_000_000

        def to_bytes(self) -> bytes:
            raise AssertionError("copied before its size was checked")

    with pytest.raises(m.BadRequest, match=r"^trajectory: payload is 32000000 bytes, at most"):
        m.decode_request("trajectory", Huge())
