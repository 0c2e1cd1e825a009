"""A Lissajous curve: x and y oscillate at different frequencies (a trajectory plugin).

Try it:  gcs sim plugin --trajectory lissajous --set ratio=3 --set ax=0.6
A trajectory is a class whose constructor's keyword arguments are its parameters (a
dataclass's fields are exactly that); the UI builds an input for each one.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gcs.core.trajectories import TrajectoryBase


@dataclasses.dataclass(frozen=True, kw_only=True)
class Lissajous(TrajectoryBase):
    """x = ax·sin(ratio·ωt + phase), y = ay·sin(ωt), at a fixed height (SI units)."""

    ax: float = 0.5  # m, half-width along x
    ay: float = 0.5  # m, half-width along y
    ratio: int = 2  # x turns this many times for each turn of y (2 draws a figure-8)
    phase: float = 1.5708  # rad, between the x and y waves (π/2)
    period: float = 12.0  # s, one turn of y
    height: float = 1.0  # m
    laps: int = 2

    def __post_init__(self) -> None:
        # Refuse what cannot be flown here, where the number is typed, not mid-flight.
        if not (0.0 < self.ax <= 3.0 and 0.0 < self.ay <= 3.0):
            raise ValueError("ax and ay must be in (0, 3] m")
        if not (1 <= self.ratio <= 6 and 2.0 <= self.period <= 600.0 and 1 <= self.laps <= 100):
            raise ValueError("ratio in [1, 6], period in [2, 600] s, laps in [1, 100]")

    @property
    def duration(self) -> float:
        return self.laps * self.period

    def sample(self, t: np.ndarray) -> np.ndarray:
        # Rows of 12: position, velocity, acceleration (x, y, z), then yaw and its rates.
        t = np.clip(np.asarray(t, dtype=float).reshape(-1), 0.0, self.duration)
        w = 2.0 * math.pi / self.period
        wx = self.ratio * w
        out = np.zeros((t.size, 12))
        out[:, 0] = self.ax * np.sin(wx * t + self.phase)
        out[:, 1] = self.ay * np.sin(w * t)
        out[:, 2] = self.height
        out[:, 3] = self.ax * wx * np.cos(wx * t + self.phase)  # the derivatives are exact:
        out[:, 4] = self.ay * w * np.cos(w * t)  # the SMC feeds the acceleration forward
        out[:, 6] = -self.ax * wx * wx * np.sin(wx * t + self.phase)
        out[:, 7] = -self.ay * w * w * np.sin(w * t)
        return out


TRAJECTORIES = {"lissajous": Lissajous}
