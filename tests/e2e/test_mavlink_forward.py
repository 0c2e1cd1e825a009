"""QGroundControl alongside: ``gcs controller --mavlink-forward`` relays the emulated vehicle
to a pymavlink client that plays QGC over loopback UDP, and filters what it sends back while
the controller flies (real processes: the controller and ``gcs vehicle-emulator``)."""

from __future__ import annotations

import collections
import time
from pathlib import Path
from typing import Any

import pytest

from gcs.vehicles import _mav
from tests.e2e.test_mavlink import _flight, _free_udp_port, _hover, _Relay, _wait_event

pytestmark = pytest.mark.slow


class _Qgc:
    """A pymavlink ground station on ``udpin``, as QGC listens on 14550 (system 254)."""

    def __init__(self, port: int) -> None:
        self.conn = _mav.mavutil().mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=254, source_component=190
        )
        self.arrivals: dict[str, list[float]] = collections.defaultdict(list)
        self.last: dict[str, Any] = {}
        self.param_ids: set[str] = set()

    def pump(self, seconds: float) -> None:
        """Reads (and stamps) what the controller relays, for ``seconds``."""
        deadline = time.monotonic() + seconds
        for _ in range(1_000_000):
            now = time.monotonic()
            if now > deadline:
                return
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            self.arrivals[msg.get_type()].append(now)
            self.last[msg.get_type()] = msg
            if msg.get_type() == "PARAM_VALUE":
                self.param_ids.add(str(msg.param_id))

    def rate(self, kind: str, since: float) -> float:
        stamps = [t for t in self.arrivals[kind] if t >= since]
        return 0.0 if len(stamps) < 2 else (len(stamps) - 1) / (stamps[-1] - stamps[0])

    def command(self, command: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.conn.mav.command_long_send(1, 1, command, 0, *p)

    def close(self) -> None:
        self.conn.close()


def _armed(qgc: _Qgc) -> bool:
    hb = qgc.last["HEARTBEAT"]
    return bool(hb.base_mode & _mav.MAV_MODE_FLAG_SAFETY_ARMED)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_qgc_sees_the_vehicle_and_only_its_disarm_passes_while_we_fly(
    tmp_path: Path, autopilot: str
) -> None:
    qport = _free_udp_port()
    qgc = _Qgc(qport)
    relays: list[_Relay] = []
    forward = ("--mavlink-forward", f"udpout:127.0.0.1:{qport}", "--mocap", "mavlink")
    try:
        with _flight(tmp_path, autopilot, controller=forward, relays=relays) as (vehicle, _):
            bus = vehicle.bus
            qgc.pump(3.0)
            start = time.monotonic() - 3.0
            # It sees the vehicle at the vehicle's rates (what the controller asked for).
            assert qgc.rate("HEARTBEAT", start) == pytest.approx(1.0, rel=0.3)
            assert qgc.rate("ATTITUDE", start) > 30.0
            assert qgc.rate("SYS_STATUS", start) == pytest.approx(2.0, rel=0.5)
            assert qgc.last["HEARTBEAT"].get_srcSystem() == 1
            # A read-only parameter read reaches the vehicle, and its answer comes back.
            name = _mav.profile(autopilot).params[1].name  # COM_OF_LOSS_T, GUID_TIMEOUT
            # Once the controller's own parameter sync is done, it reads nothing more.
            assert bus.wait_for(
                lambda: sum(e.name == "param_ok" for e in list(bus.events)) >= 2, 15.0
            )
            qgc.pump(0.5)
            qgc.param_ids.clear()
            qgc.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
            qgc.pump(1.0)
            assert name in qgc.param_ids

            _hover(bus)
            bus.ok("trajectory", {"name": "circle", "params": {"laps": 2}})
            bus.ok("start")
            bus.wait_state("TRACKING", 5.0)
            n = len(bus.events)
            # QGC asks for another mode and re-arms: dropped while we track, each logged.
            qgc.command(_mav.MAV_CMD_DO_SET_MODE, 1.0, 3.0)
            qgc.command(_mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            t0 = time.monotonic()
            qgc.pump(2.0)
            dropped = _wait_event(bus, "mavlink_dropped", 5.0, since=n)
            assert dropped.data["origin"] == f"udpout:127.0.0.1:{qport}"
            assert dropped.data["system"] == 254 and not dropped.data["passed"]
            names = [
                e.data.get("command") for e in list(bus.events)[n:] if e.name == "mavlink_dropped"
            ]
            assert "MAV_CMD_DO_SET_MODE" in names and "MAV_CMD_COMPONENT_ARM_DISARM" in names
            st = bus.latest_status()
            assert st is not None and st.flight_state == "TRACKING"
            assert _armed(qgc)  # and the vehicle never left OFFBOARD / GUIDED_NOGPS
            assert qgc.last["HEARTBEAT"].custom_mode == _mav.profile(autopilot).attitude_mode
            # Our stream kept its rate meanwhile (SET_ATTITUDE_TARGETs seen on the wire).
            targets = [t for t, _ in relays[0].targets if t >= t0]
            assert len(targets) / (targets[-1] - targets[0]) > 80.0

            # QGC's kill switch: a forced disarm always reaches the vehicle.
            n = len(bus.events)
            qgc.command(_mav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, _mav.FORCE_DISARM)
            passed = _wait_event(bus, "mavlink_forwarded", 5.0, since=n)
            assert passed.data["passed"] and passed.data["reason"] == "disarm"
            for _ in range(40):
                qgc.pump(0.25)
                if not _armed(qgc):
                    break
            assert not _armed(qgc), "the vehicle did not disarm on QGC's kill"
            _wait_event(bus, "vehicle_disarmed", 5.0, since=n)
    finally:
        qgc.close()
