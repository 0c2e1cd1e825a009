"""Ground effect: rotors near the floor give more thrust than far from it (a plant plugin).

Cheeseman and Bennett's estimate for a rotor of radius R at height z:
T_in_ground_effect / T = 1 / (1 − (R / 4z)²). Try it on a take-off:
    gcs sim step --step-z -0.9 --plant-option ground_effect
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass
class GroundEffect:
    """Extra lift u1·(1/(1 − (R/4z)²) − 1) along the thrust axis, below a few rotor radii."""

    rotor_radius: float = 0.1  # m, the Hummingbird's 8-inch propellers
    max_gain: float = 1.5  # the formula blows up as z → R/4; real rotors top out near here

    def force(self, t: float, state, command) -> tuple[float, float, float]:
        z, phi, theta, thrust = state[2], state[6], state[7], command[3]
        ratio = self.rotor_radius / (4.0 * max(z, 1e-3))
        gain = 1.0 / (1.0 - ratio * ratio) if ratio < 0.99 else math.inf
        extra = thrust * (min(gain, self.max_gain) - 1.0)
        # Thrust points along the body's third axis (eq 3 with ψ = 0 is close enough here).
        return (
            extra * math.cos(phi) * math.sin(theta),
            -extra * math.sin(phi),
            extra * math.cos(phi) * math.cos(theta),
        )


PLANTS = {"ground_effect": GroundEffect}
