"""A flight log's ticks as :class:`gcs.core.identify.FlightData`."""

from __future__ import annotations

from pathlib import Path
from typing import Final

import numpy as np

from gcs.core.identify import MIN_TICKS, FlightData
from gcs.core.params import VehicleParams
from gcs.logs import read_log

__all__ = ["flight_data_from_log"]

AIRBORNE: Final = ("HOVER", "TRACKING")
"""Flight states whose ticks are fitted: the vehicle flies under the law."""


def flight_data_from_log(path: Path | str) -> tuple[FlightData, str | None]:
    """The longest run of consecutive airborne ticks of a flight log, and the reader's
    warning (a truncated file, say) or None.

    Telemetry gives each tick's command and flight state; ``/mocap`` its measured pose
    (the raw sample, not the estimate: the estimator's low-pass would add lag).

    Raises:
        ValueError: One line: not a log, or no stretch of flight long enough to fit.
    """
    log = read_log(path)
    poses = {m.seq: m for m in log.mocap()}
    rows: list[tuple[int, tuple[float, ...], bool, tuple[float, ...]]] = []
    for tel in log.telemetry():
        mocap = poses.get(tel.seq)
        if mocap is None or tel.flight_state.upper() not in AIRBORNE:
            continue
        c = tel.cmd
        rows.append(
            (
                tel.seq,
                (*mocap.pos, *mocap.rpy),
                mocap.valid,
                (c.roll, c.pitch, c.yaw_rate, c.thrust_n, 0.0),
            )
        )
    best: tuple[int, int] = (0, 0)
    start = 0
    for i in range(1, len(rows) + 1):
        if i == len(rows) or rows[i][0] != rows[i - 1][0] + 1:
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = i
    picked = rows[best[0] : best[1]]
    if len(picked) < MIN_TICKS:
        raise ValueError(
            f"{path}: {len(picked)} consecutive airborne ticks (HOVER or TRACKING) with mocap; "
            f"identification needs at least {MIN_TICKS} (fly `gcs sim ident`'s manoeuvre)"
        )
    rate = log.config.get("rate_hz", 120.0)
    rate = float(rate) if isinstance(rate, int | float) and rate > 0 else 120.0
    plant = log.config.get("plant", {})
    weight = plant.get("weight_n") if isinstance(plant, dict) else None
    hover = (
        float(weight)
        if isinstance(weight, int | float) and weight > 0
        else VehicleParams().hover_thrust
    )
    data = FlightData(
        dt=1.0 / rate,
        pose=np.array([r[1] for r in picked], dtype=np.float64),
        valid=np.array([r[2] for r in picked], dtype=bool),
        command=np.array([r[3] for r in picked], dtype=np.float64),
        hover_thrust=hover,
    )
    return data, log.warning
