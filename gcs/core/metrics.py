"""Tracking metrics over a flown run (numpy, no I/O).

All take arrays sampled at the controller's ticks: ``t`` (N,), true states (N, 12),
references (N, 12), commands (N, 5).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from gcs.core.angles import wrap_angles

__all__ = [
    "RollingRmse",
    "chatter_deg_per_tick",
    "eval_window",
    "max_error_mm",
    "max_tilt_cmd_deg",
    "rise_time",
    "rmse_mm",
    "settle_time",
    "yaw_rmse_deg",
]

FloatArray = npt.NDArray[np.float64]


def eval_window(n: int, eval_from: float) -> slice:
    """The rows from fraction ``eval_from`` of the run to its end."""
    if not 0.0 <= eval_from < 1.0:
        raise ValueError(f"eval_from must be in [0, 1), got {eval_from!r}")
    return slice(min(math.floor(eval_from * n), n - 1), n)


def rmse_mm(truth: FloatArray, refs: FloatArray) -> dict[str, float]:
    """Per-axis RMSE of true position against the reference, mm."""
    err = truth[:, 0:3] - refs[:, 0:3]
    values = np.sqrt(np.mean(err * err, axis=0)) * 1e3
    return {axis: float(v) for axis, v in zip("xyz", values, strict=True)}


def yaw_rmse_deg(truth: FloatArray, refs: FloatArray) -> float:
    """RMSE of the wrapped yaw error, degrees."""
    e = wrap_angles(truth[:, 8] - refs[:, 9])
    return float(np.degrees(np.sqrt(np.mean(e * e))))


def max_error_mm(truth: FloatArray, refs: FloatArray) -> float:
    """Largest 3D position error, mm."""
    return float(np.max(np.linalg.norm(truth[:, 0:3] - refs[:, 0:3], axis=1)) * 1e3)


def max_tilt_cmd_deg(cmd: FloatArray) -> float:
    """Largest commanded roll or pitch magnitude, degrees."""
    return float(np.degrees(np.max(np.abs(cmd[:, 0:2]))))


def chatter_deg_per_tick(cmd: FloatArray) -> float:
    """Mean |Δθd| between consecutive ticks, degrees: how much the command chatters."""
    if cmd.shape[0] < 2:
        return 0.0
    return float(np.degrees(np.mean(np.abs(np.diff(cmd[:, 1])))))


def _first_time_below(t: FloatArray, err: FloatArray, level: float) -> float | None:
    idx = np.flatnonzero(err <= level)
    return float(t[idx[0]]) if idx.size else None


def rise_time(t: FloatArray, error: FloatArray) -> float | None:
    """Time for |error| to fall from 90 % to 10 % of its initial value, s (None if never)."""
    e = np.abs(error)
    e0 = e[0]
    if e0 == 0.0:
        return None
    t90 = _first_time_below(t, e, 0.9 * e0)
    t10 = _first_time_below(t, e, 0.1 * e0)
    if t90 is None or t10 is None:
        return None
    return t10 - t90


def settle_time(t: FloatArray, error: FloatArray, *, band: float = 0.02) -> float | None:
    """First time after which |error| stays within ``band`` of its initial value, s."""
    e = np.abs(error)
    e0 = e[0]
    if e0 == 0.0:
        return 0.0
    outside = np.flatnonzero(e > band * e0)
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    if last + 1 >= t.size:
        return None
    return float(t[last + 1])


class RollingRmse:
    """Per-axis RMSE of position errors over the last ``window`` samples (a ring buffer).

    Args:
        window: Samples the RMSE covers (the controller's 10 s at its rate).
    """

    def __init__(self, window: int) -> None:
        if window < 1:
            raise ValueError(f"window must be at least 1 sample, got {window}")
        self._sq = np.zeros((window, 3))
        self._n = 0
        self._i = 0

    def add(self, error: FloatArray) -> None:
        """Adds one position error (x, y, z), m."""
        self._sq[self._i] = error * error
        self._i = (self._i + 1) % self._sq.shape[0]
        self._n = min(self._n + 1, self._sq.shape[0])

    def reset(self) -> None:
        """Forgets every sample."""
        self._n = 0
        self._i = 0

    def mm(self) -> tuple[float, float, float]:
        """The RMSE of x, y and z over the samples held, mm (zeros before the first)."""
        if self._n == 0:
            return (0.0, 0.0, 0.0)
        r = np.sqrt(self._sq[: self._n].mean(axis=0)) * 1e3
        return (float(r[0]), float(r[1]), float(r[2]))
