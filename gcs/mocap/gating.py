"""Outlier gating and the hand-over slot between a mocap source's thread and the loop.

The gate trusts one source, in order, at plausible speeds. What it refuses it counts, and
what looks like an attack or a broken bridge it also raises as an alarm (the controller
turns each into a fault and an event):

- ``mocap_source``: a pose from a bridge id other than the configured one (or, with none
  configured, the first one seen); it is refused.
- ``mocap_step``: a pose further from the last accepted one (or from the prediction, while
  reacquiring) than the gate allows.
- ``mocap_rejects``: a burst of refusals (:attr:`GateConfig.burst_count` within
  :attr:`GateConfig.burst_window_s`).

Each alarm is raised once, and again only after its cause has cleared (an accepted pose,
or a quiet window).
"""

from __future__ import annotations

import collections
import dataclasses
import math
import threading
import time
from typing import Any

from gcs.core._validate import check_range

__all__ = ["Alarm", "GateConfig", "PoseGate", "PoseSlot"]

Pose6 = tuple[float, float, float, float, float, float]


@dataclasses.dataclass(frozen=True, kw_only=True)
class GateConfig:
    """What a plausible pose is (not in the paper; chosen for a lab-sized flight volume).

    Attributes:
        max_jump_m: Largest position change from the last accepted pose, m.
        max_speed: Largest speed implied by two poses' source stamps, m/s.
        reacquire_s: After this long without an accepted pose, the gate reacquires:
            it accepts again only after ``reacquire_fixes`` poses in a row agree, s.
        reacquire_fixes: N, consecutive poses that must agree with each other (each within
            ``max_jump_m`` of the one before, at a plausible speed) and with the prediction
            from the last accepted pose, to (re)acquire. The first acquisition needs N too.
        drift_speed: How fast the vehicle may have drifted while unseen, m/s: a
            reacquiring pose must lie within ``max_jump_m + drift_speed × min(gap,
            drift_s)`` of the prediction (the last accepted pose moved on at its last
            velocity for at most ``drift_s``).
        drift_s: The longest drift counted, s (so the bound stops growing: 0.8 m).
        forget_s: After this long unseen the prediction is dropped and N agreeing fixes
            suffice, s: by then the mocap failsafe has landed the vehicle, which may have
            been carried anywhere since.
        future_s: Tolerance for a stamp ahead of the receiver's wall clock, s (clock
            offset between the bridge's and the controller's machines, plus jitter): a
            pose stamped further ahead is refused, so it can never hold back the live
            source's later stamps.
        source: The bridge id to trust (the ``source`` of each pose); None: the first one
            seen.
        burst_count: Refusals within ``burst_window_s`` that raise ``mocap_rejects``.
        burst_window_s: The window of ``burst_count``, s.
    """

    max_jump_m: float = 0.3
    max_speed: float = 10.0
    reacquire_s: float = 0.5
    reacquire_fixes: int = 3
    drift_speed: float = 0.25
    drift_s: float = 2.0
    forget_s: float = 15.0
    future_s: float = 0.1
    source: str | None = None
    burst_count: int = 10
    burst_window_s: float = 1.0

    def __post_init__(self) -> None:
        check_range("mocap gate", "max_jump_m", self.max_jump_m, lo=0.001, hi=100.0, unit="m")
        check_range("mocap gate", "max_speed", self.max_speed, lo=0.1, hi=1000.0, unit="m/s")
        check_range("mocap gate", "reacquire_s", self.reacquire_s, lo=0.01, hi=60.0, unit="s")
        check_range("mocap gate", "drift_speed", self.drift_speed, lo=0.0, hi=100.0, unit="m/s")
        check_range("mocap gate", "future_s", self.future_s, lo=0.0, hi=10.0, unit="s")
        check_range("mocap gate", "drift_s", self.drift_s, lo=0.0, hi=60.0, unit="s")
        check_range("mocap gate", "forget_s", self.forget_s, lo=0.1, hi=3600.0, unit="s")
        check_range("mocap gate", "burst_window_s", self.burst_window_s, lo=0.01, hi=60.0, unit="s")
        for name, lo, hi in (("reacquire_fixes", 1, 100), ("burst_count", 1, 10_000)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                raise ValueError(
                    f"mocap gate: {name} must be an integer in [{lo}, {hi}], got {value!r}"
                )
        if self.source is not None and not 1 <= len(self.source) <= 128:
            raise ValueError("mocap gate: source must be 1 to 128 characters")


@dataclasses.dataclass(frozen=True)
class Alarm:
    """Something the controller raises as a fault and an event.

    Attributes:
        name: ``mocap_source``, ``mocap_step`` or ``mocap_rejects``.
        detail: One line for a person.
        data: Machine-readable details.
    """

    name: str
    detail: str
    data: dict[str, Any] = dataclasses.field(default_factory=dict)


_REFUSALS = ("nonfinite", "future", "source", "out_of_order", "jump", "speed")


class PoseGate:
    """Refuses implausible poses and counts why (pure: the caller passes every time).

    Args:
        config: The thresholds.
    """

    def __init__(self, config: GateConfig | None = None) -> None:
        self.config = config or GateConfig()
        self.counts = dict.fromkeys(("accepted", "acquiring", *_REFUSALS), 0)
        self.alarms: collections.deque[Alarm] = collections.deque(maxlen=64)
        self._source = self.config.source
        self._locked = self.config.source is not None  # else: on the first accepted pose
        self._candidate_source: str | None = None
        self._foreign: set[str | None] = set()
        self._last: Pose6 | None = None
        self._last_stamp = -math.inf
        self._last_arrival = -math.inf
        self._velocity = (0.0, 0.0, 0.0)
        self._candidates: list[tuple[Pose6, float]] = []
        self._refused_at: collections.deque[float] = collections.deque()
        self._step_alarmed = False
        self._burst_alarmed = False

    def check(
        self,
        pose: Pose6,
        stamp_s: float,
        arrival_s: float,
        *,
        source: str | None = None,
        wall_s: float | None = None,
    ) -> str | None:
        """None when ``pose`` is accepted, else the counter it went under.

        Args:
            pose: x, y, z (m), φ, θ, ψ (rad).
            stamp_s: The source's stamp, s.
            arrival_s: When it arrived (monotonic), s.
            source: The bridge id it came from (None: the bridge sent none).
            wall_s: The receiver's wall clock at arrival, s, when ``stamp_s`` is a wall
                clock too (a Zenoh bridge): enables the future-stamp check.
        """
        reason = self._reason(pose, stamp_s, arrival_s, source, wall_s)
        if reason is None:
            if self._last is not None and stamp_s > self._last_stamp:
                dt = stamp_s - self._last_stamp
                v = [(pose[i] - self._last[i]) / dt for i in range(3)]
                speed = math.hypot(*v)
                scale = 1.0 if speed <= self.config.max_speed else self.config.max_speed / speed
                self._velocity = (v[0] * scale, v[1] * scale, v[2] * scale)
            self._last, self._last_stamp, self._last_arrival = pose, stamp_s, arrival_s
            if not self._locked:
                self._source, self._locked = source, True
            self._step_alarmed = False
            self.counts["accepted"] += 1
            return None
        self.counts[reason] += 1
        if reason != "acquiring":
            self._refused(arrival_s)
        return reason

    def _refused(self, arrival_s: float) -> None:
        window = self.config.burst_window_s
        times = self._refused_at
        times.append(arrival_s)
        while times and arrival_s - times[0] > window:
            times.popleft()
        if len(times) >= self.config.burst_count and not self._burst_alarmed:
            self._burst_alarmed = True
            self.alarms.append(
                Alarm(
                    "mocap_rejects",
                    f"mocap: {len(times)} poses refused within {window:g} s",
                    {"refused": len(times), "counts": dict(self.counts)},
                )
            )
        elif len(times) <= 1:
            self._burst_alarmed = False  # a quiet window re-arms it

    def _step(self, distance: float, limit: float) -> str:
        if not self._step_alarmed:
            self._step_alarmed = True
            self.alarms.append(
                Alarm(
                    "mocap_step",
                    f"mocap: a pose {distance:.2f} m from where the vehicle should be "
                    f"(at most {limit:.2f} m)",
                    {"distance_m": distance, "limit_m": limit},
                )
            )
        return "jump"

    def _reason(
        self,
        pose: Pose6,
        stamp_s: float,
        arrival_s: float,
        source: str | None,
        wall_s: float | None,
    ) -> str | None:
        c = self.config
        if not all(math.isfinite(v) for v in pose) or not math.isfinite(stamp_s):
            return "nonfinite"
        if wall_s is not None and stamp_s - wall_s > c.future_s:
            return "future"
        if self._locked or self._candidates:
            expected = self._source if self._locked else self._candidate_source
            if source != expected:
                if source not in self._foreign:
                    self._foreign.add(source)
                    self.alarms.append(
                        Alarm(
                            "mocap_source",
                            f"mocap: poses from bridge {source!r}, not {expected!r}: refused",
                            {"source": source, "expected": expected},
                        )
                    )
                return "source"
        last = self._last
        gap = arrival_s - self._last_arrival
        if last is not None and gap <= c.reacquire_s:
            if stamp_s <= self._last_stamp:
                return "out_of_order"
            jump = math.dist(pose[0:3], last[0:3])
            if jump > c.max_jump_m:
                return self._step(jump, c.max_jump_m)
            if jump / (stamp_s - self._last_stamp) > c.max_speed and jump > 0.01:
                return "speed"  # a centimetre of noise over a short stamp gap is not a speed
            return None
        return self._acquire(pose, stamp_s, gap, source)

    def _acquire(self, pose: Pose6, stamp_s: float, gap: float, source: str | None) -> str | None:
        """Collects consecutive agreeing fixes after a gap (or before the first one)."""
        c = self.config
        cands = self._candidates
        if cands:
            prev, prev_stamp = cands[-1]
            if stamp_s <= prev_stamp:
                return "out_of_order"
            hop = math.dist(pose[0:3], prev[0:3])
            if hop > c.max_jump_m or (hop > 0.01 and hop / (stamp_s - prev_stamp) > c.max_speed):
                cands.clear()  # they disagree: start again from this one
        last = self._last
        if last is not None and gap <= c.forget_s:
            dt = min(max(stamp_s - self._last_stamp, 0.0), c.drift_s)
            predicted = [last[i] + self._velocity[i] * dt for i in range(3)]
            miss = math.dist(pose[0:3], predicted)
            limit = c.max_jump_m + c.drift_speed * dt
            if miss > limit:
                cands.clear()
                return self._step(miss, limit)
        if not cands:
            self._candidate_source = source
        cands.append((pose, stamp_s))
        if len(cands) < c.reacquire_fixes:
            return "acquiring"
        cands.clear()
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

    def put(
        self,
        pose: Pose6,
        stamp_s: float,
        arrival_ns: int | None = None,
        *,
        source: str | None = None,
        wall_s: float | None = None,
    ) -> str | None:
        """Offers a pose (source stamp ``stamp_s``, s); returns why it was refused, or None.

        ``source`` and ``wall_s`` are as in :meth:`PoseGate.check`.
        """
        arrival = time.monotonic_ns() if arrival_ns is None else arrival_ns
        with self._lock:
            reason = self.gate.check(pose, stamp_s, arrival / 1e9, source=source, wall_s=wall_s)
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

    def alarms(self) -> list[Alarm]:
        """The gate's alarms since the last call (the loop raises each as a fault)."""
        with self._lock:
            out = list(self.gate.alarms)
            self.gate.alarms.clear()
        return out
