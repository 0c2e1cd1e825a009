"""The trajectory editor's document: waypoints, segment times, undo and redo (pure).

The browser edits a :class:`WaypointPlan`; every edit returns a new, immutable plan, so
undo and redo are a stack of plans and two browsers editing at once can never leave a
half-applied change. The plan builds the core's :class:`~gcs.core.trajectories.WaypointSpline`
and runs the core's feasibility check, so what the editor shows red is what the controller
would refuse.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from gcs.core.trajectories import (
    Violation,
    WaypointSpline,
    check_feasibility,
)

__all__ = [
    "MAX_WAYPOINTS",
    "EditRefused",
    "Fence",
    "History",
    "WaypointPlan",
]

FloatArray = npt.NDArray[np.float64]
MAX_WAYPOINTS = 500  # the controller's own limit on a waypoint upload
MIN_SEGMENT_S = 0.2  # shorter legs between distinct waypoints are never feasible
MAX_SEGMENT_S = 600.0
MAX_CRUISE_SPEED = 5.0  # m/s; the controller's default reference limit is 2 m/s


class EditRefused(ValueError):
    """An edit that would leave the plan invalid (one line for the person editing)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Fence:
    """The flight volume, an axis-aligned box in m (world frame, z up)."""

    lo: tuple[float, float, float] = (-3.0, -3.0, 0.0)
    hi: tuple[float, float, float] = (3.0, 3.0, 3.0)

    def check(self, what: str, point: Sequence[float]) -> tuple[float, float, float]:
        """Returns ``point`` as a tuple, or raises :class:`EditRefused` naming the axis."""
        if len(point) != 3:
            raise EditRefused(f"{what}: needs x, y and z")
        out = []
        for axis, value, lo, hi in zip("xyz", point, self.lo, self.hi, strict=True):
            v = float(value)
            if not math.isfinite(v):
                raise EditRefused(f"{what}: {axis} must be a finite number")
            if not lo <= v <= hi:
                raise EditRefused(
                    f"{what}: {axis} = {v:.2f} m is outside the geofence [{lo:g}, {hi:g}] m"
                )
            out.append(v)
        return (out[0], out[1], out[2])


@dataclasses.dataclass(frozen=True)
class WaypointPlan:
    """Waypoints with the time of each segment between them.

    Attributes:
        points: Waypoint positions (x, y, z), m.
        yaws_deg: Heading at each waypoint, degrees (a person types them).
        segment_s: Time of each segment ``k`` (waypoint k to k+1), s.
    """

    points: tuple[tuple[float, float, float], ...]
    yaws_deg: tuple[float, ...]
    segment_s: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.points)
        if len(self.yaws_deg) != n or len(self.segment_s) != max(0, n - 1):
            raise EditRefused("plan: one yaw per waypoint and one time per segment")

    # ---- construction ---------------------------------------------------------------
    @classmethod
    def from_spline(cls, spline: WaypointSpline) -> WaypointPlan:
        """The plan of a spline (an imported waypoint file)."""
        pts = [tuple(float(v) for v in p) for p in spline.points]
        return cls(
            points=tuple((p[0], p[1], p[2]) for p in pts),
            yaws_deg=tuple(float(math.degrees(y)) for y in spline.yaws),
            segment_s=tuple(float(h) for h in np.diff(spline.knots)),
        )

    @classmethod
    def from_samples(cls, rows: FloatArray, times: FloatArray) -> WaypointPlan:
        """Waypoints at sampled reference rows (a preset turned into something to edit)."""
        pts = tuple((float(r[0]), float(r[1]), float(r[2])) for r in rows)
        yaws = tuple(float(math.degrees(r[9])) for r in rows)
        return cls(points=pts, yaws_deg=yaws, segment_s=tuple(float(h) for h in np.diff(times)))

    @property
    def count(self) -> int:
        return len(self.points)

    @property
    def times(self) -> FloatArray:
        """Time at which each waypoint is passed, s, from 0."""
        return np.concatenate([[0.0], np.cumsum(self.segment_s)])

    @property
    def duration(self) -> float:
        return float(sum(self.segment_s))

    # ---- edits (each returns a new plan) --------------------------------------------
    def _index(self, what: str, i: int, *, end: int | None = None) -> int:
        last = self.count - 1 if end is None else end
        if not isinstance(i, int) or not 0 <= i <= last:
            raise EditRefused(f"{what}: waypoint index must be in [0, {last}], got {i}")
        return i

    def _with(
        self,
        points: Sequence[tuple[float, float, float]],
        yaws: Sequence[float],
        segments: Sequence[float],
    ) -> WaypointPlan:
        if len(points) > MAX_WAYPOINTS:
            raise EditRefused(f"waypoints: at most {MAX_WAYPOINTS}")
        return WaypointPlan(tuple(points), tuple(yaws), tuple(segments))

    def add(self, point: Sequence[float], fence: Fence, *, cruise_speed: float) -> WaypointPlan:
        """Appends a waypoint; its segment takes the time that ``cruise_speed`` (m/s) gives."""
        p = fence.check("add", point)
        segs = list(self.segment_s)
        if self.count:
            segs.append(_leg_time(self.points[-1], p, cruise_speed))
        yaw = self.yaws_deg[-1] if self.count else 0.0
        return self._with([*self.points, p], [*self.yaws_deg, yaw], segs)

    def insert(self, k: int) -> WaypointPlan:
        """Splits segment ``k`` at its midpoint, halving its time."""
        if self.count < 2:
            raise EditRefused("insert: needs two waypoints to insert between")
        k = self._index("insert", k, end=self.count - 2)
        a, b = np.array(self.points[k]), np.array(self.points[k + 1])
        mid = tuple(float(v) for v in (a + b) / 2.0)
        half = self.segment_s[k] / 2.0
        if half < MIN_SEGMENT_S:
            raise EditRefused(
                f"insert: segment {k} lasts {self.segment_s[k]:.2f} s; halves would be "
                f"shorter than {MIN_SEGMENT_S:g} s"
            )
        pts = [*self.points[: k + 1], (mid[0], mid[1], mid[2]), *self.points[k + 1 :]]
        yaw = (self.yaws_deg[k] + self.yaws_deg[k + 1]) / 2.0
        yaws = [*self.yaws_deg[: k + 1], yaw, *self.yaws_deg[k + 1 :]]
        segs = [*self.segment_s[:k], half, half, *self.segment_s[k + 1 :]]
        return self._with(pts, yaws, segs)

    def delete(self, i: int) -> WaypointPlan:
        """Removes waypoint ``i``; its two segments merge (their times add up)."""
        i = self._index("delete", i)
        pts = [*self.points[:i], *self.points[i + 1 :]]
        yaws = [*self.yaws_deg[:i], *self.yaws_deg[i + 1 :]]
        segs = list(self.segment_s)
        if self.count == 1:
            segs = []
        elif i == 0:
            segs = segs[1:]
        elif i == self.count - 1:
            segs = segs[:-1]
        else:
            segs[i - 1 : i + 1] = [segs[i - 1] + segs[i]]
        return self._with(pts, yaws, segs)

    def move(self, i: int, point: Sequence[float], fence: Fence) -> WaypointPlan:
        """Puts waypoint ``i`` at ``point`` (refused outside the fence)."""
        i = self._index("move", i)
        p = fence.check(f"waypoint {i}", point)
        pts = list(self.points)
        pts[i] = p
        return self._with(pts, self.yaws_deg, self.segment_s)

    def swap(self, i: int, j: int) -> WaypointPlan:
        """Exchanges waypoints ``i`` and ``j`` (reordering; segment times stay in place)."""
        i, j = self._index("reorder", i), self._index("reorder", j)
        pts, yaws = list(self.points), list(self.yaws_deg)
        pts[i], pts[j] = pts[j], pts[i]
        yaws[i], yaws[j] = yaws[j], yaws[i]
        return self._with(pts, yaws, self.segment_s)

    def set_yaw(self, i: int, yaw_deg: float) -> WaypointPlan:
        """Sets waypoint ``i``'s heading, degrees in [-360, 360]."""
        i = self._index("yaw", i)
        y = float(yaw_deg)
        if not (math.isfinite(y) and -360.0 <= y <= 360.0):
            raise EditRefused(f"yaw of waypoint {i} must be in [-360, 360] deg, got {y:g}")
        yaws = list(self.yaws_deg)
        yaws[i] = y
        return self._with(self.points, yaws, self.segment_s)

    def set_segment_time(self, k: int, seconds: float) -> WaypointPlan:
        """Sets segment ``k``'s time, s in [0.2, 600]."""
        if self.count < 2:
            raise EditRefused("segment time: needs two waypoints")
        k = self._index("segment", k, end=self.count - 2)
        s = float(seconds)
        if not (math.isfinite(s) and MIN_SEGMENT_S <= s <= MAX_SEGMENT_S):
            raise EditRefused(
                f"segment {k} time must be in [{MIN_SEGMENT_S:g}, {MAX_SEGMENT_S:g}] s, got {s:g}"
            )
        segs = list(self.segment_s)
        segs[k] = s
        return self._with(self.points, self.yaws_deg, segs)

    def retime(self, cruise_speed: float) -> WaypointPlan:
        """Every segment timed for ``cruise_speed`` (m/s, in (0, 5]) along its chord."""
        segs = [
            _leg_time(a, b, cruise_speed)
            for a, b in zip(self.points[:-1], self.points[1:], strict=True)
        ]
        return self._with(self.points, self.yaws_deg, segs)

    # ---- what the editor shows ------------------------------------------------------
    def spline(self) -> WaypointSpline:
        """The core's spline through the plan (needs two waypoints)."""
        if self.count < 2:
            raise EditRefused("trajectory: needs at least two waypoints")
        return WaypointSpline(
            np.array(self.points), self.times, np.radians(np.array(self.yaws_deg))
        )

    def check(
        self, *, v_max: float = 2.0, a_max: float = 4.0, tilt_max_deg: float = 30.0
    ) -> list[Violation]:
        """The core's feasibility verdict on the plan, worst per segment and limit."""
        return check_feasibility(
            self.spline(), v_max=v_max, a_max=a_max, tilt_max_rad=math.radians(tilt_max_deg)
        )

    def waypoint_messages(self) -> list[dict[str, float]]:
        """The ``waypoints`` field of a trajectory command (yaw in rad)."""
        return [
            {"t": float(t), "x": p[0], "y": p[1], "z": p[2], "yaw": math.radians(y)}
            for t, p, y in zip(self.times, self.points, self.yaws_deg, strict=True)
        ]


def _leg_time(a: Sequence[float], b: Sequence[float], cruise_speed: float) -> float:
    v = float(cruise_speed)
    if not (math.isfinite(v) and 0.0 < v <= MAX_CRUISE_SPEED):
        raise EditRefused(f"cruise speed must be in (0, {MAX_CRUISE_SPEED:g}] m/s, got {v:g}")
    # A rest-to-rest quintic peaks at 1.875x its mean speed: time it for the peak.
    distance = float(np.linalg.norm(np.subtract(b, a)))
    return float(min(MAX_SEGMENT_S, max(MIN_SEGMENT_S, 1.875 * distance / v)))


class History:
    """Undo and redo over immutable plans (bounded, oldest dropped first)."""

    def __init__(self, plan: WaypointPlan, *, limit: int = 200) -> None:
        self._undo: list[WaypointPlan] = []
        self._redo: list[WaypointPlan] = []
        self._limit = limit
        self.plan = plan

    def push(self, plan: WaypointPlan) -> WaypointPlan:
        """Makes ``plan`` current; the old one can be undone to."""
        if plan == self.plan:
            return plan
        self._undo.append(self.plan)
        del self._undo[: -self._limit]
        self._redo.clear()
        self.plan = plan
        return plan

    def replace(self, plan: WaypointPlan) -> WaypointPlan:
        """Makes ``plan`` current without a new undo step (the frames of one drag)."""
        self.plan = plan
        return plan

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def undo(self) -> WaypointPlan:
        if not self._undo:
            raise EditRefused("undo: nothing to undo")
        self._redo.append(self.plan)
        self.plan = self._undo.pop()
        return self.plan

    def redo(self) -> WaypointPlan:
        if not self._redo:
            raise EditRefused("redo: nothing to redo")
        self._undo.append(self.plan)
        self.plan = self._redo.pop()
        return self.plan
