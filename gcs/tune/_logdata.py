"""A flight log's ticks as :class:`gcs.core.identify.FlightData`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Final

import numpy as np

from gcs.core.identify import MIN_TICKS, FlightData
from gcs.core.params import VehicleParams
from gcs.logs import read_log

__all__ = ["airborne_stretch", "flight_data_from_log"]

AIRBORNE: Final = ("HOVER", "TRACKING")
"""Flight states whose ticks are fitted: the vehicle flies under the law."""
MAX_GAP_TICKS: Final = 12
"""Longest run of ticks missing from the log (0.1 s at 120 Hz) bridged inside one stretch
of flight: their command is interpolated and their pose left out of the fit. A recorder
under load drops a few ticks now and then (PX4 SITL: 97 gaps of 1 to 6 ticks in 56 s);
splitting there kept 15 s of a 45 s manoeuvre."""


def airborne_stretch(seqs: Sequence[int], *, max_gap: int = MAX_GAP_TICKS) -> tuple[int, int]:
    """The longest stretch of ``seqs`` (increasing tick numbers) with no more than
    ``max_gap`` ticks missing between neighbours, as (first index, index past the last);
    longest by ticks spanned."""
    best, start = (0, 0), 0
    for i in range(1, len(seqs) + 1):
        if i == len(seqs) or not 0 < seqs[i] - seqs[i - 1] <= max_gap + 1:
            if seqs[i - 1] - seqs[start] >= (seqs[best[1] - 1] - seqs[best[0]] if best[1] else -1):
                best = (start, i)
            start = i
    return best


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
    first, last = airborne_stretch([r[0] for r in rows])
    picked = rows[first:last]
    span = picked[-1][0] - picked[0][0] + 1 if picked else 0
    if span < MIN_TICKS:
        raise ValueError(
            f"{path}: {span} consecutive airborne ticks (HOVER or TRACKING) with mocap; "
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
    seqs = np.array([r[0] for r in picked])
    ticks = np.arange(seqs[0], seqs[-1] + 1)
    at = seqs - seqs[0]
    pose = np.array([r[1] for r in picked], dtype=np.float64)
    command = np.array([r[3] for r in picked], dtype=np.float64)
    throttle = _throttle_sent(log.config, command[:, 3])
    valid = np.zeros(ticks.size, dtype=bool)
    valid[at] = [r[2] for r in picked]
    data = FlightData(
        dt=1.0 / rate,
        pose=np.column_stack([np.interp(ticks, seqs, pose[:, j]) for j in range(6)]),
        valid=valid,
        command=np.column_stack([np.interp(ticks, seqs, command[:, j]) for j in range(5)]),
        hover_thrust=hover,
        throttle=None if throttle is None else np.interp(ticks, seqs, throttle),
        gravity=_gravity(plant),
    )
    return data, log.warning


def _gravity(plant: object) -> float:
    g = plant.get("gravity") if isinstance(plant, dict) else None
    return float(g) if isinstance(g, int | float) and g > 0 else 9.8


def _throttle_sent(config: dict[str, object], thrust_n: np.ndarray) -> np.ndarray | None:
    """The normalised thrust each tick sent over MAVLink: the log's own thrust map applied
    to the commanded u1 as the link applied it (``ThrustMap.to_throttle``: T = F·(u1 /
    m g)^(1/E), clamped to [0, 1]); None for a log of the sim plant."""
    plant = config.get("plant")
    if not isinstance(plant, dict) or plant.get("kind") != "mavlink":
        return None
    link = plant.get("mavlink")
    if not isinstance(link, dict):
        return None
    try:
        weight = float(plant.get("weight_n", VehicleParams().hover_thrust))
        hover = float(link["hover_throttle"])
        exponent = float(link.get("thrust_exponent", 1.0))
    except (KeyError, TypeError, ValueError):
        return None  # an unreadable calibration: no thrust map, the rest still fits
    if not (weight > 0.0 and 0.0 < hover < 1.0 and exponent > 0.0):
        return None
    u1 = np.where(np.isfinite(thrust_n), thrust_n, weight)
    ratio = np.maximum(u1, 0.0) / weight
    out: np.ndarray = np.clip(hover * ratio ** (1.0 / exponent), 0.0, 1.0)
    return out
