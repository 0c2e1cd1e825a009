"""The MAVLink link against the emulator, both in this process over loopback UDP: what the
link reports about the vehicle and what it puts on the wire (bounded, real clock, ~1 s each)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from gcs.mocap.gating import PoseGate, PoseSlot
from gcs.vehicles.emulator import EmulatorConfig, VehicleEmulator
from gcs.vehicles.mavlink import MavlinkConfig, MavlinkLink

DT = 1.0 / 120.0


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Bench:
    """An emulator on its own thread and a link ticked here, at 120 Hz."""

    def __init__(
        self, autopilot: str, *, emulator: dict[str, object] | None = None, **link: object
    ) -> None:
        port = _port()
        self.emu = VehicleEmulator(
            EmulatorConfig(
                listen=f"udpin:127.0.0.1:{port}",
                autopilot=autopilot,  # type: ignore[arg-type]
                **(emulator or {}),  # type: ignore[arg-type]
            )
        )
        self._thread = threading.Thread(target=self.emu.run, kwargs={"duration": 30.0})
        self._thread.start()
        self.link = MavlinkLink(
            MavlinkConfig(url=f"udpout:127.0.0.1:{port}", autopilot=autopilot, **link),  # type: ignore[arg-type]
            weight=4.9,
            tilt_max=0.5,
            pose_slot=PoseSlot(PoseGate(None)),
        )
        self.command = np.zeros(5)
        self.command[3] = 4.9

    def run(
        self, seconds: float, *, motors_on: bool = False, until: Callable[[], bool] | None = None
    ) -> bool:
        """Ticks for ``seconds`` (or until ``until()``); returns whether ``until`` came true."""
        next_tick = time.monotonic()
        for _ in range(round(seconds / DT)):
            self.link.send_tick(self.command, motors_on=motors_on, psi_estimate=0.0, dt=DT)
            if until is not None and until():
                return True
            next_tick += DT
            time.sleep(max(0.0, next_tick - time.monotonic()))
        return until is None

    def close(self) -> None:
        self.emu.stop()
        self._thread.join(5.0)
        self.link.close()
        self.emu.close()


@pytest.fixture(params=["px4", "ardupilot"])
def bench(request: pytest.FixtureRequest) -> Iterator[Bench]:
    b = Bench(request.param)
    try:
        yield b
    finally:
        b.close()


@pytest.mark.realclock
def test_the_vehicles_own_state_comes_from_its_heartbeat(bench: Bench) -> None:
    before = bench.link.vehicle_state()
    assert before.armed is None and before.custom_mode is None and before.heartbeat_age_s is None
    # EXTENDED_SYS_STATE can come before the first HEARTBEAT: wait for both.
    assert bench.run(
        3.0,
        until=lambda: (
            bench.link.vehicle_state().landed_state is not None
            and bench.link.vehicle_state().armed is not None
        ),
    )
    state = bench.link.vehicle_state()
    assert state.armed is False and state.landed_state == 1  # MAV_LANDED_STATE_ON_GROUND
    assert state.custom_mode == bench.emu.mode and not state.in_attitude_mode
    assert state.heartbeat_age_s is not None and state.heartbeat_age_s < 1.5


def test_setpoints_off_sends_no_attitude_target_but_keeps_the_link(bench: Bench) -> None:
    bench.link.setpoints_enabled = False
    assert bench.run(2.5, until=lambda: bench.link.vehicle_state().armed is not None)
    bench.run(0.5)
    assert bench.emu.setpoints == 0 and bench.link.sent == 0
    bench.link.setpoints_enabled = True
    bench.run(0.5)
    assert 40 <= bench.link.sent <= 70
    for _ in range(50):  # the last few are still in flight to the emulator's thread
        if bench.emu.setpoints == bench.link.sent:
            break
        time.sleep(0.01)
    assert bench.emu.setpoints == bench.link.sent


def _arm_line(link: MavlinkLink) -> str:
    try:
        link.check_arm()
    except ValueError as exc:
        return str(exc)
    return ""


def test_stock_ardupilot_streams_once_asked_and_arming_waits_for_it() -> None:
    b = Bench("ardupilot")
    try:
        assert b.run(3.0, until=b.link.link_ok)
        # The link asks on its next tick (stock ArduPilot streams nothing until then).
        assert b.run(1.0, until=lambda: bool(b.emu.intervals))
        assert b.run(4.0, until=lambda: b.link.message_rates().get("ATTITUDE", 0.0) > 90.0)
        assert b.run(3.0, until=lambda: _arm_line(b.link) == ""), _arm_line(b.link)
        rates = b.link.message_rates()
        assert rates["LOCAL_POSITION_NED"] > 90.0 and 1.0 <= rates["SYS_STATUS"] <= 3.5
    finally:
        b.close()


def test_firmware_that_ignores_set_message_interval_gets_request_data_stream() -> None:
    b = Bench("ardupilot", emulator={"message_interval": False})
    try:
        assert b.run(3.0, until=b.link.link_ok)
        line = _arm_line(b.link)
        assert "arrives at 0.0 Hz, needs >= 25 Hz" in line and "MAV1_EXTRA1" in line, line
        # The first check (2 s after link-up) finds nothing and falls back.
        assert b.run(6.0, until=lambda: b.link.message_rates().get("ATTITUDE", 0.0) > 40.0)
        assert b.link.streams.fallback
        assert b.run(3.0, until=lambda: _arm_line(b.link) == ""), _arm_line(b.link)
        # ArduPilot's groups carry types the controller does not read: counted, one event.
        b.run(0.5)
        counts = b.link.snapshot_counts()
        assert counts.get("unread_AHRS2", 0) > 10
        events = list(b.link.events)
        assert [e.name for e in events].count("mavlink_unread") == 1
        assert not [e for e in events if e.kind == "fault"]
    finally:
        b.close()


def test_heartbeat_timeout_is_three_periods_and_does_not_flap() -> None:
    b = Bench("ardupilot")
    try:
        assert b.link.config.heartbeat_timeout_s == 3.0
        assert b.run(3.0, until=b.link.link_ok)
        worst = 0.0
        for _ in range(25):  # 2.5 s of 1 Hz heartbeats: the link never drops
            b.run(0.1)
            assert b.link.link_ok()
            worst = max(worst, b.link.heartbeat_age_s() or 0.0)
        assert 0.8 < worst < 1.6  # the age does reach a heartbeat period
    finally:
        b.close()


KEY = bytes(range(32))


def test_signed_link_flies_and_the_emulator_drops_unsigned_and_wrong_keys() -> None:
    b = Bench("px4", emulator={"signing_key": KEY}, signing_key=KEY)
    try:
        assert b.run(3.0, until=b.link.link_ok)
        b.run(0.5)
        assert b.emu.setpoints > 30 and b.emu.bad_signature == 0
        assert b.link.snapshot_counts().get("bad_signature", 0) == 0
    finally:
        b.close()
    b = Bench("px4", emulator={"signing_key": KEY})  # we send unsigned
    try:
        b.run(1.5)
        assert b.emu.setpoints == 0 and b.emu.bad_signature > 30
    finally:
        b.close()
    b = Bench("px4", emulator={"signing_key": KEY}, signing_key=bytes(32))  # a wrong key
    try:
        b.run(2.0)
        assert not b.link.link_ok() and b.emu.setpoints == 0
        assert b.link.snapshot_counts().get("bad_signature", 0) > 30
    finally:
        b.close()


def test_udpout_binds_the_interface_that_reaches_the_vehicle(bench: Bench) -> None:
    assert bench.link.conn.port.getsockname()[0] == "127.0.0.1"  # not 0.0.0.0


def test_the_vehicles_address_is_pinned_and_spoofed_heartbeats_are_dropped(bench: Bench) -> None:
    assert bench.run(3.0, until=lambda: bench.link.pinned is not None)
    assert bench.run(2.0, until=lambda: bench.link.vehicle_state().armed is False)
    from gcs.vehicles import _mav

    mav = _mav.mavutil().mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    armed_in_mode = mav.heartbeat_encode(2, 3, 128 | 1, 20, 4).pack(mav)
    target = bench.link.conn.port.getsockname()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as spoofer:
        spoofer.bind(("127.0.0.1", 0))
        for _ in range(20):
            spoofer.sendto(armed_in_mode, target)
        bench.run(0.3)
    assert bench.link.snapshot_counts().get("foreign_address", 0) == 20
    assert bench.link.vehicle_state().armed is False  # the claim changed nothing
    assert "mavlink_foreign_address" in [e.name for e in bench.link.events]


def test_a_cut_frame_in_one_datagram_does_not_swallow_the_next_datagrams_frame() -> None:
    """UDP carries whole frames: what a cut datagram leaves in the parser is dropped, so a
    good HEARTBEAT in the next datagram is still read (it used to be lost whole)."""
    from gcs.vehicles import _mav

    mavlink = _mav.mavutil().mavlink
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
        vehicle.bind(("127.0.0.1", 0))
        vehicle.settimeout(0.5)
        link = MavlinkLink(
            MavlinkConfig(url=f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", autopilot="px4"),
            weight=4.9,
            tilt_max=0.5,
            pose_slot=PoseSlot(PoseGate(None)),
        )
        try:
            command = np.array([0.0, 0.0, 0.0, 4.9, 0.0])
            link.send_tick(command, motors_on=False, psi_estimate=0.0, dt=DT)
            _, controller = vehicle.recvfrom(4096)  # the link's own address
            me = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
            other = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
            cut = me.heartbeat_encode(2, 3, 1, 0, 3).pack(me)[:5]  # magic, length, flags…
            vehicle.sendto(cut, controller)
            vehicle.sendto(other.heartbeat_encode(6, 8, 0, 0, 4).pack(other), controller)
            for _ in range(60):  # half a second of ticks, bounded
                link.send_tick(command, motors_on=False, psi_estimate=0.0, dt=DT)
                if link.foreign:
                    break
                time.sleep(DT)
            assert dict(link.foreign) == {42: 1}
            assert link.snapshot_counts()["bad_data"] >= 1  # the cut frame, counted
        finally:
            link.close()
