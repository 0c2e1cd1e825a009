"""The bus over real Zenoh: two sessions in this process on a loopback TCP endpoint."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import zenoh

from gcs.bus import keys, messages
from gcs.bus.session import default_config, free_tcp_port, open_session

WAIT_S = 5.0


def _until(done: threading.Event, action: Any, *, period_s: float = 0.05) -> bool:
    """Repeats ``action`` until ``done`` is set or WAIT_S has passed (links take a moment)."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        action()
        if done.wait(period_s):
            return True
    return done.is_set()


def _get_reply(session: zenoh.Session, key: str, payload: bytes) -> messages.Reply | None:
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        for reply in session.get(key, payload=payload, timeout=1.0):
            if reply.ok is not None:
                return messages.decode_reply(reply.ok.payload.to_bytes())
        time.sleep(0.05)
    return None


def test_telemetry_commands_and_liveliness_across_two_sessions() -> None:
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    vehicle_session = ui_session = None
    try:
        vehicle_session = open_session(default_config(listen=[endpoint]))
        ui_session = open_session(default_config(connect=[endpoint]))

        # Telemetry: publisher on the vehicle, subscriber on the UI.
        got: list[messages.Telemetry] = []
        got_key: list[str] = []
        received = threading.Event()

        def on_telemetry(sample: zenoh.Sample) -> None:
            got.append(messages.decode_telemetry(sample.payload.to_bytes()))
            got_key.append(str(sample.key_expr))
            received.set()

        ui_session.declare_subscriber(keys.TELEMETRY_ANY, on_telemetry)
        pub = vehicle_session.declare_publisher(keys.telemetry("qd1"))
        state = np.zeros(12)
        state[2] = 1.0
        blob = messages.encode_telemetry(
            vehicle="qd1",
            seq=7,
            t=1.0,
            state=state,
            ref=np.zeros(12),
            s=np.zeros(4),
            cmd=np.array([0.0, 0.0, 0.0, 4.9, 0.0]),
            flight_state="hover",
            gains_rev=0,
        )
        assert _until(received, lambda: pub.put(blob)), "no telemetry within 5 s"
        assert got[0].state.pos == (0.0, 0.0, 1.0) and got[0].seq == 7
        assert keys.vehicle_of(got_key[0]) == "qd1"

        # Commands: one queryable on gcs/qd1/cmd/*, replies made by encode_reply.
        handled: list[messages.CommandRequest] = []

        def on_command(query: zenoh.Query) -> None:
            name = keys.command_of(query.key_expr)
            try:
                req = messages.decode_request(name, query.payload)
            except messages.BadRequest as exc:
                query.reply(query.key_expr, messages.encode_reply(ok=False, error=str(exc)))
                return
            handled.append(req)
            query.reply(query.key_expr, messages.encode_reply(ok=True, gains_rev=1))

        vehicle_session.declare_queryable(keys.cmd_all("qd1"), on_command)
        request = messages.encode(messages.GainsRequest(gains={"lambda_x": 3.0}, requester="t"))
        reply = _get_reply(ui_session, keys.cmd("qd1", "gains"), request)
        assert reply == messages.Reply(ok=True, data={"gains_rev": 1})
        assert handled == [messages.GainsRequest(gains={"lambda_x": 3.0}, requester="t")]
        bad = _get_reply(ui_session, keys.cmd("qd1", "takeoff"), b'{"height": "high"}')
        assert bad == messages.Reply(ok=False, error="takeoff: height must be a number, got 'high'")

        # Liveliness: the token is seen (history) and its loss too.
        seen: list[tuple[str, zenoh.SampleKind]] = []
        put_seen, delete_seen = threading.Event(), threading.Event()

        def on_alive(sample: zenoh.Sample) -> None:
            seen.append((str(sample.key_expr), sample.kind))
            (put_seen if sample.kind == zenoh.SampleKind.PUT else delete_seen).set()

        token = vehicle_session.liveliness().declare_token(keys.alive("qd1"))
        ui_session.liveliness().declare_subscriber(keys.ALIVE_ANY, on_alive, history=True)
        assert put_seen.wait(WAIT_S), "liveliness token not seen within 5 s"
        token.undeclare()  # type: ignore[no-untyped-call]
        assert delete_seen.wait(WAIT_S), "liveliness loss not seen within 5 s"
        assert seen[0] == ("gcs/qd1/alive", zenoh.SampleKind.PUT)
        assert seen[-1] == ("gcs/qd1/alive", zenoh.SampleKind.DELETE)
    finally:
        if ui_session is not None:
            ui_session.close()  # type: ignore[no-untyped-call]
        if vehicle_session is not None:
            vehicle_session.close()  # type: ignore[no-untyped-call]
