"""The emulator on the wire, in-process, over real UDP on loopback: what each autopilot
accepts and refuses, as a test client speaking raw pymavlink sees it."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from gcs.core.frames import euler_to_quat
from gcs.vehicles import _mav
from gcs.vehicles.emulator import (
    PX4_AUTO_LAND,
    PX4_AUTO_LOITER,
    EmulatorConfig,
    VehicleEmulator,
)


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Client:
    """The ground side: a pymavlink udpout connection, read without a thread."""

    def __init__(self, port: int) -> None:
        mavutil = _mav.mavutil()
        self.mavlink = mavutil.mavlink
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=255, source_component=190
        )
        self.got: list[Any] = []

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        for _ in range(100_000):
            if time.monotonic() > end:
                return
            m = self.conn.recv_msg()
            if m is None:
                time.sleep(0.001)
            elif m.get_type() != "BAD_DATA":
                self.got.append(m)

    def target(self, mask: int = 7, thrust: float = 0.5, roll: float = 0.0) -> None:
        self.conn.mav.set_attitude_target_send(
            0, 1, 1, mask, euler_to_quat(roll, 0.0, 0.0), 0, 0, 0, thrust
        )

    def stream(self, seconds: float, **kw: Any) -> None:
        for _ in range(round(seconds * 50)):
            self.target(**kw)
            self.pump(0.02)

    def command(self, command: int, *params: float) -> int:
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self.conn.mav.command_long_send(1, 1, command, 0, *p)
        for _ in range(50):
            self.pump(0.02)
            acks = [m for m in self.got if m.get_type() == "COMMAND_ACK" and m.command == command]
            if acks:
                self.got.remove(acks[-1])
                return int(acks[-1].result)
        raise AssertionError("no COMMAND_ACK")

    def texts(self) -> list[str]:
        return [m.text for m in self.got if m.get_type() == "STATUSTEXT"]


@pytest.fixture(params=["px4", "ardupilot"])
def pair(request: pytest.FixtureRequest) -> Iterator[tuple[VehicleEmulator, Client]]:
    port = _port()
    emu = VehicleEmulator(EmulatorConfig(listen=f"udpin:127.0.0.1:{port}", autopilot=request.param))
    thread = threading.Thread(target=emu.run, kwargs={"duration": 30.0}, daemon=True)
    thread.start()
    client = Client(port)
    try:
        client.conn.mav.heartbeat_send(6, 8, 0, 0, 4)  # udpin answers once it heard us
        client.pump(0.2)
        yield emu, client
    finally:
        emu.stop()
        thread.join(5.0)
        emu.close()
        client.conn.close()


def _mode(emu: VehicleEmulator) -> tuple[float, float]:
    return emu.profile.set_mode_params


def _rate(c: Client, kind: str, seconds: float = 1.0) -> float:
    c.got.clear()
    c.pump(seconds)
    return sum(m.get_type() == kind for m in c.got) / seconds


def test_streams_what_the_firmware_streams_and_what_is_asked_for(
    pair: tuple[VehicleEmulator, Client],
) -> None:
    emu, c = pair
    c.got.clear()
    c.pump(1.2)
    kinds = [m.get_type() for m in c.got]
    if emu.px4:  # PX4's defaults: ODOMETRY at 30 Hz among them
        assert 28 <= kinds.count("ODOMETRY") <= 44, kinds.count("ODOMETRY")
        assert "VFR_HUD" in kinds  # a type the controller does not read
    else:  # stock ArduPilot: stream rates all 0, nothing but heartbeats until asked
        assert {"ATTITUDE", "LOCAL_POSITION_NED", "ODOMETRY", "SYS_STATUS"}.isdisjoint(kinds)
    pose = 331 if emu.px4 else 30
    assert c.command(_mav.MAV_CMD_SET_MESSAGE_INTERVAL, pose, 1e6 / 120) == 0
    assert 100 <= _rate(c, "ODOMETRY" if emu.px4 else "ATTITUDE", 1.2) / 1.0 <= 160
    if not any(m.get_type() == "HEARTBEAT" for m in c.got):
        c.pump(1.5)  # 1 Hz: a loaded machine may drift past 1.2 s
    beat = next(m for m in c.got if m.get_type() == "HEARTBEAT")
    assert beat.autopilot == emu.profile.autopilot_id and beat.type == 2
    assert c.command(_mav.MAV_CMD_SET_MESSAGE_INTERVAL, pose, -1) == 0  # -1: off
    c.pump(0.1)
    assert _rate(c, "ODOMETRY" if emu.px4 else "ATTITUDE", 0.5) == 0


def test_ardupilot_data_streams_turn_on_groups_with_unread_types(
    pair: tuple[VehicleEmulator, Client],
) -> None:
    emu, c = pair
    if emu.px4:
        pytest.skip("PX4 ignores REQUEST_DATA_STREAM")
    c.conn.mav.request_data_stream_send(1, 1, 10, 20, 1)  # EXTRA1 at 20 Hz
    c.pump(0.2)
    c.got.clear()
    c.pump(1.0)
    kinds = [m.get_type() for m in c.got]
    assert 15 <= kinds.count("ATTITUDE") <= 26 and kinds.count("AHRS2") >= 15


def test_heartbeat_is_1_hz(pair: tuple[VehicleEmulator, Client]) -> None:
    _, c = pair
    c.got.clear()
    c.pump(3.3)
    assert 3 <= sum(m.get_type() == "HEARTBEAT" for m in c.got) <= 4


def test_parameters_read_and_set(pair: tuple[VehicleEmulator, Client]) -> None:
    emu, c = pair
    req = emu.profile.params[0]
    c.conn.mav.param_request_read_send(1, 1, req.name.encode(), -1)
    c.pump(0.2)
    value = next(m for m in c.got if m.get_type() == "PARAM_VALUE")
    assert value.param_id == req.name and value.param_type == _mav.MAV_PARAM_TYPE_INT32
    raw = _mav.encode_param(req.bits, value.param_type, bytewise=emu.profile.bytewise_params)
    c.conn.mav.param_set_send(1, 1, req.name.encode(), raw, value.param_type)
    c.pump(0.2)
    assert emu.params[req.name][0] == req.bits
    if emu.px4:  # PX4 carries integers byte-wise: the float field is not the number
        assert raw != float(req.bits)


def test_mode_and_arming_rules(pair: tuple[VehicleEmulator, Client]) -> None:
    emu, c = pair
    p2, p3 = _mode(emu)
    ok, denied = _mav.MAV_RESULT_ACCEPTED, _mav.MAV_RESULT_DENIED
    if emu.px4:
        assert c.command(_mav.MAV_CMD_DO_SET_MODE, 1, p2, p3) == denied  # no setpoints yet
        assert "Switching to Offboard is currently not available" in c.texts()
        c.stream(2.0)  # PX4 wants over 1 s of setpoints; slack for a loaded machine
    assert c.command(_mav.MAV_CMD_DO_SET_MODE, 1, p2, p3) == ok
    assert c.command(_mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ok
    assert emu.armed and emu.mode == emu.profile.attitude_mode
    assert c.command(_mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ok
    assert c.command(12345) == _mav.MAV_RESULT_UNSUPPORTED


def _arm(emu: VehicleEmulator, c: Client) -> None:
    p2, p3 = _mode(emu)
    c.stream(2.0)  # PX4 wants over 1 s of setpoints; slack for a loaded machine
    assert c.command(_mav.MAV_CMD_DO_SET_MODE, 1, p2, p3) == _mav.MAV_RESULT_ACCEPTED
    assert c.command(_mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == _mav.MAV_RESULT_ACCEPTED


def test_thrust_climbs_and_setpoint_loss_is_the_firmwares(
    pair: tuple[VehicleEmulator, Client],
) -> None:
    emu, c = pair
    _arm(emu, c)
    if not emu.px4:
        # GUID_OPTIONS = 0: thrust 0.5 is a climb-rate demand of zero: it stays down.
        c.stream(1.0, thrust=0.5)
        assert emu.plant.state[2] < 0.05
        c.stream(1.0, mask=3, thrust=0.9)  # a quaternion with a yaw rate: rejected
        assert any("type mask 3 rejected" in t for t in c.texts())
        emu.params["GUID_OPTIONS"] = (8.0, _mav.MAV_PARAM_TYPE_INT32)
    c.stream(1.5, thrust=0.6)  # 0.6 / 0.5 of m g: climbs
    assert emu.plant.state[2] > 0.3
    c.pump(emu._param("COM_OF_LOSS_T" if emu.px4 else "GUID_TIMEOUT") + 1.5)
    assert emu.failsafe
    if emu.px4:
        assert emu.mode == PX4_AUTO_LAND
        assert "Failsafe: offboard lost, landing" in c.texts()
    else:
        assert any("timed out" in t for t in c.texts())
        c.pump(1.5)
        assert abs(emu.plant.state[5]) < 0.2  # level, holding altitude


def test_px4_offboard_loss_holds_when_told_to(pair: tuple[VehicleEmulator, Client]) -> None:
    """COM_OBL_RC_ACT 5 (what the controller sets): PX4 holds (AUTO.LOITER) and flags its
    failsafe in the heartbeat, where a restarted controller finds it."""
    emu, c = pair
    if not emu.px4:
        pytest.skip("PX4's offboard-loss action")
    emu.params["COM_OBL_RC_ACT"] = (_mav.PX4_OBL_HOLD, _mav.MAV_PARAM_TYPE_INT32)
    _arm(emu, c)
    c.stream(1.5, thrust=0.6)
    up = float(emu.plant.state[2])
    assert up > 0.3
    c.got.clear()
    c.pump(emu._param("COM_OF_LOSS_T") + 1.5)
    assert emu.failsafe and emu.mode == PX4_AUTO_LOITER and emu.armed
    assert "Failsafe: offboard lost, holding" in c.texts()
    beat = [m for m in c.got if m.get_type() == "HEARTBEAT"][-1]
    assert beat.custom_mode == PX4_AUTO_LOITER
    assert beat.system_status == _mav.MAV_STATE_CRITICAL
    assert emu.plant.state[2] > up - 0.3  # holding, not landing at 0.7 m/s


def test_targets_for_another_system_and_garbage_are_counted(
    pair: tuple[VehicleEmulator, Client],
) -> None:
    emu, c = pair
    c.conn.mav.set_attitude_target_send(0, 7, 1, 7, (1, 0, 0, 0), 0, 0, 0, 0.9)
    c.conn.write(b"\xfd\x09garbage" * 5)
    c.pump(0.3)
    assert emu.foreign_rx == 1 and emu.setpoints == 0
    assert emu.bad_rx >= 1


def test_spool_up_disarm_rules_and_landing_as_the_firmware(
    pair: tuple[VehicleEmulator, Client],
) -> None:
    emu, c = pair
    if not emu.px4:
        emu.params["GUID_OPTIONS"] = (8.0, _mav.MAV_PARAM_TYPE_INT32)
    _arm(emu, c)
    c.stream(1.0, thrust=0.7)
    if not emu.px4:  # ArduPilot spools up for 2.5 s after arming: nothing lifts yet
        assert emu.plant.state[2] < 0.01
    c.stream(2.5, thrust=0.6)
    assert emu.plant.state[2] > 0.2 and not emu.land_complete
    disarm = _mav.MAV_CMD_COMPONENT_ARM_DISARM
    assert c.command(disarm, 0) == _mav.MAV_RESULT_DENIED  # in the air: refused
    c.stream(3.0, thrust=0.3)  # down, then low throttle on the ground for a while
    c.stream(1.5, thrust=0.0)
    assert emu.land_complete
    if emu.px4:
        c.pump(1.0)  # COM_DISARM_LAND: PX4 disarms by itself 2 s after landing
        assert not emu.armed and "Disarmed by landing" in c.texts()
    else:
        assert emu.armed and c.command(disarm, 0) == _mav.MAV_RESULT_ACCEPTED


def test_forced_disarm_always_and_a_second_gcs_heartbeat_forwarded(
    pair: tuple[VehicleEmulator, Client],
) -> None:
    emu, c = pair
    if not emu.px4:
        emu.params["GUID_OPTIONS"] = (8.0, _mav.MAV_PARAM_TYPE_INT32)
    _arm(emu, c)
    c.stream(3.5, thrust=0.6)
    assert emu.plant.state[2] > 0.1
    disarm = _mav.MAV_CMD_COMPONENT_ARM_DISARM
    assert c.command(disarm, 0, _mav.FORCE_DISARM) == _mav.MAV_RESULT_ACCEPTED
    assert not emu.armed
    other = _mav.mavutil().mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as second:
        target = ("127.0.0.1", emu.conn.port.getsockname()[1])
        second.sendto(other.heartbeat_encode(6, 8, 0, 0, 4).pack(other), target)
        c.got.clear()
        c.pump(0.5)
    forwarded = [m for m in c.got if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 254]
    if emu.px4:
        assert emu.forwarded == 0  # PX4 forwards only with MAV_x_FORWARD set
    else:  # ArduPilot routes MAVLink between its links
        assert emu.forwarded == 1 and len(forwarded) == 1
