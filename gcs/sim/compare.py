"""``gcs sim compare``: the paper's scenarios under each controller, beside its figures."""

from __future__ import annotations

from typing import Any, Final

from gcs.core.controller import ControllerName
from gcs.core.smc import SlidingModeGains
from gcs.core.trajectories import Circle, Fig7Tour, Hover
from gcs.sim.runner import Scenario, simulate

__all__ = ["COMPARE_CASES", "CONTROLLERS", "run_compare"]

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
)
CONTROLLERS: Final[tuple[ControllerName, ...]] = ("smc", "smc-pid", "pid")


def run_compare(*, seed: int = 0) -> list[dict[str, Any]]:
    """Flies every case under every controller; one row per (case, controller)."""
    rows: list[dict[str, Any]] = []
    for case, paper, settings in COMPARE_CASES:
        for controller in CONTROLLERS:
            scenario = Scenario(name=case, controller=controller, seed=seed, **settings)
            summary = simulate(scenario).summary()
            rows.append(
                {
                    "case": case,
                    "controller": controller,
                    "rmse_mm": summary["rmse_mm"],
                    "max_error_mm": summary["max_error_mm"],
                    "chatter_deg_per_tick": summary["chatter_deg_per_tick"],
                    "max_tilt_cmd_deg": summary["max_tilt_cmd_deg"],
                    "paper": paper,
                }
            )
    return rows
