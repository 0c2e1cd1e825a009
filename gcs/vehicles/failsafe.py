"""The controller's failsafes: each a state, an event and an action (pure: no I/O, no clock).

=================  ============================================  =========================
state              when (while airborne)                         what the controller does
=================  ============================================  =========================
``mocap_hold``     no accepted pose for > 3 pose periods,        level attitude at hover
                   never under 50 ms (:func:`stale_after_s`)     thrust; the reference stops
                                                                 only if it lasts twice that
``mocap_descent``  none for > 0.5 s                              level, 0.9·m·g: a slow blind
                                                                 descent (LANDING); motors off
                                                                 after ``descent_timeout_s``
``link_lost``      no vehicle heartbeat for the link timeout     LANDING (the vehicle's own
                                                                 failsafe flies meanwhile)
``fence_hold``     the estimate leaves the fence by the margin   stop at the boundary (HOVER)
``fence_land``     ``fence_hold_s`` after the breach             LANDING
=================  ============================================  =========================

The mocap states override the controller's command (a controller fed a stale estimate
would chase it); the others act through the flight state machine. A failsafe ends when its
cause does: a pose arrives, the heartbeat returns, the vehicle is on the ground.

**Staleness from the stream itself.** A pose is stale after three of the stream's own
measured periods (:class:`PeriodMeter`), never under ``mocap_hold_s`` (50 ms): at 120 Hz
that is 50 ms, at PX4's default 30 Hz 100 ms, where a fixed 50 ms tripped on one message
the machine had delayed to 65 ms. A single late message then never drops a trajectory:
the level hold acts at once, but the reference stops (HOVER) only when no pose came for
twice the threshold, a real loss.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from gcs.core._validate import check_range
from gcs.core.layout import CMD_THRUST

__all__ = [
    "STALE_PERIODS",
    "Action",
    "FailsafeConfig",
    "FailsafeState",
    "Failsafes",
    "PeriodMeter",
    "stale_after_s",
]

FloatArray = npt.NDArray[np.float64]
Action = Literal["hold", "land", "off"]
STALE_PERIODS = 3.0  # a pose this many stream periods old is stale
LOSS_FACTOR = 2.0  # stale for this many thresholds is a real loss: the reference stops


def stale_after_s(period_s: float | None, *, floor_s: float) -> float:
    """The pose age that counts as stale, s: 3 measured periods, never under ``floor_s``.

    Args:
        period_s: The pose stream's measured mean period, s (None: not measured yet).
        floor_s: The least threshold (``mocap_hold_s``, 50 ms by default), s.
    """
    if period_s is None or not math.isfinite(period_s) or period_s <= 0.0:
        return floor_s
    return max(floor_s, STALE_PERIODS * period_s)


class PeriodMeter:
    """The mean period of a stream from its running count of arrivals, over windows of at
    least ``window_s`` (the last one measured is kept while nothing arrives: then the age
    itself says the stream is gone).

    Args:
        window_s: Shortest window, s.
    """

    def __init__(self, *, window_s: float = 1.0) -> None:
        self.window_ns = int(window_s * 1e9)
        self._start: tuple[int, int] | None = None
        self.period_s: float | None = None

    def update(self, now_ns: int, count: int) -> float | None:
        """Takes the running count at ``now_ns``; returns the mean period, s (None: none)."""
        if self._start is None or count < self._start[1]:
            self._start = (now_ns, count)
            return self.period_s
        t0, n0 = self._start
        if now_ns - t0 < self.window_ns:
            return self.period_s
        if count > n0:
            self.period_s = (now_ns - t0) / 1e9 / (count - n0)
        self._start = (now_ns, count)
        return self.period_s


class FailsafeState(enum.StrEnum):
    """Which failsafe is acting (``nominal``: none)."""

    NOMINAL = "nominal"
    MOCAP_HOLD = "mocap_hold"
    MOCAP_DESCENT = "mocap_descent"
    LINK_LOST = "link_lost"
    FENCE_HOLD = "fence_hold"
    FENCE_LAND = "fence_land"


# The fault name each state raises (one line in the status' faults, one event).
FAULT_OF = {
    FailsafeState.MOCAP_HOLD: "mocap_stale",
    FailsafeState.MOCAP_DESCENT: "mocap_lost",
    FailsafeState.LINK_LOST: "link_lost",
    FailsafeState.FENCE_HOLD: "geofence",
    FailsafeState.FENCE_LAND: "geofence",
}


@dataclasses.dataclass(frozen=True, kw_only=True)
class FailsafeConfig:
    """Thresholds of the failsafes (not in the paper; see docs/hardware.md).

    Attributes:
        mocap_hold_s: The least pose age that starts the level hold, s (6 ticks at
            120 Hz); the threshold is 3 measured pose periods when that is longer.
        mocap_descent_s: Mocap age that starts the blind descent, s.
        descent_thrust: Thrust of the blind descent, fraction of m·g.
        descent_timeout_s: Blind descent after which the motors go off, s.
        fence_margin_m: How far outside the fence the estimate must be to breach, m.
        fence_hold_s: Hold at the boundary this long before landing, s.
    """

    mocap_hold_s: float = 0.05
    mocap_descent_s: float = 0.5
    descent_thrust: float = 0.9
    descent_timeout_s: float = 10.0
    fence_margin_m: float = 0.1
    fence_hold_s: float = 2.0

    def __post_init__(self) -> None:
        check_range("failsafe", "mocap_hold_s", self.mocap_hold_s, lo=0.005, hi=10.0, unit="s")
        check_range(
            "failsafe",
            "mocap_descent_s",
            self.mocap_descent_s,
            lo=self.mocap_hold_s,
            hi=60.0,
            unit="s",
        )
        check_range("failsafe", "descent_thrust", self.descent_thrust, lo=0.5, hi=1.0)
        check_range(
            "failsafe", "descent_timeout_s", self.descent_timeout_s, lo=0.5, hi=600.0, unit="s"
        )
        check_range("failsafe", "fence_margin_m", self.fence_margin_m, lo=0.0, hi=10.0, unit="m")
        check_range("failsafe", "fence_hold_s", self.fence_hold_s, lo=0.0, hi=60.0, unit="s")


class Failsafes:
    """The failsafe state of one vehicle.

    Args:
        config: Thresholds.
        weight: m·g, N (hover thrust of the level hold).
    """

    def __init__(self, config: FailsafeConfig | None = None, *, weight: float) -> None:
        self.config = config or FailsafeConfig()
        self.weight = weight
        self.state = FailsafeState.NOMINAL
        self._since = 0.0
        self._loss_told = False

    def _loss(self, age_s: float | None, hold_s: float) -> Action | None:
        """ "hold" once the pose has been missing for a real loss (twice the threshold)."""
        if age_s is not None and age_s >= LOSS_FACTOR * hold_s:
            self._loss_told = True
            return "hold"
        return None

    def update(
        self,
        t: float,
        *,
        airborne: bool,
        mocap_age_s: float | None,
        link_ok: bool | None,
        outside_fence: bool,
        stale_s: float | None = None,
    ) -> tuple[FailsafeState | None, Action | None]:
        """Advances one tick; returns (the new state when it changed, the action to take).

        Args:
            t: Controller time, s.
            airborne: Whether the flight has the motors on.
            mocap_age_s: Age of the last accepted pose, s (None: none ever).
            link_ok: Whether the vehicle link is alive (None: no link, the sim plant).
            outside_fence: Whether the estimate is outside the fence by the margin.
            stale_s: The pose age that is stale, s (:func:`stale_after_s`; None: the
                configured ``mocap_hold_s``).
        """
        c = self.config
        hold_s = c.mocap_hold_s if stale_s is None else min(stale_s, c.mocap_descent_s)
        before = self.state
        if not airborne:
            new = FailsafeState.NOMINAL
        elif link_ok is False:
            new = FailsafeState.LINK_LOST
        elif mocap_age_s is None or mocap_age_s > c.mocap_descent_s:
            new = FailsafeState.MOCAP_DESCENT
        elif mocap_age_s > hold_s:
            # Once descending blind, a pose or two does not make a fix: stay until the
            # mocap is back under the hold threshold.
            new = (
                FailsafeState.MOCAP_DESCENT
                if before == FailsafeState.MOCAP_DESCENT
                else FailsafeState.MOCAP_HOLD
            )
        elif outside_fence and before not in (FailsafeState.FENCE_HOLD, FailsafeState.FENCE_LAND):
            new = FailsafeState.FENCE_HOLD
        elif before in (FailsafeState.FENCE_HOLD, FailsafeState.FENCE_LAND):
            new = before  # a breach ends on the ground
        else:
            new = FailsafeState.NOMINAL
        action: Action | None = None
        if new != before:
            self.state = new
            self._since = t
            actions: dict[FailsafeState, Action] = {
                FailsafeState.MOCAP_DESCENT: "land",
                FailsafeState.LINK_LOST: "land",
                FailsafeState.FENCE_HOLD: "hold",
            }
            action = actions.get(new)
            if new == FailsafeState.MOCAP_HOLD:
                self._loss_told = False
                action = self._loss(mocap_age_s, hold_s)
            return new, action
        if new == FailsafeState.MOCAP_HOLD and not self._loss_told:
            return None, self._loss(mocap_age_s, hold_s)
        if new == FailsafeState.FENCE_HOLD and t - self._since >= c.fence_hold_s:
            self.state = FailsafeState.FENCE_LAND
            self._since = t
            return self.state, "land"
        if new == FailsafeState.MOCAP_DESCENT and t - self._since >= c.descent_timeout_s:
            return None, "off"
        return None, None

    def override(self, command: FloatArray) -> bool:
        """Writes the failsafe's own command over ``command`` (layout CMD) when the state
        calls for one; returns whether it did."""
        if self.state == FailsafeState.MOCAP_HOLD:
            command[:] = 0.0
            command[CMD_THRUST] = self.weight
            return True
        if self.state == FailsafeState.MOCAP_DESCENT:
            command[:] = 0.0
            command[CMD_THRUST] = self.config.descent_thrust * self.weight
            return True
        return False
