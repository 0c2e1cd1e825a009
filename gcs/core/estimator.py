"""Motion-capture model and the state estimator the controller sees.

Vicon gives pose only (position and Euler angles) at the controller rate. Velocities and
angle rates come from a backward difference followed by a first-order low-pass,
v ← v + α(Δp/T − v) with α = T/(T + 1/(2π f_c)), f_c = 10 Hz by default. A dropped
sample is bridged by dead reckoning, and the next difference spans the gap.

Estimator memory is a float64 vector of ``ESTIMATOR_SIZE`` values: the last measured
pose (6), the filtered rates (6), and the number of ticks since that pose.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt

from gcs.core._jit import kernel
from gcs.core._validate import check_range
from gcs.core.angles import wrap_angle
from gcs.core.layout import POSE_COLUMNS

__all__ = [
    "ESTIMATOR_SIZE",
    "MocapNoise",
    "estimator_init",
    "estimator_update",
    "lowpass_alpha",
]

FloatArray = npt.NDArray[np.float64]
ESTIMATOR_SIZE = 13


@dataclasses.dataclass(frozen=True, kw_only=True)
class MocapNoise:
    """The simulated motion-capture system (not in the paper; defaults in docs/paper.md).

    Attributes:
        position_mm: Standard deviation of position noise, mm.
        angle_mrad: Standard deviation of angle noise, mrad.
        latency_ticks: Age of the sample the controller gets, in whole ticks.
        dropout: Probability that a tick's sample is missing, [0, 0.9].
        cutoff_hz: Low-pass cutoff of the velocity filter, Hz.
    """

    position_mm: float = 0.3
    angle_mrad: float = 0.3
    latency_ticks: int = 0
    dropout: float = 0.0
    cutoff_hz: float = 10.0

    def __post_init__(self) -> None:
        check_range("mocap", "position_mm", self.position_mm, lo=0.0, hi=1000.0, unit="mm")
        check_range("mocap", "angle_mrad", self.angle_mrad, lo=0.0, hi=1000.0, unit="mrad")
        if isinstance(self.latency_ticks, bool) or not isinstance(self.latency_ticks, int):
            got = self.latency_ticks
            raise ValueError(f"mocap latency_ticks must be a whole number in [0, 120], got {got!r}")
        check_range("mocap", "latency_ticks", self.latency_ticks, lo=0, hi=120, unit="ticks")
        check_range("mocap", "dropout", self.dropout, lo=0.0, hi=0.9)
        check_range(
            "mocap", "cutoff_hz", self.cutoff_hz, lo=0.0, hi=1000.0, lo_open=True, unit="Hz"
        )

    def streams(self, seed: int) -> MocapStreams:
        """The noise and dropout streams of ``seed`` (see :class:`MocapStreams`)."""
        return MocapStreams(self, seed)

    def draw(self, ticks: int, seed: int) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """Every tick's noise (ticks × 6: x, y, z m; φ, θ, ψ rad) and dropout mask."""
        return self.streams(seed).draw(ticks)


class MocapStreams:
    """Seeded noise and dropout draws, identical however they are chunked.

    Noise and dropouts come from two independent child streams of one seed, so drawing
    tick by tick (the controller process) and all at once (``gcs sim``) give the same
    numbers, and turning dropouts on does not change the noise.
    """

    def __init__(self, mocap: MocapNoise, seed: int) -> None:
        noise_seed, drop_seed = np.random.SeedSequence(seed).spawn(2)
        self._mocap = mocap
        self._noise = np.random.default_rng(noise_seed)
        self._drop = np.random.default_rng(drop_seed)

    def draw(self, ticks: int) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """The next ``ticks`` ticks' noise (ticks × 6) and dropout mask."""
        m = self._mocap
        noise = self._noise.standard_normal((ticks, 6))
        noise[:, :3] *= m.position_mm * 1e-3
        noise[:, 3:] *= m.angle_mrad * 1e-3
        dropped = self._drop.random(ticks) < m.dropout
        return noise, dropped


def lowpass_alpha(dt: float, cutoff_hz: float) -> float:
    """α = T/(T + 1/(2π f_c)) of the first-order velocity filter."""
    return dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))


@kernel
def estimator_init(state0: FloatArray, dt: float, memory: FloatArray) -> None:
    """Warm start: as if the estimator had been running before t = 0 along the initial
    velocity, so the first difference reproduces it and the filter has nothing to settle.
    """
    for j in range(6):
        c = POSE_COLUMNS[j]
        memory[j] = state0[c] - state0[c + 3] * dt
        memory[6 + j] = state0[c + 3]
    memory[12] = 1.0


@kernel
def estimator_update(
    pose: FloatArray, valid: bool, alpha: float, dt: float, memory: FloatArray, est: FloatArray
) -> None:
    """Feeds one mocap sample (or its absence) and writes the state estimate.

    Args:
        pose: Measured x, y, z (m), φ, θ, ψ (rad).
        valid: False when this tick's sample was dropped.
        alpha: Low-pass coefficient (:func:`lowpass_alpha`).
        dt: Tick, s.
        memory: Estimator memory (``ESTIMATOR_SIZE``), updated in place.
        est: Output state estimate (layout STATE).
    """
    n = memory[12]
    if valid:
        for j in range(6):
            delta = pose[j] - memory[j]
            if j >= 3:
                delta = wrap_angle(delta)
            rate = delta / (n * dt)
            memory[6 + j] += alpha * (rate - memory[6 + j])
            memory[j] = pose[j]
        memory[12] = 1.0
        for j in range(6):
            c = POSE_COLUMNS[j]
            est[c] = memory[j]
            est[c + 3] = memory[6 + j]
    else:
        # Dead reckoning from the last sample; the filter state is kept as it was.
        for j in range(6):
            c = POSE_COLUMNS[j]
            est[c] = memory[j] + memory[6 + j] * n * dt
            est[c + 3] = memory[6 + j]
        est[8] = wrap_angle(est[8])
        memory[12] = n + 1.0
