"""Two live controllers with one vehicle id, met over real Zenoh sessions on loopback."""

from __future__ import annotations

import time
from collections.abc import Callable

import node_harness

from gcs.bus.session import default_config, free_tcp_port, session_scope
from gcs.controller.node import NodeConfig


def _until(predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def test_a_second_controller_with_the_same_id_is_a_fault_on_both_until_it_leaves() -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    config = NodeConfig(vehicle_id="twin", clock="sim")
    with (
        session_scope(default_config(listen=[endpoint])) as sa,
        node_harness.running(config, session=sa) as a,
    ):
        events: list[str] = []  # the bus drains the outbox: watch as they are raised
        a.on_event.append(lambda e: events.append(e.name))
        assert "duplicate_id" not in a.faults  # alone: its own token is not a twin
        with (
            session_scope(default_config(connect=[endpoint])) as sb,
            node_harness.running(config, session=sb) as b,
        ):
            assert _until(lambda: "duplicate_id" in a.faults and "duplicate_id" in b.faults)
            for n in (a, b):
                reply = node_harness.command(n, "arm")
                assert reply["ok"] is False
                assert "another controller with vehicle id twin is live" in str(reply["error"])
                assert node_harness.command(n, "estop")["ok"]  # E-STOP still goes
            assert a.flight.state.value == "ESTOP"
        assert _until(lambda: "duplicate_id" not in a.faults)
        assert events.count("duplicate_id") == 1 and "duplicate_resolved" in events
        assert node_harness.command(a, "reset")["ok"]
