"""The MAVLink plant as the controller node sees it: a vehicle link plus a mocap source."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from gcs.mocap.gating import GateConfig, PoseGate, PoseSlot
from gcs.vehicles.mavlink import LinkEvent, MavlinkConfig, MavlinkLink

__all__ = ["HardwarePlant", "MocapSource"]

FloatArray = npt.NDArray[np.float64]
MocapSource = Literal["zenoh", "mavlink"]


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

    def sample(self) -> tuple[FloatArray, bool]:
        """The newest accepted pose (x, y, z, φ, θ, ψ) and whether it is new this tick."""
        pose, fresh, stamp = self.slot.take()
        if pose is not None:
            self._pose[:] = pose
            if fresh and self.mocap == "zenoh":
                self.link.forward_pose(pose, stamp)
        return self._pose, fresh

    def mocap_age_s(self) -> float | None:
        """Seconds since the last accepted pose (None: none yet)."""
        return self.slot.age_s()

    def send(self, command: FloatArray, *, motors_on: bool, psi: float, dt: float) -> None:
        """This tick's setpoint, then the link's slower traffic."""
        self.link.send_tick(command, motors_on=motors_on, psi_estimate=psi, dt=dt)

    def events(self) -> list[LinkEvent]:
        """What the link has to report since the last call."""
        out: list[LinkEvent] = []
        q = self.link.events
        for _ in range(len(q)):
            out.append(q.popleft())
        # The mocap gate's alarms (source change, step, reject burst) are faults too.
        out += [LinkEvent("fault", a.name, a.detail, a.data) for a in self.slot.alarms()]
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
