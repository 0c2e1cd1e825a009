"""Can a vehicle fly this reference? Speed, acceleration and tilt checks per segment.

A multirotor holding a reference acceleration ``a`` must point its thrust along
``a + g e_z``, so the tilt it needs is the angle between that vector and ``e_z``. When the
vertical acceleration reaches -g the thrust would have to vanish or point down (free
fall), which a fixed-pitch vehicle cannot do: that counts as a tilt of at least 90°.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from gcs.core import layout

from ._base import Trajectory, as_times, check_number

Limit = Literal["speed", "acceleration", "tilt"]
LIMITS: tuple[Limit, ...] = ("speed", "acceleration", "tilt")

# Even a short segment gets enough samples to see its peak; the spline's segments are
# smooth quintics, so a few dozen points resolve their extremes to well under 1 %.
_MIN_SAMPLES_PER_SEGMENT = 32
# Samples per call to `sample`, to bound memory on day-long trajectories.
_CHUNK = 1 << 16


@runtime_checkable
class SegmentedTrajectory(Protocol):
    """A trajectory made of segments between waypoints, such as a WaypointSpline."""

    @property
    def duration(self) -> float:
        """Length in s."""
        ...

    @property
    def knots(self) -> npt.NDArray[np.float64]:
        """Waypoint times ``(N,)`` in s, from 0 to ``duration``."""
        ...

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows at the times ``t``."""
        ...


@dataclasses.dataclass(frozen=True, kw_only=True)
class Violation:
    """The worst breach of one limit on one segment.

    Attributes:
        segment: Segment index from 0; for a waypoint trajectory segment ``k`` runs
            from waypoint ``k`` to ``k + 1``, otherwise 0 is the whole trajectory.
        limit: Which limit: ``"speed"`` (m/s), ``"acceleration"`` (m/s²) or
            ``"tilt"`` (rad).
        value: Worst value on the segment, in the limit's unit.
        allowed: The limit, same unit.
        t: Time of the worst value, s.
        t_start: Segment start, s.
        t_end: Segment end, s.
        between_waypoints: Whether the segment joins two waypoints.
    """

    segment: int
    limit: Limit
    value: float
    allowed: float
    t: float
    t_start: float
    t_end: float
    between_waypoints: bool = True

    @property
    def message(self) -> str:
        """One line for a person, e.g. ``segment 2 (waypoints 2→3, t=1.00–2.50 s): ...``."""
        k = self.segment
        where = f"waypoints {k}→{k + 1}" if self.between_waypoints else "whole trajectory"
        if self.limit == "speed":
            what = f"speed {self.value:.2f} m/s exceeds the limit {self.allowed:.2f} m/s"
        elif self.limit == "acceleration":
            what = f"acceleration {self.value:.2f} m/s² exceeds the limit {self.allowed:.2f} m/s²"
        else:
            what = (
                f"tilt {math.degrees(self.value):.1f}° exceeds the limit "
                f"{math.degrees(self.allowed):.1f}°"
            )
            if self.value >= math.pi / 2:
                what += " (vertical acceleration at or below -g: free fall)"
        return (
            f"segment {k} ({where}, t={self.t_start:.2f}–{self.t_end:.2f} s): {what} "
            f"(worst at t={self.t:.2f} s)"
        )


def _segment_knots(traj: Trajectory) -> tuple[npt.NDArray[np.float64], bool]:
    duration = check_number(
        "trajectory duration",
        traj.duration,
        low=0.0,
        high=math.inf,
        unit="s",
        low_open=True,
        high_open=True,
    )
    if not isinstance(traj, SegmentedTrajectory):
        return np.array([0.0, duration]), False
    knots = as_times(traj.knots)
    if knots.shape[0] < 2 or knots[0] != 0.0 or not np.all(np.diff(knots) > 0.0):
        raise ValueError("trajectory knots must start at 0 s and strictly increase")
    return knots, True


def check_feasibility(
    traj: Trajectory,
    *,
    v_max: float = 2.0,
    a_max: float = 4.0,
    tilt_max_rad: float = math.radians(30.0),
    g: float = 9.8,
    samples_per_second: float = 200.0,
) -> list[Violation]:
    """Sample a trajectory and report the limits that each segment breaks.

    Args:
        traj: The trajectory. One with ``knots`` (a :class:`WaypointSpline`,
            :class:`Fig7Tour`) is checked per segment between waypoints; any other as
            one segment.
        v_max: Speed limit |v|, m/s, in (0, 100].
        a_max: Acceleration limit |a|, m/s², in (0, 100].
        tilt_max_rad: Tilt limit, rad, in (0, π/2).
        g: Gravity, m/s², in (0, 100].
        samples_per_second: Sampling density, in [1, 10000] per s; each segment also
            gets at least 32 samples.

    Returns:
        At most one :class:`Violation` per (segment, limit), the worst one, ordered by
        segment then limit (speed, acceleration, tilt). Empty when feasible. A value
        equal to its limit passes.
    """
    allowed = np.array(
        [
            check_number(
                "feasibility v_max", v_max, low=0.0, high=100.0, unit="m/s", low_open=True
            ),
            check_number(
                "feasibility a_max", a_max, low=0.0, high=100.0, unit="m/s²", low_open=True
            ),
            check_number(
                "feasibility tilt_max_rad",
                tilt_max_rad,
                low=0.0,
                high=math.pi / 2,
                unit="rad",
                low_open=True,
                high_open=True,
                range_text="(0, π/2)",
            ),
        ]
    )
    gravity = check_number("feasibility g", g, low=0.0, high=100.0, unit="m/s²", low_open=True)
    density = check_number(
        "feasibility samples_per_second", samples_per_second, low=1.0, high=10000.0, unit="1/s"
    )

    knots, between = _segment_knots(traj)
    h = np.diff(knots)
    counts = np.maximum(np.ceil(h * density), _MIN_SAMPLES_PER_SEGMENT).astype(np.int64) + 1
    ends = np.cumsum(counts)
    starts = ends - counts
    n_segments = h.shape[0]

    worst = np.full((n_segments, len(LIMITS)), -np.inf)
    worst_t = np.zeros((n_segments, len(LIMITS)))
    for first in range(0, int(ends[-1]), _CHUNK):
        index = np.arange(first, min(first + _CHUNK, int(ends[-1])))
        seg = np.searchsorted(ends, index, side="right")
        t = knots[seg] + h[seg] * (index - starts[seg]) / (counts[seg] - 1)
        rows = traj.sample(t)
        if rows.shape != (t.shape[0], layout.REF_SIZE) or not np.all(np.isfinite(rows)):
            raise ValueError(
                f"trajectory sample must be finite with shape (N, {layout.REF_SIZE}), "
                f"got shape {rows.shape}"
            )
        acc = rows[:, layout.REF_ACC]
        thrust_z = acc[:, 2] + gravity
        tilt = np.arctan2(np.hypot(acc[:, 0], acc[:, 1]), thrust_z)
        tilt = np.where(thrust_z <= 0.0, np.maximum(tilt, math.pi / 2), tilt)
        values = np.column_stack(
            [np.linalg.norm(rows[:, layout.REF_VEL], axis=1), np.linalg.norm(acc, axis=1), tilt]
        )
        for k in range(len(LIMITS)):
            # Largest value of each segment in this chunk: sort by segment, then value
            # descending, and take the first row of each segment.
            order = np.lexsort((-values[:, k], seg))
            segs, first_rows = np.unique(seg[order], return_index=True)
            best = order[first_rows]
            better = values[best, k] > worst[segs, k]
            worst[segs[better], k] = values[best[better], k]
            worst_t[segs[better], k] = t[best[better]]

    violations: list[Violation] = []
    for s, k in zip(*np.nonzero(worst > allowed[None, :]), strict=True):
        violations.append(
            Violation(
                segment=int(s),
                limit=LIMITS[k],
                value=float(worst[s, k]),
                allowed=float(allowed[k]),
                t=float(worst_t[s, k]),
                t_start=float(knots[s]),
                t_end=float(knots[s + 1]),
                between_waypoints=between,
            )
        )
    return violations
