"""The low-battery failsafe as a pure state machine: the pack voltage the vehicle reports
(SYS_STATUS ``voltage_battery``), per cell, against a warning and a critical level.

A level counts only once the voltage has stayed below it for ``hold_s`` (a LiPo sags by
0.1-0.2 V a cell under a climb's thrust and recovers at hover; one low sample is not an
empty pack), and clears once it has stayed above it for as long. Below the warning level:
the fault ``battery_low`` (and arming is refused); below the critical level: the fault
``battery_critical``, on which the controller lands.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from gcs.core._validate import check_range
from gcs.vehicles._events import LinkEvent

__all__ = ["BatteryConfig", "BatteryLevel", "BatteryMonitor"]

BatteryLevel = Literal["unknown", "ok", "low", "critical"]
UNKNOWN_MV = 65535  # SYS_STATUS voltage_battery: UINT16_MAX means not sent


@dataclasses.dataclass(frozen=True, kw_only=True)
class BatteryConfig:
    """The vehicle's pack and its thresholds.

    Attributes:
        cells: Cells in series (the AscTec Hummingbird flies a 3S LiPo).
        warn_v: Warning level, V a cell: below it, ``battery_low``; no arming.
        critical_v: Critical level, V a cell: below it, ``battery_critical``: land.
        hold_s: How long the voltage must stay past a level before it counts, s.
    """

    cells: int = 3
    warn_v: float = 3.5
    critical_v: float = 3.3
    hold_s: float = 2.0

    def __post_init__(self) -> None:
        if isinstance(self.cells, bool) or not isinstance(self.cells, int):
            raise ValueError(f"battery cells must be a whole number in [1, 14], got {self.cells!r}")
        check_range("battery", "cells", self.cells, lo=1, hi=14, unit="")
        check_range("battery", "critical_v", self.critical_v, lo=2.5, hi=4.2, unit="V")
        check_range("battery", "warn_v", self.warn_v, lo=self.critical_v, hi=4.35, unit="V")
        check_range("battery", "hold_s", self.hold_s, lo=0.0, hi=60.0, unit="s")


class BatteryMonitor:
    """The pack's level from the reported voltage.

    Args:
        config: The pack and its thresholds.
    """

    def __init__(self, config: BatteryConfig) -> None:
        self.config = config
        self.level: BatteryLevel = "unknown"
        self.voltage_v: float | None = None
        self._below: dict[str, int | None] = {"low": None, "critical": None}
        self._above: dict[str, int | None] = {"low": None, "critical": None}
        self._raised: set[str] = set()

    @property
    def cell_v(self) -> float | None:
        """The last voltage a cell, V (None: none reported)."""
        return None if self.voltage_v is None else self.voltage_v / self.config.cells

    def update(self, now_ns: int, voltage_mv: int | None) -> list[LinkEvent]:
        """Takes the last reported pack voltage (mV; None or 65535: not reported).

        Returns:
            The faults raised (``battery_low``, ``battery_critical``) and cleared.
        """
        if voltage_mv is None or voltage_mv >= UNKNOWN_MV or voltage_mv <= 0:
            return []
        self.voltage_v = voltage_mv / 1000.0
        cell = self.voltage_v / self.config.cells
        hold_ns = int(self.config.hold_s * 1e9)
        events: list[LinkEvent] = []
        for name, limit in (("low", self.config.warn_v), ("critical", self.config.critical_v)):
            fault = f"battery_{name}"
            if cell < limit:
                self._above[name] = None
                since = self._below[name]
                if since is None:
                    self._below[name] = since = now_ns
                if fault not in self._raised and now_ns - since >= hold_ns:
                    self._raised.add(fault)
                    what = "land" if name == "critical" else "no arming"
                    events.append(
                        LinkEvent(
                            "fault",
                            fault,
                            f"battery {self.voltage_v:.2f} V ({cell:.2f} V a cell) below "
                            f"{limit:.2f} V a cell for {self.config.hold_s:g} s: {what}",
                            {"voltage_v": self.voltage_v, "cell_v": cell, "limit_v": limit},
                        )
                    )
            else:
                self._below[name] = None
                since = self._above[name]
                if since is None:
                    self._above[name] = since = now_ns
                if fault in self._raised and now_ns - since >= hold_ns:
                    self._raised.discard(fault)
                    events.append(
                        LinkEvent("clear", fault, f"battery {cell:.2f} V a cell, above {limit:.2f}")
                    )
        if "battery_critical" in self._raised:
            self.level = "critical"
        elif "battery_low" in self._raised:
            self.level = "low"
        else:
            self.level = "ok"
        return events

    def arm_refusal(self) -> str | None:
        """Why the pack may not be armed, in one line, or None.

        Refused below the warning level now (not after ``hold_s``: nothing sags on the
        ground) and while a battery fault stands.
        """
        cell = self.cell_v
        if cell is None:
            return None
        if cell < self.config.warn_v or self.level in ("low", "critical"):
            return (
                f"arm: battery {self.voltage_v:.2f} V ({cell:.2f} V a cell, "
                f"{self.config.cells} cells) is below the warning level "
                f"{self.config.warn_v:.2f} V a cell; charge or change it"
            )
        return None
