"""The link and the emulator on the ground rules: the emulator's frame offset and its pose
stream's rate and jitter, and faults that clear when the vehicle's heartbeat says their
cause is gone (in this process, over loopback UDP, real clock)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from gcs.vehicles.hardware import HardwarePlant
from gcs.vehicles.mavlink import MavlinkConfig
from tests.vehicles.test_link import DT, Bench


def test_disarm_failed_clears_once_the_heartbeat_says_disarmed() -> None:
    """PX4 refused our disarm ("not landed") and then disarmed by landing (issue figures)."""
    bench = Bench("px4")
    try:
        link, emu = bench.link, bench.emu
        assert bench.run(3.0, until=lambda: link.vehicle_state().armed is not None)
        link.request_arm()
        assert bench.run(6.0, until=lambda: link.phase == "armed")
        bench.command[3] = 5.5  # climb: its landing detector then says in the air
        assert bench.run(5.0, motors_on=True, until=lambda: emu.plant.state[2] > 0.3)
        bench.command[3] = 4.9
        link.request_disarm()
        events = []

        def failed() -> bool:
            events.extend(link.events)
            link.events.clear()
            return any(e.name == "disarm_failed" for e in events)

        assert bench.run(8.0, motors_on=True, until=failed), [e.name for e in events]
        assert "disarm_failed" in link._faults
        assert emu.armed  # refused: in the air
        emu.armed = False  # it disarms by itself, as PX4 does 2 s after landing

        def cleared() -> bool:
            events.extend(link.events)
            link.events.clear()
            return any(e.kind == "clear" and e.name == "disarm_failed" for e in events)

        assert bench.run(3.0, until=cleared)  # within one heartbeat (1 Hz)
        assert "disarm_failed" not in link._faults
    finally:
        bench.close()


def test_the_emulator_sends_its_frame_with_the_ground_offset() -> None:
    bench = Bench("px4", emulator={"ground_z": -0.56, "noise_mm": 0.0})
    try:
        slot = bench.link.pose_slot
        assert slot is not None
        assert bench.run(3.0, until=lambda: slot.take()[0] is not None)
        pose, _, _ = slot.take()
        assert pose is not None and pose[2] == pytest.approx(-0.56, abs=1e-6)
        assert bench.emu.plant.state[2] == 0.0  # the vehicle itself is on the ground
        assert bench.run(3.0, until=lambda: bench.link.vehicle_state().landed_state == 1)
    finally:
        bench.close()


@pytest.mark.realclock
def test_a_slow_jittered_pose_stream_sets_the_stale_threshold_and_refuses_arming() -> None:
    """30 Hz with up to 40 ms of delay: stale after 3 measured periods (100 ms), not 50 ms;
    10 Hz: arming refused, naming the rate."""
    for hz, jitter in ((30.0, 40.0), (10.0, 0.0)):
        bench = Bench("px4", emulator={"pose_max_hz": hz, "pose_jitter_ms": jitter})
        bench.link.close()  # the bench's own link; a hardware plant's link instead
        hw = HardwarePlant(
            MavlinkConfig(url=f"udpout:127.0.0.1:{bench.emu.conn.port.getsockname()[1]}"),
            mocap="mavlink",
            session=None,
            vehicle_id="v",
            weight=4.9,
            tilt_max=0.5,
        )
        try:
            ages = []
            next_tick = time.monotonic()
            for _ in range(round(3.0 / DT)):
                hw.sample()
                hw.send(np.zeros(5), motors_on=False, psi=0.0, dt=DT)
                age = hw.mocap_age_s()
                if age is not None:
                    ages.append(age)
                next_tick += DT
                time.sleep(max(0.0, next_tick - time.monotonic()))
            period = hw.pose_period.period_s
            assert period is not None and period == pytest.approx(1.0 / hz, rel=0.2)
            stale = hw.stale_after_s(0.05)
            assert stale == pytest.approx(3.0 / hz, rel=0.2)
            short = hw.pose_rate_shortfall()
            if hz < 25.0:
                assert short is not None and f"{hz:.0f}." in short and "needs >= 25 Hz" in short
            else:
                assert short is None
                # The jittered stream's gaps exceed the fixed 50 ms, not the measured rule
                # (a loaded machine may add its own delays: most, not all, gaps).
                late = np.asarray(ages)
                assert np.mean(late > 0.05) > 0.0
                assert np.mean(late > stale) < 0.01
        finally:
            hw.close()
            bench.emu.stop()
            bench._thread.join(5.0)
            bench.emu.close()


def test_a_mocap_gate_fault_clears_once_no_pose_is_refused_for_a_while() -> None:
    hw = HardwarePlant(
        MavlinkConfig(url="udpout:127.0.0.1:9"),  # nobody there: only the gate matters
        mocap="mavlink",
        session=None,
        vehicle_id="v",
        weight=4.9,
        tilt_max=0.5,
    )
    hw.alarm_clear_s = 0.3
    try:
        stamp = 0.0

        def put(x: float) -> None:
            nonlocal stamp
            stamp += DT
            hw.slot.put((x, 0.0, 0.0, 0.0, 0.0, 0.0), stamp)

        for _ in range(5):
            put(0.0)
        for _ in range(12):  # a pose 1 m away, again and again: a step, then a burst
            put(1.0)
        raised = {e.name for e in hw.events() if e.kind == "fault"}
        assert {"mocap_step", "mocap_rejects"} <= raised
        cleared: set[str] = set()
        for _ in range(100):  # good poses again, ~0.5 s of ticks
            put(0.0)
            cleared |= {e.name for e in hw.events() if e.kind == "clear"}
            time.sleep(DT)
        assert {"mocap_step", "mocap_rejects"} <= cleared
        assert not [e for e in hw.events() if e.kind in ("fault", "clear")]  # once each
    finally:
        hw.close()
