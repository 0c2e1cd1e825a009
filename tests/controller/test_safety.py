"""The fault set and the command table, alone."""

from __future__ import annotations

import errno
import time
from pathlib import Path
from typing import IO, Any

import pytest

from gcs.bus.messages import REQUEST_TYPES, SimpleRequest
from gcs.controller.commands import COMMANDS
from gcs.controller.flight import Refused
from gcs.controller.loop import LoopStats, Percentiles
from gcs.controller.node import ControllerNode, NodeConfig
from gcs.controller.safety import FaultSet, loop_health


class _Recorder:
    def __init__(self) -> None:
        self.events: list[tuple[str, str, dict[str, Any]]] = []
        self.changes = 0

    def emit(self, kind: str, name: str, **fields: Any) -> None:
        self.events.append((kind, name, fields))

    def changed(self) -> None:
        self.changes += 1


def test_a_fault_is_raised_listed_once_and_cleared_with_its_event() -> None:
    r = _Recorder()
    faults = FaultSet(emit=r.emit, changed=r.changed)
    assert not faults and "guard" not in faults
    faults.raise_fault("guard", "non-finite command", data={"k": 1})
    faults.raise_fault("link_lost", "never heard")
    faults.raise_fault("guard", "again")  # still one entry, but a second event
    assert faults.active() == ["guard", "link_lost"] and len(faults) == 2
    assert [(k, n, f["detail"]) for k, n, f in r.events] == [
        ("fault", "guard", "non-finite command"),
        ("fault", "link_lost", "never heard"),
        ("fault", "guard", "again"),
    ]
    assert r.events[0][2]["ok"] is False and r.events[0][2]["data"] == {"k": 1}
    assert r.changes == 3
    assert faults.clear("link_lost", event="link_back", detail="heartbeats resumed")
    assert r.events[-1] == ("info", "link_back", {"detail": "heartbeats resumed"})
    assert not faults.clear("link_lost", event="link_back")  # not active: no event
    assert faults.clear("guard")  # a silent clear
    assert len(r.events) == 4 and r.changes == 5 and faults.active() == []


def test_the_active_list_is_a_copy() -> None:
    r = _Recorder()
    faults = FaultSet(emit=r.emit, changed=r.changed)
    faults.raise_fault("guard", "x")
    faults.active().append("bogus")
    assert list(faults) == ["guard"] and repr(faults) == "['guard']"


def test_every_bus_command_has_its_entry_with_the_bus_request_type() -> None:
    assert set(COMMANDS) == set(REQUEST_TYPES)
    for name, command in COMMANDS.items():
        assert command.request is REQUEST_TYPES[name], name
    prepared = {name for name, c in COMMANDS.items() if c.prepare is not None}
    assert prepared == {"trajectory", "controller", "plant_options"}


# ---- the node's own checks, ticked by hand -------------------------------------------------
def _stats(*, ticks: int, overruns: int, rate_hz: float = 120.0, p99: float = 0.3) -> LoopStats:
    return LoopStats(
        ticks=ticks,
        rate_hz=rate_hz,
        period_jitter_ms=Percentiles(p50=0.1, p99=p99, max=p99),
        tick_duration_ms=Percentiles(p50=0.2, p99=0.3, max=0.4),
        overruns=overruns,
        late_starts=0,
        tick_errors=0,
        last_error=None,
        cpu_share=0.05,
        realtime=False,
    )


def test_loop_health_names_each_broken_target() -> None:
    ok = {"rate_hz": 119.9, "nominal_hz": 120.0, "overrun_share": 0.004, "jitter_p99_ms": 1.9}
    assert loop_health(**ok) is None
    assert loop_health(**{**ok, "rate_hz": 117.9}) == (
        "loop degraded over 10 s: rate 117.9 Hz (< 118)"
    )
    both = loop_health(**{**ok, "overrun_share": 0.006, "jitter_p99_ms": 2.5})
    assert both == "loop degraded over 10 s: overruns 0.6% (> 0.5%), jitter p99 2.5 ms (> 2)"


def test_loop_degraded_is_raised_after_ten_seconds_and_cleared_when_healthy() -> None:
    n = ControllerNode(NodeConfig(clock="sim"))
    # 1 % of the deadlines skipped, second after second.
    for s in range(10):
        n.safety.check_loop(_stats(ticks=119 * s, overruns=1 * s), float(s))
    assert "loop_degraded" not in n.faults  # 9 s: not a whole window yet
    n.safety.check_loop(_stats(ticks=1190, overruns=12), 10.0)
    assert n.faults.active() == ["loop_degraded"]
    fault = [e for e in n.outbox if e.name == "loop_degraded"]
    assert len(fault) == 1 and "overruns 1.0% (> 0.5%)" in fault[0].detail
    n.safety.check_loop(_stats(ticks=1309, overruns=13), 11.0)  # still degraded: no new event
    assert len([e for e in n.outbox if e.name == "loop_degraded"]) == 1
    for s in range(12, 23):  # ten clean seconds
        n.safety.check_loop(_stats(ticks=1309 + 120 * (s - 11), overruns=13), float(s))
    assert "loop_degraded" not in n.faults
    assert [e.name for e in n.outbox][-1] == "loop_recovered"


def test_a_stall_of_more_than_five_ticks_is_an_event_with_its_length() -> None:
    n = ControllerNode(NodeConfig(clock="sim"))
    n._tick(0, 0.0)
    n._tick(1, 1 / 120)
    n._tick(7, 7 / 120)  # 5 deadlines missed: not yet a stall
    assert not [e for e in n.outbox if e.name == "loop_stall"]
    t_ns = time.monotonic_ns()
    n.safety.tick_started(8, t_ns)
    n.safety.tick_started(249, t_ns + 2_010_000_000)  # a 2 s SIGSTOP: 240 missed
    stalls = [e for e in n.outbox if e.name == "loop_stall"]
    assert len(stalls) == 1 and stalls[0].kind == "fault" and not stalls[0].ok
    assert stalls[0].detail == "the loop stalled for 2.01 s (240 ticks missed)"
    assert stalls[0].data == {"stall_s": 2.01, "missed_ticks": 240}
    assert "loop_stall" not in n.faults  # over once seen: nothing stays active
    n.safety.tick_started(0, t_ns + 3_000_000_000)  # a new run counts from 0: no stall
    assert len([e for e in n.outbox if e.name == "loop_stall"]) == 1


def test_arming_with_a_failed_flight_log_is_refused_unless_allowed() -> None:
    n = ControllerNode(NodeConfig(clock="sim"))
    n.raise_fault("log_failed", "flight log: cannot write /x (disk full); recording stopped")
    with pytest.raises(Refused, match=r"^arm: the flight log cannot be written .*--allow-no-log$"):
        n.commands.apply("arm", SimpleRequest())
    assert n.flight.state.value == "DISARMED"
    allowed = ControllerNode(NodeConfig(clock="sim", allow_no_log=True))
    allowed.raise_fault("log_failed", "flight log: cannot write /x (disk full)")
    allowed.commands.apply("arm", SimpleRequest())
    assert allowed.flight.state.value == "ARMED"


def test_a_recorder_that_cannot_write_blocks_arming(tmp_path: Path) -> None:
    from gcs.logs import FlightRecorder

    def full_disk(path: Path) -> IO[bytes]:
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    n = ControllerNode(NodeConfig(clock="sim"))
    recorder = FlightRecorder(tmp_path, opener=full_disk)
    recorder.attach(n)
    try:
        for _ in range(50):  # the writer thread fails on its first file
            n.run(ticks=12)
            if "log_failed" in n.faults:
                break
            time.sleep(0.02)
        assert "log_failed" in n.faults
        with pytest.raises(Refused, match="--allow-no-log"):
            n.commands.apply("arm", SimpleRequest())
    finally:
        recorder.close()
