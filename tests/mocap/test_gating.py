"""The mocap gate and slot, and the Zenoh pose source over a real loopback session."""

from __future__ import annotations

import math
import time

import pytest
import zenoh

from gcs.bus import keys
from gcs.bus.messages import Pose, encode
from gcs.bus.session import default_config, free_tcp_port
from gcs.mocap.gating import GateConfig, PoseGate, PoseSlot
from gcs.mocap.zenoh import ZenohPoseSource

P0 = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


def _at(x: float) -> tuple[float, float, float, float, float, float]:
    return (x, 0.0, 1.0, 0.0, 0.0, 0.0)


def _acquired(gate: PoseGate, x: float = 0.0, t: float = 0.0, **kw: object) -> float:
    """Feeds the N agreeing fixes the gate needs to acquire; returns the last stamp."""
    n = gate.config.reacquire_fixes
    for i in range(n):
        stamp = t + i / 120
        reason = gate.check(_at(x), stamp, stamp, **kw)  # type: ignore[arg-type]
        assert reason == ("acquiring" if i < n - 1 else None)
    return t + (n - 1) / 120


def test_smooth_motion_passes_after_three_agreeing_fixes() -> None:
    gate = PoseGate()
    assert gate.config.reacquire_fixes == 3
    for i in range(120):
        reason = gate.check(_at(0.5 * i / 120), i / 120, i / 120)
        assert reason == ("acquiring" if i < 2 else None)
    assert gate.counts["accepted"] == 118 and gate.counts["acquiring"] == 2
    assert not gate.alarms


def test_jump_speed_order_and_nonfinite_are_refused_and_counted() -> None:
    gate = PoseGate(GateConfig(max_jump_m=0.3, max_speed=5.0))
    t = _acquired(gate)
    assert gate.check(_at(0.5), t + 0.01, t + 0.01) == "jump"
    assert gate.check(_at(0.1), t + 0.011, t + 0.011) == "speed"  # 10 m/s over 11 ms
    assert gate.check(_at(0.001), t, t + 0.012) == "out_of_order"
    assert gate.check((math.nan, 0.0, 1.0, 0.0, 0.0, 0.0), t + 0.02, t + 0.02) == "nonfinite"
    assert gate.check(_at(0.01), t + 0.02, t + 0.02) is None
    assert {k: v for k, v in gate.counts.items() if v} == {
        "accepted": 2,
        "acquiring": 2,
        "nonfinite": 1,
        "out_of_order": 1,
        "jump": 1,
        "speed": 1,
    }
    (step,) = gate.alarms  # the jump: a step larger than the gate
    assert step.name == "mocap_step" and step.data["distance_m"] == pytest.approx(0.5)


def test_a_one_metre_jump_after_a_gap_is_not_a_fresh_fix() -> None:
    gate = PoseGate(GateConfig(reacquire_s=0.5))
    t = _acquired(gate)
    # Unseen for 0.7 s, then for up to 14 s: the vehicle may have drifted at most
    # 0.3 + 0.25 × min(gap, 2) = 0.8 m, not 1 m.
    for k in range(5):
        assert gate.check(_at(1.0), t + 0.7 + k / 120, t + 0.7 + k / 120) == "jump"
        assert gate.check(_at(1.0), t + 14 + k / 120, t + 14 + k / 120) == "jump"
    assert [a.name for a in gate.alarms] == ["mocap_step"]
    # Three fixes that agree with each other and with the prediction (0.75 m: within the
    # 0.8 m it may have drifted): reacquired.
    t2 = t + 3.0
    assert gate.check(_at(0.75), t2, t2) == "acquiring"
    assert gate.check(_at(0.751), t2 + 0.01, t2 + 0.01) == "acquiring"
    assert gate.check(_at(0.752), t2 + 0.02, t2 + 0.02) is None


def test_after_a_long_gap_agreeing_fixes_suffice() -> None:
    gate = PoseGate()
    t = _acquired(gate) + 16.0  # past forget_s (15 s): carried elsewhere after landing
    assert [gate.check(_at(3.0), t + k / 120, t + k / 120) for k in range(3)] == [
        "acquiring",
        "acquiring",
        None,
    ]


def test_reacquiring_fixes_must_agree_with_each_other() -> None:
    gate = PoseGate(GateConfig(reacquire_s=0.5, drift_speed=5.0))  # a generous prediction
    t = _acquired(gate) + 1.0
    # Two sources of poses alternating 0.5 m apart never make three in a row.
    for k in range(12):
        x = 0.0 if k % 2 == 0 else 0.5
        assert gate.check(_at(x), t + k / 120, t + k / 120) == "acquiring"
    assert gate.counts["accepted"] == 1


def test_a_future_stamp_is_refused_and_never_locks_out_the_live_source() -> None:
    gate = PoseGate()
    wall = 1_700_000_000.0
    t = _acquired(gate, t=wall, wall_s=wall)
    spoof = t + 3600.0  # an hour ahead
    for k in range(20):
        now = t + (k + 1) / 120
        assert gate.check(_at(0.6), spoof + k, now, wall_s=now) == "future"
        assert gate.check(_at(0.0), now, now, wall_s=now) is None  # the live bridge
    assert gate.counts["future"] == 20
    # Within the stated tolerance (0.1 s) a stamp ahead is a clock offset, not an attack.
    now = t + 0.3
    assert gate.check(_at(0.0), now + 0.09, now, wall_s=now) is None
    assert [a.name for a in gate.alarms] == ["mocap_rejects"]  # 20 refusals within 1 s


def test_only_the_first_source_counts() -> None:
    gate = PoseGate()
    t = _acquired(gate, source="vicon-1")
    for k in range(3):
        now = t + (k + 1) / 120
        assert gate.check(_at(0.0), now, now, source="intruder") == "source"
        assert gate.check(_at(0.0), now, now, source="vicon-1") is None
    (alarm,) = gate.alarms  # once per foreign id
    assert alarm.name == "mocap_source" and alarm.data == {
        "source": "intruder",
        "expected": "vicon-1",
    }


def test_a_configured_source_is_the_only_one_even_at_the_start() -> None:
    gate = PoseGate(GateConfig(source="vicon-1"))
    assert gate.check(_at(0.0), 0.0, 0.0, source="intruder") == "source"
    _acquired(gate, t=0.01, source="vicon-1")
    with pytest.raises(ValueError, match="reacquire_fixes must be an integer in"):
        GateConfig(reacquire_fixes=0)


def test_a_reject_burst_raises_once_per_burst() -> None:
    gate = PoseGate(GateConfig(burst_count=10, burst_window_s=1.0))
    t = _acquired(gate)
    for k in range(30):
        gate.check(_at(math.nan), t + k / 100, t + k / 100)
    assert [a.name for a in gate.alarms] == ["mocap_rejects"]
    gate.alarms.clear()
    t += 5.0  # a quiet window re-arms it
    gate.check(_at(math.nan), t, t)
    for k in range(1, 12):
        gate.check(_at(math.nan), t + k / 100, t + k / 100)
    assert [a.name for a in gate.alarms] == ["mocap_rejects"]


def test_slot_hands_over_newest_and_ages() -> None:
    slot = PoseSlot()
    assert slot.take() == (None, False, 0.0) and slot.age_s() is None
    for k in range(3):
        slot.put(P0, 1.0 + k * 0.01, arrival_ns=1_000_000_000 + k * 10_000_000)
    slot.put(_at(0.001), 1.03, arrival_ns=1_030_000_000)
    pose, fresh, stamp = slot.take()
    assert pose == _at(0.001) and fresh and stamp == 1.03
    assert slot.take()[1] is False
    assert slot.age_s(now_ns=1_080_000_000) == pytest.approx(0.05)
    slot.put(_at(2.0), 1.04, arrival_ns=1_040_000_000)
    assert [a.name for a in slot.alarms()] == ["mocap_step"] and slot.alarms() == []


def test_zenoh_source_feeds_the_slot_and_counts_garbage() -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    slot = PoseSlot()
    with (
        zenoh.open(default_config(listen=[endpoint])) as node_session,
        zenoh.open(default_config(connect=[endpoint])) as bridge,
    ):
        source = ZenohPoseSource(node_session, "v7", slot)
        try:
            key = keys.mocap("v7")
            half = math.sqrt(0.5)
            for _ in range(50):  # until the peers have met (bounded)
                bridge.put(
                    key,
                    encode(
                        Pose(
                            stamp_ns=time.time_ns(),
                            pos=(1.0, 2.0, 0.5),
                            quat=(half, 0.0, 0.0, half),
                            source="bridge-1",
                        )
                    ),
                )
                if slot.take()[0] is not None:
                    break
                time.sleep(0.05)
            bridge.put(key, b"{not json")
            deadline = time.monotonic() + 5.0
            while source.malformed == 0 and time.monotonic() < deadline:
                time.sleep(0.01)
            pose = slot.take()[0] or slot._pose
            assert pose is not None
            assert pose[0:3] == pytest.approx((1.0, 2.0, 0.5))
            assert pose[5] == pytest.approx(math.pi / 2)  # 90° about z: heading +y
            assert source.malformed == 1
        finally:
            source.close()


def test_a_pose_marked_lost_is_a_missing_sample_never_a_pose() -> None:
    """The Zenoh source counts an invalid pose and leaves the slot untouched, so the loop
    sees nothing new and its staleness failsafe acts, as for a silent bridge."""
    from types import SimpleNamespace

    class _Session:
        def declare_subscriber(self, key: str, cb: object) -> object:
            return SimpleNamespace(undeclare=lambda: None)

    slot = PoseSlot()
    source = ZenohPoseSource(_Session(), "qd1", slot)
    lost = Pose(
        stamp_ns=time.time_ns(), pos=(5.0, 5.0, 5.0), quat=(1.0, 0.0, 0.0, 0.0), valid=False
    )
    source._on_sample(SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: encode(lost))))
    assert source.invalid == 1 and source.received == 1
    pose, new, _ = slot.take()
    assert pose is None and not new
