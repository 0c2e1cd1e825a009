"""Message schemas: round trips, the wire form, and one-line errors for bad payloads."""

from __future__ import annotations

import json
import math
import re
from typing import Any

import msgspec
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.bench.bus import bench_encode
from gcs.bus import messages as m
from gcs.bus.keys import COMMAND_NAMES

finite = st.floats(allow_nan=False, allow_infinity=False)


def _telemetry_args(**over: Any) -> dict[str, Any]:
    state = np.zeros(12)
    state[0:3] = (0.5, -0.25, 1.0)
    state[3:6] = (0.1, 0.2, -0.3)
    state[6:9] = (0.01, -0.02, 0.03)
    ref = np.arange(12, dtype=float) / 10.0
    args: dict[str, Any] = {
        "vehicle": "qd1",
        "seq": 42,
        "t": 0.35,
        "stamp_ns": 1_700_000_000_123_456_789,
        "state": state,
        "ref": ref,
        "s": np.array([0.1, -0.2, 0.3, -0.4]),
        "cmd": np.array([0.05, -0.06, 0.07, 4.9, 0.0]),
        "flight_state": "tracking",
        "gains_rev": 3,
    }
    args.update(over)
    return args


def _status(**over: Any) -> m.Status:
    fields: dict[str, Any] = {
        "vehicle": "qd1",
        "stamp_ns": 1_700_000_000_000_000_000,
        "t": 12.5,
        "armed": True,
        "flight_state": "tracking",
        "plant": "sim",
        "controller": "smc",
        "gains": {"lambda_x": 2.0, "sigma_x": 1.5, "epsilon": 0.5},
        "gains_rev": 1,
        "trajectory": m.TrajectoryInfo(
            name="circle", params={"radius": 0.5, "period": 10.0}, duration=30.0, progress=0.25
        ),
        "loop": m.LoopMsg(rate_hz=120.0, jitter_p99_ms=0.4, overruns=0),
        "link_age_s": 0.004,
        "mocap_age_s": None,
        "operator_age_s": 0.2,
        "faults": ["mocap_timeout"],
        "rmse_mm": m.RmseMsg(x=3.1, y=2.9, z=1.2),
    }
    fields.update(over)
    return m.Status(**fields)


# ------------------------------------------------------------------ telemetry


def test_telemetry_wire_form() -> None:
    blob = m.encode_telemetry(**_telemetry_args())
    body = json.loads(blob)
    assert body["schema"] == m.SCHEMA == 1
    assert body["vehicle"] == "qd1" and body["seq"] == 42 and body["t"] == 0.35
    assert body["stamp_ns"] == 1_700_000_000_123_456_789
    assert body["state"] == {
        "pos": [0.5, -0.25, 1.0],
        "vel": [0.1, 0.2, -0.3],
        "rpy": [0.01, -0.02, 0.03],
    }
    assert body["ref"]["pos"] == [0.0, 0.1, 0.2]
    assert body["ref"]["acc"] == [0.6, 0.7, 0.8]
    assert body["ref"]["yaw"] == 0.9
    assert body["s"] == [0.1, -0.2, 0.3, -0.4]
    assert body["cmd"] == {"roll": 0.05, "pitch": -0.06, "yaw_rate": 0.07, "thrust_n": 4.9}
    assert body["flight_state"] == "tracking" and body["gains_rev"] == 3


def test_telemetry_round_trip_and_plain_sequences() -> None:
    args = _telemetry_args()
    tel = m.decode_telemetry(m.encode_telemetry(**args))
    assert tel.state.pos == (0.5, -0.25, 1.0)
    assert tel.cmd.thrust_n == 4.9
    listed = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in args.items()}
    assert m.encode_telemetry(**listed) == m.encode_telemetry(**args)
    assert m.encode(tel) == m.encode_telemetry(**args)


def test_telemetry_takes_numpy_scalars_in_lists() -> None:
    args = _telemetry_args(s=[np.float64(0.1), np.float64(0.2), 0.3, 4])
    assert m.decode_telemetry(m.encode_telemetry(**args)).s == (0.1, 0.2, 0.3, 4.0)


def test_telemetry_huge_finite_values_pass() -> None:
    args = _telemetry_args(state=[1.7e308] * 12, ref=[1.7e308] * 12)
    assert m.decode_telemetry(m.encode_telemetry(**args)).state.pos == (1.7e308,) * 3


def test_telemetry_takes_numpy_scalars() -> None:
    args = _telemetry_args(t=np.float64(0.5), seq=np.int64(3), gains_rev=np.int32(1))
    tel = m.decode_telemetry(m.encode_telemetry(**args))
    assert (tel.t, tel.seq, tel.gains_rev) == (0.5, 3, 1)


def test_encode_takes_numpy_values_in_messages() -> None:
    status = _status(gains={"lambda_x": np.float64(2.0), "sigma_x": np.float32(1.5)})
    assert m.decode_status(m.encode(status)).gains == {"lambda_x": 2.0, "sigma_x": 1.5}
    event = m.Event(vehicle="v", stamp_ns=1, t=0.0, kind="info", name="x", data={"a": np.ones(2)})
    assert m.decode_event(m.encode(event)).data == {"a": [1.0, 1.0]}
    with pytest.raises(ValueError, match=r"^status: gains.x must be finite$"):
        m.encode(_status(gains={"x": np.float32("nan")}))


def test_telemetry_stamp_defaults_to_now() -> None:
    import time

    before = time.time_ns()
    tel = m.decode_telemetry(m.encode_telemetry(**_telemetry_args(stamp_ns=None)))
    assert before <= tel.stamp_ns <= time.time_ns()


@given(values=st.lists(finite, min_size=33, max_size=33), t=finite, seq=st.integers(0, 2**62))
def test_telemetry_floats_survive_exactly(values: list[float], t: float, seq: int) -> None:
    args = _telemetry_args(
        t=t,
        seq=seq,
        state=values[0:12],
        ref=values[12:24],
        s=values[24:28],
        cmd=values[28:33],
    )
    tel = m.decode_telemetry(m.encode_telemetry(**args))
    assert tel.t == t and tel.seq == seq
    assert tel.state.pos + tel.state.vel + tel.state.rpy == tuple(values[0:9])
    assert tel.ref.pos + tel.ref.vel + tel.ref.acc + (tel.ref.yaw,) == tuple(values[12:22])
    assert tel.s == tuple(values[24:28])
    assert (tel.cmd.roll, tel.cmd.pitch, tel.cmd.yaw_rate, tel.cmd.thrust_n) == tuple(values[28:32])


@pytest.mark.parametrize(
    ("field", "index", "where"),
    [("state", 2, "state[2]"), ("ref", 9, "ref[9]"), ("s", 0, "s[0]"), ("cmd", 3, "cmd[3]")],
)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_telemetry_refuses_non_finite(field: str, index: int, where: str, bad: float) -> None:
    args = _telemetry_args()
    args[field] = args[field].copy()
    args[field][index] = bad
    with pytest.raises(ValueError, match=rf"^telemetry: {re.escape(where)} must be finite"):
        m.encode_telemetry(**args)


def test_telemetry_refuses_non_finite_time() -> None:
    with pytest.raises(ValueError, match=r"^telemetry: t must be finite"):
        m.encode_telemetry(**_telemetry_args(t=math.nan))


def test_telemetry_refuses_short_arrays() -> None:
    with pytest.raises(ValueError, match=r"^telemetry: state needs 9 values, ref 10, s 4, cmd 4"):
        m.encode_telemetry(**_telemetry_args(ref=np.zeros(9)))


def test_decode_telemetry_errors_are_one_line() -> None:
    body = json.loads(m.encode_telemetry(**_telemetry_args()))
    body["state"]["pos"] = [1.0, 2.0]
    with pytest.raises(m.BadMessage, match=r"^telemetry: state.pos must be an array of 3 numbers"):
        m.decode_telemetry(json.dumps(body).encode())
    body = json.loads(m.encode_telemetry(**_telemetry_args()))
    body["seq"] = 1.5
    with pytest.raises(m.BadMessage, match=r"^telemetry: seq must be an integer, got 1.5$"):
        m.decode_telemetry(json.dumps(body).encode())
    body["seq"] = 1
    body["extra"] = 1
    with pytest.raises(m.BadMessage, match=r"^telemetry: unknown field 'extra'$"):
        m.decode_telemetry(json.dumps(body).encode())
    body.pop("extra")
    body["schema"] = 2
    with pytest.raises(m.BadMessage, match=r"^telemetry: schema 2 is not supported"):
        m.decode_telemetry(json.dumps(body).encode())
    with pytest.raises(m.BadMessage, match=r"^telemetry: payload is empty$"):
        m.decode_telemetry(b"")


def test_decoders_take_zbytes_like_payloads() -> None:
    blob = m.encode_telemetry(**_telemetry_args())

    class ZBytes:
        def to_bytes(self) -> bytes:
            return blob

    assert m.decode_telemetry(ZBytes()) == m.decode_telemetry(bytearray(blob))
    assert m.decode_telemetry(memoryview(blob)).seq == 42


def test_bench_encode_reports_medians() -> None:
    out = bench_encode(calls=200)
    assert set(out) == {
        "telemetry_bytes",
        "encode_telemetry_us",
        "encode_telemetry_p99_us",
        "decode_telemetry_us",
        "decode_telemetry_p99_us",
    }
    assert 0 < out["encode_telemetry_us"] < 1000
    assert 200 < out["telemetry_bytes"] < 1000
    with pytest.raises(ValueError, match="bench calls"):
        bench_encode(calls=10)


# ------------------------------------------------------------------ other messages


def test_status_round_trip_and_wire_form() -> None:
    status = _status()
    blob = m.encode(status)
    assert m.decode_status(blob) == status
    body = json.loads(blob)
    assert body["schema"] == 1
    assert body["trajectory"]["params"] == {"radius": 0.5, "period": 10.0}
    assert body["mocap_age_s"] is None
    assert body["rmse_mm"] == {"x": 3.1, "y": 2.9, "z": 1.2}
    bare = _status(trajectory=None, link_age_s=None, faults=[])
    assert m.decode_status(m.encode(bare)) == bare


@given(x=finite, y=finite, z=finite, rate=finite, age=st.none() | finite)
def test_status_floats_survive(
    x: float, y: float, z: float, rate: float, age: float | None
) -> None:
    status = _status(
        rmse_mm=m.RmseMsg(x=x, y=y, z=z),
        loop=m.LoopMsg(rate_hz=rate, jitter_p99_ms=0.1, overruns=2),
        operator_age_s=age,
    )
    assert m.decode_status(m.encode(status)) == status


def test_encode_refuses_non_finite_and_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"^status: rmse_mm.y must be finite$"):
        m.encode(_status(rmse_mm=m.RmseMsg(x=1.0, y=math.nan, z=1.0)))
    with pytest.raises(ValueError, match=r"^status: gains.sigma_x must be finite$"):
        m.encode(_status(gains={"sigma_x": math.inf}))
    event = m.Event(
        vehicle="v", stamp_ns=1, t=0.0, kind="info", name="x", data={"a": [1, math.nan]}
    )
    with pytest.raises(ValueError, match=r"^event: data.a\[1\] must be finite$"):
        m.encode(event)


def test_event_round_trip_and_defaults() -> None:
    event = m.Event(
        vehicle="qd1",
        stamp_ns=5,
        t=1.25,
        kind="command",
        name="takeoff",
        ok=False,
        detail="takeoff: refused while disarmed",
        requester="ui@laptop",
        data={"height": 1.0},
    )
    assert m.decode_event(m.encode(event)) == event
    short = m.Event(vehicle="qd1", stamp_ns=5, t=1.0, kind="state", name="hover")
    assert short.ok and short.detail == "" and short.requester is None and short.data == {}
    assert m.decode_event(m.encode(short)) == short


def test_event_kind_is_checked() -> None:
    body = json.loads(m.encode(m.Event(vehicle="v", stamp_ns=1, t=0.0, kind="info", name="x")))
    body["kind"] = "gossip"
    with pytest.raises(m.BadMessage, match=r"^event: kind has an invalid value 'gossip'$"):
        m.decode_event(json.dumps(body).encode())


def test_heartbeat_and_pose_round_trip() -> None:
    hb = m.Heartbeat(operator="ui@laptop", stamp_ns=123)
    assert m.decode_heartbeat(m.encode(hb)) == hb
    assert json.loads(m.encode(hb)) == {"schema": 1, "operator": "ui@laptop", "stamp_ns": 123}
    pose = m.Pose(stamp_ns=9, pos=(0.1, 0.2, 1.0), quat=(1.0, 0.0, 0.0, 0.0))
    assert m.decode_pose(m.encode(pose)) == pose
    with pytest.raises(m.BadMessage, match=r"^heartbeat: missing required field 'operator'$"):
        m.decode_heartbeat(b'{"stamp_ns": 1}')


# ------------------------------------------------------------------ requests


def test_request_types_cover_every_command() -> None:
    assert tuple(m.REQUEST_TYPES) == COMMAND_NAMES
    for name in ("arm", "disarm", "land", "hold", "resume", "estop", "reset"):
        assert m.REQUEST_TYPES[name] is m.SimpleRequest
    assert m.REQUEST_TYPES["start"] is m.StartRequest


REQUESTS: list[tuple[str, m.CommandRequest]] = [
    ("gains", m.GainsRequest(gains={"lambda_x": 3.0, "sigma_z": 0.5}, requester="me")),
    ("trajectory", m.TrajectoryRequest(name="circle", params={"radius": 0.5, "c": [0, 0, 1]})),
    (
        "trajectory",
        m.TrajectoryRequest(
            waypoints=[
                m.WaypointMsg(t=0.0, x=0.0, y=0.0, z=1.0),
                m.WaypointMsg(t=4.0, x=1.0, y=0.5, z=1.2, yaw=0.5),
            ]
        ),
    ),
    ("takeoff", m.TakeoffRequest(height=1.5)),
    ("takeoff", m.TakeoffRequest()),
    ("plant", m.PlantRequest(plant="mavlink", requester="script")),
    ("arm", m.SimpleRequest()),
    ("start", m.StartRequest(repeat=True)),
    ("estop", m.SimpleRequest(requester="ui@laptop")),
]


@pytest.mark.parametrize(("name", "req"), REQUESTS)
def test_request_round_trip(name: str, req: m.CommandRequest) -> None:
    assert m.decode_request(name, m.encode(req)) == req


@given(gains=st.dictionaries(st.text(min_size=1, max_size=12), finite, min_size=1, max_size=9))
def test_gains_request_floats_survive(gains: dict[str, float]) -> None:
    req = m.GainsRequest(gains=gains)
    assert m.decode_request("gains", m.encode(req)) == req


@given(height=finite)
def test_takeoff_height_survives(height: float) -> None:
    payload = json.dumps({"height": height}).encode()
    assert m.decode_request("takeoff", payload) == m.TakeoffRequest(height=height)


@pytest.mark.parametrize("name", ["arm", "disarm", "land", "hold", "resume", "estop", "reset"])
@pytest.mark.parametrize("payload", [b"", b"  \n", None, b"{}"])
def test_empty_payload_is_fine_when_all_fields_have_defaults(name: str, payload: bytes) -> None:
    assert m.decode_request(name, payload) == m.SimpleRequest()
    assert m.decode_request("takeoff", payload) == m.TakeoffRequest(height=1.0)
    assert m.decode_request("start", payload) == m.StartRequest(repeat=False)


def test_requests_may_omit_requester_and_schema() -> None:
    assert m.decode_request("gains", b'{"gains": {"epsilon": 0.2}}').requester is None
    assert m.decode_request("arm", b'{"schema": 1, "requester": "x"}').requester == "x"


BAD_REQUESTS = [
    # wrong type
    ("takeoff", b'{"height": "high"}', "takeoff: height must be a number, got 'high'"),
    ("takeoff", b'{"height": true}', "takeoff: height must be a number, got true"),
    ("takeoff", b'{"height": null}', "takeoff: height must be a number, got null"),
    ("arm", b'{"requester": 5}', "arm: requester must be a string or null, got 5"),
    (
        "gains",
        b'{"gains": {"lambda_x": 2, "sigma_x": "fast"}}',
        "gains: gains.sigma_x must be a number, got 'fast'",
    ),
    ("gains", b'{"gains": [1, 2]}', "gains: gains must be an object, got [1, 2]"),
    ("trajectory", b'{"name": 5}', "trajectory: name must be a string or null, got 5"),
    (
        "trajectory",
        b'{"waypoints": [{"t": 0, "x": 0, "y": 0, "z": 1}, {"t": 1, "x": 1, "y": "a", "z": 1}]}',
        "trajectory: waypoints[1].y must be a number, got 'a'",
    ),
    ("trajectory", b'{"waypoints": {}}', "trajectory: waypoints must be an array or null, got {}"),
    ("plant", b'{"plant": ["sim"]}', 'plant: plant must be a string, got ["sim"]'),
    ("arm", b'{"schema": "1"}', "arm: schema must be an integer, got '1'"),
    # unknown field
    ("gains", b'{"gainz": {"lambda_x": 1}}', "gains: unknown field 'gainz'"),
    ("arm", b'{"force": true}', "arm: unknown field 'force'"),
    (
        "trajectory",
        b'{"waypoints": [{"t": 0, "x": 0, "y": 0, "z": 1, "w": 2}]}',
        "trajectory: unknown field 'waypoints[0].w'",
    ),
    # missing field
    ("gains", b"", "gains: missing required field 'gains'"),
    ("plant", b"{}", "plant: missing required field 'plant'"),
    (
        "trajectory",
        b'{"waypoints": [{"t": 0, "x": 0, "y": 0}]}',
        "trajectory: missing required field 'waypoints[0].z'",
    ),
    # non-finite
    ("takeoff", b'{"height": 1e999}', "takeoff: height must be finite"),
    ("takeoff", b'{"height": -1e999}', "takeoff: height must be finite"),
    ("gains", b'{"gains": {"epsilon": 1e999}}', "gains: gains.epsilon must be finite"),
    (
        "trajectory",
        b'{"name": "circle", "params": {"center": [0, 0, 1e999]}}',
        "trajectory: params.center[2] must be finite",
    ),
    (
        "trajectory",
        b'{"waypoints": [{"t": 0, "x": 1e400, "y": 0, "z": 1}]}',
        "trajectory: waypoints[0].x must be finite",
    ),
    # not JSON
    ("trajectory", b'{"name" "circle"}', "trajectory: not valid JSON, expected ':' (line 1 col 9)"),
    ("takeoff", b'{"height": NaN}', "takeoff: not valid JSON, invalid character (line 1 col 12)"),
    ("arm", b'{\n  "requester": me\n}', "arm: not valid JSON, invalid character (line 2 col 16)"),
    ("arm", b'{"requester": "me"', "arm: not valid JSON, it ends too early (line 1 col 19)"),
    ("arm", b"{} {}", "arm: not valid JSON, trailing characters (line 1 col 4)"),
    ("arm", b'{"requester": "\xff"}', "arm: not valid JSON, it is not UTF-8 text"),
    # not an object
    ("arm", b"[]", "arm: payload must be a JSON object"),
    ("arm", b"null", "arm: payload must be a JSON object"),
    ("takeoff", b"1.5", "takeoff: payload must be a JSON object"),
    ("gains", b'"lambda_x=2"', "gains: payload must be a JSON object"),
    # checks beyond types
    ("gains", b'{"gains": {}}', "gains: gains must name at least one gain"),
    ("trajectory", b"", "trajectory: give exactly one of name or waypoints"),
    (
        "trajectory",
        b'{"name": "hover", "waypoints": [{"t": 0, "x": 0, "y": 0, "z": 1}]}',
        "trajectory: give exactly one of name or waypoints",
    ),
    ("trajectory", b'{"name": ""}', "trajectory: name must not be empty"),
    ("trajectory", b'{"waypoints": []}', "trajectory: waypoints must not be empty"),
    ("plant", b'{"plant": ""}', "plant: plant must not be empty"),
    ("arm", b'{"schema": 2}', "arm: schema 2 is not supported (this side speaks 1)"),
]


@pytest.mark.parametrize(("name", "payload", "message"), BAD_REQUESTS)
def test_bad_request_messages(name: str, payload: bytes, message: str) -> None:
    with pytest.raises(m.BadRequest) as info:
        m.decode_request(name, payload)
    assert str(info.value) == message
    assert isinstance(info.value, ValueError)


def test_unknown_command() -> None:
    with pytest.raises(m.BadRequest, match=r"^unknown command 'fly'; choose from gains, "):
        m.decode_request("fly", b"{}")


# ------------------------------------------------------------------ replies


def test_reply_forms() -> None:
    assert json.loads(m.encode_reply(ok=True)) == {"ok": True}
    assert json.loads(m.encode_reply(ok=True, gains_rev=4, ramp_s=0.5)) == {
        "ok": True,
        "gains_rev": 4,
        "ramp_s": 0.5,
    }
    assert json.loads(m.encode_reply(ok=False, error="arm: refused in state 'flying'")) == {
        "ok": False,
        "error": "arm: refused in state 'flying'",
    }


def test_reply_round_trip() -> None:
    reply = m.decode_reply(m.encode_reply(ok=True, state="armed", gains={"lambda_x": 2.0}))
    assert reply == m.Reply(ok=True, data={"state": "armed", "gains": {"lambda_x": 2.0}})
    reply = m.decode_reply(m.encode_reply(ok=False, error="no", state="idle"))
    assert reply == m.Reply(ok=False, error="no", data={"state": "idle"})


def test_reply_rules() -> None:
    with pytest.raises(ValueError, match="error must be None when ok is true"):
        m.encode_reply(ok=True, error="x")
    with pytest.raises(ValueError, match="error must be a non-empty string when ok is false"):
        m.encode_reply(ok=False)
    with pytest.raises(ValueError, match=r"^reply: value must be finite$"):
        m.encode_reply(ok=True, value=math.nan)
    for payload, message in [
        (b"[]", "reply: payload must be a JSON object"),
        (b'{"ok": 1}', "reply: ok must be true or false, got 1"),
        (b'{"ok": false}', "reply: error must be a string when ok is false, got null"),
        (b'{"ok": true, "error": "x"}', "reply: error must be absent when ok is true"),
        (b"{", "reply: not valid JSON, it ends too early (line 1 col 2)"),
    ]:
        with pytest.raises(m.BadMessage) as info:
            m.decode_reply(payload)
        assert str(info.value) == message


def test_structs_refuse_unknown_fields_when_received() -> None:
    received: list[type[msgspec.Struct]] = [
        m.Telemetry,
        m.Status,
        m.Event,
        m.Heartbeat,
        m.Pose,
        m.WaypointMsg,
        *m.REQUEST_TYPES.values(),
    ]
    for cls in received:
        assert cls.__struct_config__.forbid_unknown_fields, cls
    assert isinstance(msgspec.json.decode(m.encode(m.SimpleRequest())), dict)
