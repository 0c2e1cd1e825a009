"""The MAVLink plant as the controller node sees it: a vehicle link plus a mocap source."""

from __future__ import annotations

import time
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from gcs.mocap.gating import GateConfig, PoseGate, PoseSlot
from gcs.vehicles.failsafe import PeriodMeter, stale_after_s
from gcs.vehicles.mavlink import LinkEvent, MavlinkConfig, MavlinkLink

__all__ = ["HardwarePlant", "MocapSource"]

FloatArray = npt.NDArray[np.float64]
MocapSource = Literal["zenoh", "mavlink"]
POSE_MIN_HZ = 25.0  # slower than this, arming is refused (stale after 120 ms or more)
METER_EVERY = 12  # ticks between reads of the gate's accepted count (10 Hz at 120 Hz)
ALARM_CLEAR_S = 5.0  # a gate alarm's fault clears after this long with no pose refused


class HardwarePlant:
    """A real (or emulated) vehicle: commands out over MAVLink, poses in from a mocap source.

    Args:
        config: The vehicle link.
        mocap: ``mavlink`` (the vehicle's own LOCAL_POSITION_NED / ODOMETRY / ATTITUDE) or
            ``zenoh`` (a bridge on ``gcs/ID/mocap``).
        session: The node's Zenoh session (needed for ``zenoh``).
        vehicle_id: The vehicle id (the pose topic's).
        weight: m·g, N.
        tilt_max: Largest roll or pitch sent, rad.
        gate: Outlier-gate thresholds.
    """

    kind = "mavlink"

    def __init__(
        self,
        config: MavlinkConfig,
        *,
        mocap: MocapSource,
        session: Any,
        vehicle_id: str,
        weight: float,
        tilt_max: float,
        gate: GateConfig | None = None,
    ) -> None:
        if mocap == "zenoh" and session is None:
            raise ValueError("mocap zenoh: needs the Zenoh bus (drop --no-bus)")
        self.mocap = mocap
        self.slot = PoseSlot(PoseGate(gate))
        self.link = MavlinkLink(
            config,
            weight=weight,
            tilt_max=tilt_max,
            pose_slot=self.slot if mocap == "mavlink" else None,
        )
        self.source: Any = None
        if mocap == "zenoh":
            from gcs.mocap.zenoh import ZenohPoseSource

            try:
                self.source = ZenohPoseSource(session, vehicle_id, self.slot)
            except BaseException:
                self.link.close()
                raise
        self._pose = np.zeros(6)
        self.pose_period = PeriodMeter()
        self._ticks = 0
        self.alarm_clear_s = ALARM_CLEAR_S
        self._alarmed: set[str] = set()  # gate alarms raised as faults, not cleared yet
        self._refused = 0
        self._refused_ns = 0

    def sample(self) -> tuple[FloatArray, bool]:
        """The newest accepted pose (x, y, z, φ, θ, ψ) and whether it is new this tick."""
        pose, fresh, stamp = self.slot.take()
        self._ticks += 1
        if self._ticks % METER_EVERY == 0:
            self.pose_period.update(time.monotonic_ns(), self.slot.counts().get("accepted", 0))
        if pose is not None:
            self._pose[:] = pose
            if fresh and self.mocap == "zenoh":
                self.link.forward_pose(pose, stamp)
        return self._pose, fresh

    def mocap_age_s(self) -> float | None:
        """Seconds since the last accepted pose (None: none yet)."""
        return self.slot.age_s()

    def stale_after_s(self, floor_s: float) -> float:
        """The pose age that counts as stale here: 3 of the stream's measured periods,
        never under ``floor_s`` (``--mocap-hold``), s."""
        return stale_after_s(self.pose_period.period_s, floor_s=floor_s)

    def pose_rate_shortfall(self) -> str | None:
        """Why the accepted poses come too slowly to arm, in one line, or None."""
        period = self.pose_period.period_s
        if period is None or 1.0 / period >= POSE_MIN_HZ:
            return None
        return (
            f"poses arrive at {1.0 / period:.1f} Hz (accepted, measured over 1 s), needs >= "
            f"{POSE_MIN_HZ:g} Hz (stale after 3 periods: {3e3 * period:.0f} ms); raise the "
            f"pose stream's rate"
        )

    def send(self, command: FloatArray, *, motors_on: bool, psi: float, dt: float) -> None:
        """This tick's setpoint, then the link's slower traffic."""
        self.link.send_tick(command, motors_on=motors_on, psi_estimate=psi, dt=dt)

    def events(self) -> list[LinkEvent]:
        """What the link has to report since the last call."""
        out: list[LinkEvent] = []
        q = self.link.events
        for _ in range(len(q)):
            out.append(q.popleft())
        # The mocap gate's alarms (source change, step, reject burst) are faults too; each
        # clears once no pose was refused for alarm_clear_s while poses kept coming.
        now = time.monotonic_ns()
        for a in self.slot.alarms():
            out.append(LinkEvent("fault", a.name, a.detail, a.data))
            self._alarmed.add(a.name)
            self._refused_ns = now
        if self._alarmed:
            counts = self.slot.counts()
            refused = sum(n for k, n in counts.items() if k not in ("accepted", "acquiring"))
            if refused != self._refused:
                self._refused, self._refused_ns = refused, now
            age = self.slot.age_s(now)
            quiet = (now - self._refused_ns) / 1e9 >= self.alarm_clear_s
            if quiet and age is not None and age < 0.5:
                for name in sorted(self._alarmed):
                    out.append(
                        LinkEvent(
                            "clear", name, f"{name}: no pose refused for {self.alarm_clear_s:g} s"
                        )
                    )
                self._alarmed.clear()
        return out

    def counts(self) -> dict[str, int]:
        """Link and gate counters."""
        gate = {f"mocap_{k}": v for k, v in self.slot.counts().items()}
        return {**self.link.snapshot_counts(), **gate}

    def close(self) -> None:
        """Closes the source and the link."""
        try:
            if self.source is not None:
                self.source.close()
        finally:
            self.link.close()
