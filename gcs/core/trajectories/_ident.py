"""The identification manoeuvre: small attitude sweeps from a hover, for ``gcs identify``.

The sliding-mode law feeds the reference acceleration forward (eqs 17–18: θd ≈ ẍd/g at
hover), so a reference whose acceleration is a sine of amplitude ``accel`` commands an
attitude sine of about ``accel/g`` rad. The manoeuvre holds the hover, then flies one
Hann-windowed sine per frequency on x (pitch) and, at other frequencies, on y (roll),
then holds again. Each window spans a whole number of periods, so position, velocity and
acceleration are continuous and every segment ends where it began. The frequencies
(0.5–5.5 Hz) bracket the eq 13 autopilot's poles (about 1–6 Hz), and the lowest ones
show its DC gain and the translational drag.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Final

import numpy as np
import numpy.typing as npt

from gcs.core import layout

from ._base import TrajectoryBase, as_times, check_number, check_vector3

__all__ = ["IDENT_FREQUENCIES_HZ", "Identification"]

IDENT_FREQUENCIES_HZ: Final = (
    (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0),  # x, so pitch
    (0.75, 1.25, 1.75, 2.5, 3.5, 4.5, 5.5),  # y, so roll
)
"""Sine frequency of each segment on x and on y, Hz (each a whole number of periods per
4 s segment)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Identification(TrajectoryBase):
    """Hover, then attitude sweeps on both axes, then hover (32 s by default).

    Args:
        position: Hover point (x, y, z), m.
        accel: Peak reference acceleration per axis, m/s², in (0, 3] (0.6 ≈ 3.5° of tilt).
        segment: Length of each sine segment, s: 4 or a multiple of 4, in [4, 40].
        hold: Hover before and after the sweeps, s, in [0.5, 30].
    """

    name: ClassVar[str] = "ident"

    position: tuple[float, float, float] = (0.0, 0.0, 1.0)
    accel: float = 0.6
    segment: float = 4.0
    hold: float = 2.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", check_vector3("ident position", self.position))
        check_number("ident accel", self.accel, low=0.0, high=3.0, unit="m/s^2", low_open=True)
        seg = check_number("ident segment", self.segment, low=4.0, high=40.0, unit="s")
        if abs(seg / 4.0 - round(seg / 4.0)) > 1e-9:
            raise ValueError(f"ident segment must be a multiple of 4 s in [4, 40], got {seg:g}")
        check_number("ident hold", self.hold, low=0.5, high=30.0, unit="s")

    @property
    def duration(self) -> float:
        """Hold, the sweeps, hold, s."""
        return 2.0 * self.hold + len(IDENT_FREQUENCIES_HZ[0]) * self.segment

    def sample(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Reference rows ``(N, REF_SIZE)`` at the times ``t`` in s."""
        times = as_times(t)
        out = np.zeros((times.shape[0], layout.REF_SIZE), dtype=np.float64)
        out[:, layout.REF_POS] = self.position
        tau = times - self.hold
        big_omega = 2.0 * math.pi / self.segment
        for axis, freqs in enumerate(IDENT_FREQUENCIES_HZ):
            for i, f in enumerate(freqs):
                local = tau - i * self.segment
                inside = (local >= 0.0) & (local < self.segment)
                if not np.any(inside):
                    continue
                s = local[inside]
                omega = 2.0 * math.pi * f
                amp = self.accel / (omega * omega)
                w = 0.5 * (1.0 - np.cos(big_omega * s))
                w1 = 0.5 * big_omega * np.sin(big_omega * s)
                w2 = 0.5 * big_omega * big_omega * np.cos(big_omega * s)
                sn, cs = np.sin(omega * s), np.cos(omega * s)
                out[inside, axis] += amp * w * sn
                out[inside, 3 + axis] = amp * (w1 * sn + w * omega * cs)
                out[inside, 6 + axis] = amp * (w2 * sn + 2.0 * w1 * omega * cs - w * omega**2 * sn)
        return out
