"""The flight envelope against a gain fuzzer, on the sim clock (a healthy loop, no load):
a TRACKING circle with a random in-range SMC gain 20 times a second (often an end of its
range) stays within 2x the RMSE of the untouched circle; with the envelope off it does not."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from gcs.bus.messages import GainsRequest
from gcs.controller.node import ControllerNode, NodeConfig
from gcs.core.envelope import GainEnvelope
from gcs.core.settings import GAIN_LIMITS
from gcs.core.smc import GAIN_NAMES
from gcs.core.trajectories import Circle

SECONDS = 60.0
WINDOW = 1200  # the controller's 10 s RMSE window


def _worst_window_rmse_mm(*, fuzz: bool, envelope: GainEnvelope | None) -> tuple[float, int]:
    circle = Circle(laps=int(SECONDS / 10) + 3)
    n = ControllerNode(NodeConfig(clock="sim", envelope=envelope))
    n.place(circle.initial_state())
    n.flight.begin_scenario(0.0, circle)
    rng = random.Random(0)
    errors: list[float] = []
    refused = 0

    def observe(node: ControllerNode) -> None:
        nonlocal refused
        if node.k <= WINDOW:
            return  # the first lap settles the estimator
        e = node.estimate[0:3] - node.reference[0:3]
        errors.append(math.hypot(e[0], e[1]))
        if fuzz and node.k % 6 == 0:  # 20 a second at 120 Hz
            name = rng.choice(GAIN_NAMES)
            lo, hi = GAIN_LIMITS[name]
            # The ends of the ranges too (sigma = 0, epsilon = 5): a hostile fuzzer's picks.
            value = rng.choice((lo, lo, hi, rng.uniform(lo, hi), rng.uniform(lo, hi)))
            try:
                node.commands.apply("gains", GainsRequest(gains={name: value}))
            except ValueError:
                refused += 1

    n.on_tick.append(observe)
    n.run(ticks=round((SECONDS + 10.0) * 120))
    a = np.asarray(errors)
    windows = [
        math.sqrt(float(np.mean(a[i : i + WINDOW] ** 2))) for i in range(0, a.size - WINDOW, 120)
    ]
    return max(windows) * 1e3, refused


@pytest.mark.slow  # three simulated minutes, tick by tick through the node
def test_the_envelope_keeps_a_fuzzed_circle_within_twice_its_rmse() -> None:
    normal, _ = _worst_window_rmse_mm(fuzz=False, envelope=GainEnvelope())
    fuzzed, refused = _worst_window_rmse_mm(fuzz=True, envelope=GainEnvelope())
    unguarded, _ = _worst_window_rmse_mm(fuzz=True, envelope=None)
    print(
        f"\nworst 10 s RMSE xy: normal {normal:.1f} mm, fuzzed {fuzzed:.1f} mm "
        f"({refused} refused), envelope off {unguarded:.1f} mm"
    )
    assert refused > 0
    assert fuzzed <= 2.0 * normal
    assert unguarded > 2.0 * normal  # the fuzzer does find gains that lose the circle
