"""Closed-form reference trajectories: hover, step, circle, helix, figure-8 and a 3D tour.

Each generator is a frozen, keyword-only dataclass, validated on construction, so a bad
parameter fails where it is given rather than mid-flight. Yaw is held constant on all of
them except :class:`Fig7Tour`. Outside ``[0, duration]`` every reference holds its
nearest end point at rest.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np
import numpy.typing as npt

from gcs.core import layout

from ._base import (
    TrajectoryBase,
    as_times,
    check_duration,
    check_int,
    check_number,
    check_vector3,
    check_yaw,
    state_from_reference,
)
from ._spline import WaypointSpline

_RADIUS_LIMIT_M = 50.0
_PERIOD_RANGE_S = (1.0, 3600.0)
_LAPS_LIMIT = 1000


def _rows(n: int, yaw: float) -> npt.NDArray[np.float64]:
    out = np.zeros((n, layout.REF_SIZE), dtype=np.float64)
    out[:, layout.REF_PSI] = yaw
    return out


def _check_radius(name: str, field: str, value: object) -> float:
    return check_number(
        f"{name} {field}", value, low=0.0, high=_RADIUS_LIMIT_M, unit="m", low_open=True
    )


def _check_period(name: str, value: object) -> float:
    low, high = _PERIOD_RANGE_S
    return check_number(f"{name} period", value, low=low, high=high, unit="s")


def _check_laps(name: str, value: object) -> int:
    return check_int(f"{name} laps", value, low=1, high=_LAPS_LIMIT)


def _set(obj: object, field: str, value: object) -> None:
    # Frozen dataclasses store their normalised fields (tuples of floats) this way.
    object.__setattr__(obj, field, value)


class _Periodic(TrajectoryBase):
    """Shared time handling for the lap-based curves."""

    period: float
    laps: int

    @property
    def duration(self) -> float:
        """laps · period, s."""
        return self.laps * self.period

    def _clamped(self, t: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
        times = as_times(t)
        inside = (times >= 0.0) & (times <= self.duration)
        return np.clip(times, 0.0, self.duration), inside


@dataclasses.dataclass(frozen=True, kw_only=True)
class Hover(TrajectoryBase):
    """Hold one position and yaw.

    Args:
        position: Hover point (x, y, z) in m.
        yaw: Heading in rad, in [-2π, 2π].
        duration: Hold time in s, in (0, 86400].
    """

    name: ClassVar[str] = "hover"

    position: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw: float = 0.0
    duration: float = 20.0

    def __post_init__(self) -> None:
        _set(self, "position", check_vector3("hover position", self.position))
        _set(self, "yaw", check_yaw("hover yaw", self.yaw))
        _set(self, "duration", check_duration("hover duration", self.duration))

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows ``(N, REF_SIZE)`` at the times ``t`` in s."""
        out = _rows(as_times(t).shape[0], self.yaw)
        out[:, layout.REF_POS] = self.position
        return out


@dataclasses.dataclass(frozen=True, kw_only=True)
class Step(TrajectoryBase):
    """Step response: the reference holds ``hover``, the vehicle starts ``offset`` away.

    Args:
        hover: Reference point (x, y, z) in m.
        offset: Start position relative to ``hover``, m, each in [-10, 10].
        duration: Hold time in s, in (0, 86400].
        yaw: Heading in rad, in [-2π, 2π].
    """

    name: ClassVar[str] = "step"

    hover: tuple[float, float, float] = (0.0, 0.0, 1.0)
    offset: tuple[float, float, float] = (0.5, 0.5, 0.0)
    duration: float = 10.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        _set(self, "hover", check_vector3("step hover", self.hover))
        # A step of more than a few metres is a transit, not a step response.
        _set(self, "offset", check_vector3("step offset", self.offset, limit=10.0))
        _set(self, "duration", check_duration("step duration", self.duration))
        _set(self, "yaw", check_yaw("step yaw", self.yaw))

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows ``(N, REF_SIZE)`` at the times ``t`` in s."""
        out = _rows(as_times(t).shape[0], self.yaw)
        out[:, layout.REF_POS] = self.hover
        return out

    def initial_state(self) -> npt.NDArray[np.float64]:
        """At rest and level at ``hover + offset``, with the reference yaw."""
        state = state_from_reference(self.sample(0.0)[0])
        state[layout.X : layout.Z + 1] += self.offset
        return state


@dataclasses.dataclass(frozen=True, kw_only=True)
class Circle(_Periodic):
    """Counter-clockwise circle at constant speed in a horizontal plane.

    x = cx + R cos ωt, y = cy + R sin ωt, z = cz, with ω = 2π / period. It starts at
    (cx + R, cy, cz) moving at (0, Rω, 0).

    Args:
        center: Centre (cx, cy, cz) in m.
        radius: R in m, in (0, 50].
        period: Time of one lap in s, in [1, 3600].
        laps: Number of laps, an integer in [1, 1000].
        yaw: Heading held throughout, rad, in [-2π, 2π].
    """

    name: ClassVar[str] = "circle"

    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    radius: float = 0.5
    period: float = 10.0
    laps: int = 3
    yaw: float = 0.0

    def __post_init__(self) -> None:
        _set(self, "center", check_vector3(f"{self.name} center", self.center))
        _set(self, "radius", _check_radius(self.name, "radius", self.radius))
        _set(self, "period", _check_period(self.name, self.period))
        _set(self, "laps", _check_laps(self.name, self.laps))
        _set(self, "yaw", check_yaw(f"{self.name} yaw", self.yaw))

    @property
    def omega(self) -> float:
        """Angular rate ω = 2π / period, rad/s."""
        return 2.0 * math.pi / self.period

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows ``(N, REF_SIZE)`` at the times ``t`` in s."""
        times, inside = self._clamped(t)
        w, r = self.omega, self.radius
        c, s = np.cos(w * times), np.sin(w * times)
        out = _rows(times.shape[0], self.yaw)
        out[:, 0] = self.center[0] + r * c
        out[:, 1] = self.center[1] + r * s
        out[:, 2] = self.center[2]
        out[:, 3] = -r * w * s * inside
        out[:, 4] = r * w * c * inside
        out[:, 6] = -r * w**2 * c * inside
        out[:, 7] = -r * w**2 * s * inside
        return out


@dataclasses.dataclass(frozen=True, kw_only=True)
class Helix(Circle):
    """:class:`Circle` that climbs ``climb_per_lap`` each lap, at a constant rate.

    Args:
        center: Centre of the first lap (cx, cy, cz) in m.
        radius: R in m, in (0, 50].
        period: Time of one lap in s, in [1, 3600].
        laps: Number of laps, an integer in [1, 1000].
        climb_per_lap: Height gained per lap, m, in [-50, 50] (negative descends).
        yaw: Heading held throughout, rad, in [-2π, 2π].
    """

    name: ClassVar[str] = "helix"

    climb_per_lap: float = 0.2

    def __post_init__(self) -> None:
        super().__post_init__()
        _set(
            self,
            "climb_per_lap",
            check_number("helix climb_per_lap", self.climb_per_lap, low=-50.0, high=50.0, unit="m"),
        )

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows ``(N, REF_SIZE)`` at the times ``t`` in s."""
        out = super().sample(t)
        times, inside = self._clamped(t)
        rate = self.climb_per_lap / self.period
        out[:, 2] = self.center[2] + rate * times
        out[:, 5] = rate * inside
        return out


@dataclasses.dataclass(frozen=True, kw_only=True)
class Figure8(_Periodic):
    """Figure-8 through its centre: x = cx + a sin ωt, y = cy + (a/2) sin 2ωt.

    It starts at the centre moving at (aω, aω, 0), at 45° across the crossing.

    Args:
        center: Crossing point (cx, cy, cz) in m.
        size: Half-width a in m (the figure is 2a by a), in (0, 50].
        period: Time of one full figure in s, in [1, 3600].
        laps: Number of figures, an integer in [1, 1000].
        yaw: Heading held throughout, rad, in [-2π, 2π].
    """

    name: ClassVar[str] = "figure8"

    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    size: float = 0.5
    period: float = 10.0
    laps: int = 3
    yaw: float = 0.0

    def __post_init__(self) -> None:
        _set(self, "center", check_vector3("figure8 center", self.center))
        _set(self, "size", _check_radius("figure8", "size", self.size))
        _set(self, "period", _check_period("figure8", self.period))
        _set(self, "laps", _check_laps("figure8", self.laps))
        _set(self, "yaw", check_yaw("figure8 yaw", self.yaw))

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows ``(N, REF_SIZE)`` at the times ``t`` in s."""
        times, inside = self._clamped(t)
        w, a = 2.0 * math.pi / self.period, self.size
        s1, c1 = np.sin(w * times), np.cos(w * times)
        s2, c2 = np.sin(2.0 * w * times), np.cos(2.0 * w * times)
        out = _rows(times.shape[0], self.yaw)
        out[:, 0] = self.center[0] + a * s1
        out[:, 1] = self.center[1] + 0.5 * a * s2
        out[:, 2] = self.center[2]
        out[:, 3] = a * w * c1 * inside
        out[:, 4] = a * w * c2 * inside
        out[:, 6] = -a * w**2 * s1 * inside
        out[:, 7] = -2.0 * a * w**2 * s2 * inside
        return out


# The tour of Fig7Tour at scale 1 around (0, 0, height): horizontal offsets, height above
# the start, yaw, and the fraction of the duration at which each waypoint is reached. The
# corners are 0.8 m out because the spline swings about 0.45 m wide of a square corner
# flown at speed; that keeps the path inside a 3 m x 3 m flight area. It never goes below
# the start, so `height` is the lowest point. Yaw ramps through the corners rather than
# stepping between plateaus, which would make the spline overshoot 45° by about 10°.
_TOUR = np.array(
    [
        # x,    y,    dz,  yaw_deg, time fraction
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [0.8, 0.0, 0.3, 20.0, 0.15],
        [0.8, 0.8, 0.8, 45.0, 0.35],
        [-0.8, 0.8, 0.5, 25.0, 0.55],
        [-0.8, -0.8, 0.2, 0.0, 0.80],
        [0.0, 0.0, 0.0, 0.0, 1.0],
    ]
)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Fig7Tour(TrajectoryBase):
    """A basic three-dimensional tour, like the paper's Fig 7 simulation.

    From (0, 0, height) it climbs out to four corners at different heights, turning to
    +45° yaw in the middle and back, and returns to the start, along a
    :class:`WaypointSpline`. At the defaults it stays within |x|, |y| <= 1.25 m and
    1 <= z <= 1.8 m, and peaks near 0.36 m/s, 0.13 m/s² and 1° of tilt. Tilt grows with
    scale / duration²: at duration 5 s it needs about 27°.

    Args:
        scale: Size factor for all offsets from the start (horizontal and vertical),
            in (0, 10].
        duration: Total time in s, in [5, 3600].
        height: Start, end and lowest altitude in m, in [0.3, 100].
    """

    name: ClassVar[str] = "fig7"

    scale: float = 1.0
    duration: float = 30.0
    height: float = 1.0
    spline: WaypointSpline = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        scale = check_number("fig7 scale", self.scale, low=0.0, high=10.0, low_open=True)
        duration = check_number("fig7 duration", self.duration, low=5.0, high=3600.0, unit="s")
        height = check_number("fig7 height", self.height, low=0.3, high=100.0, unit="m")
        _set(self, "scale", scale)
        _set(self, "duration", duration)
        _set(self, "height", height)
        points = _TOUR[:, :3] * scale + np.array([0.0, 0.0, height])
        spline = WaypointSpline(points, _TOUR[:, 4] * duration, np.radians(_TOUR[:, 3]))
        _set(self, "spline", spline)

    @property
    def knots(self) -> npt.NDArray[np.float64]:
        """Waypoint times in s, as in :attr:`WaypointSpline.knots`."""
        return self.spline.knots

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows ``(N, REF_SIZE)`` at the times ``t`` in s."""
        return self.spline.sample(t)
