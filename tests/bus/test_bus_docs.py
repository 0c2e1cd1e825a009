"""docs/protocol.md stays true: each example decodes, each config loads, the script runs."""

from __future__ import annotations

import contextlib
import io
import json
import re
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from gcs.bus import keys, messages
from gcs.bus.session import default_config, free_tcp_port, load_config, session_scope

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
BLOCK = re.compile(r"<!-- check: ([\w -]+) -->\n```\w+\n(.*?)```", re.S)


def _blocks(kind: str) -> list[str]:
    found = [body for tag, body in BLOCK.findall(DOC.read_text()) if tag.split()[0] == kind]
    assert found, f"no '{kind}' example in {DOC.name}"
    return found


DECODERS: dict[str, Callable[[bytes], Any]] = {
    "telemetry": messages.decode_telemetry,
    "status": messages.decode_status,
    "event": messages.decode_event,
    "heartbeat": messages.decode_heartbeat,
    "pose": messages.decode_pose,
}


@pytest.mark.parametrize("kind", sorted(DECODERS))
def test_published_examples_decode_and_round_trip(kind: str) -> None:
    for body in _blocks(kind):
        msg = DECODERS[kind](body.encode())
        assert json.loads(messages.encode(msg)) == json.loads(body)


def test_request_examples_decode() -> None:
    tags = [tag for tag, _ in BLOCK.findall(DOC.read_text()) if tag.startswith("request")]
    assert {t.split()[1] for t in tags} >= {"gains", "trajectory", "takeoff", "plant"}
    for tag, body in BLOCK.findall(DOC.read_text()):
        if tag.startswith("request"):
            messages.decode_request(tag.split()[1], body.encode())


def test_reply_examples_decode() -> None:
    replies = [messages.decode_reply(b.encode()) for b in _blocks("reply")]
    assert any(r.ok for r in replies) and any(not r.ok for r in replies)


def test_malformed_request_table() -> None:
    section = DOC.read_text().split("### Malformed requests", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `(\w+)` \| (`.*?`|\(empty\)) \| `(.*)` \|$", section, re.M)
    assert len(rows) >= 5
    for name, payload, error in rows:
        data = b"" if payload == "(empty)" else payload.strip("`").encode()
        with pytest.raises(messages.BadRequest) as info:
            messages.decode_request(name, data)
        assert str(info.value) == error


def test_command_table_lists_every_command() -> None:
    text = DOC.read_text()
    for name in keys.COMMAND_NAMES:
        assert f"| `{name}` |" in text, name


def test_zenoh_config_examples_load(tmp_path: Path) -> None:
    for i, body in enumerate(_blocks("zenoh-config")):
        path = tmp_path / f"example{i}.json5"
        path.write_text(body)
        load_config(path)


def test_python_example_runs_against_a_controller() -> None:
    """The script, pointed at a stand-in controller on a free loopback port."""
    (script,) = _blocks("python-example")
    port = free_tcp_port()
    script = script.replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{port}")
    stop = threading.Event()
    with session_scope(default_config(listen=[f"tcp/127.0.0.1:{port}"])) as vehicle:

        def on_command(query: Any) -> None:
            req = messages.decode_request(keys.command_of(query.key_expr), query.payload)
            assert isinstance(req, messages.GainsRequest)
            query.reply(query.key_expr, messages.encode_reply(ok=True, gains_rev=1, ramp_s=0.5))

        queryable = vehicle.declare_queryable(keys.cmd_all("qd1"), on_command)
        pub = vehicle.declare_publisher(keys.telemetry("qd1"))

        def publish() -> None:
            seq = 0
            while not stop.wait(1 / 120):
                pub.put(
                    messages.encode_telemetry(
                        vehicle="qd1",
                        seq=seq,
                        t=seq / 120,
                        state=[0.0, 0.0, 1.0] + [0.0] * 9,
                        ref=[0.0, 0.0, 1.0] + [0.0] * 9,
                        s=[0.0] * 4,
                        cmd=[0.0, 0.0, 0.0, 4.9, 0.0],
                        flight_state="HOVER",
                        gains_rev=0,
                    )
                )
                seq += 1

        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                exec(compile(script, "protocol.md example", "exec"), {})
        finally:
            stop.set()
            thread.join(timeout=5.0)
            queryable.undeclare()  # type: ignore[no-untyped-call]
    printed = out.getvalue()
    assert "{'ok': True, 'gains_rev': 1, 'ramp_s': 0.5}" in printed
    assert "[0.0, 0.0, 1.0] HOVER" in printed
