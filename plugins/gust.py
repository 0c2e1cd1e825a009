"""A wind gust: the "1 − cos" gust of aircraft design, as a force on the vehicle (a plant plugin).

Try it:  gcs sim hover --plant-option gust --set peak=0.3 --set start=4
A plant plugin adds a world-frame force (N) to the simulated vehicle every tick.
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass
class Gust:
    """Force rising and falling smoothly, F(τ) = peak·(1 − cos 2πτ/length)/2, then calm."""

    peak: float = 0.2  # N; 0.2 N pushes Table I's 0.5 kg vehicle at 0.4 m/s²
    start: float = 3.0  # s after the run starts
    length: float = 2.0  # s the gust lasts
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)  # world frame, normalised below

    def force(self, t: float, state, command) -> tuple[float, float, float]:
        tau = t - self.start
        if not 0.0 <= tau <= self.length:
            return (0.0, 0.0, 0.0)
        size = self.peak * 0.5 * (1.0 - math.cos(2.0 * math.pi * tau / self.length))
        norm = math.sqrt(sum(d * d for d in self.direction)) or 1.0
        return tuple(size * d / norm for d in self.direction)


PLANTS = {"gust": Gust}
