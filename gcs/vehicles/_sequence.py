"""The command sequence of the link (arm, mode, disarm) as a pure state machine.

Each step is one COMMAND_LONG that waits for its COMMAND_ACK: sent, then resent after
:data:`ACK_TIMEOUT_S` without an ack, at most :data:`ACK_RETRIES` times in all; a refusal
may be temporary (PX4 counts the setpoint stream itself), so it is asked again after the
same wait, within the same budget. Time and acks come in as arguments; what to send and
what to report come out, so every path is a millisecond unit test.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from gcs.vehicles import _mav
from gcs.vehicles._events import LinkEvent

__all__ = ["ACK_RETRIES", "ACK_TIMEOUT_S", "CommandSequence", "CommandStep", "Phase"]

ACK_TIMEOUT_S = 1.0
ACK_RETRIES = 3
Phase = Literal["idle", "arming", "armed", "disarming"]


@dataclasses.dataclass(frozen=True)
class CommandStep:
    """One COMMAND_LONG of a sequence.

    Attributes:
        name: ``mode``, ``arm`` or ``disarm`` (the fault is ``NAME_failed``).
        command: MAV_CMD id.
        params: param1… (the rest are 0).
    """

    name: str
    command: int
    params: tuple[float, ...]


def command_name(command: int) -> str:
    """A MAV_CMD id as a name for events."""
    return {
        _mav.MAV_CMD_COMPONENT_ARM_DISARM: "COMPONENT_ARM_DISARM",
        _mav.MAV_CMD_DO_SET_MODE: "DO_SET_MODE",
        _mav.MAV_CMD_SET_MESSAGE_INTERVAL: "SET_MESSAGE_INTERVAL",
    }.get(command, str(command))


class CommandSequence:
    """Arming (mode, then arm) or disarming, one acknowledged command at a time.

    Args:
        ack_timeout_s: Wait for an ack before resending, s.
        retries: Sends of one step in all, before it fails.
        stream_before_mode_s: Setpoints streamed before the mode is asked for, s (PX4
            refuses OFFBOARD before a second of them).
        mode_name: The mode's name, for the ``vehicle_ready`` event.
    """

    def __init__(
        self,
        *,
        ack_timeout_s: float = ACK_TIMEOUT_S,
        retries: int = ACK_RETRIES,
        stream_before_mode_s: float = 0.0,
        mode_name: str = "the attitude mode",
    ) -> None:
        self.mode_name = mode_name
        self.ack_timeout_ns = int(ack_timeout_s * 1e9)
        self.retries = retries
        self.stream_before_mode_s = stream_before_mode_s
        self.phase: Phase = "idle"
        self._steps: list[CommandStep] = []
        self._pending: CommandStep | None = None
        self._sent_ns = 0
        self._tries = 0
        self._ack: int | None = None
        self.refusal = ""

    def start(self, phase: Phase, steps: list[CommandStep]) -> None:
        """Replaces whatever was running with ``steps`` (``phase``: arming or disarming)."""
        self.phase = phase
        self._steps = list(steps)
        self._pending = None
        self._ack = None
        self.refusal = ""

    def on_ack(self, command: int, result: int) -> None:
        """A COMMAND_ACK arrived (acks of commands not pending are ignored)."""
        if self._pending is not None and command == self._pending.command:
            self._ack = result

    @property
    def busy(self) -> bool:
        """Whether a step is pending or queued."""
        return self._pending is not None or bool(self._steps)

    def step(
        self, now_ns: int, *, streamed_s: float = 0.0
    ) -> tuple[list[CommandStep], list[LinkEvent]]:
        """Advances to ``now_ns``; returns the commands to send now and the events.

        Args:
            now_ns: Monotonic time, ns.
            streamed_s: How long setpoints have streamed without a gap, s.
        """
        sends: list[CommandStep] = []
        events: list[LinkEvent] = []
        if self._pending is None:
            if not self._steps:
                return sends, events
            nxt = self._steps[0]
            if nxt.name == "mode" and streamed_s < self.stream_before_mode_s:
                return sends, events  # PX4 takes OFFBOARD only after a second of setpoints
            self._steps.pop(0)
            self._pending, self._sent_ns, self._tries, self._ack = nxt, now_ns, 1, None
            self.refusal = ""
            sends.append(nxt)
            return sends, events
        pending, result = self._pending, self._ack
        if result is not None and result != _mav.MAV_RESULT_ACCEPTED:
            self.refusal = f"refused ({_mav.RESULT_NAMES.get(result, str(result))})"
            self._ack = None
            if self._tries >= self.retries:
                events.append(self._failed(pending.name, f"{self.refusal}, {self._tries} tries"))
            return sends, events
        if result is None:
            if now_ns - self._sent_ns < self.ack_timeout_ns:
                return sends, events
            if self._tries >= self.retries:
                why = self.refusal or f"no COMMAND_ACK, {self._tries} tries"
                events.append(self._failed(pending.name, why))
                return sends, events
            self._sent_ns, self._tries = now_ns, self._tries + 1
            sends.append(pending)
            return sends, events
        self._pending, self._ack = None, None
        if not self._steps:
            if self.phase == "arming":
                self.phase = "armed"
                events.append(LinkEvent("info", "vehicle_ready", f"armed in {self.mode_name}"))
            elif self.phase == "disarming":
                self.phase = "idle"
                events.append(LinkEvent("info", "vehicle_disarmed", "disarm accepted"))
        return sends, events

    def _failed(self, name: str, why: str) -> LinkEvent:
        failed = self.phase
        self._steps, self._pending, self._ack = [], None, None
        self.phase = "idle"
        return LinkEvent("fault", f"{name}_failed", f"{name}: {why}", {"phase": failed})
