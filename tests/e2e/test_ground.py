"""Height above the ground, not above an origin: a vehicle whose estimator frame does not
put the ground at z = 0 arms on its own landed state, takes off to 1 m above the ground it
armed on, and lands there.

``gcs controller --plant mavlink`` and ``gcs vehicle-emulator --ground-z`` as real child
processes over real UDP on loopback (PX4 SIH reads z = 0.55 m on the ground on one boot,
-0.16 m on another; here the ground is at -0.56 m and at +0.3 m).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.e2e.conftest import BusClient
from tests.e2e.test_mavlink import _arm, _flight, _wait_event

pytestmark = pytest.mark.slow


def _z_now(bus: BusClient, ticks: int = 60) -> float:
    tel = bus.snapshot_telemetry()[-ticks:]
    return float(np.median([t.state.pos[2] for _, t in tel]))


# PX4 as measured on SIH: its ground at -0.56 m here, and its default 30 Hz ODOMETRY with up
# to 40 ms of delay on the way (one 65 ms gap had dropped a trajectory).
PX4_STREAM = ("--pose-max-hz", "30", "--pose-jitter-ms", "40")


@pytest.mark.parametrize(
    ("autopilot", "ground_z", "stream"),
    [("px4", -0.56, PX4_STREAM), ("ardupilot", 0.3, ())],
    ids=["px4-0.56-30hz", "ap+0.3"],
)
def test_arm_take_off_one_metre_above_the_ground_and_land(
    autopilot: str, ground_z: float, stream: tuple[str, ...], log_dir: Path
) -> None:
    emulator = ("--ground-z", str(ground_z), *stream)
    # The default 50 ms hold: the measured-period rule is what lets 30 Hz fly.
    controller = ("--mocap-hold", "0.05") if stream else ()
    with _flight(log_dir, autopilot, emulator=emulator, controller=controller) as (v, _):
        bus = v.bus
        # The estimate starts at zero; once poses flow, it is where the ground is, not 0.
        bus.wait_for(lambda: abs(_z_now(bus, 12) - ground_z) < 0.02, 20.0)
        assert _z_now(bus, 12) == pytest.approx(ground_z, abs=0.02)
        _arm(bus, timeout=30.0)
        _wait_event(bus, "vehicle_ready", 15.0)
        bus.ok("takeoff", {"height": 1.0})
        try:
            bus.wait_state("HOVER", 30.0)
        except AssertionError as exc:
            seen = [(e.name, e.detail) for e in bus.snapshot_events()][-30:]
            raise AssertionError(f"{exc}; events {seen}") from None
        flying = bus.latest_status()
        assert flying is not None and flying.armed  # the vehicle's heartbeat says armed
        bus.wait_for(lambda: abs(_z_now(bus) - (ground_z + 1.0)) < 0.03, 10.0)
        seen = [(e.name, e.detail) for e in bus.snapshot_events()]
        assert _z_now(bus) == pytest.approx(ground_z + 1.0, abs=0.03), seen
        if stream:  # a short circle at 30 Hz poses flies to its end, never dropped
            circle = {"laps": 1, "period": 5.0, "center": [0.0, 0.0, ground_z + 1.0]}
            bus.ok("trajectory", {"name": "circle", "params": circle})
            bus.ok("start")
            done = bus.wait_status(
                lambda s: s.trajectory is not None and s.trajectory.progress >= 0.99, 30.0
            )
            assert done is not None, [(e.name, e.detail) for e in bus.snapshot_events()][-20:]
            bus.wait_state("HOVER", 10.0)
            tel = [t for _, t in bus.snapshot_telemetry() if t.flight_state == "TRACKING"]
            err = np.array([np.subtract(t.state.pos, t.ref.pos) for t in tel[-480:]])
            rmse = np.sqrt((err**2).mean(axis=0)) * 1e3
            stale = [e for e in bus.snapshot_events() if e.name == "mocap_stale"]
            print(f"\n30 Hz poses, 40 ms jitter, ground {ground_z} m: circle (r 0.5 m, 5 s) "
                  f"RMSE x/y/z {rmse[0]:.1f} / {rmse[1]:.1f} / {rmse[2]:.1f} mm over the last "
                  f"{len(err)} ticks; mocap_stale x{len(stale)}")  # fmt: skip
        bus.ok("land")
        bus.wait_state("DISARMED", 30.0)
        assert _z_now(bus, 30) == pytest.approx(ground_z, abs=0.03)
        # No geofence, no mismatch, no failed arm or disarm: the fence's floor is the ground.
        # (A loaded machine's loop stalls and late poses are other tests' business.)
        events = bus.snapshot_events()
        faults = [(e.name, e.detail) for e in events if e.kind == "fault"]
        ours = {"geofence", "armed_mismatch", "arm_failed", "disarm_failed", "vehicle_disarmed"}
        assert not [f for f in faults if f[0] in ours], faults
        st = bus.latest_status()
        assert st is not None and not st.armed
