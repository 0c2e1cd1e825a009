"""The controller's faults about itself, in a real ``gcs controller`` process over loopback."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from .harness import BusClient, ControllerProcess


@pytest.mark.slow  # a real-clock controller process, frozen for half a second
def test_a_sigstop_of_the_controller_is_a_loop_stall_event_with_its_length(
    tmp_path: Path,
) -> None:
    vid = "e2e_stall"
    proc = ControllerProcess(vid, "--operator-timeout", "0", log_dir=tmp_path)
    bus: BusClient | None = None
    try:
        proc.wait_listening()
        bus = BusClient(proc.endpoint, vid)
        bus.wait_alive()
        assert bus.wait_for(lambda: len(bus.statuses) > 0, 10.0), "no status after start"
        # Half a second: under the 1 s Zenoh lease, so the client's link survives it.
        proc.signal(signal.SIGSTOP)
        time.sleep(0.5)
        proc.signal(signal.SIGCONT)
        stall = bus.wait_for(
            lambda: [e for e in bus.snapshot_events() if e.name == "loop_stall"], 10.0
        )
        assert stall, "no loop_stall event after a 0.5 s SIGSTOP"
        event = stall[0]
        assert event.kind == "fault" and not event.ok
        assert 0.45 <= event.data["stall_s"] <= 3.0, event.data  # 0.5 s, plus a loaded machine
        assert event.data["missed_ticks"] >= 50
        assert event.detail.startswith("the loop stalled for ")
        assert "loop_stall" not in (bus.latest_status() or bus.next_status()).faults
    finally:
        if bus is not None:
            bus.close()
        proc.stop()
