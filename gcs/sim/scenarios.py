"""The named scenarios of ``gcs sim`` and the paper comparison of ``gcs sim compare``."""

from __future__ import annotations

import dataclasses
from typing import Any, Final

from gcs.core.trajectories import (
    Circle,
    Fig7Tour,
    Figure8,
    Helix,
    Hover,
    Identification,
    Step,
    Trajectory,
)

__all__ = ["SCENARIO_NAMES", "TrajectoryArgs", "build_trajectory"]

SCENARIO_NAMES: Final = (
    "hover",
    "step",
    "circle",
    "helix",
    "figure8",
    "fig7",
    "ident",
    "waypoints",
)


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrajectoryArgs:
    """The trajectory knobs of ``gcs sim`` (defaults as documented there).

    Attributes:
        duration: Run length, s, or None for the trajectory's own.
        radius: Circle / helix radius, figure-8 size, m.
        period: Time per lap, s.
        height: Hover / centre height, m.
        laps: Laps of a periodic trajectory.
        step: Start offset of the step scenario from the hover point, m.
    """

    duration: float | None = None
    radius: float = 0.5
    period: float = 10.0
    height: float = 1.0
    laps: int = 3
    step: tuple[float, float, float] = (0.5, 0.5, 0.0)


def build_trajectory(name: str, args: TrajectoryArgs) -> Trajectory:
    """The reference of scenario ``name`` (all but ``waypoints``, which reads a file)."""
    centre = (0.0, 0.0, args.height)
    kw: dict[str, Any] = {}
    if name == "hover":
        if args.duration is not None:
            kw["duration"] = args.duration
        return Hover(position=centre, **kw)
    if name == "step":
        if args.duration is not None:
            kw["duration"] = args.duration
        return Step(hover=centre, offset=args.step, **kw)
    if name == "circle":
        return Circle(center=centre, radius=args.radius, period=args.period, laps=args.laps)
    if name == "helix":
        return Helix(center=centre, radius=args.radius, period=args.period, laps=args.laps)
    if name == "figure8":
        return Figure8(center=centre, size=args.radius, period=args.period, laps=args.laps)
    if name == "fig7":
        if args.duration is not None:
            kw["duration"] = args.duration
        return Fig7Tour(height=args.height, **kw)
    if name == "ident":
        return Identification(position=centre)
    raise ValueError(f"scenario must be one of {', '.join(SCENARIO_NAMES)}, got {name!r}")
