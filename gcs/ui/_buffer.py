"""A fixed-size ring of telemetry rows, written by the bus thread, read by the render thread.

Each row packs one Telemetry message into floats (columns :data:`COLUMNS`), so a plot
frame is a slice of one array rather than a walk over message objects.
"""

from __future__ import annotations

import threading

import numpy as np
import numpy.typing as npt

__all__ = ["COL", "COLUMNS", "MODE_CODES", "TelemetryRing"]

FloatArray = npt.NDArray[np.float64]
COLUMNS = (
    "t", "x", "y", "z", "xd", "yd", "zd", "phi", "theta", "psi", "psid",
    "s_x", "s_y", "s_z", "s_psi", "roll_d", "pitch_d", "thrust", "gains_rev", "seq", "mode",
)  # fmt: skip
"""Columns of a row: telemetry time (s), position and reference (m), yaw and its reference
(rad), roll and pitch (rad), the sliding variables, the commanded roll and pitch (rad)
and thrust (N), the gains revision, the sequence number, and the tick's own flight state
as :data:`MODE_CODES` give it."""
COL = {name: i for i, name in enumerate(COLUMNS)}
MODE_CODES = {"HOVER": 1.0, "TRACKING": 2.0}
"""The ``mode`` column: what the tick's telemetry says it was flying (0: anything else).
The RMSE counts a tick by its own state: the status, at 2 Hz, lags it by up to half a
second, and after an E-STOP that lag counted the fall as tracking."""


class TelemetryRing:
    """The last ``capacity`` telemetry rows.

    Args:
        capacity: Rows kept (120 Hz × 20 s = 2400 by default).
    """

    def __init__(self, capacity: int = 2400) -> None:
        self._rows = np.zeros((capacity, len(COLUMNS)))
        self._next = 0
        self._count = 0
        self._lock = threading.Lock()
        self.written = 0  # rows ever written (the render thread sees what is new)

    def append(self, row: FloatArray) -> None:
        with self._lock:
            self._rows[self._next] = row
            self._next = (self._next + 1) % self._rows.shape[0]
            self._count = min(self._count + 1, self._rows.shape[0])
            self.written += 1

    def clear(self) -> None:
        with self._lock:
            self._count = 0
            self._next = 0

    def snapshot(self) -> FloatArray:
        """A copy of the rows, oldest first."""
        with self._lock:
            n, cap, i = self._count, self._rows.shape[0], self._next
            if n < cap:
                return self._rows[:n].copy()
            return np.concatenate([self._rows[i:], self._rows[:i]])

    def latest(self) -> FloatArray | None:
        with self._lock:
            if self._count == 0:
                return None
            row: FloatArray = self._rows[(self._next - 1) % self._rows.shape[0]].copy()
            return row
