"""The pure parts of ``gcs mocap``: axis and unit conventions, body offsets, health.

No I/O here. A mocap system reports each rigid body's position and attitude in its own
world frame: z up (Vicon, Qualisys by default) or y up (OptiTrack Motive by default), in
m or mm. The bridge turns each into the project's frame (ENU-like, z up, m; quaternion
w, x, y, z, body to world) and moves the tracked origin to the vehicle's centre.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Literal

__all__ = [
    "AXES",
    "UNITS",
    "BodyOffset",
    "Convention",
    "Health",
    "circle_pose",
    "to_project",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

AXES = ("z-up", "y-up")
UNITS = ("m", "mm")

_H = math.sqrt(0.5)
# y-up to z-up: x stays, the system's y (up) becomes z, its z becomes -y: a +90 deg turn
# about x, whose quaternion is (cos 45, sin 45, 0, 0).
_YUP_TO_ZUP: Quat = (_H, _H, 0.0, 0.0)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Convention:
    """A system's world frame.

    Attributes:
        axes: ``"z-up"`` or ``"y-up"`` (y up, x and z on the floor, right-handed).
        unit: ``"m"`` or ``"mm"``: the unit of the positions the system reports.
    """

    axes: Literal["z-up", "y-up"] = "z-up"
    unit: Literal["m", "mm"] = "m"

    def __post_init__(self) -> None:
        if self.axes not in AXES:
            raise ValueError(f"axes must be one of {', '.join(AXES)}, got {self.axes!r}")
        if self.unit not in UNITS:
            raise ValueError(f"unit must be one of {', '.join(UNITS)}, got {self.unit!r}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class BodyOffset:
    """Where the vehicle's centre is relative to the tracked rigid body's origin.

    Attributes:
        pos: The centre in the rigid body's frame (after the axis conversion), m.
        yaw: A turn about the body's z axis from the rigid body's axes to the vehicle's, rad
            (markers placed with the body's x not along the vehicle's nose).
    """

    pos: Vec3 = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if len(self.pos) != 3 or not all(math.isfinite(v) and abs(v) <= 10.0 for v in self.pos):
            raise ValueError(f"offset must be three numbers within 10 m, got {self.pos!r}")
        if not (math.isfinite(self.yaw) and abs(self.yaw) <= 2 * math.pi):
            raise ValueError(f"offset yaw must be within ±2π rad, got {self.yaw!r}")


def _mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _rotate(q: Quat, v: Vec3) -> Vec3:
    _w, x, y, z = _mul(_mul(q, (0.0, *v)), (q[0], -q[1], -q[2], -q[3]))
    return (x, y, z)


def to_project(
    pos: Vec3,
    quat: Quat,
    convention: Convention,
    offset: BodyOffset | None = None,
) -> tuple[Vec3, Quat]:
    """One rigid body's pose in the project's frame.

    Args:
        pos: Position as the system reports it, in ``convention.unit``.
        quat: Attitude w, x, y, z, body to the system's world (need not be unit length).
        convention: The system's frame.
        offset: The vehicle's centre and yaw relative to the rigid body.

    Returns:
        Position (m, z up) and unit quaternion (w ≥ 0) of the vehicle, body to world. A
        y-up body frame is turned like the world, so a body that is level in the system
        is level here.

    Raises:
        ValueError: A non-finite value or a zero quaternion.
    """
    if not all(math.isfinite(v) for v in (*pos, *quat)):
        raise ValueError("mocap pose: non-finite value")
    norm = math.sqrt(sum(v * v for v in quat))
    if norm < 1e-9:
        raise ValueError("mocap pose: zero quaternion")
    q: Quat = (quat[0] / norm, quat[1] / norm, quat[2] / norm, quat[3] / norm)
    scale = 0.001 if convention.unit == "mm" else 1.0
    p: Vec3 = (pos[0] * scale, pos[1] * scale, pos[2] * scale)
    if convention.axes == "y-up":
        c = _YUP_TO_ZUP
        p = _rotate(c, p)
        q = _mul(_mul(c, q), (c[0], -c[1], -c[2], -c[3]))
    if offset is not None:
        d = _rotate(q, offset.pos)
        p = (p[0] + d[0], p[1] + d[1], p[2] + d[2])
        if offset.yaw:
            q = _mul(q, (math.cos(offset.yaw / 2), 0.0, 0.0, math.sin(offset.yaw / 2)))
    if q[0] < 0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return p, q


def circle_pose(t: float, *, center: Vec3, radius: float, period: float) -> tuple[Vec3, Quat]:
    """The ``sim-mock`` path: a slow horizontal circle (radius 0: a hover), level, nose on x.

    Args:
        t: Time since the start, s.
        center: Centre of the circle, m (z up).
        radius: m; 0 hovers at ``center``.
        period: One lap, s (> 0).
    """
    a = 2 * math.pi * t / period
    return (
        (center[0] + radius * math.cos(a), center[1] + radius * math.sin(a), center[2]),
        (1.0, 0.0, 0.0, 0.0),
    )


@dataclasses.dataclass
class _Body:
    frames: int = 0
    missing: int = 0
    jumps: int = 0
    last: Vec3 | None = None


class Health:
    """The bridge's health over a sliding window (pure: the caller passes every time).

    Args:
        window_s: The window of the rate and latency figures, s.
        jump_m: A body moving further than this between two frames counts as a jump, m.
    """

    def __init__(self, *, window_s: float = 2.0, jump_m: float = 0.3) -> None:
        self.window_s = window_s
        self.jump_m = jump_m
        self.frames = 0
        self._arrivals: collections.deque[float] = collections.deque()
        self._latencies: collections.deque[tuple[float, float]] = collections.deque()
        self._bodies: dict[str, _Body] = {}

    def frame(self, arrival_s: float) -> None:
        """A frame arrived (monotonic s)."""
        self.frames += 1
        self._arrivals.append(arrival_s)
        while self._arrivals and arrival_s - self._arrivals[0] > self.window_s:
            self._arrivals.popleft()

    def seen(self, body: str, pos: Vec3) -> None:
        """``body`` was in the frame at ``pos`` (project frame, m)."""
        b = self._bodies.setdefault(body, _Body())
        b.frames += 1
        if b.last is not None and math.dist(b.last, pos) > self.jump_m:
            b.jumps += 1
        b.last = pos

    def lost(self, body: str) -> None:
        """``body`` was not in the frame (or not tracked): nothing was published for it."""
        b = self._bodies.setdefault(body, _Body())
        b.missing += 1
        b.last = None  # a jump is counted between consecutive frames only

    def latency(self, arrival_s: float, seconds: float) -> None:
        """The bridge's own latency of one frame: arrival to the last pose put, s."""
        self._latencies.append((arrival_s, seconds))
        while self._latencies and arrival_s - self._latencies[0][0] > self.window_s:
            self._latencies.popleft()

    def rate_hz(self) -> float:
        """Frames a second over the window (0 with fewer than two)."""
        a = self._arrivals
        if len(a) < 2 or a[-1] <= a[0]:
            return 0.0
        return (len(a) - 1) / (a[-1] - a[0])

    def latency_ms(self) -> tuple[float, float]:
        """Median and p99 of the bridge latency over the window, ms (0, 0 with none)."""
        values = sorted(s for _, s in self._latencies)
        if not values:
            return (0.0, 0.0)
        n = len(values)
        return (values[n // 2] * 1e3, values[min(n - 1, math.ceil(0.99 * n) - 1)] * 1e3)

    def summary(self) -> dict[str, object]:
        """The status fields (see docs/protocol.md, "Mocap bridge status")."""
        p50, p99 = self.latency_ms()
        return {
            "frames": self.frames,
            "rate_hz": round(self.rate_hz(), 2),
            "latency_p50_ms": round(p50, 4),
            "latency_p99_ms": round(p99, 4),
            "bodies": {
                name: {
                    "frames": b.frames,
                    "missing": b.missing,
                    "jumps": b.jumps,
                    "tracked": b.last is not None,
                }
                for name, b in self._bodies.items()
            },
        }
