"""Each lesson's claim, flown in the simulator (short runs: the whole set takes a second).

A check returns what it measured and whether the claim held, so a test, the docs and a
curious teacher (``gcs lesson NAME --check``) read the same numbers.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from gcs.core.estimator import MocapNoise
from gcs.core.models import PITCH_INPUT, PITCH_STIFFNESS
from gcs.core.smc import SlidingModeGains
from gcs.core.trajectories import Circle, Hover, Step
from gcs.sim.runner import Scenario, SimResult, simulate

__all__ = ["CHECKS", "Finding", "check_lesson"]

CIRCLE = Circle(center=(0.0, 0.0, 1.0), laps=1)


@dataclasses.dataclass(frozen=True)
class Finding:
    """What a lesson's check measured.

    Attributes:
        lesson: The lesson's name.
        claim: What the student should see.
        measured: The numbers, by name (units in the names).
        holds: Whether the claim held.
    """

    lesson: str
    claim: str
    measured: dict[str, Any]
    holds: bool


def _fly(**kwargs: Any) -> SimResult:
    return simulate(Scenario(name=kwargs.pop("name", "lesson"), **kwargs))


def _surface() -> tuple[dict[str, Any], bool]:
    settle: dict[str, Any] = {}
    for lam in (0.5, 1.0, 2.0, 4.0):
        r = _fly(
            trajectory=Step(offset=(0.5, 0.0, 0.0), duration=12.0),
            gains=SlidingModeGains(lambda_x=lam),
        )
        settle[f"settle_s_lambda_{lam:g}"] = r.step_response()["settle_time_s"]["x"]
    s = [float("inf") if v is None else float(v) for v in settle.values()]
    holds = (
        s[0] > s[1] > s[2]
        and s[3] > 0.8 * s[2]  # the reaching phase now limits: λ = 4 gains little
    )
    return settle, holds


def _chattering() -> tuple[dict[str, Any], bool]:
    out: dict[str, Any] = {}
    for eps in (0.5, 0.2, 0.1, 0.05, 0.001):
        r = _fly(trajectory=Hover(duration=6.0), gains=SlidingModeGains(epsilon=eps)).summary()
        out[f"chatter_deg_per_tick_eps_{eps:g}"] = r["chatter_deg_per_tick"]
        out[f"rmse_x_mm_eps_{eps:g}"] = r["rmse_mm"]["x"]
    c = list(out[k] for k in out if k.startswith("chatter"))
    rmse = list(out[k] for k in out if k.startswith("rmse"))
    rising = all(a < b for a, b in itertools.pairwise(c[:4]))
    return out, rising and c[4] > 3.0 * c[0] and rmse[4] > 10.0 * rmse[0]


def _mismatch() -> tuple[dict[str, Any], bool]:
    a = _fly(trajectory=CIRCLE, plant="autopilot").summary()["rmse_mm"]
    f = _fly(trajectory=CIRCLE, plant="full").summary()["rmse_mm"]
    out = {
        "autopilot_rmse_x_mm": a["x"],
        "autopilot_rmse_y_mm": a["y"],
        "autopilot_ratio_y_over_x": a["y"] / a["x"],
        "full_rmse_x_mm": f["x"],
        "full_rmse_y_mm": f["y"],
    }
    return out, a["y"] > 1.2 * a["x"] and max(f["x"], f["y"]) < 3.0


def predicted_wind_offset_m(force_n: float, epsilon: float, gains: SlidingModeGains) -> float:
    """The boundary layer's steady offset along x: σ·sat(s) must supply the wind's
    acceleration through the pitch autopilot's DC gain (183.62/252.15 ≈ 0.728)."""
    m, g = 0.5, 9.8
    k = PITCH_INPUT / PITCH_STIFFNESS
    tilt = math.atan(force_n / (m * g))
    acc = math.sin(tilt / k) * (m * g / math.cos(tilt)) / m
    r = acc / gains.sigma_x
    return epsilon * r / (1.0 - r) / gains.lambda_x


def _wind() -> tuple[dict[str, Any], bool]:
    out: dict[str, Any] = {}
    quiet = MocapNoise(position_mm=0.0, angle_mrad=0.0)
    for eps in (0.5, 0.1):
        gains = SlidingModeGains(epsilon=eps)
        r = _fly(trajectory=Hover(duration=20.0), wind=(0.2, 0.0, 0.0), gains=gains, mocap=quiet)
        noisy = _fly(trajectory=Hover(duration=10.0), wind=(0.2, 0.0, 0.0), gains=gains)
        out[f"offset_x_mm_eps_{eps:g}"] = 1e3 * float(
            np.mean(r.truth[-600:, 0] - r.reference[-600:, 0])
        )
        out[f"predicted_mm_eps_{eps:g}"] = 1e3 * predicted_wind_offset_m(0.2, eps, gains)
        out[f"chatter_deg_per_tick_eps_{eps:g}"] = noisy.summary()["chatter_deg_per_tick"]
    o5, o1 = out["offset_x_mm_eps_0.5"], out["offset_x_mm_eps_0.1"]
    holds = (
        abs(o5 - out["predicted_mm_eps_0.5"]) < 0.02 * o5
        and abs(o1 - out["predicted_mm_eps_0.1"]) < 0.02 * o1
        and o1 < o5 / 4.0
        and out["chatter_deg_per_tick_eps_0.1"] > 2.0 * out["chatter_deg_per_tick_eps_0.5"]
    )
    return out, holds


def _beyond() -> tuple[dict[str, Any], bool]:
    out: dict[str, Any] = {}
    quiet = MocapNoise(position_mm=0.0, angle_mrad=0.0)
    for law in ("smc", "smc-i", "stsmc"):
        r = _fly(trajectory=Hover(duration=20.0), wind=(0.2, 0.0, 0.0), controller=law, mocap=quiet)
        noisy = _fly(trajectory=Hover(duration=10.0), wind=(0.2, 0.0, 0.0), controller=law)
        out[f"offset_x_mm_{law}"] = 1e3 * float(np.mean(r.truth[-600:, 0] - r.reference[-600:, 0]))
        out[f"chatter_deg_per_tick_{law}"] = noisy.summary()["chatter_deg_per_tick"]
    holds = (
        130.0 < out["offset_x_mm_smc"] < 160.0
        and all(abs(out[f"offset_x_mm_{law}"]) < 5.0 for law in ("smc-i", "stsmc"))
        and all(out[f"chatter_deg_per_tick_{law}"] <= 1.0 for law in ("smc-i", "stsmc"))
    )
    return out, holds


def _smc_vs_pid() -> tuple[dict[str, Any], bool]:
    smc = _fly(trajectory=CIRCLE, controller="smc").summary()["rmse_mm"]
    pid = _fly(trajectory=CIRCLE, controller="pid").summary()["rmse_mm"]
    out = {
        "smc_rmse_x_mm": smc["x"],
        "smc_rmse_y_mm": smc["y"],
        "pid_rmse_x_mm": pid["x"],
        "pid_rmse_y_mm": pid["y"],
    }
    return out, smc["x"] < pid["x"] and smc["y"] < pid["y"]


CHECKS: dict[str, Callable[[], tuple[dict[str, Any], bool]]] = {
    "surface": _surface,
    "chattering": _chattering,
    "mismatch": _mismatch,
    "wind": _wind,
    "beyond": _beyond,
    "smc-vs-pid": _smc_vs_pid,
}


def check_lesson(name: str) -> Finding:
    """Flies lesson ``name``'s claim; see :class:`Finding`."""
    from gcs.lessons._catalogue import get_lesson

    lesson = get_lesson(name)
    measured, holds = CHECKS[name]()
    return Finding(name, lesson.expect, measured, bool(holds))
