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


def test_smooth_motion_passes() -> None:
    gate = PoseGate()
    for i in range(120):
        assert gate.check(_at(0.5 * i / 120), i / 120, i / 120) is None
    assert gate.counts["accepted"] == 120


def test_jump_speed_order_and_nonfinite_are_refused_and_counted() -> None:
    gate = PoseGate(GateConfig(max_jump_m=0.3, max_speed=5.0))
    assert gate.check(P0, 0.0, 0.0) is None
    assert gate.check(_at(0.5), 0.01, 0.01) == "jump"
    assert gate.check(_at(0.1), 0.011, 0.011) == "speed"  # 10 m/s over 11 ms
    assert gate.check(_at(0.001), 0.0, 0.012) == "out_of_order"
    assert gate.check((math.nan, 0.0, 1.0, 0.0, 0.0, 0.0), 0.02, 0.02) == "nonfinite"
    assert gate.check(_at(0.01), 0.02, 0.02) is None
    assert gate.counts == {
        "accepted": 2,
        "nonfinite": 1,
        "out_of_order": 1,
        "jump": 1,
        "speed": 1,
    }


def test_reacquires_after_a_gap() -> None:
    gate = PoseGate(GateConfig(reacquire_s=0.5))
    assert gate.check(P0, 0.0, 0.0) is None
    assert gate.check(_at(2.0), 0.1, 0.1) == "jump"
    assert gate.check(_at(2.0), 0.7, 0.7) is None  # unseen for 0.7 s: it may have moved


def test_slot_hands_over_newest_and_ages() -> None:
    slot = PoseSlot()
    assert slot.take() == (None, False, 0.0) and slot.age_s() is None
    slot.put(P0, 1.0, arrival_ns=1_000_000_000)
    slot.put(_at(0.001), 1.01, arrival_ns=1_010_000_000)
    pose, fresh, stamp = slot.take()
    assert pose == _at(0.001) and fresh and stamp == 1.01
    assert slot.take()[1] is False
    assert slot.age_s(now_ns=1_060_000_000) == pytest.approx(0.05)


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
