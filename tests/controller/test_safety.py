"""The fault set and the command table, alone."""

from __future__ import annotations

from typing import Any

from gcs.bus.messages import REQUEST_TYPES
from gcs.controller.commands import COMMANDS
from gcs.controller.safety import FaultSet


class _Recorder:
    def __init__(self) -> None:
        self.events: list[tuple[str, str, dict[str, Any]]] = []
        self.changes = 0

    def emit(self, kind: str, name: str, **fields: Any) -> None:
        self.events.append((kind, name, fields))

    def changed(self) -> None:
        self.changes += 1


def test_a_fault_is_raised_listed_once_and_cleared_with_its_event() -> None:
    r = _Recorder()
    faults = FaultSet(emit=r.emit, changed=r.changed)
    assert not faults and "guard" not in faults
    faults.raise_fault("guard", "non-finite command", data={"k": 1})
    faults.raise_fault("link_lost", "never heard")
    faults.raise_fault("guard", "again")  # still one entry, but a second event
    assert faults.active() == ["guard", "link_lost"] and len(faults) == 2
    assert [(k, n, f["detail"]) for k, n, f in r.events] == [
        ("fault", "guard", "non-finite command"),
        ("fault", "link_lost", "never heard"),
        ("fault", "guard", "again"),
    ]
    assert r.events[0][2]["ok"] is False and r.events[0][2]["data"] == {"k": 1}
    assert r.changes == 3
    assert faults.clear("link_lost", event="link_back", detail="heartbeats resumed")
    assert r.events[-1] == ("info", "link_back", {"detail": "heartbeats resumed"})
    assert not faults.clear("link_lost", event="link_back")  # not active: no event
    assert faults.clear("guard")  # a silent clear
    assert len(r.events) == 4 and r.changes == 5 and faults.active() == []


def test_the_active_list_is_a_copy() -> None:
    r = _Recorder()
    faults = FaultSet(emit=r.emit, changed=r.changed)
    faults.raise_fault("guard", "x")
    faults.active().append("bogus")
    assert list(faults) == ["guard"] and repr(faults) == "['guard']"


def test_every_bus_command_has_its_entry_with_the_bus_request_type() -> None:
    assert set(COMMANDS) == set(REQUEST_TYPES)
    for name, command in COMMANDS.items():
        assert command.request is REQUEST_TYPES[name], name
    prepared = {name for name, c in COMMANDS.items() if c.prepare is not None}
    assert prepared == {"trajectory", "controller", "plant_options"}
