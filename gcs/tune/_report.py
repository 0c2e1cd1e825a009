"""The table ``gcs identify`` prints: each coefficient, its interval, R², the paper's."""

from __future__ import annotations

import dataclasses

from gcs.core.identify import AxisFit, Identification
from gcs.core.vehicle_model import PAPER_MODEL

__all__ = ["identification_table"]

_UNITS = {"wn": "rad/s", "zeta": "", "dc_gain": "", "delay_ticks": "ticks", "gain": "m/s^2",
          "drag": "1/s", "bias": "m/s^2"}  # fmt: skip


def _rows(label: str, fit: AxisFit, paper: dict[str, float]) -> list[str]:
    out = []
    for i, (name, value) in enumerate(fit.values.items()):
        ci = fit.ci95.get(name, 0.0)
        shown = f"{value:.0f}" if name == "delay_ticks" else f"{value:.4g}"
        interval = "" if name == "delay_ticks" else f"± {ci:.2g}"
        r2 = f"{fit.r2:.4f}" if i == 0 else ""
        out.append(
            f"{label if i == 0 else '':<8} {name:<12} {shown:>10} {interval:<10} "
            f"{_UNITS[name]:<6} {paper[name]:>8.4g}  {r2}"
        )
    return out


def identification_table(result: Identification, *, source: str = "") -> str:
    """A readable table; the paper column holds eq 13 (errata signs) and eq 12."""
    head = (
        f"{'axis':<8} {'coefficient':<12} {'fitted':>10} {'95 % CI':<10} {'unit':<6} "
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
    lines.append(
        "attitude: eq 13 form, R² of the simulated angle (both high-passed: --highpass); "
        "translation: eq 12 form, R² of the "
        "acceleration (paper: eq 12's Vicon fit)"
    )
    return "\n".join(lines)
