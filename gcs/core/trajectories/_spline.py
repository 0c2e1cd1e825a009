"""Smooth trajectories through waypoints: a C4 piecewise quintic in x, y, z and yaw.

Why this spline: the controllers feed forward the reference acceleration, so it has to be
continuous (C2 at least) or each knot kicks the attitude command. We use the quintic
spline that interpolates the waypoints at their times with zero velocity and acceleration
at both ends. It is C4 at the interior knots and is the unique interpolant of its class
that minimises the integrated squared jerk, so it is the smoothest path through the given
points at the given times. Yaw is splined the same way, as a fourth coordinate.

Each segment is a quintic Hermite polynomial fixed by the position, velocity and
acceleration at its two knots. The interior velocities and accelerations are the unknowns:
setting the gradient of the total squared jerk to zero gives a symmetric positive
definite block-tridiagonal system (2 x 2 blocks, one per interior knot), solved once at
construction by block elimination, which needs no pivoting for such a system and costs
O(N). Those equations weigh each segment by h^-5, so precision drops as neighbouring
segment times diverge: about 1e-12 of the path's extent for ratios up to 100, 1e-8 at
600:1, which is still far below anything a vehicle can follow. Sampling is vectorised:
``np.searchsorted`` finds each time's segment, then the quintics are evaluated together.

Waypoints and segments are numbered from 0: segment ``k`` runs from waypoint ``k`` to
waypoint ``k + 1``.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np
import numpy.typing as npt

from gcs.core import layout

from ._base import (
    COORDINATE_LIMIT_M,
    DURATION_LIMIT_S,
    TrajectoryBase,
    as_times,
    check_number,
    show,
)

MIN_SEGMENT_TIME_S = 1e-3
"""Shortest allowed time between two waypoints, s; shorter ones make the system singular."""

# Quintic Hermite basis on tau in [0, 1]: monomial coefficients c0..c5 (rows) from the end
# data q(0), q'(0), q''(0), q(1), q'(1), q''(1) (columns), derivatives taken in tau.
_HERMITE = np.array(
    [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
        [-10.0, -6.0, -1.5, 10.0, -4.0, 0.5],
        [15.0, 8.0, 1.5, -15.0, 7.0, -1.0],
        [-6.0, -3.0, -0.5, 6.0, -3.0, 0.5],
    ]
)


def _unit_jerk_energy() -> npt.NDArray[np.float64]:
    """Matrix Q with integral_0^1 q'''(tau)^2 dtau = d^T Q d for Hermite end data d."""
    j = np.arange(6)
    weight = (j * (j - 1) * (j - 2)).astype(np.float64)  # d^3/dtau^3 of tau^j
    power = np.maximum(j[:, None] + j[None, :] - 5, 1)  # integral of tau^(j+k-6) = 1/(j+k-5)
    gram = np.where((j[:, None] >= 3) & (j[None, :] >= 3), 1.0 / power, 0.0)
    gram *= weight[:, None] * weight[None, :]
    result: npt.NDArray[np.float64] = _HERMITE.T @ gram @ _HERMITE
    return result


_UNIT_JERK_ENERGY = _unit_jerk_energy()

_VEL = slice(1, 3)  # start knot's (v, a) in a segment's end data
_POS0 = 0
_POS1 = 3
_END = slice(4, 6)  # end knot's (v, a)


def _solve_knot_derivatives(
    values: npt.NDArray[np.float64], h: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Velocities and accelerations at the knots of the minimum-jerk spline.

    Args:
        values: Knot values ``(N, D)``.
        h: Segment durations ``(N - 1,)`` in s.

    Returns:
        ``(velocity, acceleration)``, each ``(N, D)``, zero at both ends.
    """
    n_knots, dims = values.shape
    velocity = np.zeros((n_knots, dims))
    acceleration = np.zeros((n_knots, dims))
    n = n_knots - 2
    if n == 0:
        return velocity, acceleration

    # Jerk energy of segment k in physical units: h^-5 x^T S Q S x, x = (p0, v0, a0, p1, v1,
    # a1) and S = diag(1, h, h^2, 1, h, h^2).
    s = np.stack([np.ones_like(h), h, h**2, np.ones_like(h), h, h**2], axis=1)
    q = _UNIT_JERK_ENERGY[None] * s[:, :, None] * s[:, None, :] / h[:, None, None] ** 5

    before, after = q[:-1], q[1:]  # the segments ending and starting at each interior knot
    diag = before[:, _END, _END] + after[:, _VEL, _VEL]
    upper = after[:-1, _VEL, _END]  # couples knot i to i + 1
    rhs = -(
        before[:, _END, _POS0, None] * values[:-2, None, :]
        + (before[:, _END, _POS1, None] + after[:, _VEL, _POS0, None]) * values[1:-1, None, :]
        + after[:, _VEL, _POS1, None] * values[2:, None, :]
    )

    # Velocities scale as 1/T and accelerations as 1/T^2: rescaling the unknowns by the
    # local segment time keeps the blocks well conditioned when durations differ widely.
    tau = 0.5 * (h[:-1] + h[1:])
    scale = np.stack([tau, tau**2], axis=1)  # unknown = scaled / scale
    diag = diag / (scale[:, :, None] * scale[:, None, :])
    upper = upper / (scale[:-1, :, None] * scale[1:, None, :])
    rhs = rhs / scale[:, :, None]

    solution = _block_solve(diag, upper, rhs)
    solution = solution / scale[:, :, None]
    velocity[1:-1] = solution[:, 0]
    acceleration[1:-1] = solution[:, 1]
    return velocity, acceleration


def _block_solve(
    diag: npt.NDArray[np.float64], upper: npt.NDArray[np.float64], rhs: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Solve the symmetric positive definite block-tridiagonal system by block LDL^T.

    Args:
        diag: Diagonal blocks ``(n, 2, 2)``.
        upper: Blocks ``(n - 1, 2, 2)`` coupling unknown i to i + 1 (the lower ones are
            their transposes).
        rhs: Right-hand sides ``(n, 2, D)``.
    """
    n = diag.shape[0]
    pivots = np.empty_like(diag)
    reduced = np.empty_like(rhs)
    pivots[0] = diag[0]
    reduced[0] = rhs[0]
    for i in range(1, n):
        w = np.linalg.solve(pivots[i - 1], upper[i - 1]).T  # lower @ inv(pivot)
        pivots[i] = diag[i] - w @ upper[i - 1]
        reduced[i] = rhs[i] - w @ reduced[i - 1]
    solution = np.empty_like(rhs)
    solution[n - 1] = np.linalg.solve(pivots[n - 1], reduced[n - 1])
    for i in range(n - 2, -1, -1):
        solution[i] = np.linalg.solve(pivots[i], reduced[i] - upper[i] @ solution[i + 1])
    return solution


def _as_points(points: npt.ArrayLike) -> npt.NDArray[np.float64]:
    try:
        array = np.array(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("waypoint spline points must be an (N, 3) array of numbers") from None
    if array.ndim != 2 or array.shape[1] != 3 or array.shape[0] < 2:
        raise ValueError(
            f"waypoint spline points must have shape (N, 3) with N >= 2, got {array.shape}"
        )
    bad = ~(np.isfinite(array) & (np.abs(array) <= COORDINATE_LIMIT_M)).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"waypoint spline points must be finite and in [{-COORDINATE_LIMIT_M:g}, "
            f"{COORDINATE_LIMIT_M:g}] m; waypoint {i} is {show(array[i].tolist())}"
        )
    return array


def _as_vector(name: str, values: npt.ArrayLike, n: int) -> npt.NDArray[np.float64]:
    try:
        array = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"waypoint spline {name} must be an array of numbers") from None
    if array.shape != (n,):
        raise ValueError(
            f"waypoint spline {name} must have shape ({n},) to match the points, got {array.shape}"
        )
    if not np.isfinite(array).all():
        i = int(np.argmax(~np.isfinite(array)))
        raise ValueError(f"waypoint spline {name} must be finite; waypoint {i} is {array[i]}")
    return array


def _unwrap_yaws(yaws: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """First yaw wrapped into [-π, π], each next one within π of its predecessor.

    That makes the vehicle turn the short way between consecutive waypoints (350° to
    10° passes through 0°, not 180°), and keeps the reference continuous, so a
    controller never sees a 2π jump.
    """
    first = math.remainder(float(yaws[0]), 2.0 * math.pi)
    unwrapped: npt.NDArray[np.float64] = first + np.unwrap(yaws - yaws[0])
    return unwrapped


class WaypointSpline(TrajectoryBase):
    """Smooth rest-to-rest trajectory through waypoints at given times.

    Position, velocity and acceleration are continuous (the spline is C4 at interior
    knots); velocity and acceleration are zero at the first and last waypoint. Outside
    ``[0, duration]`` the reference holds the nearest end waypoint at rest.

    Args:
        points: Waypoints ``(N, 3)`` in m, world frame, N >= 2.
        times: Times ``(N,)`` in s at which the waypoints are passed; start at 0 and
            increase by at least :data:`MIN_SEGMENT_TIME_S`.
        yaws: Yaw ``(N,)`` in rad at each waypoint, or None for 0. Consecutive yaws
            are unwrapped so the vehicle turns the short way (a difference of exactly
            π keeps the sign given); the first is wrapped into [-π, π].
    """

    def __init__(
        self,
        points: npt.ArrayLike,
        times: npt.ArrayLike,
        yaws: npt.ArrayLike | None = None,
    ) -> None:
        pts = _as_points(points)
        n = pts.shape[0]
        knots = _as_vector("times", times, n)
        if knots[0] != 0.0:
            raise ValueError(f"waypoint spline times must start at 0 s, got {knots[0]:g}")
        h = np.diff(knots)
        if (h < MIN_SEGMENT_TIME_S).any():
            i = int(np.argmax(h < MIN_SEGMENT_TIME_S)) + 1
            raise ValueError(
                f"waypoint spline times must increase by at least {MIN_SEGMENT_TIME_S:g} s; "
                f"waypoint {i} at {knots[i]:g} s follows {knots[i - 1]:g} s"
            )
        if knots[-1] > DURATION_LIMIT_S:
            raise ValueError(
                f"waypoint spline duration must be in (0, {DURATION_LIMIT_S:g}] s, "
                f"got {knots[-1]:g}"
            )
        yaw = np.zeros(n) if yaws is None else _unwrap_yaws(_as_vector("yaws", yaws, n))

        values = np.column_stack([pts, yaw])
        velocity, acceleration = _solve_knot_derivatives(values, h)
        hh = h[:, None]
        end_data = np.stack(
            [
                values[:-1],
                velocity[:-1] * hh,
                acceleration[:-1] * hh**2,
                values[1:],
                velocity[1:] * hh,
                acceleration[1:] * hh**2,
            ],
            axis=1,
        )
        self._coefficients = np.einsum("ij,kjd->kid", _HERMITE, end_data)  # (N-1, 6, 4)
        self._points = pts
        self._knots = knots
        self._yaws = yaw
        self._segment_times = h
        for array in (self._coefficients, pts, knots, yaw, h):
            array.setflags(write=False)

    @classmethod
    def from_speed(
        cls,
        points: npt.ArrayLike,
        *,
        cruise_speed: float,
        yaws: npt.ArrayLike | None = None,
        min_segment_time: float = 1.0,
    ) -> WaypointSpline:
        """Spline whose segment times follow from distance and a cruise speed.

        Args:
            points: Waypoints ``(N, 3)`` in m.
            cruise_speed: Average speed over each segment, m/s, in (0, 20]. Peaks are
                higher: up to 1.875 times this on a lone rest-to-rest segment.
            yaws: Yaw at each waypoint in rad, or None for 0.
            min_segment_time: Shortest segment in s, in [0.001, 3600]; also the time
                given to a segment that only turns in yaw.
        """
        pts = _as_points(points)
        speed = check_number(
            "waypoint spline cruise_speed",
            cruise_speed,
            low=0.0,
            high=20.0,
            unit="m/s",
            low_open=True,
        )
        shortest = check_number(
            "waypoint spline min_segment_time",
            min_segment_time,
            low=MIN_SEGMENT_TIME_S,
            high=3600.0,
            unit="s",
        )
        distance = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        h = np.maximum(distance / speed, shortest)
        return cls(pts, np.concatenate([[0.0], np.cumsum(h)]), yaws)

    @property
    def duration(self) -> float:
        """Time of the last waypoint, s."""
        return float(self._knots[-1])

    @property
    def points(self) -> npt.NDArray[np.float64]:
        """Waypoints ``(N, 3)`` in m (read-only)."""
        return self._points

    @property
    def knots(self) -> npt.NDArray[np.float64]:
        """Waypoint times ``(N,)`` in s (read-only)."""
        return self._knots

    @property
    def yaws(self) -> npt.NDArray[np.float64]:
        """Yaw at each waypoint ``(N,)`` in rad, after unwrapping (read-only)."""
        return self._yaws

    @property
    def segment_times(self) -> npt.NDArray[np.float64]:
        """Duration of each segment ``(N - 1,)`` in s (read-only)."""
        return self._segment_times

    @property
    def segment_count(self) -> int:
        """Number of segments, N - 1."""
        return int(self._segment_times.shape[0])

    @overload
    def segment_of(self, t: float) -> int: ...

    @overload
    def segment_of(self, t: npt.NDArray[np.float64]) -> npt.NDArray[np.intp]: ...

    def segment_of(self, t: float | npt.NDArray[np.float64]) -> int | npt.NDArray[np.intp]:
        """Index of the segment that is flown at time ``t`` in s.

        Segment ``k`` covers ``[knots[k], knots[k + 1])``; the last one also its end
        time, and times outside the spline map to the nearest end segment.
        """
        times = as_times(t)
        seg = np.searchsorted(self._knots, times, side="right") - 1
        seg = np.clip(seg, 0, self.segment_count - 1)
        if np.ndim(t) == 0:
            return int(seg[0])
        result: npt.NDArray[np.intp] = seg.reshape(np.shape(t))
        return result

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows ``(N, REF_SIZE)`` at the times ``t`` in s."""
        times = as_times(t)
        seg = np.clip(
            np.searchsorted(self._knots, times, side="right") - 1, 0, self.segment_count - 1
        )
        h = self._segment_times[seg]
        tau = (np.clip(times, 0.0, self.duration) - self._knots[seg]) / h

        powers = tau[:, None] ** np.arange(6)
        j = np.arange(6)
        d_powers = np.zeros_like(powers)
        d_powers[:, 1:] = j[1:] * powers[:, :-1]
        dd_powers = np.zeros_like(powers)
        dd_powers[:, 2:] = j[2:] * (j[2:] - 1) * powers[:, :-2]

        c = self._coefficients[seg]
        value = np.einsum("nj,njd->nd", powers, c)
        rate = np.einsum("nj,njd->nd", d_powers, c) / h[:, None]
        accel = np.einsum("nj,njd->nd", dd_powers, c) / h[:, None] ** 2

        # Pin the ends exactly: the hold outside the spline must match the waypoints bit
        # for bit, or a hover after the tour would drift by rounding error.
        before, after = times <= 0.0, times >= self.duration
        value[before] = np.append(self._points[0], self._yaws[0])
        value[after] = np.append(self._points[-1], self._yaws[-1])
        rate[before | after] = 0.0
        accel[before | after] = 0.0

        out = np.empty((times.shape[0], layout.REF_SIZE), dtype=np.float64)
        out[:, layout.REF_POS] = value[:, :3]
        out[:, layout.REF_VEL] = rate[:, :3]
        out[:, layout.REF_ACC] = accel[:, :3]
        out[:, layout.REF_PSI] = value[:, 3]
        out[:, layout.REF_PSI_DOT] = rate[:, 3]
        out[:, layout.REF_PSI_DDOT] = accel[:, 3]
        return out

    def __repr__(self) -> str:
        return f"WaypointSpline({self._points.shape[0]} waypoints, duration={self.duration:g} s)"
