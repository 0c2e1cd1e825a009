"""The controller's failsafes: each a state, an event and an action (pure: no I/O, no clock).

=================  ============================================  =========================
state              when (while airborne)                         what the controller does
=================  ============================================  =========================
``mocap_hold``     no accepted mocap pose for > 50 ms            level attitude at hover
                                                                 thrust; the reference stops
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
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Literal

import numpy as np
import numpy.typing as npt

from gcs.core._validate import check_range
from gcs.core.layout import CMD_THRUST

__all__ = ["Action", "FailsafeConfig", "FailsafeState", "Failsafes"]

FloatArray = npt.NDArray[np.float64]
Action = Literal["hold", "land", "off"]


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
        mocap_hold_s: Mocap age that starts the level hold, s (6 ticks at 120 Hz).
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

    def update(
        self,
        t: float,
        *,
        airborne: bool,
        mocap_age_s: float | None,
        link_ok: bool | None,
        outside_fence: bool,
    ) -> tuple[FailsafeState | None, Action | None]:
        """Advances one tick; returns (the new state when it changed, the action to take).

        Args:
            t: Controller time, s.
            airborne: Whether the flight has the motors on.
            mocap_age_s: Age of the last accepted pose, s (None: none ever).
            link_ok: Whether the vehicle link is alive (None: no link, the sim plant).
            outside_fence: Whether the estimate is outside the fence by the margin.
        """
        c = self.config
        before = self.state
        if not airborne:
            new = FailsafeState.NOMINAL
        elif link_ok is False:
            new = FailsafeState.LINK_LOST
        elif mocap_age_s is None or mocap_age_s > c.mocap_descent_s:
            new = FailsafeState.MOCAP_DESCENT
        elif mocap_age_s > c.mocap_hold_s:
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
                FailsafeState.MOCAP_HOLD: "hold",
                FailsafeState.MOCAP_DESCENT: "land",
                FailsafeState.LINK_LOST: "land",
                FailsafeState.FENCE_HOLD: "hold",
            }
            action = actions.get(new)
            return new, action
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
