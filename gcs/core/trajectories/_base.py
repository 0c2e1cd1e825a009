"""The trajectory interface, its shared base class and parameter checks.

A trajectory maps time to a reference row of :data:`gcs.core.layout.REF_SIZE` float64
values (position, velocity, acceleration, yaw and its two derivatives; world frame, z up,
SI units, radians). Controllers only ever call :meth:`Trajectory.sample`, so anything
with these three members (a plugin's class, say) can be flown.
"""

from __future__ import annotations

import abc
import math
from typing import Any, Protocol, TypeGuard, runtime_checkable

import numpy as np
import numpy.typing as npt

from gcs.core import layout

# Coordinates are checked against a generous box so that a unit mistake (mm for m) is
# caught before it reaches a controller; it holds any indoor or local outdoor frame.
COORDINATE_LIMIT_M = 1000.0
# Yaw parameters beyond one turn either way are almost always degrees typed as radians.
YAW_LIMIT_RAD = 2.0 * math.pi
# One day: long enough for any flight, short enough to keep sample grids finite.
DURATION_LIMIT_S = 86400.0


@runtime_checkable
class Trajectory(Protocol):
    """What a controller needs from a reference trajectory."""

    @property
    def duration(self) -> float:
        """Length of the trajectory in s: finite and > 0."""
        ...

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows at the times ``t``.

        Args:
            t: Times in s, a scalar or any array (flattened). Outside ``[0, duration]``
                the reference holds the nearest end point at rest.

        Returns:
            Array of shape ``(N, REF_SIZE)``; columns as in :mod:`gcs.core.layout`.
        """
        ...

    def initial_state(self) -> npt.NDArray[np.float64]:
        """Vehicle state ``(STATE_SIZE,)`` at t = 0, where a simulation starts."""
        ...


class TrajectoryBase(abc.ABC):
    """Shared code for the built-in trajectories.

    Subclasses provide ``duration`` (a property or a dataclass field) and :meth:`sample`.
    """

    @property
    @abc.abstractmethod
    def duration(self) -> float:
        """Length of the trajectory in s: finite and > 0."""

    @abc.abstractmethod
    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows ``(N, REF_SIZE)`` at the times ``t`` in s."""

    def initial_state(self) -> npt.NDArray[np.float64]:
        """Vehicle state at t = 0: on the reference, level, and with its velocity.

        Starting on the reference (rather than at rest) keeps a simulation's transient
        out of the tracking error, so runs measure tracking, not take-off.

        Returns:
            Array ``(STATE_SIZE,)``: reference position, velocity, yaw and yaw rate at
            t = 0; roll, pitch and their rates zero.
        """
        ref = self.sample(0.0)[0]
        return state_from_reference(ref)


def state_from_reference(ref: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Level vehicle state that sits on the reference row ``ref``."""
    state = np.zeros(layout.STATE_SIZE, dtype=np.float64)
    state[layout.X : layout.Z + 1] = ref[layout.REF_POS]
    state[layout.VX : layout.VZ + 1] = ref[layout.REF_VEL]
    state[layout.PSI] = ref[layout.REF_PSI]
    state[layout.PSI_DOT] = ref[layout.REF_PSI_DOT]
    return state


def sample_at(traj: Trajectory, t: float) -> npt.NDArray[np.float64]:
    """One reference row ``(REF_SIZE,)`` of ``traj`` at time ``t`` in s."""
    rows = traj.sample(np.array([t], dtype=np.float64))
    if rows.shape != (1, layout.REF_SIZE):
        raise ValueError(
            f"trajectory sample must have shape (1, {layout.REF_SIZE}), got {rows.shape}"
        )
    row: npt.NDArray[np.float64] = rows[0]
    return row


def as_times(t: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Flatten sample times to a float64 vector, rejecting non-finite ones."""
    times = np.asarray(t, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(times)):
        bad = times[~np.isfinite(times)][0]
        raise ValueError(f"trajectory sample times must be finite, got {bad}")
    return times


def show(value: object) -> str:
    """A value as an error message shows it: numbers compactly, the rest by repr."""
    if isinstance(value, bool):
        return repr(value)
    if isinstance(value, int | float | np.integer | np.floating):
        try:
            return f"{float(value):g}"
        except OverflowError:  # an integer too large for any float
            return "a number too large"
    if isinstance(value, tuple | list):
        return "(" + ", ".join(show(v) for v in value) + ")"
    return repr(value)


def _is_number(value: object) -> TypeGuard[float | int | np.integer[Any] | np.floating[Any]]:
    # bool is an int subclass, but `radius = true` is a typo, not a radius of 1.
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def check_number(
    what: str,
    value: object,
    *,
    low: float,
    high: float,
    unit: str = "",
    low_open: bool = False,
    high_open: bool = False,
    range_text: str | None = None,
) -> float:
    """Validate a finite number in an interval.

    Args:
        what: Field name as the message shows it, e.g. ``"circle radius"``.
        value: The value given.
        low: Lower bound.
        high: Upper bound.
        unit: Unit shown after the interval, e.g. ``"m"``.
        low_open: Whether ``low`` itself is excluded.
        high_open: Whether ``high`` itself is excluded.
        range_text: Replaces the generated interval text in the message.

    Returns:
        The value as a float.

    Raises:
        ValueError: "<what> must be in <interval> <unit>, got <value>".
    """
    if range_text is None:
        range_text = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    suffix = f" {unit}" if unit else ""
    if not _is_number(value):
        raise ValueError(f"{what} must be a number in {range_text}{suffix}, got {show(value)}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf  # refused just below, as any non-finite value
    ok = (
        math.isfinite(x)
        and (x > low if low_open else x >= low)
        and (x < high if high_open else x <= high)
    )
    if not ok:
        raise ValueError(f"{what} must be in {range_text}{suffix}, got {show(value)}")
    return x


def check_int(what: str, value: object, *, low: int, high: int) -> int:
    """Validate an integer in ``[low, high]``; integral floats (from JSON) are accepted."""
    message = f"{what} must be an integer in [{low}, {high}], got {show(value)}"
    if not _is_number(value):
        raise ValueError(message)
    x = float(value)
    if not (math.isfinite(x) and x.is_integer() and low <= x <= high):
        raise ValueError(message)
    return int(x)


def check_vector3(
    what: str, value: object, *, limit: float = COORDINATE_LIMIT_M, unit: str = "m"
) -> tuple[float, float, float]:
    """Validate three finite numbers, each in ``[-limit, limit]``.

    Raises:
        ValueError: "<what> must be 3 numbers (x, y, z) each in [-l, l] <unit>, got ...".
    """
    message = (
        f"{what} must be 3 numbers (x, y, z) each in [{-limit:g}, {limit:g}] {unit}, "
        f"got {show(value)}"
    )
    if not isinstance(value, tuple | list | np.ndarray) or len(value) != 3:
        raise ValueError(message)
    items: list[object] = list(value)
    numbers = [float(v) for v in items if _is_number(v)]
    if len(numbers) != 3 or not all(math.isfinite(v) and abs(v) <= limit for v in numbers):
        raise ValueError(message)
    return (numbers[0], numbers[1], numbers[2])


def check_yaw(what: str, value: object) -> float:
    """Validate a yaw angle in rad within one turn either way."""
    return check_number(
        what,
        value,
        low=-YAW_LIMIT_RAD,
        high=YAW_LIMIT_RAD,
        unit="rad",
        range_text="[-2π, 2π]",
    )


def check_duration(what: str, value: object) -> float:
    """Validate a duration in (0, 86400] s."""
    return check_number(what, value, low=0.0, high=DURATION_LIMIT_S, unit="s", low_open=True)
