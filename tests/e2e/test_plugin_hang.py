"""A controller plugin whose step never returns, flown by a real ``gcs controller``: the
plugin is stopped from outside, the built-in SMC takes over, the vehicle holds, and the
loop and the bus go on."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from .conftest import BusClient, ControllerProcess

pytestmark = pytest.mark.slow

STUCK = '''
"""A hover-thrust controller that, after ``after`` steps, loops for ever."""

import numpy as np


class Stuck:
    def __init__(self, *, after: int = 10**9) -> None:
        self.after, self.k = after, 0

    def step(self, est, ref):
        self.k += 1
        while self.k > self.after:  # a student's loop whose condition never changes
            pass
        return np.array([0.0, 0.0, 0.0, 0.5 * 9.81, 0.0])


CONTROLLERS = {"stuck": Stuck}
'''


def test_a_plugin_stuck_in_an_endless_loop_is_stopped_and_the_vehicle_holds(
    tmp_path: Path,
) -> None:
    plugins = tmp_path / "plugins"
    plugins.mkdir()
    (plugins / "stuck.py").write_text(textwrap.dedent(STUCK))
    proc = ControllerProcess(
        "hang1",
        "--operator-timeout", "0", "--no-log", "--plugins", str(plugins),
        "--controller", "stuck", "--set", "after=360",
        log_dir=tmp_path,
    )  # fmt: skip
    bus: BusClient | None = None
    try:
        proc.wait_listening()
        bus = BusClient(proc.endpoint, "hang1")
        bus.wait_alive()
        st = bus.next_status()
        assert st.controller == "stuck", st
        bus.ok("arm")
        bus.ok("takeoff", {"height": 1.0})  # the plugin's 361st step never returns
        st = bus.wait_status(lambda s: "plugin" in s.faults and s.controller == "smc", 15.0)
        assert st is not None, bus.latest_status()
        # The event may come just after the status that already lists the fault.
        fault = bus.wait_for(
            lambda: next((e for e in bus.events if e.kind == "fault" and e.name == "plugin"), None),
            3.0,
        )
        assert fault is not None, bus.snapshot_events()
        assert "controller plugin stuck: step did not return within 100 ms" in fault.detail
        assert bus.wait_state("HOVER", 20.0).flight_state == "HOVER"
        # The loop runs on at its rate, on the built-in: one status a half second later,
        # telemetry ticking.
        n0 = len(bus.snapshot_telemetry())
        later = bus.next_status(3.0)
        assert later.loop.rate_hz > 100.0, later.loop
        assert len(bus.snapshot_telemetry()) > n0
        assert proc.alive()
    finally:
        if bus is not None:
            bus.close()
        code = proc.stop()
    err = proc.stderr_path.read_text(errors="replace")
    assert code == 0, (code, err)
    assert "Traceback" not in err
