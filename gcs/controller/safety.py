"""The node's safety monitor: the faults in force, and the checks that raise and clear them.

Threads. Everything here runs on the loop thread, except three calls from Zenoh threads:
:meth:`SafetyMonitor.on_heartbeat` only stamps the time of the operator's last heartbeat,
:meth:`SafetyMonitor.on_peer_token` only records (under a lock) another controller with
this vehicle id, which the loop then turns into the ``duplicate_id`` fault, and
:meth:`SafetyMonitor.duplicate_refusal` only reads whether that fault is active.

A fault is a name in :class:`FaultSet`. Raising one marks the status dirty (it is published
at once) and emits a ``fault`` event; clearing one marks the status dirty and, when the
clearing has news in it, emits an ``info`` event. ``status.faults`` lists the faults active
now, in the order they were raised. The checks each clear their own fault when its cause
clears: a failsafe's when the failsafe ends, ``link_lost`` when heartbeats resume,
``operator_lost`` when the operator is back or tracking starts again, ``loop_degraded`` after
10 healthy seconds, ``duplicate_id`` when the other controller leaves. The rest (``guard``,
``command_error``, a plugin's or a recorder's) stay until the process restarts. A loop
stall is an event only (``loop_stall``): it is over by the time it is seen.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any, Final

from gcs.bus.messages import decode_heartbeat
from gcs.controller.flight import FlightState
from gcs.core.layout import DIAG_GUARD
from gcs.vehicles.failsafe import FAULT_OF

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from gcs.controller.loop import LoopStats
    from gcs.controller.node import ControllerNode

__all__ = ["STALL_TICKS", "FaultSet", "SafetyMonitor", "loop_health"]

Emit = Callable[..., None]
STALL_TICKS: Final = 5  # more deadlines than this missed in a row is a stall (an event)
LOOP_HEALTH_WINDOW_S: Final = 10.0
MIN_RATE_SHARE: Final = 118.0 / 120.0  # of the nominal rate
MAX_OVERRUN_SHARE: Final = 0.005
MAX_JITTER_P99_MS: Final = 2.0


def loop_health(
    *, rate_hz: float, nominal_hz: float, overrun_share: float, jitter_p99_ms: float
) -> str | None:
    """What is wrong with the loop's timing over the last 10 s, in one line (None: nothing).

    Args:
        rate_hz: Measured tick rate, Hz.
        nominal_hz: The rate asked for, Hz.
        overrun_share: Deadlines skipped over deadlines due (0–1).
        jitter_p99_ms: 99th percentile of the period jitter, ms.
    """
    wrong = []
    floor = MIN_RATE_SHARE * nominal_hz
    if rate_hz < floor:
        wrong.append(f"rate {rate_hz:.1f} Hz (< {floor:.0f})")
    if overrun_share > MAX_OVERRUN_SHARE:
        wrong.append(f"overruns {overrun_share:.1%} (> {MAX_OVERRUN_SHARE:.1%})")
    if jitter_p99_ms > MAX_JITTER_P99_MS:
        wrong.append(f"jitter p99 {jitter_p99_ms:.1f} ms (> {MAX_JITTER_P99_MS:g})")
    if not wrong:
        return None
    return f"loop degraded over {LOOP_HEALTH_WINDOW_S:g} s: " + ", ".join(wrong)


class FaultSet:
    """The faults active now, in the order they were raised.

    Args:
        emit: Emits an event: ``emit(kind, name, ok=..., detail=..., data=...)``.
        changed: Called on every change (marks the status dirty).
    """

    def __init__(self, *, emit: Emit, changed: Callable[[], None]) -> None:
        self._emit = emit
        self._changed = changed
        self._active: list[str] = []

    def raise_fault(self, name: str, detail: str, *, data: dict[str, Any] | None = None) -> None:
        """Makes ``name`` active and emits its fault event (on every call: a check that
        must raise once guards with ``in``)."""
        if name not in self._active:
            self._active.append(name)
        self._changed()
        self._emit("fault", name, ok=False, detail=detail, data=data)

    def clear(self, name: str, *, event: str | None = None, detail: str = "") -> bool:
        """Makes ``name`` inactive; returns whether it was active.

        Args:
            name: The fault.
            event: The name of the ``info`` event that says so, or None for none.
            detail: That event's one line.
        """
        if name not in self._active:
            return False
        self._active.remove(name)
        self._changed()
        if event is not None:
            self._emit("info", event, detail=detail)
        return True

    def active(self) -> list[str]:
        """The active faults, oldest first (a copy)."""
        return list(self._active)

    def __contains__(self, name: object) -> bool:
        return name in self._active

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._active))

    def __len__(self) -> int:
        return len(self._active)

    def __repr__(self) -> str:
        return repr(self._active)


class SafetyMonitor:
    """The per-tick checks of one node: failsafes, the vehicle link, the operator, the guard.

    Args:
        node: The node it watches and acts on (its flight, plant and faults).
    """

    def __init__(self, node: ControllerNode) -> None:
        self._node = node
        self._last_heartbeat_ns: int | None = None
        self._tracking_since_ns: int | None = None
        self._last_k: int | None = None
        self._last_tick_ns = 0
        # (monotonic s, overruns, ticks) once a second, LOOP_HEALTH_WINDOW_S back.
        self._loop_samples: collections.deque[tuple[float, int, int]] = collections.deque()
        self._next_health_k = 0
        self._others_lock = threading.Lock()
        self._others: set[str] = set()  # zenoh ids of other live controllers with our id
        self._others_seen = 0  # changes counted on the Zenoh thread, read by the loop
        self._others_done = 0

    # ---- another controller with this vehicle id (tokens arrive on a Zenoh thread) -------
    def on_peer_token(self, zid: str, *, alive: bool) -> None:
        """Another controller with this vehicle id appeared (or left); any thread."""
        with self._others_lock:
            if alive:
                self._others.add(zid)
            else:
                self._others.discard(zid)
            self._others_seen += 1

    def duplicate_refusal(self, name: str) -> str | None:
        """Why command ``name`` is refused while another controller has this id (any
        thread), or None. E-STOP still goes: whichever vehicle hears it should stop."""
        if name == "estop" or "duplicate_id" not in self._node.faults:
            return None
        return (
            f"{name}: refused: another controller with vehicle id {self._node.vehicle} is live "
            "(duplicate_id); stop one of them (estop is still accepted)"
        )

    # ---- the operator (heartbeats arrive on a Zenoh thread) ------------------------------
    def on_heartbeat(self, payload: Any) -> None:
        """Stamps an operator heartbeat (any thread); a malformed one is not a heartbeat."""
        try:
            decode_heartbeat(payload)
        except ValueError:
            return
        self._last_heartbeat_ns = time.monotonic_ns()

    def operator_age(self) -> float | None:
        """Seconds since the last operator heartbeat (None: never one)."""
        last = self._last_heartbeat_ns
        return None if last is None else (time.monotonic_ns() - last) / 1e9

    # ---- per tick ------------------------------------------------------------------------
    def check(self, t: float) -> None:
        """The checks before the law runs: the operator, then the failsafes."""
        self._check_operator(t)
        self._check_failsafes(t)
        if self._others_seen != self._others_done:
            self._check_duplicate()

    def tick_started(self, k: int, now_ns: int) -> None:
        """At the start of tick ``k`` (monotonic ``now_ns``): a stall of more than
        :data:`STALL_TICKS` missed deadlines is an event that gives its length."""
        last_k, last_ns = self._last_k, self._last_tick_ns
        self._last_k, self._last_tick_ns = k, now_ns
        if last_k is None or k <= last_k:
            self._next_health_k = 0
            return  # the first tick of a run (each run counts k from 0)
        missed = k - last_k - 1
        if missed > STALL_TICKS:
            node = self._node
            stalled_s = (now_ns - last_ns) / 1e9
            node.event(
                "fault",
                "loop_stall",
                ok=False,
                detail=f"the loop stalled for {stalled_s:.2f} s ({missed} ticks missed)",
                data={"stall_s": stalled_s, "missed_ticks": missed},
            )
        if k >= self._next_health_k and self._node.config.clock == "real":
            rate = self._node.config.rate_hz
            self._next_health_k = k + max(1, round(rate))  # once a second
            self.check_loop(self._node.loop.stats(), now_ns / 1e9)

    def check_loop(self, stats: LoopStats, now_s: float) -> None:
        """Raises ``loop_degraded`` while the last 10 s break :func:`loop_health`, and
        clears it when they no longer do (called once a second on the real clock)."""
        samples = self._loop_samples
        samples.append((now_s, stats.overruns, stats.ticks))
        if samples[-1][2] < samples[0][2]:  # a new run: its counts start again
            samples.clear()
            samples.append((now_s, stats.overruns, stats.ticks))
        while len(samples) > 1 and samples[1][0] <= now_s - LOOP_HEALTH_WINDOW_S:
            samples.popleft()
        t0, overruns0, ticks0 = samples[0]
        if now_s - t0 < LOOP_HEALTH_WINDOW_S - 0.5:
            return  # not 10 s of this run yet: the first seconds include warm-up
        missed, ran = stats.overruns - overruns0, stats.ticks - ticks0
        jitter = stats.period_jitter_ms.p99
        wrong = loop_health(
            rate_hz=stats.rate_hz if stats.rate_hz == stats.rate_hz else 0.0,
            nominal_hz=self._node.config.rate_hz,
            overrun_share=missed / max(1, missed + ran),
            jitter_p99_ms=jitter if jitter == jitter else 0.0,
        )
        faults = self._node.faults
        if wrong is not None and "loop_degraded" not in faults:
            faults.raise_fault("loop_degraded", wrong, data={"overruns": missed, "ticks": ran})
        elif wrong is None:
            faults.clear("loop_degraded", event="loop_recovered", detail="loop timing normal")

    def _check_duplicate(self) -> None:
        with self._others_lock:
            others = sorted(self._others)
            self._others_done = self._others_seen
        faults = self._node.faults
        if others and "duplicate_id" not in faults:
            faults.raise_fault(
                "duplicate_id",
                f"another controller with vehicle id {self._node.vehicle} is live (zenoh id "
                f"{others[0][:8]}); commands other than estop are refused until one stops",
                data={"zids": others},
            )
        elif not others:
            faults.clear("duplicate_id", event="duplicate_resolved", detail="the other left")

    def check_command(self, diag: npt.NDArray[np.float64]) -> None:
        """After the law ran: a non-finite command the kernel replaced is a fault (once)."""
        faults = self._node.faults
        if diag[DIAG_GUARD] > 0.5 and "guard" not in faults:
            faults.raise_fault("guard", "non-finite command replaced by level hover thrust")

    def state_entered(self, state: FlightState) -> None:
        """A new flight state: tracking again means the operator loss is over."""
        if state == FlightState.TRACKING:
            self._node.faults.clear("operator_lost")

    def link_fault(self, name: str, detail: str, data: dict[str, Any]) -> None:
        """A fault the vehicle link reported; some change the flight to match the vehicle."""
        node = self._node
        node.faults.raise_fault(name, detail, data=data)
        before = state = node.flight.state
        if name in ("arm_failed", "mode_failed") and state == FlightState.ARMED:
            node.flight.disarm(node.t)
        elif name == "vehicle_disarmed" and state == FlightState.LANDING:
            node.flight.touched_down = True  # it landed and disarmed itself (PX4)
            node.flight.disarm(node.t)
        elif name == "vehicle_disarmed" and state != FlightState.DISARMED:
            node.flight.estop(node.t)  # the motors are off whatever we ask: say so
        elif name == "vehicle_mode" and state in (FlightState.HOVER, FlightState.TRACKING):
            node.flight.land(node.t)  # its own failsafe flies now; if it hands back, land
        elif name == "battery_critical" and state in (
            FlightState.TAKEOFF,
            FlightState.HOVER,
            FlightState.TRACKING,
        ):
            node.flight.land(node.t)  # the pack is nearly empty: down while it can
        if node.flight.state != before:
            node.state_event(before)

    def _check_failsafes(self, t: float) -> None:
        """Mocap stale or lost, link lost, geofence: each enters its failsafe state once."""
        node = self._node
        hw = node.hardware
        lo, hi = node.flight.fence_lo, node.flight.fence_hi  # z above the recorded ground
        margin = node.config.failsafe.fence_margin_m
        est = node.estimate
        outside = False
        for i in range(3):  # plain floats: numpy's reductions cost ~50 µs a tick here
            if not lo[i] - margin <= est[i] <= hi[i] + margin:
                outside = True
        link_ok = None if hw is None else hw.link.link_ok()
        if hw is not None:
            self._watch_link(link_ok)
        before_fs = node.failsafes.state
        new, action = node.failsafes.update(
            t,
            airborne=node.flight.motors_on,
            mocap_age_s=node.mocap_age(),
            link_ok=link_ok,
            outside_fence=outside,
            stale_s=None if hw is None else hw.stale_after_s(node.config.failsafe.mocap_hold_s),
        )
        if new is not None:
            node.mark_status_dirty()
            fault = FAULT_OF.get(new)
            old_fault = FAULT_OF.get(before_fs)
            if old_fault is not None and old_fault != fault:
                node.faults.clear(old_fault)  # its failsafe ended
            if fault is not None:
                data: dict[str, Any] = {"failsafe": new.value, "mocap_age_s": node.mocap_age()}
                if hw is not None:
                    data["counts"] = hw.counts()
                node.faults.raise_fault(fault, f"failsafe {new.value}", data=data)
            else:
                node.event(
                    "info",
                    "failsafe_cleared",
                    detail=f"{before_fs.value} ended",
                    data={"failsafe": new.value, "from": before_fs.value},
                )
        if action is None:
            return
        before = state = node.flight.state
        if action == "hold" and state in (FlightState.TAKEOFF, FlightState.TRACKING):
            node.flight.hold(t)
        elif action == "land" and state in (
            FlightState.TAKEOFF,
            FlightState.HOVER,
            FlightState.TRACKING,
        ):
            node.flight.land(t)
        elif action == "off":
            node.faults.raise_fault("mocap_lost", "blind descent timed out: motors off")
            node.flight.estop(t)
            if hw is not None:
                hw.link.request_disarm(force=True)
        if node.flight.state != before:
            node.state_event(before)

    def _watch_link(self, link_ok: bool | None) -> None:
        """The link_lost fault also shows on the ground (the failsafe acts in the air)."""
        node = self._node
        faults = node.faults
        if link_ok is False and "link_lost" not in faults and node.hardware is not None:
            link = node.hardware.link
            age = link.heartbeat_age_s()
            if age is None and node.k * node.dt <= link.config.heartbeat_timeout_s + 1.5:
                return  # just opened: the first heartbeat may be a second away
            seen = "never heard" if age is None else f"last heartbeat {age:.1f} s ago"
            faults.raise_fault("link_lost", f"the vehicle stopped talking ({seen})")
        elif link_ok:
            faults.clear("link_lost", event="link_back", detail="vehicle heartbeats resumed")

    def _check_operator(self, t: float) -> None:
        node = self._node
        timeout = node.config.operator_timeout_s
        if timeout <= 0.0 or node.config.clock == "sim":
            return  # heartbeats are wall-clock; a sim-clock flight has no operator to lose
        if node.flight.state != FlightState.TRACKING:
            self._tracking_since_ns = None
            return
        now = time.monotonic_ns()
        if self._tracking_since_ns is None:
            self._tracking_since_ns = now
        last = self._last_heartbeat_ns
        # Silence counts from the later of the last heartbeat and the start of tracking.
        since = self._tracking_since_ns if last is None else max(last, self._tracking_since_ns)
        faults = node.faults
        if (now - since) / 1e9 <= timeout:
            # Heartbeats are back (action "none" kept it tracking).
            faults.clear(
                "operator_lost", event="operator_back", detail="operator heartbeats resumed"
            )
            return
        if "operator_lost" in faults:
            return  # raised once, on the edge
        faults.raise_fault(
            "operator_lost", f"no operator heartbeat for {timeout:g} s while tracking"
        )
        before = node.flight.state
        if node.config.operator_action == "hold":
            node.flight.hold(t)
        elif node.config.operator_action == "land":
            node.flight.land(t)
        if node.flight.state != before:
            node.state_event(before)
