"""Simulated Vicon: the true pose, delayed by whole ticks, plus seeded noise and dropouts."""

from __future__ import annotations

from collections import deque

import numpy as np
import numpy.typing as npt

from gcs.core.angles import wrap_angle
from gcs.core.estimator import MocapNoise
from gcs.core.layout import POSE_COLUMNS, RATE_COLUMNS

__all__ = ["SimMocap"]

FloatArray = npt.NDArray[np.float64]
POSE = list(POSE_COLUMNS)
RATES = list(RATE_COLUMNS)
BLOCK = 1200  # ticks of noise drawn at once: ten seconds at 120 Hz


class SimMocap:
    """Samples one pose per tick, as the compiled loop of :mod:`gcs.sim` does.

    Args:
        noise: Noise, latency and dropout settings.
        seed: Seed of the noise streams.
        state0: True state at t = 0; before it, the pose is extrapolated backwards
            along the initial velocity (as if the vehicle had been flying).
        dt: Tick, s.
    """

    def __init__(self, noise: MocapNoise, *, seed: int, state0: FloatArray, dt: float) -> None:
        self.noise = noise
        self._streams = noise.streams(seed)
        self._dt = dt
        self._state0 = np.array(state0, dtype=np.float64)
        self._history: deque[FloatArray] = deque(maxlen=noise.latency_ticks + 1)
        self._k = 0
        self._block_noise = np.zeros((0, 6))
        self._block_drop = np.zeros(0, dtype=bool)
        self._i = 0

    def sample(self, truth: FloatArray) -> tuple[FloatArray, bool]:
        """Takes tick k's true state; returns the pose measured for tick k and whether it
        arrived (False for a dropout)."""
        if self._i >= self._block_noise.shape[0]:
            self._block_noise, self._block_drop = self._streams.draw(BLOCK)
            self._i = 0
        self._history.append(truth[POSE].copy())
        j = self._k - self.noise.latency_ticks
        if j >= 0:
            pose = self._history[0].copy()
        else:
            pose = self._state0[POSE] + self._state0[RATES] * (j * self._dt)
        pose += self._block_noise[self._i]
        pose[5] = wrap_angle(pose[5])
        valid = not bool(self._block_drop[self._i])
        self._i += 1
        self._k += 1
        return pose, valid
