"""Outlier gating and the hand-over slot between a mocap source's thread and the loop."""

from __future__ import annotations

import dataclasses
import math
import threading
import time

from gcs.core._validate import check_range

__all__ = ["GateConfig", "PoseGate", "PoseSlot"]

Pose6 = tuple[float, float, float, float, float, float]


@dataclasses.dataclass(frozen=True, kw_only=True)
class GateConfig:
    """What a plausible pose is (not in the paper; chosen for a lab-sized flight volume).

    Attributes:
        max_jump_m: Largest position change from the last accepted pose, m.
        max_speed: Largest speed implied by two poses' source stamps, m/s.
        reacquire_s: After this long without an accepted pose, the next finite pose is
            taken whatever its distance (the vehicle may have moved while unseen), s.
    """

    max_jump_m: float = 0.3
    max_speed: float = 10.0
    reacquire_s: float = 0.5

    def __post_init__(self) -> None:
        check_range("mocap gate", "max_jump_m", self.max_jump_m, lo=0.001, hi=100.0, unit="m")
        check_range("mocap gate", "max_speed", self.max_speed, lo=0.1, hi=1000.0, unit="m/s")
        check_range("mocap gate", "reacquire_s", self.reacquire_s, lo=0.01, hi=60.0, unit="s")


class PoseGate:
    """Refuses implausible poses and counts why (pure: the caller passes every time).

    Args:
        config: The thresholds.
    """

    def __init__(self, config: GateConfig | None = None) -> None:
        self.config = config or GateConfig()
        self.counts = {"accepted": 0, "nonfinite": 0, "out_of_order": 0, "jump": 0, "speed": 0}
        self._last: Pose6 | None = None
        self._last_stamp = -math.inf
        self._last_arrival = -math.inf

    def check(self, pose: Pose6, stamp_s: float, arrival_s: float) -> str | None:
        """None when ``pose`` (source time ``stamp_s``, arrival ``arrival_s``, s) is
        accepted, else the counter it was refused under."""
        reason = self._reason(pose, stamp_s, arrival_s)
        if reason is None:
            self._last, self._last_stamp, self._last_arrival = pose, stamp_s, arrival_s
            self.counts["accepted"] += 1
        else:
            self.counts[reason] += 1
        return reason

    def _reason(self, pose: Pose6, stamp_s: float, arrival_s: float) -> str | None:
        if not all(math.isfinite(v) for v in pose) or not math.isfinite(stamp_s):
            return "nonfinite"
        last = self._last
        if last is None or arrival_s - self._last_arrival > self.config.reacquire_s:
            return None
        if stamp_s <= self._last_stamp:
            return "out_of_order"
        jump = math.dist(pose[0:3], last[0:3])
        if jump > self.config.max_jump_m:
            return "jump"
        if jump / (stamp_s - self._last_stamp) > self.config.max_speed and jump > 0.01:
            return "speed"  # a centimetre of noise over a short stamp gap is not a speed
        return None


class PoseSlot:
    """The newest accepted pose, handed from a source's thread to the loop (lock-protected,
    never blocks for longer than a copy)."""

    def __init__(self, gate: PoseGate | None = None) -> None:
        self.gate = gate or PoseGate()
        self._lock = threading.Lock()
        self._pose: Pose6 | None = None
        self._stamp = 0.0
        self._arrival_ns: int | None = None
        self._fresh = False

    def put(self, pose: Pose6, stamp_s: float, arrival_ns: int | None = None) -> str | None:
        """Offers a pose (source stamp ``stamp_s``, s); returns why it was refused, or None."""
        arrival = time.monotonic_ns() if arrival_ns is None else arrival_ns
        with self._lock:
            reason = self.gate.check(pose, stamp_s, arrival / 1e9)
            if reason is None:
                self._pose, self._stamp, self._arrival_ns = pose, stamp_s, arrival
                self._fresh = True
        return reason

    def take(self) -> tuple[Pose6 | None, bool, float]:
        """The newest pose, whether it is new since the last take, and its source stamp."""
        with self._lock:
            fresh, self._fresh = self._fresh, False
            return self._pose, fresh, self._stamp

    def age_s(self, now_ns: int | None = None) -> float | None:
        """Seconds since the last accepted pose arrived (None: none yet)."""
        with self._lock:
            arrival = self._arrival_ns
        if arrival is None:
            return None
        return ((time.monotonic_ns() if now_ns is None else now_ns) - arrival) / 1e9

    def counts(self) -> dict[str, int]:
        """The gate's counters."""
        with self._lock:
            return dict(self.gate.counts)
