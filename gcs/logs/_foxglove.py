"""Foxglove's well-known pose and transform messages, so that its 3D panel draws a flight.

Foxglove recognises a channel by its schema *name* (``foxglove.PoseInFrame``,
``foxglove.FrameTransform``) and reads the JSON message by the field names of its own
schema; the JSON Schemas here are those fields, written out (the ``foxglove-schemas``
package is not needed to write them). Three channels, at :data:`EVERY` ticks (30 Hz of the
120 Hz loop: enough for a 3D view, a quarter of the bytes):

- ``/foxglove/vehicle``: the estimated pose (``foxglove.PoseInFrame``; the 3D panel's
  history setting draws it as the trail);
- ``/foxglove/reference``: the reference position, with the reference yaw;
- ``/foxglove/tf``: ``world`` → the vehicle id (``foxglove.FrameTransform``).

Frames: ``world`` is the paper's ENU world frame, z up, in metres; quaternions are (x, y,
z, w) as Foxglove writes them, from the ZYX Euler angles of paper eq 3.
"""

from __future__ import annotations

import json
from typing import Any, Final

from gcs.core.frames import euler_to_quat

__all__ = [
    "EVERY",
    "FRAME",
    "REFERENCE",
    "SCHEMAS",
    "TF",
    "VEHICLE",
    "frame_transform",
    "pose_in_frame",
]

EVERY: Final = 4
FRAME: Final = "world"
VEHICLE: Final = "/foxglove/vehicle"
REFERENCE: Final = "/foxglove/reference"
TF: Final = "/foxglove/tf"

_NUMBER = {"type": "number"}
_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer"}},
    "required": ["sec", "nsec"],
}
_VECTOR3 = {
    "type": "object",
    "properties": {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER},
    "required": ["x", "y", "z"],
}
_QUATERNION = {
    "type": "object",
    "properties": {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER, "w": _NUMBER},
    "required": ["x", "y", "z", "w"],
}
_DRAFT = "https://json-schema.org/draft/2020-12/schema"
SCHEMAS: Final[dict[str, dict[str, Any]]] = {
    "foxglove.PoseInFrame": {
        "$schema": _DRAFT,
        "title": "foxglove.PoseInFrame",
        "description": "A timestamped pose for an object or reference frame in 3D space",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "pose": {
                "type": "object",
                "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
                "required": ["position", "orientation"],
            },
        },
        "required": ["timestamp", "frame_id", "pose"],
    },
    "foxglove.FrameTransform": {
        "$schema": _DRAFT,
        "title": "foxglove.FrameTransform",
        "description": "A transform between two reference frames in 3D space",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": _VECTOR3,
            "rotation": _QUATERNION,
        },
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
    },
}
"""The JSON Schema of each Foxglove message written, by its well-known name."""
CHANNEL_SCHEMAS: Final = {
    VEHICLE: "foxglove.PoseInFrame",
    REFERENCE: "foxglove.PoseInFrame",
    TF: "foxglove.FrameTransform",
}


def _time(stamp_ns: int) -> dict[str, int]:
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def _rotation(phi: float, theta: float, psi: float) -> dict[str, float]:
    w, x, y, z = euler_to_quat(phi, theta, psi)
    return {"x": x, "y": y, "z": z, "w": w}


def pose_in_frame(
    stamp_ns: int, position: tuple[float, float, float], euler: tuple[float, float, float]
) -> bytes:
    """A ``foxglove.PoseInFrame`` in :data:`FRAME` (position m, ZYX Euler angles rad)."""
    x, y, z = position
    return json.dumps(
        {
            "timestamp": _time(stamp_ns),
            "frame_id": FRAME,
            "pose": {"position": {"x": x, "y": y, "z": z}, "orientation": _rotation(*euler)},
        }
    ).encode()


def frame_transform(
    stamp_ns: int,
    child: str,
    position: tuple[float, float, float],
    euler: tuple[float, float, float],
) -> bytes:
    """A ``foxglove.FrameTransform`` from :data:`FRAME` to ``child``."""
    x, y, z = position
    return json.dumps(
        {
            "timestamp": _time(stamp_ns),
            "parent_frame_id": FRAME,
            "child_frame_id": child,
            "translation": {"x": x, "y": y, "z": z},
            "rotation": _rotation(*euler),
        }
    ).encode()
