"""Which flight command fits which flight state: the UI enables its buttons from this table.

The controller's state machine decides (:mod:`gcs.controller.flight`); this copy only keeps
buttons that cannot succeed from being pressed, and a test holds it to the real machine.
"""

from __future__ import annotations

from typing import Final

__all__ = ["ALLOWED_IN", "allowed"]

ALLOWED_IN: Final[dict[str, frozenset[str]]] = {
    "arm": frozenset({"DISARMED"}),
    "disarm": frozenset({"ARMED", "ESTOP"}),
    "takeoff": frozenset({"ARMED"}),
    "start": frozenset({"HOVER"}),
    "resume": frozenset({"HOVER"}),
    "hold": frozenset({"TAKEOFF", "HOVER", "TRACKING", "LANDING"}),
    "land": frozenset({"TAKEOFF", "HOVER", "TRACKING"}),
    "reset": frozenset({"DISARMED", "ESTOP"}),
    "plant": frozenset({"DISARMED"}),
    "estop": frozenset({"DISARMED", "ARMED", "TAKEOFF", "HOVER", "TRACKING", "LANDING", "ESTOP"}),
}
"""Flight states in which each command can be accepted."""


def allowed(command: str, state: str | None) -> bool:
    """Whether ``command`` may succeed in ``state`` (estop: always)."""
    if command == "estop":
        return True
    return state is not None and state in ALLOWED_IN.get(command, frozenset())
