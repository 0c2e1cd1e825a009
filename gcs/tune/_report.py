"""The table ``gcs identify`` prints: each coefficient, its interval, R², the paper's."""

from __future__ import annotations

import dataclasses

from gcs.core.identify import AxisFit, Identification
from gcs.core.vehicle_model import PAPER_MODEL

__all__ = ["identification_table"]

_UNITS = {"wn": "rad/s", "zeta": "", "dc_gain": "", "delay_ticks": "ticks",
          "delay_fit_ticks": "ticks", "gain": "m/s^2", "drag": "1/s", "bias": "m/s^2",
          "hover_throttle": "", "exponent": "", "weight_n": "N"}  # fmt: skip
_NOT_FITTED = {"delay_ticks", "weight_n"}  # shown without an interval


def _rows(label: str, fit: AxisFit, paper: dict[str, float]) -> list[str]:
    out = []
    for i, (name, value) in enumerate(fit.values.items()):
        ci = fit.ci95.get(name, 0.0)
        shown = f"{value:.0f}" if name == "delay_ticks" else f"{value:.4g}"
        interval = "" if name in _NOT_FITTED or ci == 0.0 else f"± {ci:.2g}"
        r2 = f"{fit.r2:.4f}" if i == 0 else ""
        ref = f"{paper[name]:>8.4g}" if name in paper else f"{'-':>8}"
        out.append(
            f"{label if i == 0 else '':<8} {name:<15} {shown:>10} {interval:<10} "
            f"{_UNITS[name]:<6} {ref}  {r2}"
        )
    return out


def identification_table(result: Identification, *, source: str = "") -> str:
    """A readable table; the paper column holds eq 13 (errata signs) and eq 12."""
    head = (
        f"{'axis':<8} {'coefficient':<15} {'fitted':>10} {'95 % CI':<10} {'unit':<6} "
        f"{'paper':>8}  R²"
    )
    lines = [f"identified from {source}" if source else "identified", head, "-" * len(head)]
    for label, fit, paper in (
        ("roll", result.roll, dataclasses.asdict(PAPER_MODEL.roll)),
        ("pitch", result.pitch, dataclasses.asdict(PAPER_MODEL.pitch)),
        ("x", result.x, dataclasses.asdict(PAPER_MODEL.x)),
        ("y", result.y, dataclasses.asdict(PAPER_MODEL.y)),
    ):
        lines += _rows(label, fit, {k: float(v) for k, v in paper.items()})
    if result.thrust_map is not None:
        lines += _rows("thrust", result.thrust_map, {})
    lines.append(
        "attitude: eq 13 form, R² of the simulated angle (both high-passed: --highpass), "
        "delay_fit_ticks the delay to a fraction of a tick (the model file holds it "
        "rounded); translation: eq 12 form, R² of the acceleration (paper: eq 12's Vicon fit)"
    )
    if result.thrust_map is not None:
        t = result.thrust_map.values
        lines.append(
            "thrust: u1 = weight_n·(throttle/hover_throttle)^exponent in eq 11's z row (drag "
            "Dz), R² of the vertical acceleration; fly with --hover-throttle "
            f"{t['hover_throttle']:.3f} --thrust-exponent {t['exponent']:.3g}"
        )
    return "\n".join(lines)
