"""The link's pure state machines, driven by hand: time in nanoseconds, no sockets, no sleep."""

from __future__ import annotations

from types import SimpleNamespace

from gcs.vehicles import _mav
from gcs.vehicles._handlers import HANDLERS, PoseFix, VehicleView
from gcs.vehicles._params import ParamRead, ParamSet, ParamSync
from gcs.vehicles._sequence import CommandSequence, CommandStep
from gcs.vehicles._streams import (
    DataStreamRequest,
    IntervalRequest,
    RateMeter,
    StreamRequests,
    wants_for,
)

MS = 1_000_000
ARM = CommandStep("arm", _mav.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
MODE = CommandStep("mode", _mav.MAV_CMD_DO_SET_MODE, (1.0, 20.0))
GUID = _mav.ARDUPILOT.params[0]  # GUID_OPTIONS, bit 3


# ---- parameter sync -----------------------------------------------------------------------
def test_params_read_until_answered_then_set_then_confirmed() -> None:
    sync = ParamSync((GUID,), retry_s=1.0)
    sends, _ = sync.step(0, {})
    assert sends == [ParamRead("GUID_OPTIONS")]
    assert sync.step(500 * MS, {})[0] == []  # not again within the retry time
    assert sync.step(1000 * MS, {})[0] == [ParamRead("GUID_OPTIONS")]
    sends, events = sync.step(1010 * MS, {"GUID_OPTIONS": (1.0, 6)})
    assert sends == [ParamSet("GUID_OPTIONS", 9.0, 6)]  # current | bit 3
    assert [e.name for e in events] == ["param_set"] and sync.state["GUID_OPTIONS"] == "setting"
    assert sync.step(1500 * MS, {"GUID_OPTIONS": (1.0, 6)})[0] == []  # the set is on its way
    sends, events = sync.step(1600 * MS, {"GUID_OPTIONS": (9.0, 6)})
    assert sends == [] and [e.name for e in events] == ["param_ok"] and sync.ok()


def test_a_confirmed_param_set_back_under_us_is_set_again() -> None:
    sync = ParamSync((GUID,))
    sync.step(0, {"GUID_OPTIONS": (8.0, 6)})
    assert sync.ok()
    sends, _ = sync.step(10 * MS, {"GUID_OPTIONS": (0.0, 6)})
    assert sends == [ParamSet("GUID_OPTIONS", 8.0, 6)] and not sync.ok()
    assert sync.missing() == [GUID]


# ---- command sequence ---------------------------------------------------------------------
def test_arming_waits_for_each_ack_in_turn() -> None:
    seq = CommandSequence(mode_name="GUIDED_NOGPS")
    seq.start("arming", [MODE, ARM])
    assert seq.step(0)[0] == [MODE]
    assert seq.step(100 * MS)[0] == []
    seq.on_ack(_mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)  # not the pending one: ignored
    assert seq.step(200 * MS)[0] == []
    seq.on_ack(_mav.MAV_CMD_DO_SET_MODE, 0)
    assert seq.step(300 * MS) == ([], [])  # the mode is done; the next step goes next turn
    assert seq.step(301 * MS)[0] == [ARM]
    seq.on_ack(_mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    sends, events = seq.step(310 * MS)
    assert sends == [] and [(e.name, e.detail) for e in events] == [
        ("vehicle_ready", "armed in GUIDED_NOGPS")
    ]
    assert seq.phase == "armed"


def test_no_ack_is_resent_each_timeout_then_fails_after_three_tries() -> None:
    seq = CommandSequence(ack_timeout_s=1.0, retries=3)
    seq.start("arming", [ARM])
    assert seq.step(0)[0] == [ARM]
    assert seq.step(999 * MS)[0] == []
    assert seq.step(1000 * MS)[0] == [ARM]
    assert seq.step(2000 * MS)[0] == [ARM]
    sends, events = seq.step(3000 * MS)
    assert sends == [] and [(e.kind, e.name) for e in events] == [("fault", "arm_failed")]
    assert "no COMMAND_ACK, 3 tries" in events[0].detail and seq.phase == "idle"


def test_a_refusal_is_asked_again_and_named_when_it_fails() -> None:
    seq = CommandSequence()
    seq.start("disarming", [CommandStep("disarm", 400, (0.0,))])
    seq.step(0)
    seq.on_ack(400, _mav.MAV_RESULT_DENIED)
    assert seq.step(10 * MS) == ([], [])  # refused once: wait, then resend
    assert seq.step(1000 * MS)[0] != []
    seq.on_ack(400, _mav.MAV_RESULT_DENIED)
    seq.step(1010 * MS)
    seq.step(2000 * MS)
    seq.on_ack(400, _mav.MAV_RESULT_DENIED)
    _, events = seq.step(2010 * MS)
    assert events[0].name == "disarm_failed" and "refused (DENIED), 3 tries" in events[0].detail


def test_px4s_mode_waits_for_a_second_of_setpoints() -> None:
    seq = CommandSequence(stream_before_mode_s=1.2)
    seq.start("arming", [MODE, ARM])
    assert seq.step(0, streamed_s=0.5)[0] == []
    assert seq.step(700 * MS, streamed_s=1.2)[0] == [MODE]


# ---- streams --------------------------------------------------------------------------------
def test_rates_are_differences_over_at_least_a_window() -> None:
    meter = RateMeter(window_s=1.0)
    assert meter.update(0, {"ATTITUDE": 0}) == {}
    assert meter.update(500 * MS, {"ATTITUDE": 60}) == {}
    assert meter.update(1000 * MS, {"ATTITUDE": 120, "SYS_STATUS": 2}) == {
        "ATTITUDE": 120.0,
        "SYS_STATUS": 2.0,
    }


def test_link_up_asks_for_every_message_then_falls_back_when_ignored() -> None:
    wants = wants_for("ardupilot", pose=True)
    req = StreamRequests(wants, kind="ardupilot", check_s=2.0)
    assert req.step(0, link_up=False, rates={}) == ([], [])
    out, _ = req.step(10 * MS, link_up=True, rates={})
    assert {r.msg_id for r in out if isinstance(r, IntervalRequest)} == {w.msg_id for w in wants}
    assert IntervalRequest(30, 8333) in out and not any(
        isinstance(r, DataStreamRequest) for r in out
    )
    assert req.step(1000 * MS, link_up=True, rates={})[0] == []  # it gets CHECK_S to show
    out, events = req.step(2010 * MS, link_up=True, rates={})
    assert DataStreamRequest(10, 50) in out  # EXTRA1 (ATTITUDE), capped at ArduPilot's 50 Hz
    assert IntervalRequest(30, 8333) in out and [e.name for e in events] == ["streams_short"]
    full = {w.name: w.hz for w in wants}
    assert req.step(4020 * MS, link_up=True, rates=full) == ([], [])  # all there: quiet


def test_a_rate_that_falls_off_is_asked_for_again_and_link_up_asks_all() -> None:
    wants = wants_for("px4", pose=True)
    req = StreamRequests(wants, kind="px4")
    req.step(0, link_up=True, rates={})
    full = {w.name: w.hz for w in wants}
    assert req.step(2000 * MS, link_up=True, rates=full)[0] == []
    low = {**full, "ODOMETRY": 30.0}
    out, _ = req.step(4000 * MS, link_up=True, rates=low)
    assert [r for r in out if isinstance(r, IntervalRequest)] == [IntervalRequest(331, 8333)]
    req.step(5000 * MS, link_up=False, rates={})
    out, _ = req.step(6000 * MS, link_up=True, rates={})  # back: everything again
    assert len([r for r in out if isinstance(r, IntervalRequest)]) == len(wants)


def test_arm_shortfall_names_the_message_its_rate_and_the_parameter() -> None:
    req = StreamRequests(wants_for("ardupilot", pose=True), kind="ardupilot")
    line = req.arm_shortfall({"ATTITUDE": 120.0, "LOCAL_POSITION_NED": 3.0}, pose=True)
    assert line is not None
    assert "LOCAL_POSITION_NED arrives at 3.0 Hz, needs >= 25 Hz" in line
    assert "MAV1_POSITION" in line and "SR0_POSITION" in line
    assert req.arm_shortfall({"ATTITUDE": 60.0, "LOCAL_POSITION_NED": 60.0}, pose=True) is None
    assert req.arm_shortfall({}, pose=False) is None  # mocap over Zenoh: not the link's pose
    px4 = StreamRequests(wants_for("px4", pose=True), kind="px4")
    assert px4.arm_shortfall({"ODOMETRY": 30.0}, pose=True) is None
    assert "mavlink stream" in (px4.arm_shortfall({"ODOMETRY": 1.0}, pose=True) or "")


# ---- handlers -------------------------------------------------------------------------------
def _msg(kind: str, src: tuple[int, int] = (1, 1), **fields: object) -> SimpleNamespace:
    return SimpleNamespace(
        get_type=lambda: kind,
        get_srcSystem=lambda: src[0],
        get_srcComponent=lambda: src[1],
        **fields,
    )


def test_heartbeat_of_the_autopilot_only_sets_armed_and_mode() -> None:
    view = VehicleView(autopilot_component=1)
    beat = {"base_mode": 128 | 1, "custom_mode": 20, "system_status": 4}
    assert HANDLERS["HEARTBEAT"](view, _msg("HEARTBEAT", (1, 154), **beat), 5) is None
    assert view.heartbeat_ns is None  # a gimbal on the same system
    HANDLERS["HEARTBEAT"](view, _msg("HEARTBEAT", **beat), 7)
    assert (view.heartbeat_ns, view.armed, view.custom_mode) == (7, True, 20)


def test_pose_handlers_prefer_odometry_and_need_an_attitude_first() -> None:
    view = VehicleView()
    lpn = _msg("LOCAL_POSITION_NED", x=1.0, y=2.0, z=-3.0, time_boot_ms=1500)
    assert HANDLERS["LOCAL_POSITION_NED"](view, lpn, 0) is None  # no attitude yet
    HANDLERS["ATTITUDE"](view, _msg("ATTITUDE", roll=0.1, pitch=0.2, yaw=0.3), 0)
    fix = HANDLERS["LOCAL_POSITION_NED"](view, lpn, 0)
    assert fix == PoseFix((1.0, 2.0, -3.0), (0.1, 0.2, 0.3), 1.5)
    odo = _msg("ODOMETRY", x=0.0, y=0.0, z=0.0, q=(1.0, 0.0, 0.0, 0.0), time_usec=2_000_000)
    assert HANDLERS["ODOMETRY"](view, odo, 0) == PoseFix((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 2.0)
    assert HANDLERS["LOCAL_POSITION_NED"](view, lpn, 0) is None  # odometry is the pose now


def test_acks_queue_and_interval_acks_make_no_event() -> None:
    view = VehicleView()
    ev = HANDLERS["COMMAND_ACK"](view, _msg("COMMAND_ACK", command=400, result=0), 0)
    assert ev is not None and getattr(ev, "detail", "") == "COMPONENT_ARM_DISARM: ACCEPTED"
    assert HANDLERS["COMMAND_ACK"](view, _msg("COMMAND_ACK", command=511, result=0), 0) is None
    assert view.acks == [(400, 0), (511, 0)]
    HANDLERS["EXTENDED_SYS_STATE"](view, _msg("EXTENDED_SYS_STATE", landed_state=2), 0)
    assert view.landed_state == 2
