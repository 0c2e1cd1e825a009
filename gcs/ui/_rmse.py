"""Tracking error as the UI shows it: rolling window, since the start, per lap (pure).

Fed with telemetry rows (the controller's estimate against its reference), so the panel's
numbers are what anyone can recompute from the published telemetry.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
import numpy.typing as npt

from gcs.core.angles import wrap_angle

__all__ = ["AXES", "PAPER_FIGURES_MM", "RmseRow", "RmseTracker"]

FloatArray = npt.NDArray[np.float64]
AXES = ("x", "y", "z", "psi")
"""Error axes: x, y, z (reported in mm) and ψ (reported in degrees)."""

PAPER_FIGURES_MM: dict[str, dict[str, str]] = {
    "hover": {"x": "< 3.5", "y": "< 3.5", "z": "< 3.5"},
    "circle": {"x": "4.5", "y": "16.8"},
}
"""What the paper measured on hardware (Selby, Vicon), mm, by trajectory name."""


@dataclasses.dataclass(frozen=True)
class RmseRow:
    """One line of the panel: RMSE and max |error| per axis.

    Attributes:
        label: What the row covers (``window``, ``since start``, ``lap 2``).
        samples: Telemetry samples counted.
        rmse: Per axis: x, y, z in mm, ψ in degrees.
        max_abs: Largest |error| per axis, same units.
    """

    label: str
    samples: int
    rmse: tuple[float, float, float, float]
    max_abs: tuple[float, float, float, float]


class _Accumulator:
    def __init__(self) -> None:
        self.n = 0
        self.sq = np.zeros(4)
        self.max = np.zeros(4)

    def add(self, e: FloatArray) -> None:
        self.n += 1
        self.sq += e * e
        np.maximum(self.max, np.abs(e), out=self.max)

    def row(self, label: str) -> RmseRow:
        r = np.sqrt(self.sq / self.n) if self.n else np.zeros(4)
        return RmseRow(label, self.n, _four(r), _four(self.max))


def _four(v: FloatArray) -> tuple[float, float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))


def error_units(
    state_pos: FloatArray, ref_pos: FloatArray, psi: float, psi_ref: float
) -> FloatArray:
    """The error vector in display units: mm for x, y, z and degrees for ψ (wrapped)."""
    e = np.empty(4)
    e[0:3] = (np.asarray(state_pos) - np.asarray(ref_pos)) * 1e3
    d = wrap_angle(psi - psi_ref)
    e[3] = math.degrees(d)
    return e


class RmseTracker:
    """Accumulates telemetry errors.

    Args:
        window_s: Length of the rolling window, s (telemetry time).
    """

    def __init__(self, *, window_s: float = 10.0) -> None:
        self.window_s = window_s
        self.reset()

    def reset(self) -> None:
        """Forgets everything (the panel's reset, or a new trajectory)."""
        self._window: collections.deque[tuple[float, FloatArray]] = collections.deque()
        self._win_sq = np.zeros(4)
        self._total = _Accumulator()
        self._laps: dict[int, _Accumulator] = {}
        self.started_t: float | None = None
        self.last_t: float | None = None
        """Telemetry time of the newest sample counted, s."""

    def add(self, t: float, error: FloatArray, *, lap: int | None = None) -> None:
        """Counts one sample at telemetry time ``t`` (s); ``lap`` from 0 when known."""
        e = np.asarray(error, dtype=np.float64)
        if not np.all(np.isfinite(e)):
            return
        if self.started_t is None:
            self.started_t = t
        self.last_t = t
        self._total.add(e)
        self._window.append((t, e))
        self._win_sq += e * e
        while self._window and self._window[0][0] < t - self.window_s:
            _, old = self._window.popleft()
            self._win_sq -= old * old
        if lap is not None and lap >= 0:
            self._laps.setdefault(lap, _Accumulator()).add(e)

    def window(self) -> RmseRow:
        n = len(self._window)
        if n == 0:
            return RmseRow("window", 0, (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
        sq = np.maximum(self._win_sq, 0.0)  # running sums can dip below 0 by rounding
        arr = np.array([e for _, e in self._window])
        return RmseRow(
            f"last {self.window_s:g} s", n, _four(np.sqrt(sq / n)), _four(np.abs(arr).max(axis=0))
        )

    def total(self) -> RmseRow:
        return self._total.row("since start")

    def laps(self) -> list[RmseRow]:
        return [self._laps[k].row(f"lap {k + 1}") for k in sorted(self._laps)]
