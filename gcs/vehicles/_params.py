"""Parameter sync as a pure state machine: read each required parameter, set it when it is
wrong, and count it confirmed only when a PARAM_VALUE says so.

Each requirement is ``unknown`` (read it: PARAM_REQUEST_READ, again every retry period
until an answer), ``setting`` (a PARAM_SET is out; its PARAM_VALUE will tell) or ``ok``. A
confirmed parameter that changes under us (someone set it back) goes back to ``unknown``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Literal

from gcs.vehicles._events import LinkEvent
from gcs.vehicles._mav import ParamRequirement

__all__ = ["PARAM_RETRY_S", "ParamRead", "ParamSet", "ParamSync"]

PARAM_RETRY_S = 1.0


@dataclasses.dataclass(frozen=True)
class ParamRead:
    """Send PARAM_REQUEST_READ for ``name``."""

    name: str


@dataclasses.dataclass(frozen=True)
class ParamSet:
    """Send PARAM_SET ``name`` = ``value`` of MAV_PARAM_TYPE ``param_type``."""

    name: str
    value: float
    param_type: int


class ParamSync:
    """Brings the vehicle's parameters to what the controller needs.

    Args:
        requirements: The parameters and what they must hold.
        retry_s: Time between reads (or sets) of a parameter that did not answer, s.
    """

    def __init__(
        self, requirements: tuple[ParamRequirement, ...], *, retry_s: float = PARAM_RETRY_S
    ) -> None:
        self.requirements = requirements
        self.retry_ns = int(retry_s * 1e9)
        self.state: dict[str, Literal["unknown", "setting", "ok"]] = {
            r.name: "unknown" for r in requirements
        }
        self._next_ns = 0

    def ok(self) -> bool:
        """Whether every requirement is confirmed."""
        return all(s == "ok" for s in self.state.values())

    def missing(self) -> list[ParamRequirement]:
        """The requirements not confirmed yet."""
        return [r for r in self.requirements if self.state[r.name] != "ok"]

    def step(
        self, now_ns: int, heard: Mapping[str, tuple[float, int]]
    ) -> tuple[list[ParamRead | ParamSet], list[LinkEvent]]:
        """Advances to ``now_ns`` with the PARAM_VALUEs heard so far (name → (value, type)).

        Returns:
            What to send now, and the events (``param_ok``, ``param_set``).
        """
        due = now_ns >= self._next_ns
        sends: list[ParamRead | ParamSet] = []
        events: list[LinkEvent] = []
        for req in self.requirements:
            state = self.state[req.name]
            got = heard.get(req.name)
            if got is None:
                if due:
                    sends.append(ParamRead(req.name))
                continue
            value, ptype = got
            if req.satisfied(value):
                if state != "ok":
                    self.state[req.name] = "ok"
                    events.append(
                        LinkEvent("info", "param_ok", f"{req.name} = {value:g} confirmed")
                    )
                continue
            if state == "setting" and not due:
                continue  # a PARAM_SET is on its way; its PARAM_VALUE will tell
            wanted = req.wanted(value)
            self.state[req.name] = "setting"
            events.append(
                LinkEvent("info", "param_set", f"{req.name}: {value:g} -> {wanted:g} ({req.why})")
            )
            sends.append(ParamSet(req.name, wanted, ptype))
        if due:
            self._next_ns = now_ns + self.retry_ns
        return sends, events
