"""Poses from any mocap bridge on ``gcs/ID/mocap`` (the documented :class:`Pose` message)."""

from __future__ import annotations

import logging
import time
from typing import Any

from gcs.bus import keys
from gcs.bus.messages import decode_pose
from gcs.core.frames import quat_to_euler
from gcs.mocap.gating import PoseSlot

__all__ = ["ZenohPoseSource"]

_log = logging.getLogger(__name__)


class ZenohPoseSource:
    """Subscribes to one vehicle's pose topic and feeds a :class:`PoseSlot`.

    Poses are in the project's world frame (ENU z-up, quaternion body to world), stamped by
    the bridge (``stamp_ns``, wall clock). A malformed payload is counted, never raised on
    the Zenoh thread.

    Args:
        session: An open Zenoh session (the caller's).
        vehicle: Vehicle id.
        slot: Where accepted poses go.
    """

    def __init__(self, session: Any, vehicle: str, slot: PoseSlot) -> None:
        self.slot = slot
        self.malformed = 0
        self.received = 0
        self.invalid = 0  # poses the bridge marked lost: missing samples, never poses
        self._sub = session.declare_subscriber(keys.mocap(vehicle), self._on_sample)

    def _on_sample(self, sample: Any) -> None:
        arrival = time.monotonic_ns()
        wall = time.time()
        try:
            pose = decode_pose(sample.payload)
        except ValueError:
            self.malformed += 1
            return
        self.received += 1
        if not pose.valid:
            self.invalid += 1  # the loop sees no new pose; the staleness failsafe acts
            return
        phi, theta, psi = quat_to_euler(*pose.quat)
        x, y, z = pose.pos
        self.slot.put(
            (x, y, z, phi, theta, psi),
            pose.stamp_ns / 1e9,
            arrival,
            source=pose.source,
            wall_s=wall,  # the bridge stamps with the wall clock: future stamps are caught
        )

    def close(self) -> None:
        """Undeclares the subscriber."""
        try:
            self._sub.undeclare()
        except Exception:  # an already-closed session
            _log.debug("undeclare failed", exc_info=True)
