"""``gcs sim compare``: the paper's scenarios under each controller, beside its figures.

The rows for ``smc``, ``smc-pid`` and ``pid`` are the paper's laws and the baseline; the
rows for ``smc-i``, ``stsmc`` and ``smc-adaptive`` are the laws beyond its boundary layer
(docs/paper.md, "Beyond the boundary layer"). The gust case needs a time-varying force,
which the compiled loop does not fly: the caller passes a ``fly_gust`` function (the
command line flies the ``gust`` plant plugin), and without one the case is left out.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Final

import numpy as np

from gcs.core.controller import ControllerName
from gcs.core.smc import SlidingModeGains, SmcOptions
from gcs.core.trajectories import Circle, Fig7Tour, Hover
from gcs.sim.runner import Scenario, SimResult, simulate

__all__ = [
    "COMPARE_CASES",
    "CONTROLLERS",
    "GUST",
    "RECOVERED_MM",
    "gust_response",
    "run_compare",
]

# (case, what the paper reports for it, the scenario's settings)
COMPARE_CASES: Final[tuple[tuple[str, str, dict[str, Any]], ...]] = (
    ("hover", "< 3.5 mm per axis (hw, Fig 8)", {"trajectory": Hover()}),
    ("circle", "x 4.5, y 16.8 mm (hw, Fig 9)", {"trajectory": Circle()}),
    ("fig7 tour", "tracks (sim, Fig 7)", {"trajectory": Fig7Tour()}),
    (
        "hover, eps=1e-3",
        "chatter evident (Fig 6)",
        {"trajectory": Hover(duration=10.0), "gains": SlidingModeGains(epsilon=1e-3)},
    ),
    ("hover, wind 0.2 N", "not reported", {"trajectory": Hover(), "wind": (0.2, 0.2, 0.0)}),
    (
        "circle, ap comp",
        "not reported (lead compensation)",
        {"trajectory": Circle(), "options": SmcOptions(autopilot_compensation="lead")},
    ),
)
CONTROLLERS: Final[tuple[ControllerName, ...]] = (
    "smc",
    "smc-pid",
    "pid",
    "smc-i",
    "stsmc",
    "smc-adaptive",
)
GUST: Final[dict[str, Any]] = {"peak": 0.3, "start": 3.0, "length": 2.0}
"""The gust case: the ``gust`` plant plugin's 1 − cos gust along +x, N and s."""
GUST_CASE: Final = "hover, gust 0.3 N"
GUST_DURATION_S: Final = 15.0
RECOVERED_MM: Final = 5.0
"""A gust is over for the controller once the 3D error stays below this, mm."""


def gust_response(result: SimResult, *, start: float) -> tuple[float, float | None]:
    """Peak 3D position error after ``start`` (mm), and the time from ``start`` until the
    error falls below :data:`RECOVERED_MM` for good (s; None if it never does)."""
    err_mm = 1e3 * np.linalg.norm(result.truth[:, 0:3] - result.reference[:, 0:3], axis=1)
    after = result.t >= start
    peak = float(err_mm[after].max())
    outside = np.nonzero(after & (err_mm >= RECOVERED_MM))[0]
    if outside.size == 0:
        return peak, 0.0
    last = int(outside[-1])
    if last == result.t.size - 1:
        return peak, None
    return peak, float(result.t[last + 1] - start)


def _row(case: str, controller: str, paper: str, summary: dict[str, Any]) -> dict[str, Any]:
    return {
        "case": case,
        "controller": controller,
        "rmse_mm": summary["rmse_mm"],
        "max_error_mm": summary["max_error_mm"],
        "chatter_deg_per_tick": summary["chatter_deg_per_tick"],
        "max_tilt_cmd_deg": summary["max_tilt_cmd_deg"],
        "recovery_s": None,
        "paper": paper,
    }


def run_compare(
    *, seed: int = 0, fly_gust: Callable[[Scenario], SimResult] | None = None
) -> list[dict[str, Any]]:
    """Flies every case under every controller; one row per (case, controller).

    Args:
        seed: Seed of the mocap noise.
        fly_gust: Flies a scenario with the gust of :data:`GUST` added; the gust rows
            carry its peak error (``max_error_mm``) and ``recovery_s``.
    """
    rows: list[dict[str, Any]] = []
    for case, paper, settings in COMPARE_CASES:
        for controller in CONTROLLERS:
            scenario = Scenario(name=case, controller=controller, seed=seed, **settings)
            rows.append(_row(case, controller, paper, simulate(scenario).summary()))
    if fly_gust is not None:
        for controller in CONTROLLERS:
            scenario = Scenario(
                name=GUST_CASE,
                controller=controller,
                seed=seed,
                trajectory=Hover(duration=GUST_DURATION_S),
            )
            result = fly_gust(scenario)
            row = _row(GUST_CASE, controller, "not reported", result.summary())
            row["max_error_mm"], row["recovery_s"] = gust_response(result, start=GUST["start"])
            rows.append(row)
    return rows
