"""A train of position steps: the reference jumps between two points (a trajectory plugin).

The step response of the paper's sliding surface, live: with the lesson "surface", watch
the error fall each time the reference jumps, faster for a larger λ.
    gcs sim plugin --trajectory steps --set offset=0.5,0,0
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gcs.core.trajectories import TrajectoryBase


@dataclasses.dataclass(frozen=True, kw_only=True)
class Steps(TrajectoryBase):
    """Holds ``center`` then ``center + offset``, each for ``hold`` seconds, ``count`` times."""

    center: tuple[float, float, float] = (0.0, 0.0, 1.0)  # m
    offset: tuple[float, float, float] = (0.5, 0.0, 0.0)  # m, the size of each step
    hold: float = 6.0  # s at each point: long enough to settle at λ = 1
    count: int = 10  # steps

    def __post_init__(self) -> None:
        if not (1.0 <= self.hold <= 600.0 and 1 <= self.count <= 1000):
            raise ValueError("hold must be in [1, 600] s and count in [1, 1000]")
        if max(abs(v) for v in self.offset) > 2.0:
            raise ValueError("each offset component must be within ±2 m")

    @property
    def duration(self) -> float:
        return self.hold * self.count

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float).reshape(-1), 0.0, self.duration)
        # Odd holds sit at the offset point. Velocity and acceleration stay zero: a step
        # is a jump in position only, which is what makes it a step response.
        away = (np.minimum(t // self.hold, self.count - 1) % 2 == 1)[:, None]
        out = np.zeros((t.size, 12))
        out[:, 0:3] = np.asarray(self.center) + away * np.asarray(self.offset)
        return out


TRAJECTORIES = {"steps": Steps}
